"""Jitter and liveness of clips, zone against zone: the motion-quality criteria.

All on a :class:`~affectmotion.evaluate.body.Body` (metres, 30 fps), on its distinct role points
relative to the pelvis (so walking itself does not count):

- **jerk**: the mean norm of the plain third finite difference of the root-relative positions,
  times fps^3, divided by the body's size (1/s^3). Deliberately not the Savitzky-Golay jerk of
  :mod:`~affectmotion.evaluate.body`, which smooths exactly the frame-to-frame noise this
  measures. A set's *jerk ratio* in a zone is its clips' mean over the recorded clips' mean.
- **joint speed** per 1-s window: the mean root-relative speed of the points (m/s); a window is
  *stalled* when it is under a tenth of the zone's recorded mean (a figure gliding in a fixed
  pose, or standing where it should walk).
- **velocity spectrum**: the power spectral density (Welch) of the root-relative point
  velocities, averaged over points, axes and clips; generated noise shows as excess power above
  the gait's few Hertz (the report plots it, generated over recorded).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.signal import welch

from affectmotion.evaluate.body import Body
from affectmotion.evaluate.roles import ROLES

#: a 1-s window is stalled under this fraction of the zone's recorded joint speed
STALL_FRACTION = 0.1
#: Welch segment length (frames): 64 frames at 30 fps resolve ~0.5 Hz
SPECTRUM_SEGMENT = 64


def _relative(body: Body) -> np.ndarray:
    """Distinct role points relative to the pelvis ``(F, U, 3)`` (metres)."""
    unique = sorted({body.roles[r] for r in ROLES})
    pos = body.positions[:, unique]
    return pos - body.positions[:, body.roles["pelvis"]][:, None]


def jerk(body: Body) -> float:
    """Mean root-relative jerk over the body's size (1/s^3); NaN for fewer than 4 frames."""

    def compute() -> float:
        if body.n_frames < 4 or body.size <= 0:
            return float("nan")
        d3 = np.diff(_relative(body), 3, axis=0) * body.fps**3
        return float(np.linalg.norm(d3, axis=-1).mean() / body.size)

    return body.cached("finite_jerk", compute)


def joint_speed_windows(body: Body) -> np.ndarray:
    """Mean root-relative point speed (m/s) in each whole 1-s window ``(n_windows,)``."""

    def compute() -> np.ndarray:
        rel = _relative(body)
        if len(rel) < 2:
            return np.zeros(0)
        speed = np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(axis=1) * body.fps
        size = max(2, round(body.fps))
        n = len(speed) // size
        return speed[: n * size].reshape(n, size).mean(axis=1) if n else speed.mean(keepdims=True)

    return body.cached("joint_speed_windows", compute)


def mean_joint_speed(bodies: Sequence[Body]) -> float:
    """Mean root-relative point speed of clips (m/s), every 1-s window weighted alike."""
    speeds = [joint_speed_windows(b) for b in bodies]
    pooled = np.concatenate(speeds) if speeds else np.zeros(0)
    return float(pooled.mean()) if len(pooled) else float("nan")


def stalled_share(bodies: Sequence[Body], recorded_speed: float) -> float:
    """Share of the clips' 1-s windows whose joint speed is under :data:`STALL_FRACTION` of
    ``recorded_speed`` (the zone's recorded mean)."""
    speeds = [joint_speed_windows(b) for b in bodies]
    pooled = np.concatenate(speeds) if speeds else np.zeros(0)
    if not len(pooled) or not np.isfinite(recorded_speed):
        return float("nan")
    return float(np.mean(pooled < STALL_FRACTION * recorded_speed))


def mean_jerk(bodies: Sequence[Body]) -> float:
    """Mean of the clips' :func:`jerk` (the clips too short to have one left out)."""
    vals = [v for v in (jerk(b) for b in bodies) if np.isfinite(v)]
    return float(np.mean(vals)) if vals else float("nan")


def ratio(a: float, b: float) -> float:
    """``a / b``, NaN where either is missing or ``b`` is not positive."""
    if not (np.isfinite(a) and np.isfinite(b)) or b <= 0:
        return float("nan")
    return float(a / b)


def velocity_spectrum(bodies: Sequence[Body]) -> tuple[np.ndarray, np.ndarray] | None:
    """Frequencies (Hz) and the mean PSD of root-relative point velocities ((m/s)^2/Hz) over
    the clips at least one segment long; None if there is none."""
    psds, freqs = [], None
    for b in bodies:
        rel = _relative(b)
        if len(rel) < SPECTRUM_SEGMENT + 1:
            continue
        vel = np.diff(rel, axis=0).reshape(len(rel) - 1, -1) * b.fps
        freqs, p = welch(vel, fs=b.fps, nperseg=SPECTRUM_SEGMENT, axis=0)
        psds.append(p.mean(axis=1))
    if not psds or freqs is None:
        return None
    return np.asarray(freqs), np.mean(psds, axis=0)
