"""What the page needs to draw a skeleton: names, parents, hidden points, root, height, ground.

BVH skeletons may have static joints above the one that carries the global translation
(Bandai's ``joint_Root`` stays at the origin while ``Hips`` walks away); a bone from such a
joint to its child would be a line from the world origin to the character, so those points are
*hidden* and their children are drawn as roots. Uploaded BVH files are turned into positions
here with the project's reader, so the page never parses BVH itself.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion, Skeleton

#: Position channels whose range is below this (file units) count as constant.
STATIC_TOL = 1e-6
#: Most position values an uploaded clip may produce (floats); longer clips are decimated.
MAX_UPLOAD_VALUES = 3_000_000


def mover_of(skeleton: Skeleton, values: np.ndarray | None = None) -> int:
    """Index of the joint that carries the global motion: the first joint whose position
    channels vary over ``values`` (F, C), else the first joint with position channels, else 0."""
    with_pos = [j for j in range(skeleton.n_joints) if skeleton.position_columns(j)]
    if values is not None and len(values) > 1:
        for j in with_pos:
            cols = skeleton.position_columns(j)
            if np.ptp(values[:, cols], axis=0).max() > STATIC_TOL:
                return j
    return with_pos[0] if with_pos else 0


def ancestors(parents: np.ndarray, j: int) -> list[int]:
    """Indices of every ancestor of point ``j`` (nearest first)."""
    out = []
    p = int(parents[j])
    while p >= 0:
        out.append(p)
        p = int(parents[p])
    return out


def figure_info(
    names: list[str], parents: np.ndarray, sample: np.ndarray, root: int
) -> dict[str, Any]:
    """The drawable description of a skeleton whose global motion is carried by point ``root``.

    ``sample`` is (F, P, 3) positions (Y up) used for the figure's height and ground level.
    Ancestors of ``root`` are hidden and bones from them are dropped (their children get parent
    -1). Returns JSON-able ``names``, ``parents``, ``hidden``, ``root``, ``height``, ``ground``.
    """
    parents = np.asarray(parents, dtype=np.int64).copy()
    hidden = sorted(set(ancestors(parents, root)))
    draw_parents = parents.copy()
    for j in range(len(parents)):
        if draw_parents[j] in hidden:
            draw_parents[j] = -1
    sample = np.asarray(sample, dtype=np.float64)
    visible = np.setdiff1d(np.arange(len(parents)), hidden)
    pts = sample[:, visible] if sample.size else np.zeros((1, 1, 3))
    finite = np.isfinite(pts).all(axis=-1)
    ys = pts[..., 1][finite]
    if ys.size:
        ground = float(np.min(ys))
        height = float(np.median(np.ptp(np.where(finite, pts[..., 1], np.nan), axis=1)))
        if not np.isfinite(height) or height <= 0:
            height = float(np.ptp(ys)) or 1.0
    else:
        ground, height = 0.0, 1.0
    return {
        "names": [str(n) for n in names],
        "parents": [int(p) for p in draw_parents],
        "hidden": [int(h) for h in hidden],
        "root": int(root),
        "height": height,
        "ground": ground,
    }


def motion_figure(motion: Motion | PointMotion) -> tuple[dict[str, Any], np.ndarray]:
    """Figure description and (F, P, 3) float32 world positions of a motion."""
    if isinstance(motion, PointMotion):
        pos = np.asarray(motion.positions, dtype=np.float64)
        roots = np.flatnonzero(np.asarray(motion.parents) < 0)
        root = int(roots[0]) if len(roots) else 0
        info = figure_info(list(motion.names), motion.parents, pos, root)
    else:
        sk = motion.skeleton
        pos = motion.positions(include_end_sites=True)
        root = mover_of(sk, motion.values)
        info = figure_info(sk.point_names(True), sk.point_parents(True), pos, root)
    return info, pos.astype(np.float32)


def upload_payload(
    motion: Motion | PointMotion, where: str, max_values: int = MAX_UPLOAD_VALUES
) -> dict[str, Any]:
    """The JSON answer to a BVH upload: figure description, fps, frames and the positions as
    base64 little-endian float32 (F * P * 3). Clips with more than ``max_values`` position
    values keep every k-th frame (``decimated`` = k, ``fps`` divided by k)."""
    info, pos = motion_figure(motion)
    if not np.isfinite(pos).all():
        bad = int(np.flatnonzero(~np.isfinite(pos).all(axis=(1, 2)))[0])
        raise MocapFormatError(where, f"frame {bad} has non-finite joint positions")
    step = max(1, int(np.ceil(pos.size / max_values)))
    pos = pos[::step]
    return {
        **info,
        "name": str(motion.name or where),
        "fps": float(motion.fps) / step,
        "frames": int(pos.shape[0]),
        "decimated": step,
        "positions": base64.b64encode(np.ascontiguousarray(pos, dtype="<f4").tobytes()).decode(
            "ascii"
        ),
    }
