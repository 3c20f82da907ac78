"""The BVH channel layout every client plays the same way: translation on the root only.

BVH readers disagree about position channels on a non-root joint: Blender (and the BVH
convention, and :mod:`affectmotion.mocap.skeleton`) let them *replace* the joint's OFFSET,
three.js's ``BVHLoader`` *adds* them to it. The Bandai recordings give every joint six channels,
so their figures play at twice their size in three.js, shifted by the Hips OFFSET (z = -452 cm).
They agree on a file where only the root has position channels and its OFFSET is zero.

:func:`standard_layout` rewrites a motion that way, keeping every joint's local rotation (the
same Euler angles, in the source's order) but the root's and the mover's:

- the root gets ``Xposition Yposition Zposition`` and three rotation channels (its own order);
  every other joint three rotation channels (a joint with fewer gets the missing axes, at zero);
- constant per-joint translations are folded into OFFSET (their mean; they vary by less than
  :data:`CONSTANT_TOLERANCE`);
- the deepest joint whose translation moves (the *mover*: Bandai ``Hips`` under
  ``joint_Root``; MoDa: the root itself, which then only changes its channel order; any other
  joint that moves must be above it, on a bare chain) hangs from its parent at its rest height
  straight up (``OFFSET 0 h 0`` in the root's frame, ``h`` the vertical part of its rest
  offset: Bandai 93.98 cm, where the recordings say ``0.85 93.98 -452.23``), and the root
  carries the motion: the root joint is *re-placed* on the ground under the hips, turned about
  +Y with the figure's heading (the mover's, as :mod:`affectmotion.mocap.kinematics` reads it),
  the mover's rotation being the rest (Bandai's ``joint_Root`` stood still at the origin). That
  is the "root motion" bone game engines expect, and the moving root our own tools find. The
  mover and every joint below it keep their world positions (2.8e-6 cm on the shared files,
  written as text); so the figure keeps its place and heading (a generated clip starts at the
  origin facing +Z; a recording where and as it was recorded).

:func:`on_skeleton` goes back: a standard-layout file on a model's training skeleton (a
generated clip as the seed of the next). Pure and vectorised over frames; the writer
(:mod:`affectmotion.mocap.bvh`) needs no change.
"""

from __future__ import annotations

import numpy as np

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.kinematics import heading_of_rotations, yaw_matrices
from affectmotion.mocap.rotations import continuous_euler_matrices
from affectmotion.mocap.skeleton import (
    POSITION_CHANNELS,
    ROTATION_CHANNELS,
    Motion,
    Skeleton,
)

LAYOUTS = ("standard", "source")
CONSTANT_TOLERANCE = 1e-3  # file units (cm): a translation that varies more is motion
UP = np.array([0.0, 1.0, 0.0])  # Bandai and MoDa are Y up


def is_standard(skeleton: Skeleton) -> bool:
    """Whether a skeleton already has the standard layout (root translation at a zero OFFSET,
    three rotation channels on every joint, position channels on the root only)."""
    for j, chans in enumerate(skeleton.channels):
        rot = [c for c in chans if c in ROTATION_CHANNELS]
        want = (POSITION_CHANNELS if j == 0 else ()) + tuple(rot)
        if len(rot) != 3 or chans != want:
            return False
    return bool(np.all(skeleton.offsets[0] == 0.0))


def apply_layout(motion: Motion, layout: str) -> Motion:
    """``layout`` ``'standard'`` (:func:`standard_layout`) or ``'source'`` (unchanged)."""
    if layout == "source":
        return motion
    if layout == "standard":
        return standard_layout(motion)
    raise ValueError(f"unknown BVH layout {layout!r}: use one of {', '.join(LAYOUTS)}")


def _rotation_channels(chans: tuple[str, ...], default: str) -> tuple[str, ...]:
    """Three rotation channels: the joint's own, then any missing axes (their values are 0)."""
    rot = [c for c in chans if c in ROTATION_CHANNELS]
    if not rot:
        return tuple(f"{a}rotation" for a in default)
    return tuple(rot) + tuple(c for c in ROTATION_CHANNELS if c not in rot)


