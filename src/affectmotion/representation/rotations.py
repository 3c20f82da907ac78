"""The joint-rotation kind: BVH motions <-> body-centric root + one exponential map per joint.

The *mover* is the first joint with position channels whose rotation varies (Bandai: ``Hips``
under ``joint_Root``; MoDa: the root ``Hips``); its world transform (ancestors' motion included:
a few Bandai files translate ``joint_Root`` instead of ``Hips``) becomes the body-centric root
(:mod:`~affectmotion.representation.root`); every other joint's rotation becomes an exponential
map (:mod:`~affectmotion.representation.expmap`) relative to its mean rotation. The other joints'
position channels (bone offsets: constant in every shared file but one, where two channels differ
by 0.04 cm) and the mover's ancestors' channels are not features: the inverse holds them at the
values of the first fitted frame, so bone lengths stay fixed in generated motion, body joints
come back exactly, and an ancestor that moved in the original stays put.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap.kinematics import heading_of_rotations, with_end_sites, yaw_matrices
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.rotations import continuous_euler, continuous_euler_matrices
from affectmotion.mocap.skeleton import Motion, Skeleton
from affectmotion.representation.base import (
    CONSTANT_TOL,
    Representation,
    StateArrays,
    StateMeta,
)
from affectmotion.representation.expmap import expmap_to_matrices, matrices_to_expmap
from affectmotion.representation.layout import ColumnLayout
from affectmotion.representation.root import RootStart, ground_deltas
from affectmotion.representation.stepwise import FramePoses, RootTrack, StepwiseInverse, euler_step


class RotationRepresentation(Representation):
    """BVH motions as the FCRBM's rows (kind "bvh").

    Fitted attributes beyond the base's: ``skeleton_``, ``mover_`` (the joint that carries the
    root), ``ancestors_`` (the mover's ancestors), ``rot_joints_`` (joints whose rotation is a
    feature), ``held_cols_``/``held_values_`` (channels the inverse holds fixed) and
    ``ref_rotations_`` (each feature joint's mean rotation, its exp map's origin)."""

    kind = "bvh"
    motion_type = Motion

    # -- fitting -------------------------------------------------------------------------------
    def _check(self, motion: Motion | PointMotion) -> None:
        if not isinstance(motion, Motion) or not motion.skeleton.same_structure(self.skeleton_):
            raise ConfigError(
                f"motion {motion.name!r} does not have the skeleton this representation was "
                "fitted on"
            )

    def _fit_structure(self, motions: Sequence[Motion | PointMotion]) -> None:
        first = motions[0]
        if not isinstance(first, Motion):
            raise ConfigError(f"motion {first.name!r} is not a BVH motion (joint rotations)")
        self.skeleton_ = first.skeleton
        for m in motions:
            self._check(m)
        bvh = [m for m in motions if isinstance(m, Motion)]
        sk = self.skeleton_
        stacked = np.concatenate([m.values for m in bvh], axis=0)
        moving = np.ptp(stacked, axis=0) > CONSTANT_TOL
        with_pos = [j for j in range(sk.n_joints) if sk.position_columns(j)]
        if not with_pos:
            raise ConfigError("the skeleton has no position channels: nothing carries the root")
        # The mover is the first joint with position channels whose rotation varies (Bandai:
        # Hips, even in the few files where the static-looking joint_Root carries the forward
        # translation; MoDa: the root Hips). Its ancestors' motion is folded into the mover's
        # world transform, so the root features are body-centric whichever joint translates.
        rotating = [j for j in with_pos if moving[sk.rotation_columns(j)].any()]
        varying = [j for j in with_pos if moving[sk.position_columns(j)].any()]
        mover = rotating[0] if rotating else varying[0] if varying else with_pos[0]
        if not sk.rotation_order(mover):
            raise ConfigError(f"root joint {sk.names[mover]!r} has no rotation channels")
        ancestors = []
        p = sk.parents[mover]
        while p >= 0:
            ancestors.append(int(p))
            p = sk.parents[p]
        self.mover_ = int(mover)
        self.ancestors_ = sorted(ancestors)
        self.rot_joints_ = [
            j
            for j in range(sk.n_joints)
            if j != mover and j not in ancestors and sk.rotation_order(j)
        ]
        # held channels are not features: the inverse sets them to these values. They are the
        # ancestors' channels and the other joints' position channels (bone offsets).
        held = [c for a in ancestors for c in sk.rotation_columns(a)]
        held += [c for j in range(sk.n_joints) if j != mover for c in sk.position_columns(j)]
        self.held_cols_ = sorted(held)
        self.held_values_ = bvh[0].values[0, self.held_cols_].copy()
        # Each joint's exp map is taken relative to its mean rotation over the corpus. A joint
        # that rests near a half-turn (Bandai's upper legs: about 180 degrees about Z) would
        # otherwise sit on the exp map's |theta| = pi shell, where takes that start on either
        # side of it give two modes and a huge std (2.2 rad) to one dimension.
        local = sk.local_rotations(stacked)[:, self.rot_joints_]
        self.ref_rotations_ = (
            np.stack(
                [
                    Rotation.from_matrix(local[:, k]).mean().as_matrix()
                    for k in range(local.shape[1])
                ]
            )
            if self.rot_joints_
            else np.zeros((0, 3, 3))
        )

    def _layout(self) -> ColumnLayout:
        return ColumnLayout.rotations([self.skeleton_.names[j] for j in self.rot_joints_])

    # -- features ------------------------------------------------------------------------------
    def _raw_features(self, motion: Motion | PointMotion) -> np.ndarray:
        assert isinstance(motion, Motion)
        sk = self.skeleton_
        rot_local = sk.local_rotations(motion.values)
        rot_world, pos = sk.world_transforms(motion.values, rot_local)
        r_root = rot_world[:, self.mover_]
        psi = heading_of_rotations(r_root)
        tilt = matrices_to_expmap(np.swapaxes(yaw_matrices(psi), 1, 2) @ r_root)
        root_pos = pos[:, self.mover_]
        deltas = ground_deltas(psi, root_pos[:, [0, 2]])
        local = np.swapaxes(self.ref_rotations_, 1, 2) @ rot_local[:, self.rot_joints_]
        expmaps = matrices_to_expmap(local).reshape(motion.n_frames, -1)
        return self.layout_.assemble(deltas, root_pos[:, 1:2], tilt, expmaps)

    def root_start(self, motion: Motion | PointMotion) -> RootStart:
        assert isinstance(motion, Motion)
        rot_world, pos = self.skeleton_.world_transforms(motion.values[:1])
        psi = float(heading_of_rotations(rot_world[:, self.mover_])[0])
        return RootStart(psi, float(pos[0, self.mover_, 0]), float(pos[0, self.mover_, 2]))

    # -- inverse -------------------------------------------------------------------------------
    def _held_channels(self, sk: Skeleton) -> np.ndarray:
        """``(C,)`` channels: the held ones at their values, the others 0."""
        held = np.zeros(sk.n_channels)
        held[self.held_cols_] = self.held_values_
        return held

    def _ancestor_frame(self, sk: Skeleton) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (3, 3) and position (3,) of the mover's parent (held fixed)."""
        if not self.ancestors_:
            return np.eye(3), np.zeros(3)
        rw, pw = sk.world_transforms(self._held_channels(sk)[None])
        parent = int(sk.parents[self.mover_])
        return rw[0, parent], pw[0, parent]

    def _local_pose(
        self, raw: np.ndarray, at: RootTrack, ancestor: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mover's local rotation (F, 3, 3) and translation (F, 3) under its (fixed)
        ``ancestor`` frame, its root standing ``at`` (heading, ground x and z); and the feature
        joints' local rotations (F, len(rot_joints_), 3, 3)."""
        lay = self.layout_
        anc_rot, anc_pos = ancestor
        r_world = yaw_matrices(at.psi) @ expmap_to_matrices(lay.tilt_of(raw))
        x_world = np.stack([at.x, lay.height_of(raw), at.z], axis=1)
        r_local = anc_rot.T @ r_world
        x_local = (x_world - anc_pos) @ anc_rot  # anc_rot.T @ (x - p) per row
        # each joint's exp map is relative to its mean rotation
        joints = self.ref_rotations_ @ expmap_to_matrices(lay.parts_of(raw))
        return r_local, x_local, joints

    def _inverse(
        self, raw: np.ndarray, psi: np.ndarray, ground: np.ndarray, sk: Skeleton | None, name: str
    ) -> Motion:
        sk = sk or self.skeleton_
        if not sk.same_structure(self.skeleton_):
            raise ConfigError("inverse_transform: the skeleton has another structure")
        values = np.zeros((len(raw), sk.n_channels))
        values[:, self.held_cols_] = self.held_values_
        at = RootTrack(psi, ground[:, 0], ground[:, 1])
        r_local, x_local, local = self._local_pose(raw, at, self._ancestor_frame(sk))
        values[:, sk.position_columns(self.mover_)] = x_local
        order = sk.rotation_order(self.mover_)
        mover_cols = sk.rotation_columns(self.mover_)
        values[:, mover_cols] = continuous_euler(Rotation.from_matrix(r_local), order)
        # one batched conversion per rotation order
        by_order: dict[str, list[int]] = {}
        for k, j in enumerate(self.rot_joints_):
            by_order.setdefault(sk.rotation_order(j), []).append(k)
        for order, ks in by_order.items():
            angles = continuous_euler_matrices(local[:, ks], order)
            for i, k in enumerate(ks):
                values[:, sk.rotation_columns(self.rot_joints_[k])] = angles[:, i]
        return Motion(sk, values, self.fps_, name)

    def stepwise(self) -> RotationSteps:
        self._check_fitted()
        return RotationSteps(self)

    # -- persistence ---------------------------------------------------------------------------
    def _state(self) -> tuple[StateArrays, StateMeta]:
        arrays = {"held_values": self.held_values_, "ref_rotations": self.ref_rotations_}
        meta = {
            "skeleton": self.skeleton_.to_dict(),
            "mover": self.mover_,
            "ancestors": self.ancestors_,
            "rot_joints": self.rot_joints_,
            "held_cols": self.held_cols_,
        }
        return arrays, meta

    def _restore(self, arrays: StateArrays, meta: StateMeta) -> None:
        self.skeleton_ = Skeleton.from_dict(meta["skeleton"])
        self.mover_ = int(meta["mover"])
        self.ancestors_ = [int(a) for a in meta["ancestors"]]
        self.rot_joints_ = [int(j) for j in meta["rot_joints"]]
        self.held_cols_ = [int(c) for c in meta["held_cols"]]
        self.held_values_ = np.asarray(arrays["held_values"], dtype=np.float64)
        # absent in states written before reference rotations: plain exp maps
        self.ref_rotations_ = np.asarray(
            arrays.get("ref_rotations", np.tile(np.eye(3), (len(self.rot_joints_), 1, 1))),
            dtype=np.float64,
        )


class RotationSteps(StepwiseInverse):
    """The joint-rotation inverse one frame at a time. The local rotations come straight from
    the rows' exp maps (and the mover's from its tilt under the trajectory's heading), without
    the batch inverse's Euler round trip; each Euler triple is the equivalent nearest the
    trajectory's previous frame. Points: every joint, then every end site."""

    representation: RotationRepresentation

    def __init__(self, representation: RotationRepresentation) -> None:
        super().__init__(representation)
        rep = representation
        sk = self.skeleton = rep.skeleton_
        self.point_names = sk.point_names(True)
        self.point_parents = sk.point_parents(True)
        self.root_point = int(rep.mover_)
        # what does not change from frame to frame: the held channels, the local rotations
        # they give (joints whose rotation is not a feature) and the mover's ancestors
        self.held = rep._held_channels(sk)
        self.rest_rotations = sk.local_rotations(self.held[None])[0]
        self.ancestor = rep._ancestor_frame(sk)
        self.groups = sk.rotation_groups()

    def _poses(self, raw: np.ndarray, at: RootTrack) -> tuple[FramePoses, RootTrack]:
        rep, sk, B = self.representation, self.skeleton, len(raw)
        mover = rep.mover_
        r_local, x_local, local = rep._local_pose(raw, at, self.ancestor)
        rot = np.broadcast_to(self.rest_rotations, (B, sk.n_joints, 3, 3)).copy()
        rot[:, rep.rot_joints_] = local
        rot[:, mover] = r_local
        values = np.broadcast_to(self.held, (B, sk.n_channels)).copy()
        values[:, sk.position_columns(mover)] = x_local
        # each Euler triple: the equivalent nearest the previous frame's (as_euler's on the first)
        for order, joints, cols in self.groups:
            prev = None if at.channels is None else at.channels[:, cols]
            values[:, cols] = euler_step(rot[:, joints], order, prev)
        rw, pw = sk.world_transforms(values, rot_local=rot)
        pw = with_end_sites(sk, rw, pw)
        quats = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(B, -1, 4)
        poses = FramePoses(
            root_position=pw[:, mover].copy(),
            heading=at.psi,
            root_rotation=rw[:, mover].copy(),
            positions=pw,
            channels=values,
            rotations=rot,
            quaternions=quats,
        )
        return poses, RootTrack(at.psi, at.x, at.z, values)

    def empty(self) -> FramePoses:
        J, P = self.skeleton.n_joints, len(self.point_names)
        return FramePoses(
            root_position=np.zeros((0, 3)),
            heading=np.zeros(0),
            root_rotation=np.zeros((0, 3, 3)),
            positions=np.zeros((0, P, 3)),
            channels=np.zeros((0, self.skeleton.n_channels)),
            rotations=np.zeros((0, J, 3, 3)),
            quaternions=np.zeros((0, J, 4)),
        )
