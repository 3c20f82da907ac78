"""The point kind: point clouds (position CSVs) <-> body-centric root + root-relative points.

The root point (the first) gets the body-centric treatment of
:mod:`~affectmotion.representation.root`, with the heading taken from the hip line
(:func:`~affectmotion.mocap.kinematics.point_heading`), and every other point is expressed
relative to the root in the heading frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from affectmotion.errors import ConfigError
from affectmotion.mocap.kinematics import find_hip_pair, point_heading, yaw_matrices
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion, Skeleton
from affectmotion.representation.base import Representation, StateArrays, StateMeta
from affectmotion.representation.layout import ColumnLayout
from affectmotion.representation.root import RootStart, ground_deltas
from affectmotion.representation.stepwise import FramePoses, RootTrack, StepwiseInverse


class PointRepresentation(Representation):
    """Point clouds as the FCRBM's rows (kind "positions").

    Fitted attributes beyond the base's: ``point_names_``, ``point_parents_`` and
    ``hip_pair_`` (the left and right hip points, whose line gives the heading)."""

    kind = "positions"
    motion_type = PointMotion

    def _check(self, motion: Motion | PointMotion) -> None:
        if not isinstance(motion, PointMotion) or list(motion.names) != self.point_names_:
            raise ConfigError(
                f"motion {motion.name!r} does not have the points this representation was fitted on"
            )

    def _fit_structure(self, motions: Sequence[Motion | PointMotion]) -> None:
        first = motions[0]
        if not isinstance(first, PointMotion):
            raise ConfigError(f"motion {first.name!r} is not a point cloud")
        self.point_names_ = list(first.names)
        self.point_parents_ = first.parents.copy()
        self.hip_pair_ = find_hip_pair(first.names)
        for m in motions:
            self._check(m)

    def _layout(self) -> ColumnLayout:
        return ColumnLayout.points(self.point_names_[1:])

    def _raw_features(self, motion: Motion | PointMotion) -> np.ndarray:
        assert isinstance(motion, PointMotion)
        pos = motion.positions
        psi = point_heading(pos, self.hip_pair_)
        root = pos[:, 0]
        deltas = ground_deltas(psi, root[:, [0, 2]])
        rel = pos[:, 1:] - root[:, None]
        unyaw = np.swapaxes(yaw_matrices(psi), 1, 2)
        rel = np.einsum("fij,fpj->fpi", unyaw, rel).reshape(motion.n_frames, -1)
        return self.layout_.assemble(deltas, root[:, 1:2], None, rel)

    def root_start(self, motion: Motion | PointMotion) -> RootStart:
        assert isinstance(motion, PointMotion)
        pos = motion.positions[:1]
        psi = float(point_heading(pos, self.hip_pair_)[0])
        return RootStart(psi, float(pos[0, 0, 0]), float(pos[0, 0, 2]))

    def _inverse(
        self, raw: np.ndarray, psi: np.ndarray, ground: np.ndarray, sk: Skeleton | None, name: str
    ) -> PointMotion:
        rel = np.einsum("fij,fpj->fpi", yaw_matrices(psi), self.layout_.parts_of(raw))
        root = np.stack([ground[:, 0], self.layout_.height_of(raw), ground[:, 1]], axis=1)
        pos = np.concatenate([root[:, None], root[:, None] + rel], axis=1)
        return PointMotion(list(self.point_names_), self.point_parents_, pos, self.fps_, name)

    def stepwise(self) -> PointSteps:
        self._check_fitted()
        return PointSteps(self)

    def _state(self) -> tuple[StateArrays, StateMeta]:
        meta = {
            "point_names": self.point_names_,
            "point_parents": self.point_parents_.tolist(),
            "hip_pair": list(self.hip_pair_),
        }
        return {}, meta

    def _restore(self, arrays: StateArrays, meta: StateMeta) -> None:
        self.point_names_ = list(meta["point_names"])
        self.point_parents_ = np.asarray(meta["point_parents"], dtype=np.int64)
        self.hip_pair_ = tuple(meta["hip_pair"])


class PointSteps(StepwiseInverse):
    """The point inverse one frame at a time: each frame's body at the origin facing +Z, then
    turned by the trajectory's heading and moved to its ground position."""

    representation: PointRepresentation

    def __init__(self, representation: PointRepresentation) -> None:
        super().__init__(representation)
        self.point_names = list(representation.point_names_)
        self.point_parents = np.asarray(representation.point_parents_)
        self.root_point = 0

    def _poses(self, raw: np.ndarray, at: RootTrack) -> tuple[FramePoses, RootTrack]:
        B = len(raw)
        root = np.stack([np.zeros(B), self.layout.height_of(raw), np.zeros(B)], axis=1)
        body = np.concatenate([root[:, None], root[:, None] + self.layout.parts_of(raw)], axis=1)
        yaw = yaw_matrices(at.psi)
        shift = np.stack([at.x, np.zeros(B), at.z], axis=1)
        pos = body @ np.swapaxes(yaw, 1, 2) + shift[:, None]
        poses = FramePoses(
            root_position=pos[:, 0].copy(), heading=at.psi, root_rotation=yaw, positions=pos
        )
        return poses, RootTrack(at.psi, at.x, at.z, None)

    def empty(self) -> FramePoses:
        return FramePoses(
            root_position=np.zeros((0, 3)),
            heading=np.zeros(0),
            root_rotation=np.zeros((0, 3, 3)),
            positions=np.zeros((0, len(self.point_names), 3)),
        )
