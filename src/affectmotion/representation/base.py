"""The fitted, invertible map between motions and the FCRBM's float32 rows: what every kind of
representation shares (standardisation, the root trajectory, persistence), and how a generic
``Representation()`` becomes the kind of the motions it is fitted on.

``Representation().fit(motions)`` learns, on a training corpus, which dimensions are constant
(dropped, their values kept) and the mean and standard deviation of the others;
``transform(motion)`` gives standardised ``(frames, D)`` float32 rows and
``inverse_transform(rows)`` gives a motion back, root trajectory integrated
(:mod:`~affectmotion.representation.root`). Which raw column is which is the fitted
:class:`~affectmotion.representation.layout.ColumnLayout`. The kinds are
:class:`~affectmotion.representation.rotations.RotationRepresentation` (BVH joint rotations) and
:class:`~affectmotion.representation.points.PointRepresentation` (point clouds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from affectmotion.errors import ConfigError, MocapFormatError
from affectmotion.mocap.positions import PointMotion, check_position_range
from affectmotion.mocap.skeleton import Motion, Skeleton, check_channel_range
from affectmotion.representation.layout import ColumnLayout
from affectmotion.representation.root import RootStart, integrate_ground
from affectmotion.representation.stepwise import StepwiseInverse

STATE_VERSION = 2
CONSTANT_TOL = 1e-6  # a dimension whose range over the corpus is below this is constant
STD_FLOOR = 1e-3  # in the dimension's own units: keeps near-constant dims from blowing up
#: a fitted standard deviation above this is absurd (far beyond any feature of motions within
#: the readers' physical bounds, :mod:`affectmotion.mocap.skeleton`): fit refuses it
MAX_STD = 1e9

#: a representation's state: its arrays and its JSON metadata (see :meth:`Representation.to_state`)
StateArrays = dict[str, np.ndarray]
StateMeta = dict[str, Any]


class Representation:
    """scikit-learn style transform: ``fit``, ``transform``, ``inverse_transform``.

    ``Representation()`` is kind-agnostic until fitted: :meth:`fit` makes it an instance of the
    kind of its motions (:class:`~affectmotion.mocap.skeleton.Motion`: joint rotations;
    :class:`~affectmotion.mocap.positions.PointMotion`: points), and :meth:`from_state` restores
    the kind a state names. A kind's class may also be used directly.

    Fitted attributes: ``kind_`` ("bvh" or "positions"), ``fps_``, ``layout_`` (which raw column
    is which), ``all_names_`` (every raw dimension), ``keep_`` (mask of kept dimensions),
    ``constants_`` (values of the dropped ones), ``mean_``, ``std_``, ``row_min_``/``row_max_``
    (range of the standardised rows), ``dim_names_`` (names of the D kept dimensions) and
    ``n_dims_``; each kind adds its own (the skeleton, the points).
    """

    #: the kind's name in states and checkpoints (set by each kind)
    kind: ClassVar[str] = ""
    #: the motion class a kind represents
    motion_type: ClassVar[type] = object
    _kinds: ClassVar[dict[str, type[Representation]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind:
            Representation._kinds[cls.kind] = cls

    def __init__(self, std_floor: float = STD_FLOOR) -> None:
        self.std_floor = std_floor

    @classmethod
    def of_kind(cls, kind: str) -> type[Representation]:
        """The class of a kind by its name ("bvh", "positions")."""
        if kind not in Representation._kinds:
            raise ConfigError(
                f"unknown representation kind {kind!r}: expected one of "
                + ", ".join(sorted(Representation._kinds))
            )
        return Representation._kinds[kind]

    @staticmethod
    def kind_for(motion: Motion | PointMotion) -> type[Representation]:
        """The class that represents ``motion``."""
        for kind in Representation._kinds.values():
            if isinstance(motion, kind.motion_type):
                return kind
        raise TypeError(f"no representation for a {type(motion).__name__}")

    # -- fitting -------------------------------------------------------------------------------
    def fit(self, motions: Sequence[Motion | PointMotion]) -> Representation:
        """Learn the structure, the constant dimensions and the standardisation of
        ``motions`` (all of one kind and structure, at one fps)."""
        self._fit(motions)
        return self

    def fit_transform(self, motions: Sequence[Motion | PointMotion]) -> list[np.ndarray]:
        """``fit(motions)`` and the rows of each motion, computing the features once."""
        return [self._standardise(raw) for raw in self._fit(motions)]

    def _fit(self, motions: Sequence[Motion | PointMotion]) -> list[np.ndarray]:
        """Fit, and return each motion's raw features (so fit_transform need not redo them)."""
        if not motions:
            raise ConfigError("Representation.fit needs at least one motion")
        first = motions[0]
        if type(self) is Representation:  # generic until now: become the motions' kind
            self.__class__ = self.kind_for(first)
        self.fps_ = float(first.fps)
        for m in motions:
            if abs(m.fps - self.fps_) > 1e-6:
                raise ConfigError(
                    f"motion {m.name!r} is at {m.fps:g} fps, the others at {self.fps_:g}: "
                    "resample first (affectmotion.mocap.resample)"
                )
        self.kind_ = self.kind
        for m in motions:
            _check_values(m)
        self._fit_structure(motions)
        self.layout_ = self._layout()
        per_motion = [self._raw_features(m) for m in motions]
        for m, r in zip(motions, per_motion, strict=True):
            _check_features(m, r, self.layout_.names)
        raw = np.concatenate(per_motion, axis=0)
        self.all_names_ = self.layout_.names
        lo, hi = raw.min(axis=0), raw.max(axis=0)
        self.keep_ = (hi - lo) > CONSTANT_TOL
        self.constants_ = raw[0].copy()
        kept = raw[:, self.keep_]
        self.mean_ = kept.mean(axis=0)
        self.std_ = np.maximum(kept.std(axis=0), self.std_floor)
        bad = ~(self.std_ <= MAX_STD)  # NaN or inf too
        if bad.any():
            col = [n for n, k in zip(self.all_names_, self.keep_, strict=True) if k][
                int(np.flatnonzero(bad)[0])
            ]
            raise ConfigError(
                f"the motions' {col} varies absurdly (standard deviation "
                f"{float(self.std_[bad][0]):g}, more than {MAX_STD:g}): check the files for "
                "outlying values"
            )
        # the range of the standardised rows, for generation's range guard
        self.row_min_ = (kept.min(axis=0) - self.mean_) / self.std_
        self.row_max_ = (kept.max(axis=0) - self.mean_) / self.std_
        self._name_dims()
        return per_motion

    def _name_dims(self) -> None:
        self.dim_names_ = [n for n, k in zip(self.all_names_, self.keep_, strict=True) if k]
        self.n_dims_ = len(self.dim_names_)

    # -- what each kind provides ---------------------------------------------------------------
    def _fit_structure(self, motions: Sequence[Motion | PointMotion]) -> None:
        """Check every motion is of this kind and structure; learn the structure."""
        raise NotImplementedError

    def _layout(self) -> ColumnLayout:
        """The raw column layout of the fitted structure."""
        raise NotImplementedError

    def _check(self, motion: Motion | PointMotion) -> None:
        """Raise ConfigError unless ``motion`` has the fitted structure."""
        raise NotImplementedError

    def _raw_features(self, motion: Motion | PointMotion) -> np.ndarray:
        """``(frames, len(all_names_))`` float64 raw features of a checked motion."""
        raise NotImplementedError

    def _inverse(
        self, raw: np.ndarray, psi: np.ndarray, ground: np.ndarray, sk: Skeleton | None, name: str
    ) -> Motion | PointMotion:
        """A motion from raw features, its root's heading ``psi`` (F,) and ground (F, 2)."""
        raise NotImplementedError

    def _state(self) -> tuple[StateArrays, StateMeta]:
        """The kind's own arrays and metadata for :meth:`to_state`."""
        raise NotImplementedError

    def _restore(self, arrays: StateArrays, meta: StateMeta) -> None:
        """Set the kind's own fitted attributes from a state."""
        raise NotImplementedError

    def root_start(self, motion: Motion | PointMotion) -> RootStart:
        """The start state that puts an inverse transform where ``motion`` begins."""
        raise NotImplementedError

    def stepwise(self) -> StepwiseInverse:
        """The inverse one frame at a time, causally, for many trajectories at once (live
        agents): the same numbers as :meth:`inverse_transform` of each whole sequence."""
        raise NotImplementedError

    # -- forward -------------------------------------------------------------------------------
    def transform(self, motion: Motion | PointMotion) -> np.ndarray:
        """Standardised ``(frames, D)`` float32 rows."""
        self._check_fitted()
        self._check(motion)
        return self._standardise(self._raw_features(motion))

    def _standardise(self, raw: np.ndarray) -> np.ndarray:
        return ((raw[:, self.keep_] - self.mean_) / self.std_).astype(np.float32)

    def unstandardise(self, rows: np.ndarray) -> np.ndarray:
        """Standardised rows ``(F, D)`` back to every raw dimension ``(F, len(all_names_))``,
        the dropped constant ones included (float64)."""
        raw = np.tile(np.asarray(self.constants_, np.float64), (len(rows), 1))
        raw[:, self.keep_] = rows * self.std_ + self.mean_
        return raw

    # -- inverse -------------------------------------------------------------------------------
    def inverse_transform(
        self,
        rows: np.ndarray,
        start: RootStart | None = None,
        skeleton: Skeleton | None = None,
        name: str = "",
    ) -> Motion | PointMotion:
        """Rows back to a motion. ``start`` defaults to the origin, heading 0; ``skeleton``
        (joint rotations: same structure, other bone lengths) defaults to the fitted one."""
        self._check_fitted()
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != self.n_dims_:
            raise ConfigError(f"expected rows of shape (frames, {self.n_dims_}), got {rows.shape}")
        if not np.all(np.isfinite(rows)):
            raise ConfigError("rows contain NaN or infinity")
        start = start or RootStart()
        raw = self.unstandardise(rows)
        psi, ground = integrate_ground(self.layout_.deltas_of(raw), start)
        return self._inverse(raw, psi, ground, skeleton, name)

    # -- persistence (no pickles) --------------------------------------------------------------
    def to_state(self) -> tuple[StateArrays, StateMeta]:
        """Arrays and JSON-able metadata from which :meth:`from_state` restores this fit."""
        self._check_fitted()
        own_arrays, own_meta = self._state()
        arrays = {
            "keep": self.keep_.astype(np.uint8),
            "constants": self.constants_,
            "mean": self.mean_,
            "std": self.std_,
            "row_min": self.row_min_,
            "row_max": self.row_max_,
            **own_arrays,
        }
        meta: StateMeta = {
            "version": STATE_VERSION,
            "kind": self.kind_,
            "fps": self.fps_,
            "std_floor": self.std_floor,
            "dim_names": self.dim_names_,
            **own_meta,
        }
        return arrays, meta

    @classmethod
    def from_state(cls, arrays: StateArrays, meta: StateMeta) -> Representation:
        """The representation a :meth:`to_state` describes, of the kind it names."""
        if meta.get("version") != STATE_VERSION:
            raise ConfigError(f"unsupported representation state version {meta.get('version')!r}")
        kind = cls.of_kind(meta["kind"])
        if not issubclass(kind, cls):
            raise ConfigError(f"a {meta['kind']!r} state is not a {cls.__name__}")
        rep = kind(std_floor=float(meta["std_floor"]))
        rep.kind_ = kind.kind
        rep.fps_ = float(meta["fps"])
        rep._restore(arrays, meta)
        rep.keep_ = np.asarray(arrays["keep"]).astype(bool)
        rep.constants_ = np.asarray(arrays["constants"], dtype=np.float64)
        rep.mean_ = np.asarray(arrays["mean"], dtype=np.float64)
        rep.std_ = np.asarray(arrays["std"], dtype=np.float64)
        if "row_min" in arrays:  # absent in states written before the range guard existed
            rep.row_min_ = np.asarray(arrays["row_min"], dtype=np.float64)
            rep.row_max_ = np.asarray(arrays["row_max"], dtype=np.float64)
        rep.layout_ = rep._layout()
        rep.all_names_ = rep.layout_.names
        rep._name_dims()
        return rep

    def _check_fitted(self) -> None:
        if not hasattr(self, "keep_"):
            raise ConfigError("this Representation is not fitted yet: call fit(motions) first")


def _check_values(motion: Motion | PointMotion) -> None:
    """Refuse a motion with values a reader would refuse (non-finite or beyond the physical
    bounds of :mod:`affectmotion.mocap.skeleton`), naming its file (or name) and frame."""
    where = motion.source or motion.name or None
    if isinstance(motion, PointMotion):
        check_position_range(motion.positions.reshape(motion.n_frames, -1), where, None)
    elif isinstance(motion, Motion):
        check_channel_range(motion.values, motion.skeleton, where, None)


def _check_features(motion: Motion | PointMotion, raw: np.ndarray, names: Sequence[str]) -> None:
    """Refuse a motion whose raw features are not finite (naming its file, frame and column)."""
    bad = ~np.isfinite(raw)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        col = names[int(np.flatnonzero(bad[row])[0])]
        raise MocapFormatError(
            motion.source or motion.name or None,
            f"frame {row}: its {col} feature is not finite (NaN or inf): values out of range?",
        )
