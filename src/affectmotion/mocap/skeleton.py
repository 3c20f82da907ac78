"""Skeletons and BVH-style motions: joints, parents, offsets, channel orders, forward kinematics.

Conventions (the BVH convention, and Blender's when it imports BVH):

- joints are stored in file order, so ``parents[j] < j`` and the root is joint 0;
- a joint's rotation channels are intrinsic Euler angles in the order they are listed
  (``Zrotation Xrotation Yrotation`` -> ``R = Rz @ Rx @ Ry``), in degrees;
- a joint with position channels takes its local translation from them (the OFFSET is then only
  the rest pose); a joint without them is translated by its OFFSET. three.js's ``BVHLoader``
  differs here: it *adds* the position channels to the OFFSET, so a file with position channels
  on a non-root joint (Bandai: every joint) or a non-zero root OFFSET plays otherwise there.
  :mod:`affectmotion.mocap.convention` writes the layout on which all readers agree;
- the world position of joint j is ``pos[parent] + R_world[parent] @ t_local[j]`` and its world
  rotation is ``R_world[parent] @ R_local[j]``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.rotations import euler_matrices

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


@lru_cache(maxsize=256)
def _layout(channels: tuple[tuple[str, ...], ...]) -> tuple:
    """Per-joint column bookkeeping, computed once per distinct channel layout:
    ``(starts, rotation orders, rotation columns, XYZ position columns, (joints with position
    channels, their (k, 3) columns), number of channels)``."""
    starts, orders, rot_cols, pos_cols = [], [], [], []
    col = 0
    for chans in channels:
        starts.append(col)
        orders.append("".join(c[0] for c in chans if c in ROTATION_CHANNELS))
        rot_cols.append(tuple(col + i for i, c in enumerate(chans) if c in ROTATION_CHANNELS))
        has_pos = any(c in POSITION_CHANNELS for c in chans)
        pos_cols.append(tuple(col + chans.index(c) for c in POSITION_CHANNELS) if has_pos else ())
        col += len(chans)
    with_pos = [j for j, c in enumerate(pos_cols) if c]
    pos_table = (np.array(with_pos, np.int64), np.array([pos_cols[j] for j in with_pos], np.int64))
    return tuple(starts), tuple(orders), tuple(rot_cols), tuple(pos_cols), pos_table, col


def _depth_levels(parents: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(joints, their parents)`` of each depth below the root, shallowest first: forward
    kinematics handles one depth in one batched product (a parent's depth is less than its
    child's, so its world transform is known by then)."""
    depth = np.zeros(len(parents), np.int64)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    order = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[order], np.arange(1, depth.max() + 2))
    levels = []
    for lo, hi in itertools.pairwise(bounds):
        joints = order[lo:hi]
        levels.append((joints, parents[joints]))
    return levels


