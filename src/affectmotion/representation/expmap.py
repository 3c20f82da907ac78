"""Joint rotations <-> exponential maps (rotation vectors), kept continuous along time.

A rotation vector ``theta * axis`` has equivalents ``(theta + 2 pi k) * axis``. We pick the one that
continues the previous frame by first making the quaternions continuous (no sign flips between
consecutive frames, first frame with ``w >= 0``) and then reading the angle as
``2 atan2(|v|, w)``, which may exceed pi, so the vector passes smoothly through the half-turn.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.mocap.rotations import continuous_quaternions


def quat_to_expmap(quat: np.ndarray) -> np.ndarray:
    """``(..., 4)`` scalar-last quaternions -> ``(..., 3)`` rotation vectors (angle up to 2 pi)."""
    v = quat[..., :3]
    w = quat[..., 3]
    s = np.linalg.norm(v, axis=-1)
    theta = 2.0 * np.arctan2(s, w)
    # theta / s -> 2 / w as s -> 0 (w is then +-1)
    scale = np.where(s > 1e-12, theta / np.where(s > 1e-12, s, 1.0), 2.0 / np.where(w < 0, -1, 1))
    return v * scale[..., None]


def matrices_to_expmap(mats: np.ndarray) -> np.ndarray:
    """``(F, ..., 3, 3)`` rotation matrices -> continuous ``(F, ..., 3)`` exponential maps."""
    shape = mats.shape[:-2]
    q = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_quat().reshape(*shape, 4)
    if len(q):
        q[0] *= np.where(q[0, ..., 3:4] < 0, -1.0, 1.0)
    return quat_to_expmap(continuous_quaternions(q))


def expmap_to_matrices(expmap: np.ndarray) -> np.ndarray:
    """``(..., 3)`` exponential maps -> ``(..., 3, 3)`` rotation matrices."""
    shape = expmap.shape[:-1]
    return Rotation.from_rotvec(expmap.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)
