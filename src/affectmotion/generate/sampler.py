"""The paper's generation procedure, for many independent streams at once.

Per new frame of every stream (DESIGN.md, "Generation"): the dynamic biases ``a_hat``, ``b_hat``
are computed once from the stream's past and its context of that frame; the visible starts at
the previous frame plus Gaussian noise (std ``init_noise``, 0.05); ``n_gibbs`` alternating Gibbs
steps follow (binary hiddens sampled from their probabilities, visibles set to their means);
a final mean-field step (hidden probabilities, then the visible mean) gives the frame.

Random numbers: every stream owns a ``numpy.random.Generator`` (see :func:`stream_rngs`, children
spawned from the one generator or seed the caller passes) and draws, per frame, first the start
noise ``standard_normal(D)`` and then the uniforms ``random((n_gibbs, H))`` of its hidden samples
(``h = sigmoid(x) > u``). A stream's frames therefore depend only on its own generator, seed
window and context, never on which other streams run beside it or on how its frames are
requested (all at once by :func:`generate`, or one by one by an
:class:`~affectmotion.generate.agent.Agent`); with one stream the draws are also exactly those of
the model's plain ``predict_next``.

Speed. For the FCRBM on NumPy the kernel uses that the gated weights are linear in the context:
with ``yF = z G`` (``G = Wy``, or ``R Wy``), ``((v Wv) * yF) Wh^T = v M(z)`` where
``M(z) = sum_l z_l M_l`` and ``M_l = (Wv * G_l) Wh^T`` (D x H) are precomputed once. When every
stream has the same context (one agent, a crowd in one state) a Gibbs half-step is one
``(B, D) x (D, H)`` product instead of two products through the F factors; with per-stream
contexts the scaling by ``z`` moves onto the D-sized side. ``sigmoid(x) > u`` is evaluated as
``x > log(u / (1 - u))`` with the hidden bias folded into the threshold, so a Gibbs step is
two matrix products and one comparison. The models' own equations
(``condition``/``hidden_probs``/``visible_mean``) are used as they are for any other model or
backend (the baseline CRBM, PyTorch); :func:`reference_next` is that plain loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from affectmotion.errors import ConfigError
from affectmotion.generate.schedule import Schedule

DEFAULT_GIBBS = 30
DEFAULT_INIT_NOISE = 0.05
# Range guard (beyond the paper): each generated frame is clipped to the training rows' range,
# widened by this fraction of it on each side. It keeps a free run that leaves the data (an
# unrecorded zone, a far extrapolation) from running away; ``None`` is the paper's procedure.
DEFAULT_GUARD = 0.25
_F32 = np.float32


# -- random streams --------------------------------------------------------------------------
def stream_rngs(
    rng: np.random.Generator | int | Sequence[np.random.Generator] | None, n: int
) -> list[np.random.Generator]:
    """One generator per stream: ``rng`` (a Generator or an int seed) spawns ``n`` children,
    child ``i`` the same whatever ``n`` is; a sequence of ``n`` Generators is used as it is;
    ``None`` takes fresh entropy from the OS."""
    if n < 0:
        raise ConfigError(f"number of streams must be >= 0, got {n}")
    if isinstance(rng, Sequence) and not isinstance(rng, (str, bytes)):
        rngs = list(rng)
        if len(rngs) != n or not all(isinstance(g, np.random.Generator) for g in rngs):
            raise ConfigError(f"expected {n} numpy Generators, one per stream")
        return rngs
    if rng is None or isinstance(rng, (int, np.integer)):
        if rng is not None and int(rng) < 0:
            raise ConfigError(f"a seed must be >= 0, got {rng}")
        rng = np.random.default_rng(None if rng is None else int(rng))
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")
    return rng.spawn(n)


# -- kernels ---------------------------------------------------------------------------------
def _draws(
    rngs: Sequence[np.random.Generator], D: int, H: int, n_gibbs: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per stream, in order: start noise (D,), then uniforms (n_gibbs, H)."""
    B = len(rngs)
    noise = np.empty((B, D), _F32)
    u = np.empty((B, n_gibbs, H), _F32)
    for i, g in enumerate(rngs):
        noise[i] = g.standard_normal(D, dtype=_F32)
        if n_gibbs:
            u[i] = g.random((n_gibbs, H), dtype=_F32)
    return noise, u