def _ancestors(sk: Skeleton, joint: int) -> set[int]:
    out, p = set(), int(sk.parents[joint])
    while p >= 0:
        out.add(p)
        p = int(sk.parents[p])
    return out


def _mover(sk: Skeleton, trans: np.ndarray, source: object) -> int:
    """The deepest joint whose local translation moves (0 if none does). Unless it is the root,
    its ancestors are a bare chain (one child each, no end site: Bandai's ``joint_Root``) and no
    other joint moves (walk_normal_002: ``joint_Root`` and ``Hips`` both do)."""
    spread = np.ptp(trans, axis=0).max(axis=1) if len(trans) else np.zeros(sk.n_joints)
    varying = [j for j in range(sk.n_joints) if sk.position_columns(j)]
    varying = [j for j in varying if spread[j] > CONSTANT_TOLERANCE]
    if not varying or varying == [0]:
        return 0
    mover = varying[-1]  # file order: an ancestor comes before its descendants
    above = _ancestors(sk, mover)
    branching = [a for a in above if len(sk.children(a)) > 1 or a in sk.end_parents]
    others = [j for j in varying[:-1] if j not in above]
    if others or branching:
        j = (others or varying[:-1] or branching)[0]
        raise MocapFormatError(
            source,
            f"joint {sk.names[mover]!r} translates (by up to {spread[mover]:.3g}) and so does "
            f"{sk.names[j]!r}, or a joint above it has other branches: the standard BVH layout "
            "(translation on the root only) cannot carry that without moving them; keep the "
            "source layout (--bvh-layout source)",
        )
    return mover


def standard_layout(motion: Motion) -> Motion:
    """The motion in the standard BVH layout (see the module docstring); the world positions
    of the mover and every joint below it are unchanged, the root is re-placed under them."""
    sk = motion.skeleton
    values = motion.values
    n_frames = motion.n_frames
    trans = sk.local_translations(values)
    mover = _mover(sk, trans, motion.source or motion.name or None)
    orders = [sk.rotation_order(j) for j in range(sk.n_joints) if sk.rotation_order(j)]
    default = max(set(orders), key=orders.count) if orders else "ZXY"
    default = default if len(default) == 3 else "ZXY"

    # channels, and for each new column the source column it copies (-1: zero)
    channels: list[tuple[str, ...]] = []
    src_cols: list[int] = []
    start = sk.channel_start()
    for j, chans in enumerate(sk.channels):
        rot = _rotation_channels(chans, default)
        new = (POSITION_CHANNELS + rot) if j == 0 else rot
        channels.append(new)
        for c in new:
            src_cols.append(int(start[j]) + chans.index(c) if c in chans else -1)
    src = np.asarray(src_cols, dtype=np.int64)
    new_values = np.where(src >= 0, values[:, np.maximum(src, 0)], 0.0)
    if n_frames == 0:
        new_values = np.zeros((0, len(src)))

    # offsets: constant translations folded (their mean), the root at zero, the mover upright
    offsets = sk.offsets.copy()
    for j in range(1, sk.n_joints):
        if sk.position_columns(j) and n_frames:
            offsets[j] = trans[:, j].mean(axis=0)
    offsets[0] = 0.0
    if mover != 0 and n_frames:
        p = int(sk.parents[mover])
        rot_world, pos = sk.world_transforms(values[:1])
        rest_world = rot_world[0, p] @ sk.offsets[mover] + pos[0, p] - pos[0, 0]
        height = max(float(rest_world @ UP), 0.0)
        # the parent's frame relative to the root's: rotation and position (the root will turn
        # about UP only, so UP in its frame is UP in the world's)
        r_root = rot_world[0, 0]
        r_parent = r_root.T @ rot_world[0, p]
        c_parent = r_root.T @ (pos[0, p] - pos[0, 0])
        offsets[mover] = r_parent.T @ (height * UP - c_parent)
    out_sk = Skeleton(
        list(sk.names), sk.parents.copy(), offsets, channels, sk.end_parents, sk.end_offsets
    )

    # the root translation that puts the mover where it was, frame by frame (it adds to every
    # world position, so one forward kinematics with the root at zero gives it)
    new_values[:, :3] = 0.0
    if n_frames:
        rot_want, want = sk.world_transforms(values)
        if mover != 0:
            _turn_root_with_the_heading(out_sk, new_values, rot_want, mover)
        _, placed = out_sk.world_transforms(new_values)
        new_values[:, :3] = want[:, mover] - placed[:, mover]
    return Motion(out_sk, new_values, motion.fps, motion.name, motion.source)


