"""Rotation helpers for resampling and export: quaternion slerp, continuous Euler angles."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def axis_angle_matrices(axis: str, angles: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations by ``angles`` (radians) about ``'X'``, ``'Y'`` or ``'Z'``."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((*np.shape(angles), 3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_matrices(order: str, degrees: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles ``(..., len(order))`` in degrees -> ``(..., 3, 3)`` matrices.

    ``order`` is upper case, as in BVH channel lists: ``'ZXY'`` gives ``Rz(a) @ Rx(b) @ Ry(c)``
    (the same as ``Rotation.from_euler('ZXY', ...)``), computed with plain numpy over any batch
    shape, which is much faster than one scipy call per joint.
    """
    rad = np.deg2rad(np.asarray(degrees, dtype=np.float64))
    out = axis_angle_matrices(order[0], rad[..., 0])
    for n, axis in enumerate(order[1:], start=1):
        out = out @ axis_angle_matrices(axis, rad[..., n])
    return out


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of scalar-last quaternions ``(..., 4)`` (``a * b``: b first, then a)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def euler_quaternions(order: str, degrees: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles ``(..., len(order))`` in degrees -> scalar-last unit quaternions
    ``(..., 4)``, the rotations of :func:`euler_matrices` (numpy, batched)."""
    half = np.deg2rad(np.asarray(degrees, dtype=np.float64)) / 2.0
    out = None
    for n, axis in enumerate(order):
        q = np.zeros((*half.shape[:-1], 4))
        q[..., "XYZ".index(axis)] = np.sin(half[..., n])
        q[..., 3] = np.cos(half[..., n])
        out = q if out is None else quaternion_multiply(out, q)
    return out


def continuous_quaternions(quat: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so that consecutive quaternions lie in the same hemisphere."""
    q = np.array(quat, dtype=np.float64, copy=True)
    if len(q) < 2:
        return q
    dots = np.einsum("f...i,f...i->f...", q[1:], q[:-1])
    # cumulative parity of the flips needed at each frame
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return q


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions ``(..., 4)`` with weights ``w`` (``...``)."""
    dot = np.einsum("...i,...i->...", q0, q1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-8
    safe = np.where(small, 1.0, sin)
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(small, w, np.sin(w * theta) / safe)
    out = a[..., None] * q0 + b[..., None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def continuous_euler(rot: Rotation, order: str, reference: np.ndarray | None = None) -> np.ndarray:
    """Intrinsic Euler angles (degrees, ``(F, 3)``) of a sequence of rotations, without flips.

    Each Euler triple has an equivalent twin ``(a + 180, 180 - b, c + 180)`` (for proper orders
    such as ZXZ: ``(a + 180, -b, c + 180)``) and copies shifted by 360 degrees. The fast path
    unwraps 360-degree jumps; if a twin jump remains (the middle angle crossed +-90 degrees), frames
    are walked one by one choosing the representative nearest the previous frame.
    ``reference`` is the triple the first frame should stay near.
    """
    return _continuous(rot.as_euler(order, degrees=True).reshape(-1, 3), order, reference)


def continuous_euler_matrices(
    mats: np.ndarray, order: str, reference: np.ndarray | None = None
) -> np.ndarray:
    """:func:`continuous_euler` of ``(F, J, 3, 3)`` matrices, one conversion for all joints.

    Returns ``(F, J, 3)`` degrees; ``reference`` (``(J, 3)``) is what the first frame stays near.
    """
    n_frames, n_joints = mats.shape[:2]
    base = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_euler(order, degrees=True)
    base = base.reshape(n_frames, n_joints, 3)
    out = np.empty_like(base)
    for j in range(n_joints):
        ref = None if reference is None else reference[j]
        out[:, j] = _continuous(base[:, j], order, ref)
    return out


def _continuous(base: np.ndarray, order: str, reference: np.ndarray | None) -> np.ndarray:
    """The flip-free path through the Euler triples ``base`` (``(F, 3)`` degrees)."""
    base = np.array(base, dtype=np.float64, copy=True)
    proper = order[0] == order[2]

    def twin(e: np.ndarray) -> np.ndarray:
        t = e + np.array([180.0, 0.0, 180.0])
        t[..., 1] = -e[..., 1] if proper else 180.0 - e[..., 1]
        return t

    def nearest(e: np.ndarray, prev: np.ndarray) -> np.ndarray:
        cands = np.stack([e, twin(e)])
        cands = cands + 360.0 * np.round((prev - cands) / 360.0)
        return cands[np.argmin(np.abs(cands - prev).sum(axis=1))]

    if len(base) == 0:
        return base
    if reference is not None:
        base[0] = nearest(base[0], np.asarray(reference, dtype=np.float64))
    fast = np.unwrap(base, period=360.0, axis=0)
    if len(fast) < 2 or np.abs(np.diff(fast, axis=0)).sum(axis=1).max() < 90.0:
        return fast
    out = np.empty_like(base)
    out[0] = base[0]
    for f in range(1, len(base)):
        out[f] = nearest(base[f], out[f - 1])
    return out
