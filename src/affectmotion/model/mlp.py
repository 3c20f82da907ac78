"""A conditional autoregressive MLP: the modern baseline the FCRBM is compared with (issue 24).

    x   = [v(t-N) ... v(t-1), z_t]          (N*D + L,) the flat past and the model context
    h_1 = gelu(x W1 + b1),  h_2 = gelu(h_1 W2 + b2)
    v_t = h_2 W3 + b3                        the mean of the next frame, trained by MSE

``gelu`` is the tanh form (``0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3)))``), the same in
NumPy here and in the torch training loop (:mod:`affectmotion.training.mlp`). Inference is NumPy
float32 only: this module never imports torch.

The model is deterministic: its sampling kernel returns the mean and ignores the sampler's
draws, and it has no sampled hidden units (``n_hidden`` is 0, so the sampler draws no
uniforms). It goes through the same :class:`~affectmotion.generate.sampler.Sampler` and
checkpoint files as the FCRBM.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

import numpy as np

from affectmotion.model.gibbs import DictConfig, flat_past, roll_out
from affectmotion.model.protocol import SamplingKernel

_F32 = np.float32
_GELU_C = _F32(np.sqrt(2.0 / np.pi))


def gelu(x: np.ndarray) -> np.ndarray:
    """The tanh form of GELU (float32)."""
    return _F32(0.5) * x * (_F32(1.0) + np.tanh(_GELU_C * (x + _F32(0.044715) * x * x * x)))


@dataclass(frozen=True)
class MLPConfig(DictConfig):
    """Sizes of the MLP: ``order`` past frames of ``n_visible`` dims plus ``n_context`` context
    units in, ``depth`` hidden layers of ``width`` GELU units, one frame out."""

    n_visible: int
    n_context: int
    width: int = 512
    depth: int = 2
    order: int = 6

    @property
    def n_hidden(self) -> int:
        """Sampled hidden units: none (the sampler draws no uniforms for this model)."""
        return 0

    @property
    def n_inputs(self) -> int:
        return self.order * self.n_visible + self.n_context

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        sizes = [self.n_inputs] + [self.width] * self.depth + [self.n_visible]
        shapes: dict[str, tuple[int, ...]] = {}
        for i in range(len(sizes) - 1):
            shapes[f"W{i + 1}"] = (sizes[i], sizes[i + 1])
            shapes[f"b{i + 1}"] = (sizes[i + 1],)
        return shapes


class MLPKernel:
    """The generation step: the predicted mean of every stream (the draws are ignored)."""

    def __init__(self, model: MLP) -> None:
        self.model = model

    def step(self, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :class:`~affectmotion.model.protocol.SamplingKernel`."""
        return self.model.mean(past, z)


class MLP:
    """The conditional MLP of the module doc; ``params`` maps ``W1, b1, ...`` to float32
    arrays of ``config.param_shapes()``."""

    kind = "mlp"

    def __init__(self, config: MLPConfig, params: Mapping[str, np.ndarray]) -> None:
        self.config = config
        shapes = config.param_shapes()
        if set(params) != set(shapes):
            raise ValueError(f"parameters {sorted(params)} do not match {sorted(shapes)}")
        self.params: dict[str, np.ndarray] = {}
        for name, shape in shapes.items():
            x = np.array(params[name], dtype=_F32)
            if x.shape != shape:
                raise ValueError(f"parameter {name} has shape {x.shape}, expected {shape}")
            self.params[name] = x
        self.order = int(config.order)
        self.n_visible = int(config.n_visible)
        self.n_hidden = 0
        self._layers = [
            (self.params[f"W{i}"], self.params[f"b{i}"]) for i in range(1, config.depth + 2)
        ]

    @classmethod
    def init(cls, config: MLPConfig, rng: np.random.Generator) -> Self:
        """Weights and biases uniform in ``+-1/sqrt(fan_in)`` (PyTorch's ``Linear`` range)."""
        params = {}
        for name, shape in config.param_shapes().items():
            fan_in = config.param_shapes()["W" + name[1:]][0]
            bound = 1.0 / np.sqrt(fan_in)
            params[name] = rng.uniform(-bound, bound, shape).astype(_F32)
        return cls(config, params)

    # -- conversion -----------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Parameters as float32 NumPy arrays (copies)."""
        return {k: v.copy() for k, v in self.params.items()}

    @classmethod
    def from_arrays(
        cls, config: MLPConfig, arrays: Mapping[str, np.ndarray], backend: object = None
    ) -> Self:
        """``backend`` is accepted for the checkpoint loader and must be NumPy (or None)."""
        if backend is not None and getattr(backend, "name", "numpy") != "numpy":
            raise ValueError("the MLP runs on NumPy only (it is trained by training.mlp)")
        return cls(config, {k: arrays[k] for k in config.param_shapes()})

    def weight_norms(self) -> dict[str, float]:
        """Frobenius norm of every parameter."""
        return {k: float(np.linalg.norm(v)) for k, v in self.params.items()}

    # -- prediction -----------------------------------------------------------------------------
    def mean(self, past: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The next frame ``(B, D)`` float32 for pasts ``(B, N, D)`` or ``(B, N*D)`` and model
        contexts ``(B, L)`` or ``(L,)``."""
        p = flat_past(past, self.order, self.n_visible)
        z = np.broadcast_to(np.asarray(z, dtype=_F32), (len(p), self.config.n_context))
        h = np.concatenate([p, z], axis=1)
        *hidden, (w_out, b_out) = self._layers
        for w, b in hidden:
            h = gelu(h @ w + b)
        return np.asarray(h @ w_out + b_out, dtype=_F32)

    def predict_next(
        self, past: np.ndarray, z: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The predicted mean (``rng`` is not used: the model is deterministic)."""
        return self.mean(past, z)

    def generate(
        self, seed: np.ndarray, context: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Free run: seed ``(N, D)``/(B, N, D), context per new frame ``(T, L)``/(B, T, L)."""
        return roll_out(self.mean, self.order, seed, context)

    def sampling_kernel(
        self, n_gibbs: int = 0, init_noise: float = 0.0, fast: bool = True
    ) -> SamplingKernel:
        """The kernel the sampler drives: the mean, whatever ``n_gibbs`` and ``init_noise``."""
        return MLPKernel(self)
