"""Resampling motions to a target frame rate, rotations as rotations (slerp, never Euler averaging).

An integer ratio (120 -> 30 fps) keeps every k-th frame exactly (from frame ``phase``, so the k
phases of a fast recording give k different clips at the slow rate); any other ratio interpolates
positions linearly and joint rotations by quaternion slerp, then writes them back as continuous
Euler angles in each joint's own order.

The target rate must lie within the readers' bounds (0.1 to 10,000 fps,
:mod:`affectmotion.mocap.skeleton`), and a resampled motion may hold at most
:data:`MAX_RESAMPLED_VALUES` numbers: both are checked before anything is allocated.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.rotations import (
    continuous_euler_matrices,
    continuous_quaternions,
    euler_quaternions,
    slerp,
)
from affectmotion.mocap.skeleton import MAX_FPS, MIN_FPS, Motion

#: most numbers (frames x channels) a resampled motion may hold (400 MB of float64)
MAX_RESAMPLED_VALUES = 50_000_000


def _sample_times(
    n_frames: int, fps_in: float, fps_out: float, width: int = 1, name: str = ""
) -> np.ndarray:
    """Source frame coordinates (fractional) of the output frames (``width`` numbers each)."""
    if fps_out <= 0 or not np.isfinite(fps_out):
        raise ConfigError(f"target fps must be positive, got {fps_out}")
    n_out = int(np.floor((n_frames - 1) * fps_out / fps_in + 1e-9)) + 1
    if n_out * max(width, 1) > MAX_RESAMPLED_VALUES:
        raise ConfigError(
            f"motion {name!r}: {n_frames} frames at {fps_in:g} fps resampled to {fps_out:g} fps "
            f"would be {n_out} frames of {width} values, more than {MAX_RESAMPLED_VALUES:,}"
        )
    return np.arange(n_out) * (fps_in / fps_out)


def _integer_step(fps_in: float, fps_out: float) -> int | None:
    ratio = fps_in / fps_out
    step = round(ratio)
    return step if step >= 1 and abs(ratio - step) < 1e-6 else None


def integer_ratio(motion: Motion | PointMotion, fps: float) -> int | None:
    """k when the motion's rate is k times ``fps`` (k >= 1), else None."""
    return _integer_step(motion.fps, fps)


def resample(
    motion: Motion | PointMotion, fps: float | None, phase: int = 0
) -> Motion | PointMotion:
    """Return the motion at ``fps`` (the same object if it is already there, or if ``fps`` is
    None). ``phase`` (only for an integer ratio k, 0 <= phase < k) is the first frame kept."""
    if fps is None:
        return motion
    if not (np.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise ConfigError(f"target fps must be in [{MIN_FPS:g}, {MAX_FPS:g}], got {fps:g}")
    step = _integer_step(motion.fps, fps)
    if phase and (step is None or not 0 <= phase < step):
        raise ConfigError(
            f"phase {phase} needs an integer ratio of {motion.fps:g} to {fps:g} fps above it"
        )
    if abs(motion.fps - fps) < 1e-9:
        return motion
    if isinstance(motion, PointMotion):
        pos = motion.positions
        if step is not None:
            new = pos[phase::step].copy()
        else:
            t = _sample_times(motion.n_frames, motion.fps, fps, 3 * len(motion.names), motion.name)
            i0 = np.minimum(np.floor(t).astype(int), motion.n_frames - 1)
            i1 = np.minimum(i0 + 1, motion.n_frames - 1)
            w = (t - i0)[:, None, None]
            new = (1 - w) * pos[i0] + w * pos[i1]
        return PointMotion(list(motion.names), motion.parents, new, fps, motion.name, motion.source)
    if step is not None:
        return Motion(
            motion.skeleton, motion.values[phase::step].copy(), fps, motion.name, motion.source
        )
    return _resample_bvh(motion, fps)


def _resample_bvh(motion: Motion, fps: float) -> Motion:
    sk = motion.skeleton
    t = _sample_times(motion.n_frames, motion.fps, fps, sk.n_channels, motion.name)
    i0 = np.minimum(np.floor(t).astype(int), motion.n_frames - 1)
    i1 = np.minimum(i0 + 1, motion.n_frames - 1)
    w = t - i0
    src = motion.values
    out = (1 - w)[:, None] * src[i0] + w[:, None] * src[i1]  # positions: linear
    n_out = len(t)
    # all joints that share a rotation order in one batch: (frames, joints, 4) quaternions
    for order, joints, cols in sk.rotation_groups():
        q = continuous_quaternions(euler_quaternions(order, src[:, cols]))
        qi = slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (n_out, len(joints))))
        mats = Rotation.from_quat(qi.reshape(-1, 4)).as_matrix().reshape(n_out, len(joints), 3, 3)
        angles = continuous_euler_matrices(mats, order, reference=src[0, cols])
        for i in range(len(joints)):
            out[:, cols[i]] = angles[:, i]
    return Motion(sk, out, fps, motion.name, motion.source)
