"""The inverse transform one frame at a time: for live agents, which get one new row per step.

``rep.stepwise()`` gives a :class:`StepwiseInverse`: ``start(starts)`` a :class:`RootTrack` (where
each of B trajectories stands), ``step(rows, track)`` the poses of one new frame per trajectory
(:class:`FramePoses`) and the moved track. Frame after frame this gives the numbers
``Representation.inverse_transform`` gives for each whole sequence: the root is integrated
incrementally (:func:`~affectmotion.representation.root.integrate_step`) and each Euler triple
is the equivalent nearest the trajectory's previous frame (:func:`euler_step`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.representation.layout import ColumnLayout
from affectmotion.representation.root import RootStart, integrate_step


class Unstandardising(Protocol):
    """What the stepwise inverse needs of a fitted representation."""

    layout_: ColumnLayout

    def unstandardise(self, rows: np.ndarray) -> np.ndarray: ...


@dataclass
class RootTrack:
    """Where B trajectories stand after their last frame: heading ``psi``, ground ``x`` and
    ``z`` (B,), and (joint rotations) that frame's BVH ``channels`` (B, C), which the next
    frame's Euler angles continue (None before the first frame)."""

    psi: np.ndarray
    x: np.ndarray
    z: np.ndarray
    channels: np.ndarray | None = None

    @classmethod
    def at(cls, starts: Sequence[RootStart]) -> RootTrack:
        """Trajectories standing at ``starts``, no frame yet."""
        return cls(
            psi=np.array([s.heading for s in starts], np.float64),
            x=np.array([s.x for s in starts], np.float64),
            z=np.array([s.z for s in starts], np.float64),
        )

    def __len__(self) -> int:
        return len(self.psi)

    def append(self, start: RootStart) -> RootTrack:
        """This track and one more trajectory standing at ``start``."""
        ch = self.channels
        if ch is not None:
            ch = np.concatenate([ch, np.zeros((1, ch.shape[1]))])
        return RootTrack(
            np.append(self.psi, start.heading),
            np.append(self.x, start.x),
            np.append(self.z, start.z),
            ch,
        )

    def take(self, keep: np.ndarray) -> RootTrack:
        """The trajectories ``keep`` (a mask or indices) selects."""
        ch = None if self.channels is None else self.channels[keep]
        return RootTrack(self.psi[keep], self.x[keep], self.z[keep], ch)

    def put(self, index: np.ndarray, other: RootTrack) -> None:
        """Overwrite trajectories ``index`` with ``other``'s, in place."""
        self.psi[index], self.x[index], self.z[index] = other.psi, other.x, other.z
        if other.channels is not None:
            if self.channels is None:
                self.channels = np.zeros((len(self), other.channels.shape[1]))
            self.channels[index] = other.channels


@dataclass
class FramePoses:
    """One frame of B trajectories. ``positions`` (B, P, 3) world points (in the order of the
    stepwise inverse's ``point_names``); ``root_position`` (B, 3), ``heading`` (B,) (radians
    about +Y, 0 faces +Z) and ``root_rotation`` (B, 3, 3) of the root. Joint rotations also give
    per joint ``rotations`` (B, J, 3, 3) local rotation matrices, ``quaternions`` (B, J, 4) the
    same as (x, y, z, w), and ``channels`` (B, C) the BVH channel values (degrees)."""

    root_position: np.ndarray
    heading: np.ndarray
    root_rotation: np.ndarray
    positions: np.ndarray
    channels: np.ndarray | None = None
    rotations: np.ndarray | None = None
    quaternions: np.ndarray | None = None