@dataclass
class Skeleton:
    """A joint hierarchy with per-joint channel lists.

    Attributes:
        names: joint names, in file order (parents before children).
        parents: ``(J,)`` parent index of each joint, ``-1`` for the root.
        offsets: ``(J, 3)`` rest offset of each joint from its parent.
        channels: per joint, the tuple of channel names as written in the file.
        end_parents: ``(E,)`` joint index that each End Site hangs from.
        end_offsets: ``(E, 3)`` offset of each End Site from its joint.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    end_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # the column layout of ``channels`` (recomputed when ``channels`` is reassigned): one
    # lookup per call, so per-joint queries stay O(1) on a skeleton of thousands of joints
    _layout_of: list | None = field(default=None, init=False, repr=False, compare=False)
    _layout_cache: tuple = field(default=(), init=False, repr=False, compare=False)
    # the depth levels of ``parents`` for forward kinematics (recomputed when it is reassigned)
    _levels_of: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)
    _levels_cache: list = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.end_parents = np.asarray(self.end_parents, dtype=np.int64).reshape(-1)
        self.end_offsets = np.asarray(self.end_offsets, dtype=np.float64).reshape(-1, 3)
        self.channels = [tuple(c) for c in self.channels]
        n = len(self.names)
        if not (len(self.parents) == len(self.offsets) == len(self.channels) == n):
            raise ValueError("names, parents, offsets and channels must have one entry per joint")
        if n == 0:
            raise ValueError("a skeleton needs at least one joint")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise ValueError(f"duplicate joint names: {', '.join(dup)}")
        for j, p in enumerate(self.parents):
            if j == 0 and p != -1:
                raise ValueError("joint 0 must be the root (parent -1)")
            if j > 0 and not 0 <= p < j:
                raise ValueError(f"joint {self.names[j]!r}: parent must come before the joint")
        for j, chans in enumerate(self.channels):
            bad = [c for c in chans if c not in VALID_CHANNELS]
            if bad or len(set(chans)) != len(chans):
                raise ValueError(f"joint {self.names[j]!r}: bad channel list {chans}")
            if 0 < sum(c in POSITION_CHANNELS for c in chans) < 3:
                raise ValueError(
                    f"joint {self.names[j]!r}: needs all three position channels or none, "
                    f"got {' '.join(chans)}"
                )

    # -- channel bookkeeping -------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return self._columns()[5]

    def channel_names(self) -> list[str]:
        """Flat ``Joint.Channel`` names in file column order."""
        return [
            f"{n}.{c}" for n, chans in zip(self.names, self.channels, strict=True) for c in chans
        ]

    def _columns(self) -> tuple:
        """:func:`_layout` of the channels, cached while ``channels`` is the same list."""
        if self._layout_of is not self.channels:
            self._layout_cache = _layout(tuple(self.channels))
            self._layout_of = self.channels
        return self._layout_cache

    def channel_start(self) -> np.ndarray:
        """``(J,)`` first column of each joint's channels."""
        return np.array(self._columns()[0], dtype=np.int64)

    def rotation_order(self, joint: int) -> str:
        """Intrinsic Euler order of a joint's rotation channels, e.g. ``'ZXY'`` ('' if none)."""
        return self._columns()[1][joint]

    def rotation_columns(self, joint: int) -> list[int]:
        return list(self._columns()[2][joint])

    def position_columns(self, joint: int) -> list[int]:
        """Columns of X, Y, Z position channels, in X, Y, Z order (empty if the joint has none)."""
        return list(self._columns()[3][joint])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}") from None

    def children(self, joint: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == joint)]

    def bone_lengths(self) -> np.ndarray:
        """``(J,)`` rest length of each joint's bone to its parent (0 for the root)."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[0] = 0.0
        return lengths

    # -- kinematics ----------------------------------------------------------------------------
    def local_rotations(self, values: np.ndarray) -> np.ndarray:
        """``(F, J, 3, 3)`` local rotation matrices from a ``(F, C)`` channel array (degrees)."""
        values = np.asarray(values, dtype=np.float64)
        n_frames = values.shape[0]
        out = np.broadcast_to(np.eye(3), (n_frames, self.n_joints, 3, 3)).copy()
        # one batched conversion per distinct rotation order (Bandai, MoDa: a single one)
        for order, joints, cols in self.rotation_groups():
            out[:, joints] = euler_matrices(order, values[:, cols])
        return out

    def rotation_groups(self) -> list[tuple[str, list[int], np.ndarray]]:
        """``(order, joints, (len(joints), len(order)) columns)`` for each distinct order."""
        groups: dict[str, tuple[list[int], list[list[int]]]] = {}
        for j in range(self.n_joints):
            order = self.rotation_order(j)
            if order:
                joints, cols = groups.setdefault(order, ([], []))
                joints.append(j)
                cols.append(self.rotation_columns(j))
        return [(o, js, np.array(cs, dtype=np.int64)) for o, (js, cs) in groups.items()]

    def local_translations(self, values: np.ndarray) -> np.ndarray:
        """``(F, J, 3)`` local translations: position channels where present, else the offset."""
        values = np.asarray(values, dtype=np.float64)
        out = np.broadcast_to(self.offsets, (values.shape[0], self.n_joints, 3)).copy()
        joints, cols = self._columns()[4]
        if len(joints):
            out[:, joints] = values[:, cols]
        return out

    def _levels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """:func:`_depth_levels` of the parents, cached while ``parents`` is the same array."""
        if self._levels_of is not self.parents:
            self._levels_cache = _depth_levels(self.parents)
            self._levels_of = self.parents
        return self._levels_cache

    def forward_kinematics(self, values: np.ndarray, include_end_sites: bool = False) -> np.ndarray:
        """World joint positions ``(F, J, 3)`` (``(F, J + E, 3)`` with end sites appended)."""
        rot_world, pos = self.world_transforms(values)
        if not include_end_sites or len(self.end_parents) == 0:
            return pos
        ends = pos[:, self.end_parents] + np.einsum(
            "fejk,ek->fej", rot_world[:, self.end_parents], self.end_offsets
        )
        return np.concatenate([pos, ends], axis=1)

    def world_transforms(
        self, values: np.ndarray, rot_local: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """World rotations ``(F, J, 3, 3)`` and positions ``(F, J, 3)`` of every joint.

        ``rot_local``, if given, is :meth:`local_rotations` of ``values`` already computed.
        """
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != self.n_channels:
            raise ValueError(
                f"expected a (frames, {self.n_channels}) channel array, got {values.shape}"
            )
        if rot_local is None:
            rot_local = self.local_rotations(values)
        trans_local = self.local_translations(values)
        rot_world = np.empty_like(rot_local)
        pos = np.empty_like(trans_local)
        rot_world[:, 0] = rot_local[:, 0]
        pos[:, 0] = trans_local[:, 0]
        # one depth at a time, all its joints in one product (the sums of joint-by-joint
        # products in the same order: bit for bit the same numbers)
        for joints, parents in self._levels():
            r_parent = rot_world[:, parents]
            rot_world[:, joints] = r_parent @ rot_local[:, joints]
            pos[:, joints] = pos[:, parents] + np.einsum(
                "fkij,fkj->fki", r_parent, trans_local[:, joints]
            )
        return rot_world, pos

    def point_names(self, include_end_sites: bool = False) -> list[str]:
        names = list(self.names)
        if include_end_sites:
            names += [f"{self.names[p]}_end" for p in self.end_parents]
        return names

    def point_parents(self, include_end_sites: bool = False) -> np.ndarray:
        """Parent of each point of :meth:`forward_kinematics` output (end sites included)."""
        if not include_end_sites:
            return self.parents.copy()
        return np.concatenate([self.parents, self.end_parents])

    def same_structure(self, other: Skeleton) -> bool:
        return (
            self.names == other.names
            and self.channels == other.channels
            and np.array_equal(self.parents, other.parents)
        )

    # -- serialisation (checkpoints hold no pickles) -------------------------------------------
    def to_dict(self) -> dict:
        return {
            "names": list(self.names),
            "parents": self.parents.tolist(),
            "offsets": self.offsets.tolist(),
            "channels": [list(c) for c in self.channels],
            "end_parents": self.end_parents.tolist(),
            "end_offsets": self.end_offsets.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        return cls(
            names=list(d["names"]),
            parents=np.asarray(d["parents"]),
            offsets=np.asarray(d["offsets"]),
            channels=[tuple(c) for c in d["channels"]],
            end_parents=np.asarray(d.get("end_parents", []), dtype=np.int64),
            end_offsets=np.asarray(d.get("end_offsets", np.zeros((0, 3)))),
        )


@dataclass
class Motion:
    """A BVH-style motion: a skeleton and a ``(frames, channels)`` array of channel values.

    Rotation channels are in degrees, positions in the file's units (Bandai: cm).
    """

    skeleton: Skeleton
    values: np.ndarray
    fps: float
    name: str = ""
    source: Path | None = None

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.values.ndim != 2 or self.values.shape[1] != self.skeleton.n_channels:
            raise ValueError(
                f"motion {self.name!r}: values must be (frames, {self.skeleton.n_channels}), "
                f"got {self.values.shape}"
            )
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ValueError(f"motion {self.name!r}: fps must be positive, got {self.fps}")

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    def positions(self, include_end_sites: bool = False) -> np.ndarray:
        """World joint positions ``(F, J[+E], 3)`` by forward kinematics."""
        return self.skeleton.forward_kinematics(self.values, include_end_sites)

    def slice(self, start: int, stop: int) -> Motion:
        return Motion(
            self.skeleton, self.values[start:stop].copy(), self.fps, self.name, self.source
        )


#: physical bounds a file's values must keep (checked when reading and writing, refused beyond
#: them): a frame time in [MIN_FRAME_TIME, MAX_FRAME_TIME] seconds (10,000 fps to 0.1 fps),
#: rotation channels within +-MAX_ANGLE degrees (2,777 turns: the continuous angles of a figure
#: turning 9 degrees a frame for an hour at 30 fps stay inside), positions and offsets within
#: +-MAX_POSITION file units (100 km in centimetres, 10 km in millimetres)
MIN_FRAME_TIME = 1e-4
MAX_FRAME_TIME = 10.0
MIN_FPS, MAX_FPS = 1.0 / MAX_FRAME_TIME, 1.0 / MIN_FRAME_TIME
MAX_ANGLE = 1e6
MAX_POSITION = 1e7


def check_frame_rate(
    fps: float, path: str | Path | None, line: int | None = None, what: str = "frame rate"
) -> None:
    """Raise :class:`MocapFormatError` unless ``fps`` is within the bounds above."""
    if not (np.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise MocapFormatError(
            path, f"{what} {fps:g} fps is outside [{MIN_FPS:g}, {MAX_FPS:g}] fps", line
        )


def check_channel_range(
    values: np.ndarray, skeleton: Skeleton, path: str | Path | None, first_line: int | None
) -> None:
    """Raise :class:`MocapFormatError` naming the first frame and channel beyond the physical
    bounds (``MAX_ANGLE`` degrees for rotations, ``MAX_POSITION`` for positions)."""
    is_rot = np.array([c in ROTATION_CHANNELS for chans in skeleton.channels for c in chans])
    bound = np.where(is_rot, MAX_ANGLE, MAX_POSITION)
    bad = ~(np.abs(values) <= bound)  # NaN counts as out of range
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        col = int(np.flatnonzero(bad[row])[0])
        line = None if first_line is None else first_line + row
        unit = "degrees" if is_rot[col] else "file units"
        raise MocapFormatError(
            path,
            f"frame {row}: {skeleton.channel_names()[col]} = {values[row, col]:g} is beyond "
            f"+-{bound[col]:g} {unit}",
            line,
        )


def check_finite(values: np.ndarray, path: str | Path | None, first_line: int | None) -> None:
    """Raise :class:`MocapFormatError` naming the first row with a NaN or infinity."""
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        line = None if first_line is None else first_line + row
        raise MocapFormatError(path, f"non-finite value (NaN or inf) in frame {row}", line)
