"""The paper's generation procedure for many independent streams at once, driving the model's own
sampling kernel (:meth:`~affectmotion.model.gibbs.GibbsModel.sampling_kernel`: for the FCRBM on
NumPy the fast batched kernel of :mod:`affectmotion.model.fcrbm`, else the plain loop over the
model's equations).

Per new frame of every stream (the FCRBM equations in docs/architecture.md, "Generation"): the
dynamic biases are computed once from the stream's past and its context of that frame; the
visible starts at the previous frame plus Gaussian noise (std ``init_noise``, 0.05);
``n_gibbs`` alternating Gibbs steps follow (binary hiddens sampled from their probabilities,
visibles set to their means); a final mean-field step gives the frame.

Random numbers: every stream owns a ``numpy.random.Generator`` (see :func:`stream_rngs`, children
spawned from the one generator or seed the caller passes) and draws, per frame, first the start
noise ``standard_normal(D)`` and then the uniforms ``random((n_gibbs, H))`` of its hidden samples
(``h = sigmoid(x) > u``). A stream's frames therefore depend only on its own generator, seed
window and context, never on which other streams run beside it or on how its frames are
requested (all at once by :func:`generate`, or one by one by an
:class:`~affectmotion.generate.agent.Agent`); with one stream the draws are also exactly those of
the model's plain ``predict_next``.
"""

from __future__ import annotations

import contextlib
import enum
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from affectmotion.errors import ConfigError
from affectmotion.generate.schedule import Schedule, context_array
from affectmotion.generate.seeding import pick_seed, root_start_of_end, seed_rows_from_motion
from affectmotion.generate.smoothing import Smoothing, smooth_rows, smoothing_of
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.model.gibbs import flat_past
from affectmotion.model.protocol import ConditionalRBM
from affectmotion.representation.root import RootStart

DEFAULT_GIBBS = 30
DEFAULT_INIT_NOISE = 0.05
# Range guard (beyond the paper): each generated frame is clipped to the training rows' range,
# widened by this fraction of it on each side. It keeps a free run that leaves the data (an
# unrecorded zone, a far extrapolation) from running away; ``None`` is the paper's procedure.
DEFAULT_GUARD = 0.25
_F32 = np.float32
#: Bytes one generated frame of one stream takes, per model dimension, from the sampler to a
#: written file (rows, contexts, the decoded motion and its text), with room to spare: measured
#: about 16 x 4 bytes for the BVH export of the shipped model.
BYTES_PER_FRAME_DIM = 128


class Unset(enum.Enum):
    """The type of :data:`UNSET`: an argument left out where ``None`` is a value."""

    UNSET = "unset"


UNSET = Unset.UNSET


# -- random streams --------------------------------------------------------------------------
def stream_rngs(
    rng: np.random.Generator | int | Sequence[np.random.Generator] | None, n: int
) -> list[np.random.Generator]:
    """One generator per stream: ``rng`` (a Generator or an int seed) spawns ``n`` children,
    child ``i`` the same whatever ``n`` is; a sequence of ``n`` Generators is used as it is;
    ``None`` takes fresh entropy from the OS."""
    if n < 0:
        raise ValueError(f"number of streams must be >= 0, got {n}")
    if isinstance(rng, Sequence) and not isinstance(rng, (str, bytes)):
        rngs = list(rng)
        if len(rngs) != n or not all(isinstance(g, np.random.Generator) for g in rngs):
            raise TypeError(f"expected {n} numpy Generators, one per stream")
        return rngs
    if rng is None or isinstance(rng, (int, np.integer)):
        if rng is not None and int(rng) < 0:
            raise ConfigError(f"a seed must be >= 0, got {rng}")
        rng = np.random.default_rng(None if rng is None else int(rng))
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")
    return rng.spawn(n)


