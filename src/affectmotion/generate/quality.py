"""Checks on generated motion against the training data: bounded, walking, moving, controlled.

Everything is measured on joint positions in the *body frame*
(:func:`~affectmotion.mocap.kinematics.body_frame`: the root's ground position subtracted, the
heading removed), with the speeds of :mod:`affectmotion.mocap.kinematics` (walking speed, joint
speed, per-frame change), and per 1-s window:

- per-second pose variance: the variance over frames of the body-frame positions, summed over
  joints and axes;
- per-second speed: the mean walking speed, and a state's speed band from it.

:func:`reference` computes these on training motions (with the body-frame range of every joint);
:func:`stability` compares a generated motion with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from affectmotion.mocap.kinematics import (
    body_frame,
    frame_change,
    joint_speed,
    root_joint,
    walking_speed,
)
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion


def windows(n: int, size: int) -> list[slice]:
    """Consecutive non-overlapping windows of ``size`` frames (the last partial one dropped)."""
    return [slice(s, s + size) for s in range(0, n - size + 1, size)]


def per_second_variance(motion: Motion | PointMotion, root: int | None = None) -> np.ndarray:
    """Pose variance (summed over joints and axes) in each 1-s window (n_windows,)."""
    body, _ = body_frame(motion, root)
    size = max(2, round(motion.fps))
    return np.array([body[w].var(axis=0).sum() for w in windows(len(body), size)])


def per_second_speed(motion: Motion | PointMotion, root: int | None = None) -> np.ndarray:
    """Mean walking speed in each 1-s window (n_windows,)."""
    s = walking_speed(motion, root)
    size = max(2, round(motion.fps))
    return np.array([s[w].mean() for w in windows(len(s), size)])


def speed_band(motions: Sequence[Motion | PointMotion], skip: int = 0) -> tuple[float, float]:
    """The speed band of a state from ``motions`` of it (their first ``skip`` frames left out):
    the 10-90 % band of their 1-s mean speeds pooled, at least +-15 % of their mean. Pooled
    over several streams, since a state whose takes differ (NVLA's tired and exhausted walks)
    has no one stream's pace."""
    speeds = np.concatenate([per_second_speed(m.slice(skip, m.n_frames)) for m in motions])
    lo = min(float(np.percentile(speeds, 10)), 0.85 * float(speeds.mean()))
    hi = max(float(np.percentile(speeds, 90)), 1.15 * float(speeds.mean()))
    return lo, hi


@dataclass
class Reference:
    """Statistics of training motions (all in the motions' own units)."""

    lo: np.ndarray  # (P, 3) body-frame minimum of every joint coordinate
    hi: np.ndarray  # (P, 3) maximum
    speed: float  # mean walking speed
    joint_speed: float  # mean joint speed
    variance: float  # mean per-second pose variance
    max_change: float  # largest per-frame joint displacement anywhere
    root: int = 0  # the moving root joint of the training motions

    def box(self, factor: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
        """The box ``factor`` times the training range, about its centre."""
        centre, half = (self.hi + self.lo) / 2, (self.hi - self.lo) / 2
        half = np.maximum(half, 1e-6)
        return centre - factor * half, centre + factor * half


def reference(motions: Sequence[Motion | PointMotion]) -> Reference:
    """Training statistics of ``motions`` (all with the same skeleton or points)."""
    root = max(root_joint(m) for m in motions)
    bodies = [body_frame(m, root)[0] for m in motions]
    allb = np.concatenate(bodies)
    speeds = np.concatenate([walking_speed(m, root) for m in motions])
    jspeeds = np.concatenate([joint_speed(m, root) for m in motions])
    var = np.concatenate([per_second_variance(m, root) for m in motions])
    change = max(float(frame_change(m, root).max()) for m in motions if m.n_frames > 1)
    return Reference(
        lo=allb.min(axis=0),
        hi=allb.max(axis=0),
        speed=float(speeds.mean()),
        joint_speed=float(jspeeds.mean()),
        variance=float(var.mean()),
        max_change=change,
        root=root,
    )


@dataclass
class Stability:
    """How a generated motion compares with the training reference."""

    bounded: bool  # every joint inside the 3x box at every frame
    worst_excess: float  # largest |excursion| / box half-size (<= 1 inside)
    walking: bool  # every 1-s window's mean speed above min_speed_fraction * training speed
    min_speed: float  # slowest 1-s window, as a fraction of the training speed
    moving: bool  # every 1-s window's pose variance above min_variance_fraction * training's
    min_variance: float  # lowest 1-s window variance, as a fraction of the training's
    finite: bool

    @property
    def ok(self) -> bool:
        return self.finite and self.bounded and self.walking and self.moving


def stability(
    motion: Motion | PointMotion,
    ref: Reference,
    factor: float = 3.0,
    min_speed_fraction: float = 0.1,
    min_variance_fraction: float = 0.1,
) -> Stability:
    """Bounds, walking and motion checks of ``motion`` against ``ref``."""
    data = motion.values if isinstance(motion, Motion) else motion.positions
    finite = bool(np.all(np.isfinite(data)))
    if not finite:
        return Stability(False, np.inf, False, 0.0, False, 0.0, False)
    body, _ = body_frame(motion, ref.root)
    lo, hi = ref.box(factor)
    centre, half = (hi + lo) / 2, (hi - lo) / 2
    excess = float(np.max(np.abs(body - centre) / half)) if len(body) else 0.0
    speeds = per_second_speed(motion, ref.root) / max(ref.speed, 1e-12)
    var = per_second_variance(motion, ref.root) / max(ref.variance, 1e-12)
    min_speed = float(speeds.min()) if len(speeds) else 0.0
    min_var = float(var.min()) if len(var) else 0.0
    return Stability(
        bounded=excess <= 1.0,
        worst_excess=excess,
        walking=min_speed > min_speed_fraction,
        min_speed=min_speed,
        moving=min_var > min_variance_fraction,
        min_variance=min_var,
        finite=True,
    )
