"""What every conditional RBM with Gaussian visibles shares: parameters, the plain Gibbs kernel,
one-frame prediction and free runs.

A model defines ``condition(p, z)`` (what the past and the context fix for a frame: at least the
dynamic biases ``a_hat``, ``b_hat``), ``hidden_probs(v, c)`` and ``visible_mean(h, c)``; the
generation procedure (the FCRBM equations in docs/architecture.md, "Generation") is then, per
new frame: start from the last past frame plus ``init_noise`` times a standard normal draw,
``n_gibbs`` alternating steps ``h = P(h=1 | v) > u``, ``v = E[v | h]``, and a final mean-field
step ``v = E[v | P(h=1 | v)]``. :class:`GibbsKernel` runs it through the model's own equations
on any backend; a model may return a faster kernel with the same numbers from
:meth:`GibbsModel.sampling_kernel` (the FCRBM does, on NumPy).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict
from typing import Any, Generic, Self, TypeVar

import numpy as np

from affectmotion.model.backend import Array, Backend, get_backend
from affectmotion.model.protocol import ModelConfig, SamplingKernel

WEIGHT_INIT_STD = 0.01
_F32 = np.float32
C = TypeVar("C")  # what ``condition`` returns: a model's conditioning (a_hat, b_hat, ...)


class DictConfig:
    """``to_dict``/``from_dict`` for a model's config dataclass (unknown keys are ignored)."""

    def to_dict(self) -> dict:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, d: Mapping) -> Self:
        fields = cls.__dataclass_fields__  # type: ignore[attr-defined]
        return cls(**{k: d[k] for k in fields if k in d})


def flat_past(past: np.ndarray, order: int, n_visible: int) -> np.ndarray:
    """Pasts as float32 rows ``(B, N*D)``: from ``(B, N*D)``, or ``(B, >=N, D)`` (the last N)."""
    past = np.asarray(past, dtype=_F32)
    if past.ndim == 3 and past.shape[1] >= order and past.shape[2] == n_visible:
        past = past[:, -order:].reshape(len(past), order * n_visible)
    if past.ndim != 2 or past.shape[1] != order * n_visible:
        raise ValueError(
            f"past must be (B, {order}, {n_visible}) or (B, {order * n_visible}), got {past.shape}"
        )
    return past


def roll_out(
    predict_next: Callable[[np.ndarray, np.ndarray], np.ndarray],
    order: int,
    seed: np.ndarray,
    context: np.ndarray,
) -> np.ndarray:
    """Generate frame after frame: seed ``(N, D)`` or ``(B, N, D)``, context ``(T, L)`` or
    ``(B, T, L)`` (model coding) -> ``(T, D)`` or ``(B, T, D)`` new frames (seed not included)."""
    seed = np.asarray(seed, dtype=_F32)
    context = np.asarray(context, dtype=_F32)
    single = seed.ndim == 2
    if single:
        seed = seed[None]
    if seed.ndim != 3 or seed.shape[1] < order:
        raise ValueError(f"seed must be (N, D) or (B, N, D) with N >= {order}, got {seed.shape}")
    B, _, D = seed.shape
    if context.ndim == 2:
        context = np.broadcast_to(context, (B, *context.shape))
    if context.ndim != 3 or context.shape[0] != B:
        raise ValueError(f"context must be (T, L) or ({B}, T, L), got {context.shape}")
    T = context.shape[1]
    frames = np.empty((B, order + T, D), dtype=_F32)
    frames[:, :order] = seed[:, -order:]
    for t in range(T):
        frames[:, order + t] = predict_next(frames[:, t : t + order], context[:, t])
    out = frames[:, order:]
    return out[0] if single else out