def _draws(
    rngs: Sequence[np.random.Generator],
    D: int,
    H: int,
    n_gibbs: int,
    scratch: threading.local | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per stream, in order: start noise (D,), then uniforms (n_gibbs, H). With ``scratch``
    (a thread-local holder) the arrays are reused from call to call (the same numbers: a
    generator fills ``out`` exactly as it would a new array)."""
    B = len(rngs)
    shapes = ((B, D), (B, n_gibbs, H))
    held = getattr(scratch, "draws", None) if scratch is not None else None
    if held is None or held[0].shape != shapes[0] or held[1].shape != shapes[1]:
        held = (np.empty(shapes[0], _F32), np.empty(shapes[1], _F32))
        if scratch is not None:
            scratch.draws = held
    noise, u = held
    for i, g in enumerate(rngs):
        g.standard_normal(dtype=_F32, out=noise[i])
        if n_gibbs:
            g.random(dtype=_F32, out=u[i])
    return noise, u


# -- the sampler -----------------------------------------------------------------------------
class Sampler:
    """Generation with one model: ``n_gibbs`` Gibbs steps (default 30) and a final mean-field
    step per frame, starting from the previous frame plus ``init_noise`` noise; ``bounds``
    (low, high) per dimension clip every frame (see :func:`guard_bounds`).

    ``fast=False`` runs the model's plain kernel (its own equations step by step) instead of
    its fastest one: the same numbers up to float rounding, for checks and benchmarks."""

    def __init__(
        self,
        model: ConditionalRBM,
        n_gibbs: int = DEFAULT_GIBBS,
        init_noise: float = DEFAULT_INIT_NOISE,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
        fast: bool = True,
    ) -> None:
        if int(n_gibbs) < 0:
            raise ConfigError(f"the number of Gibbs steps must be >= 0, got {n_gibbs}")
        if not np.isfinite(init_noise) or init_noise < 0:
            raise ValueError(f"the start noise must be >= 0, got {init_noise}")
        if not callable(getattr(model, "sampling_kernel", None)):
            raise TypeError(f"{type(model).__name__} is not a Gibbs-sampled model")
        self.model = model
        self.bounds = None
        if bounds is not None:
            lo, hi = (np.asarray(x, dtype=_F32) for x in bounds)
            if lo.shape != (int(model.n_visible),) or hi.shape != lo.shape:
                raise ValueError(f"bounds must be two arrays of {model.n_visible} values")
            self.bounds = (lo, hi)
        self.n_gibbs = int(n_gibbs)
        self.init_noise = float(init_noise)
        self.order = int(model.order)
        self.n_visible = int(model.n_visible)
        self.n_hidden = int(model.n_hidden)
        self.n_context = int(model.config.n_context)
        self.kernel = model.sampling_kernel(self.n_gibbs, self.init_noise, fast=fast)
        self._scratch = threading.local()  # per-thread draw arrays, reused (see _draws)

    def step(
        self, past: np.ndarray, z: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> np.ndarray:
        """One new frame ``(B, D)`` for pasts ``(B, N, D)`` or ``(B, N*D)`` and model contexts
        ``z`` ``(B, L)`` (or ``(L,)`` for all), one generator per stream."""
        past = np.ascontiguousarray(flat_past(past, self.order, self.n_visible))
        B = len(past)
        z = np.asarray(z, dtype=_F32)
        if z.shape[-1:] != (self.n_context,):
            raise ValueError(f"context rows must have {self.n_context} values, got {z.shape}")
        z = np.array(np.broadcast_to(z, (B, self.n_context)), dtype=_F32, order="C")
        if len(rngs) != B:
            raise ValueError(f"{B} streams need {B} generators, got {len(rngs)}")
        noise, u = _draws(rngs, self.n_visible, self.n_hidden, self.n_gibbs, self._scratch)
        v = self.kernel.step(past, z, noise, u)
        if self.bounds is not None:
            np.clip(v, self.bounds[0], self.bounds[1], out=v)
        return v

    @classmethod
    def for_checkpoint(
        cls,
        checkpoint: Checkpoint,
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
            raise ValueError(f"seed rows must be (B, >= {N}, {D}), got {seed_rows.shape}")
        if not np.all(np.isfinite(seed_rows)):
            raise ConfigError("seed rows contain NaN or infinity")
        self.sampler = sampler
        # a copy: the streams shift their pasts in place
        self.past = np.array(seed_rows[:, -N:].reshape(len(seed_rows), N * D), copy=True)
        self.rngs = list(rngs)
        if len(self.rngs) != len(self.past):
            raise ValueError(f"{len(self.past)} streams need as many generators")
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
            raise ValueError(f"contexts must be (T, L) or ({B}, T, L), got {z.shape}")
        T = z.shape[1]
        out = np.empty((B, T, self.sampler.n_visible), _F32)
        for t in tqdm(range(T), "generate", unit="frame", disable=not progress, leave=False):
            out[:, t] = self.step(z[:, t])
        return out


def guard_bounds(
    checkpoint: Checkpoint, guard: float | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-dimension (low, high) of the training rows widened by ``guard`` times their range."""
    if guard is None:
        return None
    if not np.isfinite(guard) or guard < 0:
        raise ValueError(f"the range guard must be >= 0 (or off), got {guard}")
    rep = checkpoint.representation
    lo, hi = getattr(rep, "row_min_", None), getattr(rep, "row_max_", None)
    if lo is None or hi is None:
        return None  # rows without a fitted representation: nothing to guard with
    pad = guard * (hi - lo)
    return lo - pad, hi + pad


# -- batch generation ------------------------------------------------------------------------
@dataclass
class Generation:
    """Output of :func:`generate`: ``rows`` (B, T, D) new frames (the seed excluded),
    ``seed_rows`` (B, N, D), ``context`` (B, T, L) public values, and per stream the zone and
    source of its seed and the root ``start`` of its last seed frame. ``rows`` are smoothed as
    ``smoothing`` says (:mod:`~affectmotion.generate.smoothing`); ``raw_rows`` are the model's
    own frames (the same array when the smoothing is ``none``)."""

    rows: np.ndarray
    seed_rows: np.ndarray
    context: np.ndarray
    zones: list[str | None] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    starts: list[RootStart] = field(default_factory=list)
    raw_rows: np.ndarray | None = None
    smoothing: Smoothing = field(default_factory=lambda: Smoothing("none"))

    def __post_init__(self) -> None:
        if self.raw_rows is None:
            self.raw_rows = self.rows

    @property
    def n_streams(self) -> int:
        return int(self.rows.shape[0])

    @property
    def n_frames(self) -> int:
        return int(self.rows.shape[1])


def sampler_for(
    checkpoint: Checkpoint,
    sampler: Sampler | None,
    n_gibbs: int | Unset = UNSET,
    init_noise: float | Unset = UNSET,
    guard: float | Unset | None = UNSET,
    caller: str = "the sampler",
) -> Sampler:
    """``sampler`` itself, or a new one for ``checkpoint`` with the settings given (defaults
    for those left :data:`UNSET`). Giving a sampler and any setting is a TypeError: the sampler
    carries its own, and silently ignoring one would be a bug in the caller."""
    settings = {"n_gibbs": n_gibbs, "init_noise": init_noise, "guard": guard}
    given = [k for k, v in settings.items() if v is not UNSET]
    if sampler is not None:
        if given:
            raise TypeError(f"{caller} got a sampler and {', '.join(given)}: it has its own")
        return sampler
    return Sampler.for_checkpoint(
        checkpoint,
        DEFAULT_GIBBS if isinstance(n_gibbs, Unset) else n_gibbs,
        DEFAULT_INIT_NOISE if isinstance(init_noise, Unset) else init_noise,
        DEFAULT_GUARD if isinstance(guard, Unset) else guard,
    )


def available_memory() -> int | None:
    """Bytes of memory this process may still use: the system's available memory, or the
    cgroup's limit less its use where that is lower; None where neither is known."""
    found: list[int] = []
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    with contextlib.suppress(OSError, ValueError):
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as f:
            limit = f.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as f:
            used = int(f.read().strip())
        if limit != "max":
            found.append(max(int(limit) - used, 0))
    return min(found) if found else None


def check_memory(count: int, n_frames: int, n_visible: int) -> None:
    """ConfigError, before anything is allocated, when ``count`` clips of ``n_frames`` frames of
    ``n_visible`` dimensions would need more memory than is available (estimated at
    :data:`BYTES_PER_FRAME_DIM` bytes per frame and dimension, the export included)."""
    need = int(count) * int(n_frames) * int(n_visible) * BYTES_PER_FRAME_DIM
    have = available_memory()
    if have is not None and need > have:
        gib = 1024**3
        raise ConfigError(
            f"{count} clip(s) of {n_frames} frames need about {need / gib:.1f} GiB of memory, "
            f"more than the {have / gib:.1f} GiB available: ask for fewer frames or clips"
        )


def generate(
    checkpoint: Checkpoint,
    schedule: Schedule | np.ndarray,
    n_frames: int | None = None,
    count: int = 1,
    rng: np.random.Generator | int | Sequence[np.random.Generator] | None = None,
    n_gibbs: int | Unset = UNSET,
    init_noise: float | Unset = UNSET,
    seed_motion: Motion | PointMotion | None = None,
    sampler: Sampler | None = None,
    progress: bool = False,
    guard: float | Unset | None = UNSET,
    smoothing: Smoothing | str | None = "zero-phase",
) -> Generation:
    """Generate ``count`` independent clips of ``n_frames`` frames following ``schedule``.

    Each stream is seeded with a window from the checkpoint's zone nearest its first requested
    state (picked with its own generator), or with the last N frames of ``seed_motion``.
    ``n_gibbs`` (default 30), ``init_noise`` (0.05) and ``guard`` (0.25; ``None`` for none) set
    up the sampler; a ``sampler`` given instead carries its own, and passing any of them with
    it is a TypeError. ``smoothing`` (``zero-phase``, ``causal`` or ``none``: the paper's
    frames) filters the output, never what the model is conditioned on."""
    sampler = sampler_for(checkpoint, sampler, n_gibbs, init_noise, guard, "generate()")
    smoothing = smoothing_of(smoothing)
    if int(count) < 1:
        raise ConfigError(f"count must be >= 1, got {count}")
    if n_frames is not None and int(n_frames) < 1:
        raise ConfigError(f"frames must be >= 1, got {n_frames}")
    count = int(count)
    if n_frames is not None:
        frames = int(n_frames)
    elif isinstance(schedule, Schedule):
        frames = schedule.length
    else:
        shape = np.shape(schedule)
        frames = int(shape[-2]) if len(shape) >= 2 else 1  # context_array refuses other shapes
    check_memory(count, frames, sampler.n_visible)
    values = context_array(checkpoint, schedule, n_frames, count)
    rngs = stream_rngs(rng, count)

    seeds: list[np.ndarray] = []
    zones: list[str | None] = []
    sources: list[str] = []
    starts: list[RootStart] = []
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
    raw = streams.run(checkpoint.encode_context(values), progress=progress)
    out = smooth_rows(raw, seed_rows, checkpoint.fps, smoothing)
    return Generation(out, seed_rows, values, zones, sources, starts, raw, smoothing)