class _FCRBMKernel:
    """The FCRBM on NumPy float32 with the context-linear precomputation (see module doc)."""

    def __init__(self, model: Any, n_gibbs: int, init_noise: float, method: str) -> None:
        P = model.to_arrays()
        cfg = model.config
        self.D, self.H, self.F, self.N = cfg.n_visible, cfg.n_hidden, cfg.n_factors, cfg.order
        self.L = cfg.n_context
        self.n_gibbs, self.init_noise = int(n_gibbs), _F32(init_noise)
        G = P["R"] @ P["Wy"] if cfg.learn_R else P["Wy"]  # (L, F): yF = z G
        self.G = np.ascontiguousarray(G, _F32)
        self.Wv, self.Wh = P["Wv"], P["Wh"]
        self.ApBp = np.ascontiguousarray(np.concatenate([P["Ap"], P["Bp"]], axis=1))
        self.Av, self.Bh, self.a, self.b = P["Av"], P["Bh"], P["a"], P["b"]
        D, H, F, L = self.D, self.H, self.F, self.L
        # M_l = (Wv * G_l) Wh^T, stacked (L, D, H)
        self.Ms = np.ascontiguousarray(
            np.einsum("df,lf,hf->ldh", self.Wv, self.G, self.Wh, optimize=True), _F32
        )
        self.M_in = self.Ms.reshape(L * D, H)  # rows: [z_1 v, z_2 v, ...] side
        self.M_out = np.ascontiguousarray(self.Ms.transpose(2, 0, 1).reshape(H, L * D))
        self.linear_ok = L * D * H <= (D + H) * F
        if method not in ("auto", "factored"):
            raise ConfigError(f"unknown sampler method {method!r} (auto or factored)")
        self.method = method
        self._M_cache: dict[bytes, np.ndarray] = {}

    def _shared_M(self, z: np.ndarray) -> np.ndarray:
        key = z.tobytes()
        M = self._M_cache.get(key)
        if M is None:
            if len(self._M_cache) >= 64:
                self._M_cache.clear()
            M = (z @ self.Ms.reshape(self.L, -1)).reshape(self.D, self.H)
            self._M_cache[key] = M
        return M

    def step(
        self, past: np.ndarray, z: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> np.ndarray:
        D, H, F, B, K = self.D, self.H, self.F, len(past), self.n_gibbs
        noise, u = _draws(rngs, D, H, K)
        # dynamic biases, once per frame
        yF = z @ self.G
        pAB = past @ self.ApBp
        a_hat = self.a + (pAB[:, :F] * yF) @ self.Av.T
        pB = pAB[:, F:]
        pB *= yF
        b_hat = self.b + pB @ self.Bh.T
        # thresholds: h = 1 where x > log(u / (1 - u)) - b_hat, x = the hidden input without b
        with np.errstate(divide="ignore"):
            thr = np.subtract(1.0, u)
            np.divide(u, thr, out=thr)
            np.log(thr, out=thr)
        thr -= b_hat[:, None, :]
        v = past[:, -D:] + self.init_noise * noise
        x = np.empty((B, H), _F32)
        h = np.empty((B, H), _F32)

        shared = self.method == "auto" and (B == 1 or bool(np.all(z == z[:1])))
        if shared:
            M = self._shared_M(np.ascontiguousarray(z[0]))
            MT = M.T
            for i in range(K):
                np.matmul(v, M, out=x)
                np.greater(x, thr[:, i], out=h, casting="unsafe")
                np.matmul(h, MT, out=v)
                v += a_hat
            np.matmul(v, M, out=x)
            x += b_hat
            _sigmoid(x)
            np.matmul(x, MT, out=v)
            v += a_hat
            return v
        if self.method == "auto" and self.linear_ok:
            L = self.L
            zc = z[:, :, None]
            V = np.empty((B, L, D), _F32)
            Vf = V.reshape(B, L * D)
            Y = np.empty((B, L * D), _F32)
            Y3 = Y.reshape(B, L, D)

            def visible(hh: np.ndarray) -> None:
                np.matmul(hh, self.M_out, out=Y)
                np.multiply(Y3, zc, out=Y3)
                np.sum(Y3, axis=1, out=v)
                np.add(v, a_hat, out=v)

            for i in range(K):
                np.multiply(v[:, None, :], zc, out=V)
                np.matmul(Vf, self.M_in, out=x)
                np.greater(x, thr[:, i], out=h, casting="unsafe")
                visible(h)
            np.multiply(v[:, None, :], zc, out=V)
            np.matmul(Vf, self.M_in, out=x)
            x += b_hat
            _sigmoid(x)
            visible(x)
            return v
        # factored: through the F factors, gated per stream
        Wv, Wh = self.Wv, self.Wh
        for i in range(K):
            np.matmul((v @ Wv) * yF, Wh.T, out=x)
            np.greater(x, thr[:, i], out=h, casting="unsafe")
            np.matmul((h @ Wh) * yF, Wv.T, out=v)
            v += a_hat
        np.matmul((v @ Wv) * yF, Wh.T, out=x)
        x += b_hat
        _sigmoid(x)
        np.matmul((x @ Wh) * yF, Wv.T, out=v)
        v += a_hat
        return v


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """In-place logistic function (float32): ``1 / (1 + exp(-x))``."""
    np.negative(x, out=x)
    with np.errstate(over="ignore"):  # exp(-x) = inf for very negative x: sigmoid 0
        np.exp(x, out=x)
    x += 1.0
    np.reciprocal(x, out=x)
    return x


class _GenericKernel:
    """Any Gibbs model on any backend, through its own equations (the plain loop)."""

    def __init__(self, model: Any, n_gibbs: int, init_noise: float) -> None:
        self.model = model
        self.n_gibbs, self.init_noise = int(n_gibbs), _F32(init_noise)
        self.D, self.H = model.n_visible, model.n_hidden

    def step(
        self, past: np.ndarray, z: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> np.ndarray:
        noise, u = _draws(rngs, self.D, self.H, self.n_gibbs)
        return _plain_loop(self.model, past, z, noise, u, self.init_noise)


def _plain_loop(
    model: Any, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray, s: float
) -> np.ndarray:
    xp = model.xp
    D = model.n_visible
    c = model.condition(xp.asarray(past), xp.asarray(z))
    v = xp.asarray(past[:, -D:] + _F32(s) * noise)
    for i in range(u.shape[1]):
        h = xp.greater(model.hidden_probs(v, c), xp.asarray(u[:, i]))
        v = model.visible_mean(h, c)
    v = model.visible_mean(model.hidden_probs(v, c), c)
    return np.asarray(xp.to_numpy(v), dtype=_F32)


def reference_next(
    model: Any,
    past: np.ndarray,
    z: np.ndarray,
    rngs: Sequence[np.random.Generator],
    n_gibbs: int = DEFAULT_GIBBS,
    init_noise: float = DEFAULT_INIT_NOISE,
) -> np.ndarray:
    """One frame per stream by the plain loop over the model's own equations, with the same
    random numbers as :class:`Sampler` (for tests and the benchmark's baseline)."""
    past = _flat_past(past, model.order, model.n_visible)
    z = np.ascontiguousarray(np.broadcast_to(np.asarray(z, _F32), (len(past), np.shape(z)[-1])))
    noise, u = _draws(rngs, model.n_visible, model.n_hidden, n_gibbs)
    return _plain_loop(model, past, z, noise, u, init_noise)


def _flat_past(past: np.ndarray, order: int, D: int) -> np.ndarray:
    past = np.asarray(past, dtype=_F32)
    if past.ndim == 3 and past.shape[1] >= order and past.shape[2] == D:
        past = past[:, -order:].reshape(len(past), order * D)
    if past.ndim != 2 or past.shape[1] != order * D:
        raise ConfigError(f"a past must be (B, {order}, {D}) rows, got {past.shape}")
    return np.ascontiguousarray(past)


# -- the sampler -----------------------------------------------------------------------------
class Sampler:
    """Generation with one model: ``n_gibbs`` Gibbs steps (default 30) and a final mean-field
    step per frame, starting from the previous frame plus ``init_noise`` noise.

    ``method="auto"`` picks the fastest exact evaluation (see the module doc); ``"factored"``
    forces the products through the F factors (the same numbers up to float rounding)."""

    def __init__(
        self,
        model: Any,
        n_gibbs: int = DEFAULT_GIBBS,
        init_noise: float = DEFAULT_INIT_NOISE,
        method: str = "auto",
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if int(n_gibbs) < 0:
            raise ConfigError(f"the number of Gibbs steps must be >= 0, got {n_gibbs}")
        if not np.isfinite(init_noise) or init_noise < 0:
            raise ConfigError(f"the start noise must be >= 0, got {init_noise}")
        for attr in ("order", "n_visible", "n_hidden", "condition", "visible_mean"):
            if not hasattr(model, attr):
                raise ConfigError(f"{type(model).__name__} is not a Gibbs-sampled model")
        self.model = model
        self.bounds = None
        if bounds is not None:
            lo, hi = (np.asarray(x, dtype=_F32) for x in bounds)
            if lo.shape != (int(model.n_visible),) or hi.shape != lo.shape:
                raise ConfigError(f"bounds must be two arrays of {model.n_visible} values")
            self.bounds = (lo, hi)
        self.n_gibbs = int(n_gibbs)
        self.init_noise = float(init_noise)
        self.order = int(model.order)
        self.n_visible = int(model.n_visible)
        self.n_hidden = int(model.n_hidden)
        self.n_context = int(model.config.n_context)
        xp = getattr(model, "xp", None)
        fast = (
            getattr(model, "kind", "") == "fcrbm"
            and getattr(xp, "name", "") == "numpy"
            and np.dtype(getattr(xp, "dtype", np.float64)) == np.float32
        )
        if fast:
            self.kernel: Any = _FCRBMKernel(model, self.n_gibbs, self.init_noise, method)
        else:
            self.kernel = _GenericKernel(model, self.n_gibbs, self.init_noise)

    def step(
        self, past: np.ndarray, z: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> np.ndarray:
        """One new frame ``(B, D)`` for pasts ``(B, N, D)`` or ``(B, N*D)`` and model contexts
        ``z`` ``(B, L)`` (or ``(L,)`` for all), one generator per stream."""
        past = _flat_past(past, self.order, self.n_visible)
        B = len(past)
        z = np.asarray(z, dtype=_F32)
        if z.shape[-1:] != (self.n_context,):
            raise ConfigError(f"context rows must have {self.n_context} values, got {z.shape}")
        z = np.array(np.broadcast_to(z, (B, self.n_context)), dtype=_F32, order="C")
        if len(rngs) != B:
            raise ConfigError(f"{B} streams need {B} generators, got {len(rngs)}")
        v = self.kernel.step(past, z, rngs)
        if self.bounds is not None:
            np.clip(v, self.bounds[0], self.bounds[1], out=v)
        return v

    @classmethod
    def for_checkpoint(
        cls,
        checkpoint: Any,
        n_gibbs: int = DEFAULT_GIBBS,
        init_noise: float = DEFAULT_INIT_NOISE,
        guard: float | None = DEFAULT_GUARD,
    ) -> Sampler:
        """A sampler for a checkpoint's model, with the range guard of its training rows
        (``guard`` = widening as a fraction of the range; ``None``: no guard)."""
        return cls(checkpoint.model, n_gibbs, init_noise, bounds=guard_bounds(checkpoint, guard))

    def streams(self, seed_rows: np.ndarray, rngs: Sequence[np.random.Generator]) -> Streams:
        """Independent streams started from ``seed_rows`` ``(B, >=N, D)`` (the last N used)."""
        return Streams(self, seed_rows, rngs)


class Streams:
    """B generation streams in one batch: each keeps its last N frames and its generator."""

    def __init__(
        self, sampler: Sampler, seed_rows: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> None:
        seed_rows = np.asarray(seed_rows, dtype=_F32)
        N, D = sampler.order, sampler.n_visible
        if seed_rows.ndim != 3 or seed_rows.shape[1] < N or seed_rows.shape[2] != D:
            raise ConfigError(f"seed rows must be (B, >= {N}, {D}), got {seed_rows.shape}")
        if not np.all(np.isfinite(seed_rows)):
            raise ConfigError("seed rows contain NaN or infinity")
        self.sampler = sampler
        # a copy: the streams shift their pasts in place
        self.past = np.array(seed_rows[:, -N:].reshape(len(seed_rows), N * D), copy=True)
        self.rngs = list(rngs)
        if len(self.rngs) != len(self.past):
            raise ConfigError(f"{len(self.past)} streams need as many generators")
        self.frames = 0

    @property
    def n_streams(self) -> int:
        return len(self.past)

    def step(self, z: np.ndarray) -> np.ndarray:
        """Generate every stream's next frame with model contexts ``z`` (B, L) or (L,)."""
        v = self.sampler.step(self.past, z, self.rngs)
        D = self.sampler.n_visible
        self.past[:, :-D] = self.past[:, D:]
        self.past[:, -D:] = v
        self.frames += 1
        return v

    def run(self, z: np.ndarray, progress: bool = False) -> np.ndarray:
        """``T`` frames per stream for model contexts ``(T, L)`` (all streams) or ``(B, T, L)``;
        returns ``(B, T, D)``."""
        z = np.asarray(z, dtype=_F32)
        B = self.n_streams
        if z.ndim == 2:
            z = np.broadcast_to(z[None], (B, *z.shape))
        if z.ndim != 3 or z.shape[0] != B:
            raise ConfigError(f"contexts must be (T, L) or ({B}, T, L), got {z.shape}")
        T = z.shape[1]
        out = np.empty((B, T, self.sampler.n_visible), _F32)
        for t in tqdm(range(T), "generate", unit="frame", disable=not progress, leave=False):
            out[:, t] = self.step(z[:, t])
        return out


def guard_bounds(checkpoint: Any, guard: float | None) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-dimension (low, high) of the training rows widened by ``guard`` times their range."""
    if guard is None:
        return None
    if not np.isfinite(guard) or guard < 0:
        raise ConfigError(f"the range guard must be >= 0 (or off), got {guard}")
    rep = checkpoint.representation
    lo, hi = getattr(rep, "row_min_", None), getattr(rep, "row_max_", None)
    if lo is None or hi is None:
        return None  # rows without a fitted representation: nothing to guard with
    pad = guard * (hi - lo)
    return lo - pad, hi + pad


# -- seeding ---------------------------------------------------------------------------------
def nearest_zone(checkpoint: Any, values: np.ndarray) -> str:
    """The checkpoint's seed zone whose windows' mean context is nearest to ``values`` (L,)."""
    if not checkpoint.seeds:
        raise ConfigError("the checkpoint has no seed windows: pass a seed clip")
    values = np.asarray(values, dtype=np.float64)
    best, best_d = None, np.inf
    for zone, s in sorted(checkpoint.seeds.items()):
        centre = np.nanmean(np.asarray(s.context, np.float64), axis=0) if len(s) else None
        if centre is None or centre.shape != values.shape or not np.all(np.isfinite(centre)):
            continue
        d = float(np.sum((centre - values) ** 2))
        if d < best_d:
            best, best_d = zone, d
    if best is None:
        raise ConfigError("no seed zone of the checkpoint has a usable context")
    return best


def pick_seed(
    checkpoint: Any, values: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, str, str]:
    """A seed window ``(N, D)`` from the zone nearest ``values``: (rows, zone, source)."""
    zone = nearest_zone(checkpoint, values)
    s = checkpoint.seeds[zone]
    k = int(rng.integers(len(s)))
    N = int(checkpoint.model.order)
    if s.windows.shape[1] < N:
        raise ConfigError(f"the seed windows of zone {zone} are shorter than the model's order")
    source = s.sources[k] if k < len(s.sources) else f"{zone}#{k}"
    return s.windows[k, -N:], zone, source


def seed_rows_from_motion(checkpoint: Any, motion: Any) -> np.ndarray:
    """The last N frames of a motion (resampled to the model's fps) as seed rows ``(N, D)``."""
    from affectmotion.mocap.resample import resample

    rep = checkpoint.representation
    if rep is None:
        raise ConfigError("this checkpoint has no representation: it cannot read a seed clip")
    N = int(checkpoint.model.order)
    m = resample(motion, rep.fps_)
    if m.n_frames < N:
        raise ConfigError(
            f"seed clip {motion.name or ''!r} has {m.n_frames} frames at {rep.fps_:g} fps; "
            f"the model needs at least {N}"
        )
    return rep.transform(m)[-N:]


def root_start_of_end(checkpoint: Any, motion: Any) -> Any:
    """Where a motion ends (heading, ground position): the start for its continuation."""
    from affectmotion.mocap.resample import resample

    m = resample(motion, checkpoint.representation.fps_)
    return checkpoint.representation.root_start(m.slice(m.n_frames - 1, m.n_frames))


# -- batch generation ------------------------------------------------------------------------
@dataclass
class Generation:
    """Output of :func:`generate`: ``rows`` (B, T, D) new frames (the seed excluded),
    ``seed_rows`` (B, N, D), ``context`` (B, T, L) public values, and per stream the zone and
    source of its seed and the root ``start`` of its last seed frame."""

    rows: np.ndarray
    seed_rows: np.ndarray
    context: np.ndarray
    zones: list[str | None] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    starts: list[Any] = field(default_factory=list)

    @property
    def n_streams(self) -> int:
        return int(self.rows.shape[0])

    @property
    def n_frames(self) -> int:
        return int(self.rows.shape[1])


def context_array(
    checkpoint: Any, schedule: Schedule | np.ndarray, n_frames: int | None, count: int
) -> np.ndarray:
    """Public context ``(count, T, L)`` from a Schedule (matched to the checkpoint's context
    names) or an array ``(T, L)`` / ``(count, T, L)``. Implied dimensions (tempo) the schedule
    leaves out, or all of them in an array of the other dimensions only, come from their
    tables."""
    coding = checkpoint.context
    names = tuple(coding.names)
    if isinstance(schedule, Schedule):
        given = [n for n in names if n in schedule.names or n not in coding.implied]
        values = coding.complete(schedule.select(given).values(n_frames), given)
    else:
        values = np.asarray(schedule, dtype=_F32)
        if n_frames is not None and values.shape[-2:-1] != (n_frames,):
            raise ConfigError(f"context array has {values.shape[-2]} frames, asked for {n_frames}")
        if coding.implied and values.shape[-1:] == (len(coding.commanded),):
            values = coding.complete(values, coding.commanded)
    if values.shape[-1:] != (len(names),):
        raise ConfigError(
            f"the context needs {len(names)} values per frame ({', '.join(names)}), "
            f"got shape {values.shape}"
        )
    if values.ndim == 2:
        values = np.broadcast_to(values[None], (count, *values.shape))
    if values.ndim != 3 or values.shape[0] != count:
        raise ConfigError(f"context must be (T, L) or ({count}, T, L), got {values.shape}")
    if values.shape[1] < 1:
        raise ConfigError("nothing to generate: the schedule has 0 frames")
    if not np.all(np.isfinite(values)):
        raise ConfigError("the context contains NaN or infinity")
    return np.ascontiguousarray(values, dtype=_F32)


def generate(
    checkpoint: Any,
    schedule: Schedule | np.ndarray,
    n_frames: int | None = None,
    count: int = 1,
    rng: np.random.Generator | int | Sequence[np.random.Generator] | None = None,
    n_gibbs: int = DEFAULT_GIBBS,
    init_noise: float = DEFAULT_INIT_NOISE,
    seed_motion: Any = None,
    sampler: Sampler | None = None,
    progress: bool = False,
    guard: float | None = DEFAULT_GUARD,
) -> Generation:
    """Generate ``count`` independent clips of ``n_frames`` frames following ``schedule``.

    Each stream is seeded with a window from the checkpoint's zone nearest its first requested
    state (picked with its own generator), or with the last N frames of ``seed_motion``."""
    if int(count) < 1:
        raise ConfigError(f"count must be >= 1, got {count}")
    if n_frames is not None and int(n_frames) < 1:
        raise ConfigError(f"frames must be >= 1, got {n_frames}")
    count = int(count)
    values = context_array(checkpoint, schedule, n_frames, count)
    rngs = stream_rngs(rng, count)
    sampler = sampler or Sampler.for_checkpoint(checkpoint, n_gibbs, init_noise, guard)
    from affectmotion.representation.root import RootStart

    seeds, zones, sources, starts = [], [], [], []
    if seed_motion is not None:
        rows = seed_rows_from_motion(checkpoint, seed_motion)
        start = root_start_of_end(checkpoint, seed_motion)
        for _ in range(count):
            seeds.append(rows)
            zones.append(None)
            sources.append(seed_motion.name or "seed clip")
            starts.append(start)
    else:
        for i in range(count):
            rows, zone, source = pick_seed(checkpoint, values[i, 0], rngs[i])
            seeds.append(rows)
            zones.append(zone)
            sources.append(source)
            starts.append(RootStart())
    seed_rows = np.stack(seeds).astype(_F32)
    streams = sampler.streams(seed_rows, rngs)
    out = streams.run(checkpoint.encode_context(values), progress=progress)
    return Generation(out, seed_rows, values, zones, sources, starts)