def _turn_root_with_the_heading(
    sk: Skeleton, values: np.ndarray, rot_want: np.ndarray, mover: int
) -> None:
    """In place: the root's rotation channels become the mover's heading (a turn about +Y),
    the mover's the rest of its world rotation ``rot_want[:, mover]``."""
    psi = np.unwrap(heading_of_rotations(rot_want[:, mover]))
    root_cols = sk.rotation_columns(0)
    values[:, root_cols] = continuous_euler_matrices(
        yaw_matrices(psi)[:, None], sk.rotation_order(0)
    )[:, 0]
    rot_now, _ = sk.world_transforms(values)  # the mover's own channels do not move its parent
    parent = rot_now[:, int(sk.parents[mover])]
    local = np.swapaxes(parent, -1, -2) @ rot_want[:, mover]
    cols = sk.rotation_columns(mover)
    values[:, cols] = continuous_euler_matrices(
        local[:, None], sk.rotation_order(mover), values[:1, cols]
    )[:, 0]


def on_skeleton(motion: Motion, skeleton: Skeleton) -> Motion:
    """The motion in another channel layout of the same joint tree (same names and parents),
    e.g. a standard-layout file back on a model's training skeleton: the same world rotations
    and positions at every joint the target gives position channels (the others hang at the
    target's OFFSET). A joint with the same local rotation in the same order keeps its angles."""
    sk = motion.skeleton
    if sk.names != skeleton.names or not np.array_equal(sk.parents, skeleton.parents):
        raise ValueError("on_skeleton: the skeletons have different joint trees")
    if sk.same_structure(skeleton):
        return motion
    if motion.n_frames == 0:
        return Motion(skeleton, np.zeros((0, skeleton.n_channels)), motion.fps, motion.name)
    rot_world, pos = sk.world_transforms(motion.values)
    parents = skeleton.parents
    rot_parent = np.where(
        (parents < 0)[None, :, None, None], np.eye(3), rot_world[:, np.maximum(parents, 0)]
    )
    pos_parent = np.where((parents < 0)[None, :, None], 0.0, pos[:, np.maximum(parents, 0)])
    r_local = np.swapaxes(rot_parent, -1, -2) @ rot_world
    same = np.abs(r_local - sk.local_rotations(motion.values)).max(axis=(0, 2, 3)) < 1e-9
    t_local = np.einsum("fjik,fji->fjk", rot_parent, pos - pos_parent)
    values = np.zeros((motion.n_frames, skeleton.n_channels))
    start, src_start = skeleton.channel_start(), sk.channel_start()
    for j, chans in enumerate(skeleton.channels):
        cols = skeleton.position_columns(j)
        if cols:
            values[:, cols] = t_local[:, j]
        rot = tuple(c for c in chans if c in ROTATION_CHANNELS)
        mine = tuple(c for c in sk.channels[j] if c in ROTATION_CHANNELS)
        if rot and ((rot == mine and same[j]) or len(rot) < 3):  # the same angles
            for c in rot:
                if c in sk.channels[j]:
                    src = int(src_start[j]) + sk.channels[j].index(c)
                    values[:, int(start[j]) + chans.index(c)] = motion.values[:, src]
        elif rot:
            order = "".join(c[0] for c in rot)
            values[:, skeleton.rotation_columns(j)] = continuous_euler_matrices(
                r_local[:, j : j + 1], order
            )[:, 0]
    return Motion(skeleton, values, motion.fps, motion.name, motion.source)
