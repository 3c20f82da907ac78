"""Foot contacts: which foot points (ankle, toe) are planted on the ground, frame by frame.

A foot point is *in contact* when it is low (within a band above its planted height) and slow
(horizontal speed under a bound). Thresholds are in leg lengths (hip to ankle) and leg lengths
per second, so the same numbers work in centimetres (Bandai BVH) and inches (MoDa CSV). The
decision has hysteresis: a point enters contact under the tight ``*_on`` bounds and leaves it
only beyond the loose ``*_off`` bounds, so a planted foot that trembles stays planted.

:class:`ContactTracker` decides one frame at a time from the current and the previous frame only
(causal, no look-ahead: a live agent's contact is known on the frame it happens, 0 frames of
latency). :func:`detect_contacts` runs the same tracker over a whole clip, then (offline, where
the future is known) fills gaps shorter than ``gap_seconds`` and drops contacts shorter than
``min_seconds``.

Heights are measured above each point's *planted height*: the height that point has when the
foot stands on the floor (given, e.g. from recordings, or the clip's own low percentile). Y is
up.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from affectmotion.mocap.roles import RoleMap

#: the foot points of one side, in the order of a :class:`FootContacts`' columns
FOOT_POINTS = ("ankle", "toe")
SIDE_NAMES = {"l": "left", "r": "right"}
#: percentile of a point's height taken as its planted height when none is given
PLANTED_PERCENTILE = 5.0


@dataclass(frozen=True)
class ContactThresholds:
    """Contact bounds in leg lengths (hip to ankle; Bandai 0.80 m) and leg lengths per second.

    A point enters contact when its height above its planted height is under ``height_on`` and
    its horizontal speed under ``speed_on``; it leaves when either exceeds ``height_off`` /
    ``speed_off``. Offline, contacts shorter than ``min_seconds`` are dropped and gaps shorter
    than ``gap_seconds`` filled."""

    height_on: float = 0.03
    height_off: float = 0.06
    speed_on: float = 0.5
    speed_off: float = 1.2
    min_seconds: float = 0.1
    gap_seconds: float = 0.07

    def __post_init__(self) -> None:
        if not (0 < self.height_on <= self.height_off and 0 < self.speed_on <= self.speed_off):
            raise ValueError("contact bounds must be positive with *_on <= *_off")


@dataclass
class FootContacts:
    """Contact labels of a clip: ``points`` (F, 4) bool, columns ankle_l, toe_l, ankle_r,
    toe_r; a foot is in contact when its ankle or its toe is."""

    points: np.ndarray

    @property
    def left(self) -> np.ndarray:
        return self.points[:, 0] | self.points[:, 1]

    @property
    def right(self) -> np.ndarray:
        return self.points[:, 2] | self.points[:, 3]

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        """``left``, ``right``, then each point (``left_ankle`` ...), as 0/1 integer arrays."""
        out = {"left": self.left, "right": self.right}
        for k, (side, point) in enumerate(foot_point_roles()):
            out[f"{SIDE_NAMES[side]}_{point}"] = self.points[:, k]
        return {name: v.astype(np.int64) for name, v in out.items()}


def foot_point_roles() -> list[tuple[str, str]]:
    """``(side, point)`` of each contact column: (l, ankle), (l, toe), (r, ankle), (r, toe)."""
    return [(s, p) for s in ("l", "r") for p in FOOT_POINTS]


def foot_indices(roles: RoleMap) -> np.ndarray:
    """``(4,)`` point indices of ankle_l, toe_l, ankle_r, toe_r."""
    return np.array([roles[f"{p}_{s}"] for s, p in foot_point_roles()], dtype=np.int64)


def leg_length(positions: np.ndarray, roles: RoleMap) -> float:
    """Median hip-knee-ankle chain length of both legs over ``(F, P, 3)`` positions."""
    total = []
    for s in ("l", "r"):
        hip, knee = positions[:, roles[f"hip_{s}"]], positions[:, roles[f"knee_{s}"]]
        thigh = np.linalg.norm(hip - knee, axis=-1)
        shin = np.linalg.norm(knee - positions[:, roles[f"ankle_{s}"]], axis=-1)
        total.append(np.median(thigh) + np.median(shin))
    return float(np.mean(total))


def planted_heights(foot_positions: np.ndarray) -> np.ndarray:
    """``(4,)`` planted height of each foot point of ``(F, 4, 3)`` positions: its
    :data:`PLANTED_PERCENTILE`-th height percentile."""
    return np.percentile(foot_positions[..., 1], PLANTED_PERCENTILE, axis=0)


class ContactTracker:
    """Causal contact decisions for B figures, one frame per :meth:`step`.

    ``leg`` (file units) scales the thresholds; ``planted`` (4,) or (B, 4) are the foot points'
    planted heights. Each step takes the foot points ``(B, 4, 3)`` of the new frame and returns
    ``(B, 4)`` contacts, decided from that frame and the one before (a figure's first frame,
    which has no speed yet, is not in contact)."""

    def __init__(
        self,
        leg: float,
        planted: np.ndarray,
        fps: float,
        thresholds: ContactThresholds | None = None,
    ) -> None:
        if not (np.isfinite(leg) and leg > 0):
            raise ValueError(f"leg length must be positive, got {leg}")
        self.th = thresholds or ContactThresholds()
        self.leg, self.fps = float(leg), float(fps)
        self.planted = np.asarray(planted, dtype=np.float64)
        self.prev: np.ndarray | None = None
        self.state: np.ndarray | None = None

    def step(self, feet: np.ndarray, fresh: np.ndarray | None = None) -> np.ndarray:
        """Contacts of the new frame ``feet`` (B, 4, 3); ``fresh`` (B,) marks figures whose
        frame is their first (no previous frame: not in contact)."""
        feet = np.asarray(feet, dtype=np.float64)
        b = feet.shape[0]
        if self.prev is None or self.state is None or len(self.prev) != b:
            self.prev, self.state = feet.copy(), np.zeros((b, 4), bool)
            fresh = np.ones(b, bool)
        fresh = np.zeros(b, bool) if fresh is None else np.asarray(fresh, bool)
        height = (feet[..., 1] - self.planted) / self.leg
        speed = np.hypot(*(feet - self.prev)[..., [0, 2]].transpose(2, 0, 1)) * self.fps / self.leg
        on = (height < self.th.height_on) & (speed < self.th.speed_on)
        stay = (height < self.th.height_off) & (speed < self.th.speed_off)
        state = np.where(self.state, stay, on) & ~fresh[:, None]
        self.prev, self.state = feet.copy(), state
        return state.copy()

    def take(self, keep: np.ndarray) -> None:
        """Keep only the figures ``keep`` (a mask or indices) selects."""
        if self.prev is not None and self.state is not None:
            self.prev, self.state = self.prev[keep], self.state[keep]
            if self.planted.ndim == 2:
                self.planted = self.planted[keep]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the True runs of a 1-d bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _clean_runs(mask: np.ndarray, min_frames: int, gap_frames: int) -> np.ndarray:
    out = np.asarray(mask, bool).copy()
    found = runs(out)
    for (_, stop), (start, _) in itertools.pairwise(found):
        if start - stop < gap_frames:
            out[stop:start] = True
    for start, stop in runs(out):
        if stop - start < min_frames:
            out[start:stop] = False
    return out


def detect_contacts(
    positions: np.ndarray,
    roles: RoleMap,
    fps: float,
    planted: Sequence[float] | np.ndarray | None = None,
    leg: float | None = None,
    thresholds: ContactThresholds | None = None,
) -> FootContacts:
    """Contacts of every frame of ``(F, P, 3)`` positions (file units, Y up) at ``fps``.

    ``planted`` (4,): the foot points' planted heights (default: the clip's own, see
    :func:`planted_heights`); ``leg``: the leg length in the positions' units (default: the
    clip's, :func:`leg_length`). The causal :class:`ContactTracker` decides each frame; then
    short gaps are filled and short contacts dropped."""
    th = thresholds or ContactThresholds()
    positions = np.asarray(positions, dtype=np.float64)
    feet = positions[:, foot_indices(roles)]
    n = len(feet)
    if n == 0:
        return FootContacts(np.zeros((0, 4), bool))
    planted = planted_heights(feet) if planted is None else np.asarray(planted, np.float64)
    leg = leg_length(positions, roles) if leg is None else float(leg)
    tracker = ContactTracker(leg, planted, fps, th)
    out = np.zeros((n, 4), bool)
    # frame 0 has no previous frame: give it frame 1's speed by stepping from frame 1 back
    tracker.step(feet[1:2] if n > 1 else feet[:1])
    for f in range(n):
        out[f] = tracker.step(feet[f : f + 1])[0]
    min_frames = max(1, round(th.min_seconds * fps))
    gap_frames = max(1, round(th.gap_seconds * fps))
    for k in range(4):
        out[:, k] = _clean_runs(out[:, k], min_frames, gap_frames)
    return FootContacts(out)
