"""Pure motion measurements: headings, the hip line of a point cloud, the moving root, the body
frame, and walking, joint and per-frame speeds.

Y is up and heading 0 faces +Z. A joint's heading is the twist of its world rotation about +Y;
a point cloud's is the direction its hip line faces on the ground plane.

The *body frame* of a motion is its joint positions with the root's ground position subtracted
and the heading removed (rotation about +Y), so a figure walking in circles and one walking
straight compare equally. BVH motions use the moving root joint (the first whose ground
position changes) and the joints and end sites below it; point clouds use every point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion, Skeleton

#: the (left, right) hip point names a point cloud's heading is read from, first match wins
HIP_PAIRS = [("LeftUpLeg", "RightUpLeg"), ("UpperLeg_L", "UpperLeg_R"), ("LeftHip", "RightHip")]


# -- headings ----------------------------------------------------------------------------------
def yaw_matrices(psi: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about +Y by ``psi`` radians."""
    c, s = np.cos(psi), np.sin(psi)
    m = np.zeros((len(psi), 3, 3))
    m[:, 0, 0] = c
    m[:, 0, 2] = s
    m[:, 1, 1] = 1.0
    m[:, 2, 0] = -s
    m[:, 2, 2] = c
    return m


def heading_of_rotations(mats: np.ndarray) -> np.ndarray:
    """Heading (twist about Y, radians) of ``(F, 3, 3)`` rotations."""
    q = Rotation.from_matrix(mats).as_quat()
    return 2.0 * np.arctan2(q[:, 1], q[:, 3])


def find_hip_pair(names: Sequence[str]) -> tuple[int, int]:
    """Indices of the (left, right) hip points of a point cloud (the first of
    :data:`HIP_PAIRS` it has)."""
    for left, right in HIP_PAIRS:
        if left in names and right in names:
            return names.index(left), names.index(right)
    raise ConfigError(
        "cannot find the hips of this point cloud (looked for "
        + ", ".join(f"{a}/{b}" for a, b in HIP_PAIRS)
        + ")"
    )


def point_heading(pos: np.ndarray, hips: tuple[int, int]) -> np.ndarray:
    """Heading of a point cloud ``(F, P, 3)``: forward is up x (left hip - right hip) on the
    ground plane; unwrapped along time."""
    across = pos[:, hips[0]] - pos[:, hips[1]]
    # forward = up x across = (across_z, 0, -across_x); heading 0 faces +Z
    fx, fz = across[:, 2], -across[:, 0]
    return np.unwrap(np.arctan2(fx, fz))


# -- the body ----------------------------------------------------------------------------------
def with_end_sites(skeleton: Skeleton, rot_world: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """World joint positions ``(..., J, 3)`` with the end sites appended (``(..., J + E, 3)``),
    from the joints' world rotations ``(..., J, 3, 3)`` and positions."""
    if not len(skeleton.end_parents):
        return pos
    ends = pos[..., skeleton.end_parents, :] + np.einsum(
        "...eij,ej->...ei", rot_world[..., skeleton.end_parents, :, :], skeleton.end_offsets
    )
    return np.concatenate([pos, ends], axis=-2)


def _moving_root(pos: np.ndarray) -> int:
    """The first joint of ``(F, J, 3)`` world positions whose ground position changes (else 0)."""
    moving = np.ptp(pos[:, :, [0, 2]], axis=0).sum(axis=1) > 1e-9
    return int(np.argmax(moving)) if moving.any() else 0


def root_joint(motion: Motion | PointMotion) -> int:
    """The moving root: the first joint whose ground position changes (0 for point clouds or
    a motion where nothing moves)."""
    if isinstance(motion, PointMotion):
        return 0
    _, pos = motion.skeleton.world_transforms(motion.values)
    return _moving_root(pos)


def _below(parents: np.ndarray, p: int, root: int) -> bool:
    while p >= 0:
        if p == root:
            return True
        p = int(parents[p])
    return False


def body_points(
    motion: Motion | PointMotion, root: int | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """World positions of the figure ``(F, P, 3)``, its heading ``(F,)`` and the index of the
    root among the points. BVH: the moving root (``root``, default :func:`root_joint`) and every
    joint and end site below it (a static world anchor such as Bandai's ``joint_Root`` above
    the hips is not part of the figure); point clouds: every point, root 0."""
    if isinstance(motion, PointMotion):
        pos = motion.positions
        return pos, point_heading(pos, find_hip_pair(motion.names)), 0
    sk = motion.skeleton
    rot, pos = sk.world_transforms(motion.values)
    if root is None:
        root = _moving_root(pos)
    psi = np.unwrap(heading_of_rotations(rot[:, root]))
    pos = with_end_sites(sk, rot, pos)
    parents = sk.point_parents(True)
    body = [p for p in range(len(parents)) if _below(parents, p, root)]
    return pos[:, body], psi, body.index(root)


def body_frame(
    motion: Motion | PointMotion, root: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame positions (F, P, 3) and the root's world ground track (F, 2); ``root`` is the
    root joint (default :func:`root_joint`)."""
    pos, psi, root = body_points(motion, root)
    ground = pos[:, root][:, [0, 2]]
    rel = pos.copy()
    rel[..., 0] -= ground[:, None, 0]
    rel[..., 2] -= ground[:, None, 1]
    unyaw = np.swapaxes(yaw_matrices(psi), 1, 2)
    return np.einsum("fij,fpj->fpi", unyaw, rel), ground


# -- speeds ------------------------------------------------------------------------------------
def walking_speed(motion: Motion | PointMotion, root: int | None = None) -> np.ndarray:
    """Root ground speed per frame step (F - 1,), units per second."""
    _, ground = body_frame(motion, root)
    return np.linalg.norm(np.diff(ground, axis=0), axis=1) * motion.fps


def joint_speed(motion: Motion | PointMotion, root: int | None = None) -> np.ndarray:
    """Mean body-frame joint speed per frame step (F - 1,), units per second."""
    body, _ = body_frame(motion, root)
    return np.linalg.norm(np.diff(body, axis=0), axis=2).mean(axis=1) * motion.fps


def frame_change(motion: Motion | PointMotion, root: int | None = None) -> np.ndarray:
    """Largest body-frame joint displacement per frame step (F - 1,), units per frame."""
    body, _ = body_frame(motion, root)
    return np.linalg.norm(np.diff(body, axis=0), axis=2).max(axis=1)