class StepwiseInverse:
    """The inverse of one kind, frame by frame (made by ``Representation.stepwise()``).

    ``point_names``, ``point_parents`` and ``root_point`` describe the points of
    :attr:`FramePoses.positions`."""

    point_names: list[str]
    point_parents: np.ndarray
    root_point: int

    def __init__(self, representation: Unstandardising) -> None:
        self.representation = representation
        self.layout = representation.layout_

    def start(self, starts: Sequence[RootStart]) -> RootTrack:
        """Trajectories standing at ``starts``."""
        return RootTrack.at(starts)

    def step(
        self, rows: np.ndarray, track: RootTrack, integrate: np.ndarray | None = None
    ) -> tuple[FramePoses, RootTrack]:
        """Poses of one new frame per trajectory (``rows`` (B, D)) and the moved track.
        ``integrate`` (B,) bool: False places the frame where its trajectory stands (the first
        frame of a trajectory), True (default) moves it by its root deltas first."""
        rows = np.asarray(rows, np.float64)
        move = np.ones(len(rows), bool) if integrate is None else np.asarray(integrate, bool)
        raw = self.representation.unstandardise(rows)
        psi, x, z = integrate_step(self.layout.deltas_of(raw), track.psi, track.x, track.z, move)
        return self._poses(raw, RootTrack(psi, x, z, track.channels))

    def _poses(self, raw: np.ndarray, at: RootTrack) -> tuple[FramePoses, RootTrack]:
        """The kind's poses of raw features (B, len(names)) whose roots stand ``at`` (and
        whose previous frames' channels are ``at.channels``), and the track they leave."""
        raise NotImplementedError

    def empty(self) -> FramePoses:
        """The poses of no trajectory (arrays with a leading axis of 0)."""
        raise NotImplementedError


_AXIS = {"X": 0, "Y": 1, "Z": 2}
#: Below this cosine of the middle angle a rotation is taken as gimbal-locked: its angles come
#: from scipy (which picks one of the equivalent triples there) instead of the closed form.
_LOCK_COS = 1e-6


def matrices_to_euler(mats: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (degrees) of ``(..., 3, 3)`` rotations, ``order`` upper case as
    in BVH channel lists (``'ZXY'``: ``R = Rz(a) Rx(b) Ry(c)``): scipy's ``as_euler`` to float
    rounding, read off the matrix in closed form for the six Tait-Bryan orders, the middle
    angle in [-90, 90] (scipy itself for a repeated axis and at gimbal lock)."""
    i, j, k = (_AXIS[c] for c in order)
    if len({i, j, k}) < 3:
        flat = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_euler(order, degrees=True)
        return flat.reshape(*mats.shape[:-2], 3)
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # the sign of the axis permutation
    m_ii, m_ij, m_ik = mats[..., i, i], mats[..., i, j], mats[..., i, k]
    cos_b = np.sqrt(m_ii * m_ii + m_ij * m_ij)
    out = np.empty((*mats.shape[:-2], 3))
    out[..., 0] = np.arctan2(-e * mats[..., j, k], mats[..., k, k])
    out[..., 1] = np.arctan2(e * m_ik, cos_b)
    out[..., 2] = np.arctan2(-e * m_ij, m_ii)
    np.degrees(out, out=out)
    locked = cos_b < _LOCK_COS
    if locked.any():
        out[locked] = Rotation.from_matrix(mats[locked]).as_euler(order, degrees=True)
    return out


def euler_step(mats: np.ndarray, order: str, prev: np.ndarray | None) -> np.ndarray:
    """Euler angles (degrees) of ``(B, k, 3, 3)`` rotations, each the equivalent nearest
    ``prev`` (B, k, 3) (``as_euler``'s without one): the rule of
    :func:`affectmotion.mocap.rotations.continuous_euler`, one frame at a time."""
    base = matrices_to_euler(mats, order)
    if prev is None:
        return base
    twin = base + np.array([180.0, 0.0, 180.0])
    twin[..., 1] = -base[..., 1] if order[0] == order[2] else 180.0 - base[..., 1]
    base += 360.0 * np.round((prev - base) / 360.0)
    twin += 360.0 * np.round((prev - twin) / 360.0)
    # the twin only where it is strictly nearer (argmin's first minimum on a tie)
    nearer = np.abs(twin - prev).sum(axis=-1) < np.abs(base - prev).sum(axis=-1)
    return np.where(nearer[..., None], twin, base)
