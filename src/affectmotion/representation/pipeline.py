"""The fitted, invertible map between motions and the FCRBM's float32 rows.

``Representation().fit(motions)`` learns, on a training corpus, which dimensions are constant
(dropped, their values kept) and the mean and standard deviation of the others;
``transform(motion)`` gives standardised ``(frames, D)`` float32 rows and
``inverse_transform(rows)`` gives a motion back, root trajectory integrated.

BVH motions: the *mover* is the first joint with position channels whose rotation varies (Bandai:
``Hips`` under ``joint_Root``; MoDa: the root ``Hips``); its world transform (ancestors' motion
included: a few Bandai files translate ``joint_Root`` instead of ``Hips``) becomes the
body-centric root (:mod:`~affectmotion.representation.root`); every other joint's rotation becomes
an exponential map (:mod:`~affectmotion.representation.expmap`). The other joints' position
channels (bone offsets: constant in every shared file but one, where two channels differ by
0.04 cm) and the mover's ancestors' channels are not features: the inverse holds them at the
values of the first fitted frame, so bone lengths stay fixed in generated motion, body joints come
back exactly, and an ancestor that moved in the original stays put.

Point clouds: the root point gets the same body-centric treatment, with the heading taken from the
hip line, and every other point is expressed relative to the root in the heading frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.rotations import continuous_euler, continuous_euler_matrices
from affectmotion.mocap.skeleton import Motion, Skeleton
from affectmotion.representation.expmap import expmap_to_matrices, matrices_to_expmap
from affectmotion.representation.root import (
    RootStart,
    ground_deltas,
    heading_of_rotations,
    integrate_ground,
    yaw_matrices,
)

STATE_VERSION = 2
CONSTANT_TOL = 1e-6  # a dimension whose range over the corpus is below this is constant
STD_FLOOR = 1e-3  # in the dimension's own units: keeps near-constant dims from blowing up

_HIP_PAIRS = [("LeftUpLeg", "RightUpLeg"), ("UpperLeg_L", "UpperLeg_R"), ("LeftHip", "RightHip")]


class Representation:
    """scikit-learn style transform: ``fit``, ``transform``, ``inverse_transform``.

    Fitted attributes: ``kind_`` ("bvh" or "positions"), ``fps_``, ``skeleton_`` (BVH) or
    ``point_names_``/``point_parents_`` (positions), ``all_names_`` (every raw dimension),
    ``keep_`` (mask of kept dimensions), ``constants_`` (values of the dropped ones), ``mean_``,
    ``std_``, ``row_min_``/``row_max_`` (range of the standardised rows), ``dim_names_``
    (names of the D kept dimensions) and ``n_dims_``.
    """

    def __init__(self, std_floor: float = STD_FLOOR) -> None:
        self.std_floor = std_floor

    # -- fitting -------------------------------------------------------------------------------
    def fit(self, motions: Sequence[Motion | PointMotion]) -> Representation:
        self._fit(motions)
        return self

    def _fit(self, motions: Sequence[Motion | PointMotion]) -> list[np.ndarray]:
        """Fit, and return each motion's raw features (so fit_transform need not redo them)."""
        if not motions:
            raise ConfigError("Representation.fit needs at least one motion")
        first = motions[0]
        self.fps_ = float(first.fps)
        for m in motions:
            if abs(m.fps - self.fps_) > 1e-6:
                raise ConfigError(
                    f"motion {m.name!r} is at {m.fps:g} fps, the others at {self.fps_:g}: "
                    "resample first (affectmotion.mocap.resample)"
                )
        if isinstance(first, PointMotion):
            self.kind_ = "positions"
            self.point_names_ = list(first.names)
            self.point_parents_ = first.parents.copy()
            self.hip_pair_ = _find_hip_pair(first.names)
            for m in motions:
                self._check_points(m)
        else:
            self.kind_ = "bvh"
            self.skeleton_ = first.skeleton
            for m in motions:
                self._check_bvh(m)
            self._fit_bvh_layout(motions)
        per_motion = [self._raw_features(m) for m in motions]
        raw = np.concatenate(per_motion, axis=0)
        self.all_names_ = self._raw_names()
        lo, hi = raw.min(axis=0), raw.max(axis=0)
        self.keep_ = (hi - lo) > CONSTANT_TOL
        self.constants_ = raw[0].copy()
        kept = raw[:, self.keep_]
        self.mean_ = kept.mean(axis=0)
        self.std_ = np.maximum(kept.std(axis=0), self.std_floor)
        # the range of the standardised rows, for generation's range guard
        self.row_min_ = (kept.min(axis=0) - self.mean_) / self.std_
        self.row_max_ = (kept.max(axis=0) - self.mean_) / self.std_
        self.dim_names_ = [n for n, k in zip(self.all_names_, self.keep_, strict=True) if k]
        self.n_dims_ = len(self.dim_names_)
        return per_motion

    def fit_transform(self, motions: Sequence[Motion | PointMotion]) -> list[np.ndarray]:
        """``fit(motions)`` and the rows of each motion, computing the features once."""
        return [self._standardise(raw) for raw in self._fit(motions)]

    def _standardise(self, raw: np.ndarray) -> np.ndarray:
        return ((raw[:, self.keep_] - self.mean_) / self.std_).astype(np.float32)

    def unstandardise(self, rows: np.ndarray) -> np.ndarray:
        """Standardised rows ``(F, D)`` back to every raw dimension ``(F, len(all_names_))``,
        the dropped constant ones included (float64)."""
        raw = np.tile(np.asarray(self.constants_, np.float64), (len(rows), 1))
        raw[:, self.keep_] = rows * self.std_ + self.mean_
        return raw

    def _check_bvh(self, m: Motion | PointMotion) -> None:
        if not isinstance(m, Motion) or not m.skeleton.same_structure(self.skeleton_):
            raise ConfigError(
                f"motion {m.name!r} does not have the skeleton this representation was fitted on"
            )

    def _check_points(self, m: Motion | PointMotion) -> None:
        if not isinstance(m, PointMotion) or list(m.names) != self.point_names_:
            raise ConfigError(
                f"motion {m.name!r} does not have the points this representation was fitted on"
            )

    def _fit_bvh_layout(self, motions: Sequence[Motion | PointMotion]) -> None:
        sk = self.skeleton_
        stacked = np.concatenate([m.values for m in motions], axis=0)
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
        self.held_values_ = motions[0].values[0, self.held_cols_].copy()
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

    # -- names ---------------------------------------------------------------------------------
    def _raw_names(self) -> list[str]:
        root = ["root.heading_delta", "root.velocity.side", "root.velocity.forward", "root.height"]
        if self.kind_ == "positions":
            pts = [n for i, n in enumerate(self.point_names_) if i != 0]
            return root + [f"{n}.{a}" for n in pts for a in "xyz"]
        sk = self.skeleton_
        names = root + [f"root.tilt.{a}" for a in "xyz"]
        names += [f"{sk.names[j]}.expmap.{a}" for j in self.rot_joints_ for a in "xyz"]
        return names

    # -- features ------------------------------------------------------------------------------
    def _raw_features(self, m: Motion | PointMotion) -> np.ndarray:
        if self.kind_ == "positions":
            return self._point_features(m)
        sk = self.skeleton_
        rot_local = sk.local_rotations(m.values)
        rot_world, pos = sk.world_transforms(m.values, rot_local)
        r_root = rot_world[:, self.mover_]
        psi = heading_of_rotations(r_root)
        tilt = matrices_to_expmap(np.swapaxes(yaw_matrices(psi), 1, 2) @ r_root)
        root_pos = pos[:, self.mover_]
        deltas = ground_deltas(psi, root_pos[:, [0, 2]])
        local = np.swapaxes(self.ref_rotations_, 1, 2) @ rot_local[:, self.rot_joints_]
        expmaps = matrices_to_expmap(local).reshape(m.n_frames, -1)
        return np.concatenate([deltas, root_pos[:, 1:2], tilt, expmaps], axis=1)

    def _point_features(self, m: PointMotion) -> np.ndarray:
        pos = m.positions
        psi = _point_heading(pos, self.hip_pair_)
        root = pos[:, 0]
        deltas = ground_deltas(psi, root[:, [0, 2]])
        rel = pos[:, 1:] - root[:, None]
        unyaw = np.swapaxes(yaw_matrices(psi), 1, 2)
        rel = np.einsum("fij,fpj->fpi", unyaw, rel).reshape(m.n_frames, -1)
        return np.concatenate([deltas, root[:, 1:2], rel], axis=1)

    def root_start(self, motion: Motion | PointMotion) -> RootStart:
        """The start state that puts an inverse transform where ``motion`` begins."""
        if self.kind_ == "positions":
            pos = motion.positions[:1]
            psi = float(_point_heading(pos, self.hip_pair_)[0])
            return RootStart(psi, float(pos[0, 0, 0]), float(pos[0, 0, 2]))
        rot_world, pos = self.skeleton_.world_transforms(motion.values[:1])
        psi = float(heading_of_rotations(rot_world[:, self.mover_])[0])
        return RootStart(psi, float(pos[0, self.mover_, 0]), float(pos[0, self.mover_, 2]))

    def transform(self, motion: Motion | PointMotion) -> np.ndarray:
        """Standardised ``(frames, D)`` float32 rows."""
        self._check_fitted()
        (self._check_points if self.kind_ == "positions" else self._check_bvh)(motion)
        return self._standardise(self._raw_features(motion))

    # -- inverse -------------------------------------------------------------------------------
    def inverse_transform(
        self,
        rows: np.ndarray,
        start: RootStart | None = None,
        skeleton: Skeleton | None = None,
        name: str = "",
    ) -> Motion | PointMotion:
        """Rows back to a motion. ``start`` defaults to the origin, heading 0; ``skeleton``
        (same structure, other bone lengths) defaults to the fitted one."""
        self._check_fitted()
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != self.n_dims_:
            raise ConfigError(f"expected rows of shape (frames, {self.n_dims_}), got {rows.shape}")
        if not np.all(np.isfinite(rows)):
            raise ConfigError("rows contain NaN or infinity")
        start = start or RootStart()
        raw = self.unstandardise(rows)
        psi, ground = integrate_ground(raw[:, :3], start)
        height = raw[:, 3]
        if self.kind_ == "positions":
            n = len(rows)
            unyawed = raw[:, 4:].reshape(n, -1, 3)
            rel = np.einsum("fij,fpj->fpi", yaw_matrices(psi), unyawed)
            root = np.stack([ground[:, 0], height, ground[:, 1]], axis=1)
            pos = np.concatenate([root[:, None], root[:, None] + rel], axis=1)
            return PointMotion(list(self.point_names_), self.point_parents_, pos, self.fps_, name)
        return self._inverse_bvh(raw, psi, ground, height, skeleton or self.skeleton_, name)

    def _inverse_bvh(
        self,
        raw: np.ndarray,
        psi: np.ndarray,
        ground: np.ndarray,
        height: np.ndarray,
        sk: Skeleton,
        name: str,
    ) -> Motion:
        if not sk.same_structure(self.skeleton_):
            raise ConfigError("inverse_transform: the skeleton has another structure")
        n = len(raw)
        values = np.zeros((n, sk.n_channels))
        n_rot = 3 * len(self.rot_joints_)
        values[:, self.held_cols_] = self.held_values_
        # the mover's world transform, then its local channels under the (constant) ancestors
        r_world = yaw_matrices(psi) @ expmap_to_matrices(raw[:, 4:7])
        x_world = np.stack([ground[:, 0], height, ground[:, 1]], axis=1)
        anc_rot, anc_pos = np.eye(3), np.zeros(3)
        if self.ancestors_:
            rw, pw = sk.world_transforms(values[:1])
            parent = int(sk.parents[self.mover_])
            anc_rot, anc_pos = rw[0, parent], pw[0, parent]
        r_local = anc_rot.T @ r_world
        x_local = (x_world - anc_pos) @ anc_rot  # anc_rot.T @ (x - p) per row
        values[:, sk.position_columns(self.mover_)] = x_local
        self._write_euler(values, sk, self.mover_, r_local)
        local = self.ref_rotations_ @ expmap_to_matrices(raw[:, 7 : 7 + n_rot].reshape(n, -1, 3))
        # one batched conversion per rotation order
        by_order: dict[str, list[int]] = {}
        for k, j in enumerate(self.rot_joints_):
            by_order.setdefault(sk.rotation_order(j), []).append(k)
        for order, ks in by_order.items():
            angles = continuous_euler_matrices(local[:, ks], order)
            for i, k in enumerate(ks):
                values[:, sk.rotation_columns(self.rot_joints_[k])] = angles[:, i]
        return Motion(sk, values, self.fps_, name)

    @staticmethod
    def _write_euler(values: np.ndarray, sk: Skeleton, joint: int, mats: np.ndarray) -> None:
        order = sk.rotation_order(joint)
        values[:, sk.rotation_columns(joint)] = continuous_euler(Rotation.from_matrix(mats), order)

    # -- persistence (no pickles) --------------------------------------------------------------
    def to_state(self) -> tuple[dict[str, np.ndarray], dict]:
        self._check_fitted()
        arrays = {
            "keep": self.keep_.astype(np.uint8),
            "constants": self.constants_,
            "mean": self.mean_,
            "std": self.std_,
            "row_min": self.row_min_,
            "row_max": self.row_max_,
        }
        if self.kind_ == "bvh":
            arrays["held_values"] = self.held_values_
            arrays["ref_rotations"] = self.ref_rotations_
        meta: dict = {
            "version": STATE_VERSION,
            "kind": self.kind_,
            "fps": self.fps_,
            "std_floor": self.std_floor,
            "dim_names": self.dim_names_,
        }
        if self.kind_ == "positions":
            meta.update(
                point_names=self.point_names_,
                point_parents=self.point_parents_.tolist(),
                hip_pair=list(self.hip_pair_),
            )
        else:
            meta.update(
                skeleton=self.skeleton_.to_dict(),
                mover=self.mover_,
                ancestors=self.ancestors_,
                rot_joints=self.rot_joints_,
                held_cols=self.held_cols_,
            )
        return arrays, meta

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], meta: dict) -> Representation:
        if meta.get("version") != STATE_VERSION:
            raise ConfigError(f"unsupported representation state version {meta.get('version')!r}")
        rep = cls(std_floor=float(meta["std_floor"]))
        rep.kind_ = meta["kind"]
        rep.fps_ = float(meta["fps"])
        if rep.kind_ == "positions":
            rep.point_names_ = list(meta["point_names"])
            rep.point_parents_ = np.asarray(meta["point_parents"], dtype=np.int64)
            rep.hip_pair_ = tuple(meta["hip_pair"])
        else:
            rep.skeleton_ = Skeleton.from_dict(meta["skeleton"])
            rep.mover_ = int(meta["mover"])
            rep.ancestors_ = [int(a) for a in meta["ancestors"]]
            rep.rot_joints_ = [int(j) for j in meta["rot_joints"]]
            rep.held_cols_ = [int(c) for c in meta["held_cols"]]
            rep.held_values_ = np.asarray(arrays["held_values"], dtype=np.float64)
            # absent in states written before reference rotations: plain exp maps
            rep.ref_rotations_ = np.asarray(
                arrays.get("ref_rotations", np.tile(np.eye(3), (len(rep.rot_joints_), 1, 1))),
                dtype=np.float64,
            )
        rep.keep_ = np.asarray(arrays["keep"]).astype(bool)
        rep.constants_ = np.asarray(arrays["constants"], dtype=np.float64)
        rep.mean_ = np.asarray(arrays["mean"], dtype=np.float64)
        rep.std_ = np.asarray(arrays["std"], dtype=np.float64)
        if "row_min" in arrays:  # absent in states written before the range guard existed
            rep.row_min_ = np.asarray(arrays["row_min"], dtype=np.float64)
            rep.row_max_ = np.asarray(arrays["row_max"], dtype=np.float64)
        rep.all_names_ = rep._raw_names()
        rep.dim_names_ = [n for n, k in zip(rep.all_names_, rep.keep_, strict=True) if k]
        rep.n_dims_ = len(rep.dim_names_)
        return rep

    def _check_fitted(self) -> None:
        if not hasattr(self, "keep_"):
            raise ConfigError("this Representation is not fitted yet: call fit(motions) first")


def _find_hip_pair(names: Sequence[str]) -> tuple[int, int]:
    for left, right in _HIP_PAIRS:
        if left in names and right in names:
            return names.index(left), names.index(right)
    raise ConfigError(
        "cannot find the hips of this point cloud (looked for "
        + ", ".join(f"{a}/{b}" for a, b in _HIP_PAIRS)
        + ")"
    )


def _point_heading(pos: np.ndarray, hips: tuple[int, int]) -> np.ndarray:
    """Heading of a point cloud: forward is up x (left hip - right hip) on the ground plane."""
    across = pos[:, hips[0]] - pos[:, hips[1]]
    # forward = up x across = (across_z, 0, -across_x); heading 0 faces +Z
    fx, fz = across[:, 2], -across[:, 0]
    return np.unwrap(np.arctan2(fx, fz))
