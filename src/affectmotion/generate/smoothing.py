"""Output smoothing of generated rows: a zero-phase low-pass for offline clips, a causal one for
live agents, or none (the paper's frames exactly).

Why: every frame of the paper's procedure ends a Gibbs chain whose binary hidden samples differ
from the last frame's, which puts high-frequency noise into every joint (the third derivative of
the joint positions is 1.4-2.8x the recordings'; more or mean-field Gibbs steps and averaging
chains cut it by at most 40%, measured in the model card). Walking lives below ~5 Hz, so a
second-order Butterworth low-pass on the model rows removes the noise and keeps the gait:

- ``zero-phase`` (offline clips, :func:`smooth_rows`): the filter run forwards and backwards
  (``scipy.signal.filtfilt``, 7 Hz at 30 fps), no delay; the stream's seed rows go in front so
  the first frames join the seed without a step.
- ``causal`` (live agents and, for the same frames, ``generate``): the same filter forwards
  only (:class:`CausalFilter`, 5.5 Hz at 30 fps), no look-ahead; its group delay is
  ``sqrt(2) / (2 pi fc)`` = 41 ms, about 1.2 frames at 30 fps, for slow movements.
- ``none``: the model's frames as they are (the paper's procedure).

Only the output is smoothed: the model is always conditioned on its own raw frames, so the
dynamics, and every random draw, are the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt

from affectmotion.errors import ConfigError

KINDS = ("zero-phase", "causal", "none")
#: default cutoff (Hz) of each kind; chosen on the jerk ratio (model card, "Smoothing")
DEFAULT_CUTOFF = {"zero-phase": 7.0, "causal": 5.5}
_F32 = np.float32


@dataclass(frozen=True)
class Smoothing:
    """Which smoothing, and its cutoff frequency in Hz (``None``: the kind's default)."""

    kind: str = "zero-phase"
    cutoff_hz: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"unknown smoothing {self.kind!r}: choose one of {', '.join(KINDS)}")
        if self.cutoff_hz is not None and not (
            math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0
        ):
            raise ConfigError(f"the smoothing cutoff must be > 0 Hz, got {self.cutoff_hz}")

    @property
    def cutoff(self) -> float | None:
        """The cutoff in Hz (None for ``none``)."""
        if self.kind == "none":
            return None
        return DEFAULT_CUTOFF[self.kind] if self.cutoff_hz is None else float(self.cutoff_hz)

    def coefficients(self, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Second-order Butterworth ``(b, a)`` for this cutoff at ``fps``."""
        fc = self.cutoff
        if fc is None:
            raise ValueError("smoothing 'none' has no filter")
        if fc >= fps / 2:
            raise ConfigError(
                f"the smoothing cutoff {fc:g} Hz must be below half the frame rate ({fps / 2:g} Hz)"
            )
        b, a = butter(2, fc / (fps / 2))
        return np.asarray(b, np.float64), np.asarray(a, np.float64)

    def latency_frames(self, fps: float) -> float:
        """Group delay at low frequencies, in frames (0 for zero-phase and none)."""
        if self.kind != "causal":
            return 0.0
        return math.sqrt(2) / (2 * math.pi * float(self.cutoff)) * fps


def smoothing_of(value: Smoothing | str | None) -> Smoothing:
    """A :class:`Smoothing` from itself, a kind name, or None (``none``)."""
    if isinstance(value, Smoothing):
        return value
    return Smoothing("none" if value is None else str(value))


class CausalFilter:
    """The second-order low-pass for B streams stepped frame by frame (transposed direct form
    II, in ``dtype``, float32 by default): ``step(x)`` takes the new rows ``(B, D)`` and returns
    their filtered values. A stream starts (``start``) at rest on a row, as if that row had
    always been its input."""

    def __init__(
        self,
        smoothing: Smoothing,
        fps: float,
        n_streams: int,
        n_dims: int,
        dtype: type[np.floating] = _F32,
    ) -> None:
        b, a = smoothing.coefficients(fps)
        self.dtype = dtype
        self.b = b.astype(dtype)
        self.a = a.astype(dtype)
        self.state = np.zeros((int(n_streams), 2, int(n_dims)), dtype)

    def start(self, index: np.ndarray | list[int], rows: np.ndarray) -> None:
        """Put streams ``index`` at rest on ``rows`` (k, D): the steady state of a constant
        input (output = input)."""
        b, a = self.b, self.a
        x = np.asarray(rows, self.dtype)
        z1 = (b[2] - a[2]) * x
        self.state[index, 1] = z1
        self.state[index, 0] = (b[1] - a[1]) * x + z1

    def append(self, n: int = 1) -> None:
        """Room for ``n`` more streams (started with :meth:`start`)."""
        self.state = np.concatenate([self.state, np.zeros((n, *self.state.shape[1:]), self.dtype)])

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the streams where ``mask`` is true."""
        self.state = self.state[mask]

    def step(self, x: np.ndarray) -> np.ndarray:
        """Filtered rows ``(B, D)`` for new input rows ``x`` ``(B, D)``."""
        b, a, z = self.b, self.a, self.state
        x = np.asarray(x, self.dtype)
        y = b[0] * x + z[:, 0]
        z[:, 0] = b[1] * x - a[1] * y + z[:, 1]
        z[:, 1] = b[2] * x - a[2] * y
        return y


def smooth_rows(
    rows: np.ndarray, seed_rows: np.ndarray, fps: float, smoothing: Smoothing | str | None
) -> np.ndarray:
    """Generated rows ``(B, T, D)`` smoothed as ``smoothing`` says; ``seed_rows`` ``(B, N, D)``
    are the frames before them (the causal filter starts at rest on the last; the zero-phase
    filter sees them all in front)."""
    sm = smoothing_of(smoothing)
    rows = np.asarray(rows, _F32)
    if sm.kind == "none" or rows.shape[1] == 0:
        return rows
    seed_rows = np.asarray(seed_rows, _F32)
    B, T, D = rows.shape
    if sm.kind == "causal":
        filt = CausalFilter(sm, fps, B, D)
        filt.start(np.arange(B), seed_rows[:, -1])
        out = np.empty_like(rows)
        for t in range(T):
            out[:, t] = filt.step(rows[:, t])
        return out
    b, a = sm.coefficients(fps)
    full = np.concatenate([seed_rows, rows], axis=1).astype(np.float64)
    n = full.shape[1]
    if n < 2:
        return rows
    smoothed = filtfilt(b, a, full, axis=1, padlen=min(3 * len(a), n - 1))
    return smoothed[:, -T:].astype(_F32)