class GibbsKernel:
    """The generation step through a model's own ``condition``, ``hidden_probs`` and
    ``visible_mean``, on the model's backend (see the module doc)."""

    def __init__(self, model: GibbsModel[Any], n_gibbs: int, init_noise: float) -> None:
        self.model = model
        self.n_gibbs, self.init_noise = int(n_gibbs), _F32(init_noise)

    def step(self, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :class:`~affectmotion.model.protocol.SamplingKernel`."""
        model, xp = self.model, self.model.xp
        c = model.condition(xp.asarray(past), xp.asarray(z))
        v = xp.asarray(past[:, -model.n_visible :] + self.init_noise * noise)
        u = xp.asarray(u)
        for i in range(self.n_gibbs):
            h = xp.greater(model.hidden_probs(v, c), u[:, i])
            v = model.visible_mean(h, c)
        v = model.visible_mean(model.hidden_probs(v, c), c)
        return np.asarray(xp.to_numpy(v), dtype=_F32)


class GibbsModel(Generic[C]):
    """A conditional RBM's parameters and generation; subclasses define ``kind``, ``BIASES``,
    ``AUTOREGRESSIVE`` and the equations ``condition``, ``hidden_probs``, ``visible_mean``
    (``C`` is the type of what ``condition`` returns).

    ``params`` maps the names of ``config.param_shapes()`` to arrays on backend ``xp``."""

    kind = "abstract"
    BIASES: tuple[str, ...] = ()  # no weight decay
    AUTOREGRESSIVE: tuple[str, ...] = ()  # the slower learning rate

    def __init__(
        self, config: ModelConfig, params: Mapping[str, Array], backend: Backend | None = None
    ) -> None:
        self.config = config
        self.xp = get_backend(backend)
        shapes = config.param_shapes()
        if set(params) != set(shapes):
            raise ValueError(f"parameters {sorted(params)} do not match {sorted(shapes)}")
        self.params: dict[str, Array] = {}
        for name, shape in shapes.items():
            x = self.xp.copy(params[name])  # training updates it in place
            if tuple(x.shape) != shape:
                raise ValueError(f"parameter {name} has shape {tuple(x.shape)}, expected {shape}")
            self.params[name] = x
        self.order = int(config.order)
        self.n_visible = int(config.n_visible)
        self.n_hidden = int(config.n_hidden)

    @classmethod
    def init(
        cls, config: ModelConfig, rng: np.random.Generator, backend: Backend | None = None
    ) -> Self:
        """Weights ``0.01 * N(0, 1)``, biases 0, as in Taylor's code (in ``param_shapes`` order)."""
        params = {}
        for name, shape in config.param_shapes().items():
            if name in cls.BIASES:
                params[name] = np.zeros(shape, dtype=_F32)
            else:
                params[name] = _F32(WEIGHT_INIT_STD) * rng.standard_normal(shape, dtype=_F32)
        return cls(config, params, backend)

    # -- conversion -----------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Parameters as float32 NumPy arrays (copies)."""
        return {k: np.array(self.xp.to_numpy(v), dtype=_F32) for k, v in self.params.items()}

    @classmethod
    def from_arrays(
        cls, config: ModelConfig, arrays: Mapping[str, np.ndarray], backend: Backend | None = None
    ) -> Self:
        return cls(config, {k: arrays[k] for k in config.param_shapes()}, backend)

    def to(self, backend: Backend) -> Self:
        """The same parameters on another backend (a copy)."""
        return type(self).from_arrays(self.config, self.to_arrays(), backend)

    def weight_norms(self) -> dict[str, float]:
        """Frobenius norm of every parameter (inf/nan once training has diverged)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return {k: float(np.linalg.norm(v)) for k, v in self.to_arrays().items()}

    # -- the equations (per model) --------------------------------------------------------------
    def condition(self, p: Array, z: Array) -> C:
        """What past ``p`` (B, N*D) and context ``z`` (B, L) fix: ``a_hat``, ``b_hat``, ..."""
        raise NotImplementedError

    def hidden_probs(self, v: Array, c: C) -> Array:
        """``P(h=1 | v, p, z)`` (B, H)."""
        raise NotImplementedError

    def visible_mean(self, h: Array, c: C) -> Array:
        """``E[v | h, p, z]`` (B, D)."""
        raise NotImplementedError

    # -- generation -----------------------------------------------------------------------------
    def sampling_kernel(self, n_gibbs: int, init_noise: float, fast: bool = True) -> SamplingKernel:
        """The generation step with ``n_gibbs`` Gibbs steps from the last frame plus
        ``init_noise`` noise. ``fast=False`` asks for the plain :class:`GibbsKernel` (what a
        faster kernel is checked against); this base class has no other."""
        return GibbsKernel(self, n_gibbs, init_noise)

    def predict_next(
        self,
        past: np.ndarray,
        z: np.ndarray,
        rng: np.random.Generator,
        n_gibbs: int = 30,
        init_noise: float = 0.05,
    ) -> np.ndarray:
        """One new frame per row by the plain kernel, the random numbers drawn from ``rng``:
        first the start noise (B, D), then the uniforms (n_gibbs, B, H). ``past`` (B, N, D) or
        (B, N*D), ``z`` (B, L) or (L,) in the model coding."""
        p = flat_past(past, self.order, self.n_visible)
        B = p.shape[0]
        z = np.broadcast_to(np.asarray(z, dtype=_F32), (B, np.shape(z)[-1]))
        noise = rng.standard_normal((B, self.n_visible), dtype=_F32)
        if n_gibbs > 0:
            u = rng.random((n_gibbs, B, self.n_hidden), dtype=_F32)
        else:
            u = np.empty((0, B, self.n_hidden), _F32)
        kernel = self.sampling_kernel(n_gibbs, init_noise, fast=False)
        return kernel.step(p, z, noise, u.transpose(1, 0, 2))

    def generate(
        self,
        seed: np.ndarray,
        context: np.ndarray,
        rng: np.random.Generator,
        n_gibbs: int = 30,
        init_noise: float = 0.05,
    ) -> np.ndarray:
        """Free run: seed ``(N, D)``/(B, N, D), context per new frame ``(T, L)``/(B, T, L)."""
        return roll_out(
            lambda past, z: self.predict_next(past, z, rng, n_gibbs, init_noise),
            self.order,
            seed,
            context,
        )
