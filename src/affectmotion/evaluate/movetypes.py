"""The movement-type recogniser (issue 22): window features of a clip -> its movement type
(``walk``, ``walk-back``, ``walk-left``, ``walk-right``, ``run``, ``dash`` in Bandai), trained
on recordings only.

Each 1-s window (hop 0.25 s; a clip between 0.6 and 1 s long is one window) is described by
the root's mean ground velocity in the frame of where the figure faces
(:func:`~affectmotion.evaluate.movement.root_motion`: the shoulder line's normal; forward, side,
m/s) and in the frame of where its hips face (in Bandai's side steps both turn part way towards
the travel, the hips mostly further) and its ground speed, the cadence and stride length of
:mod:`~affectmotion.evaluate.features`, and the shares of frames with no foot on the ground (a
run's flight) and with both (a walk's double support). On standardised features a multinomial
logistic regression (L2 penalty, L-BFGS; every type weighted alike) gives each window's type
probabilities; a clip's type is the argmax of its windows' mean probabilities.

:func:`cross_validate_movements` is the check a reader can trust: leave-one-style-out (every clip
of one style, i.e. one performance of every type, predicted by a recogniser that never saw that
style) or leave-one-take-out (every clip by one trained on all the others, its style's other
types among them: how generated clips of the trained styles are rated), clip-level accuracy,
per-type recall and the confusion. Measured on the 56 Bandai locomotion takes: 0.91
leave-one-style-out and 0.91 leave-one-take-out, the misses between neighbours: runs and dashes
(their speeds overlap across styles) and the slow proud side step (read as a walk). With the
head's heading as the facing it was 0.89 and 0.88 (0.86 leave-one-style-out with the pose
features too): the sad side step's hanging head turned its heading round within the take.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from affectmotion.corpus.movement import corpus_movements
from affectmotion.errors import ConfigError
from affectmotion.evaluate.body import UNIT_SCALES, Body, to_body
from affectmotion.evaluate.features import FEATURE_NAMES, window_features
from affectmotion.evaluate.movement import facing_offset, root_motion
from affectmotion.evaluate.recogniser import fit_logistic, softmax
from affectmotion.mocap.contacts import detect_contacts
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion

#: window length, hop and the shortest clip that still gives one window (s)
WINDOW_S, HOP_S, MIN_WINDOW_S = 1.0, 0.25, 0.6
#: the root's velocity in the facing frame and in the hips' frame (m/s), and its ground speed
ROOT_FEATURES = ("forward", "side", "ground_speed", "hips_forward", "hips_side")
#: the gait features taken from evaluate/features.py (pose features such as trunk flexion, arm
#: swing or pelvis bounce were tried: they carry the style, and read a bouncy walk as a run)
GAIT_FEATURES = ("cadence", "stride_length")
#: the feet's contacts (:mod:`~affectmotion.mocap.contacts`: low and slow): the shares of
#: frames with no foot down (a run's flight) and with both down (a walk's double support).
#: (Geometric heights instead, a foot within 2% of a leg of the floor, were tried: 0.88
#: leave-one-style-out against 0.89.)
CONTACT_FEATURES = ("flight", "double_support")
MOVEMENT_FEATURES = (*ROOT_FEATURES, *GAIT_FEATURES, *CONTACT_FEATURES)
_GAIT_COLUMNS = [FEATURE_NAMES.index(n) for n in GAIT_FEATURES]
#: the logistic penalty (leave-one-style-out on the Bandai locomotion takes: 0.003-0.03 alike)
LAM = 0.01
FEATURE_CLIP = 6.0  # standardised features clipped to +-6 sd (wild generated motion)


class MovementClip(Protocol):
    """What the recogniser reads of a recorded clip (a corpus ``Clip`` is one)."""

    @property
    def motion(self) -> Motion | PointMotion: ...

    @property
    def labels(self) -> dict: ...

    @property
    def name(self) -> str: ...


def movement_windows(
    motion: Motion | PointMotion, offset: float = 0.0, body: Body | None = None
) -> np.ndarray:
    """``(W, K)`` movement features (:data:`MOVEMENT_FEATURES`) of a clip's windows; ``(0, K)``
    for a clip under :data:`MIN_WINDOW_S`. ``offset``: the facing offset
    (:func:`~affectmotion.evaluate.movement.facing_offset`); ``body``: the clip's body if made."""
    body = to_body(motion) if body is None else body
    wf = window_features(body, WINDOW_S, HOP_S, MIN_WINDOW_S)
    if len(wf.values) == 0:
        return np.zeros((0, len(MOVEMENT_FEATURES)))
    scale = UNIT_SCALES[body.units]
    fps = float(motion.fps)
    feet = detect_contacts(body.positions, body.roles, body.fps)
    down = feet.left.astype(int) + feet.right.astype(int)
    rows = []
    for s, gait in zip(wf.starts, wf.values[:, _GAIT_COLUMNS], strict=True):
        a = round(s / wf.fps * fps)
        b = min(motion.n_frames, a + max(2, round(wf.length / wf.fps * fps)))
        part = motion.slice(min(a, b - 2), b)
        r = root_motion(part, offset)
        h = root_motion(part, offset, facing="hips")
        root = [v * scale for v in (r.forward, r.side, r.speed, h.forward, h.side)]
        d = down[int(s) : int(s) + wf.length]
        rows.append([*root, *gait, float(np.mean(d == 0)), float(np.mean(d == 2))])
    return np.asarray(rows, dtype=np.float64)


@dataclass
class MovementRecogniser:
    """Standardised movement features -> type probabilities (multinomial logistic regression).

    Args:
        types: the movement types, in class order.
        offset: the facing offset the root features were measured with (radians).
        lam: the L2 penalty per unit of total sample weight.
    """

    types: tuple[str, ...] = ()
    offset: float = 0.0
    lam: float = LAM
    feature_names: tuple[str, ...] = MOVEMENT_FEATURES
    mean_: np.ndarray | None = None
    scale_: np.ndarray | None = None
    coef_: np.ndarray | None = None
    intercept_: np.ndarray | None = None
    n_train_: int = 0
    train_clips_: list[str] = field(default_factory=list)

    def _standardise(self, x: np.ndarray) -> np.ndarray:
        if self.mean_ is None or self.scale_ is None:
            raise RuntimeError("the movement recogniser is not fitted")
        x = np.asarray(x, dtype=np.float64).reshape(-1, len(self.mean_))
        return np.clip((x - self.mean_) / self.scale_, -FEATURE_CLIP, FEATURE_CLIP)

    def fit(self, x: np.ndarray, labels: Sequence[str]) -> MovementRecogniser:
        """Fit on windows ``x`` (N, K) of the types ``labels`` (N,), every type weighted alike."""
        x = np.asarray(x, dtype=np.float64)
        labels = [str(m) for m in labels]
        if not self.types:
            self.types = tuple(dict.fromkeys(labels))
        missing = sorted(set(labels) - set(self.types))
        if missing:
            raise ValueError(f"labels {missing} are not among the types {self.types}")
        if len(set(labels)) < 2 or len(x) < 4:
            raise ConfigError(
                f"the movement recogniser needs windows of at least two movement types "
                f"({len(x)} windows of {len(set(labels))} type(s))"
            )
        y = np.array([self.types.index(m) for m in labels])
        counts = np.bincount(y, minlength=len(self.types)).astype(float)
        w = 1.0 / counts[y]
        self.mean_ = x.mean(axis=0)
        self.scale_ = np.maximum(x.std(axis=0), 1e-8 * (1 + np.abs(self.mean_)))
        coef, b = fit_logistic(self._standardise(x), y, w, self.lam, len(self.types), maxiter=1000)
        absent = counts == 0  # a type without windows is never predicted
        b[absent] = -1e3
        self.coef_, self.intercept_ = coef, b
        self.n_train_ = len(x)
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """``(N, C)`` type probabilities per window."""
        if self.coef_ is None or self.intercept_ is None:
            raise RuntimeError("the movement recogniser is not fitted")
        return softmax(self._standardise(x) @ self.coef_ + self.intercept_)

    def rate_windows(self, x: np.ndarray) -> tuple[str, np.ndarray]:
        """A clip's type from its windows ``x``: (the type, its mean probabilities (C,))."""
        if len(x) == 0:
            raise ValueError("a clip with no windows cannot be rated (shorter than a window?)")
        p = self.predict_proba(x).mean(axis=0)
        return self.types[int(np.argmax(p))], p

    def rate(
        self, motion: Motion | PointMotion, body: Body | None = None
    ) -> tuple[str, np.ndarray]:
        """A motion's type and mean type probabilities."""
        return self.rate_windows(movement_windows(motion, self.offset, body))

    def to_dict(self) -> dict[str, object]:
        """The fitted recogniser as JSON-able data (for the report)."""
        return {
            "types": list(self.types),
            "features": list(self.feature_names),
            "facing_offset_deg": float(np.degrees(self.offset)),
            "lam": self.lam,
            "window_s": WINDOW_S,
            "hop_s": HOP_S,
            "n_train_windows": int(self.n_train_),
        }


def clip_movement(clip: MovementClip) -> str:
    """A recorded clip's ``movement`` label (ConfigError if it has none)."""
    m = clip.labels.get("movement")
    if not isinstance(m, str) or not m:
        raise ConfigError(f"clip {clip.name}: no 'movement' label to train the recogniser on")
    return m


def recorded_windows(
    clips: Sequence[MovementClip], offset: float
) -> tuple[list[np.ndarray], list[str]]:
    """Every clip's movement windows and its type."""
    return [movement_windows(c.motion, offset) for c in clips], [clip_movement(c) for c in clips]


def forward_offset(clips: Sequence[MovementClip]) -> float:
    """The facing offset (:func:`~affectmotion.evaluate.movement.facing_offset`) from the
    clips of the first forward type they have (walk, run, dash); 0 where there is none. Point
    clouds are calibrated too: MoDa's shoulder normal reads 180 degrees off its travel (its
    left and right are mirrored against Bandai's)."""
    for kind in ("walk", "run", "dash"):
        fw = [c.motion for c in clips if clip_movement(c) == kind]
        if fw:
            return facing_offset(fw)
    return 0.0


def train_movement_recogniser(
    clips: Sequence[MovementClip],
    lam: float = LAM,
    windows: tuple[list[np.ndarray], list[str]] | None = None,
    offset: float | None = None,
) -> MovementRecogniser:
    """Fit the recogniser on recorded ``clips`` (each with a ``movement`` label)."""
    types = corpus_movements(clips)
    off = forward_offset(clips) if offset is None else offset
    xs, kinds = windows if windows is not None else recorded_windows(clips, off)
    x = np.concatenate([w for w in xs if len(w)]) if any(len(w) for w in xs) else np.zeros((0, 1))
    y = [k for w, k in zip(xs, kinds, strict=True) for _ in range(len(w))]
    rec = MovementRecogniser(types=types, offset=off, lam=lam)
    rec.fit(x, y)
    rec.train_clips_ = [c.name for c in clips]
    return rec


def style_of(clip: MovementClip) -> str:
    """The group a held-out fold keeps together: the clip's ``style`` (one performance of every
    type), else its name."""
    return str(clip.labels.get("style") or clip.name)


#: the held-out splits of :func:`cross_validate_movements`
SPLITS = {
    "style": "leave-one-style-out (a style's takes of every type held out together)",
    "take": "leave-one-take-out (each take held out alone; the style's other types trained on)",
}


def cross_validate_movements(
    clips: Sequence[MovementClip],
    lam: float = LAM,
    by: str = "style",
    windows: tuple[list[np.ndarray], list[str]] | None = None,
) -> dict[str, object]:
    """Held-out accuracy of the recogniser on recorded ``clips``: ``by="style"``, every clip of
    a style is rated by a recogniser trained on the other styles' clips; ``by="take"``, every
    clip by one trained on all the others. Clips under a window are left out (listed).
    ``windows``: the clips' :func:`recorded_windows` at their :func:`forward_offset`, if made."""
    if by not in SPLITS:
        raise ValueError(f"by={by!r}: use one of {', '.join(SPLITS)}")
    types = corpus_movements(clips)
    offset = forward_offset(clips)
    xs, kinds = recorded_windows(clips, offset) if windows is None else windows
    styles = [style_of(c) if by == "style" else str(c.name) for c in clips]
    if len(set(styles)) < 2:
        raise ConfigError(f"{SPLITS[by].split(' (')[0]} needs clips of at least two {by}s")
    rated: dict[int, str] = {}
    win_right = win_all = 0
    for s in dict.fromkeys(styles):
        train = [i for i, st in enumerate(styles) if st != s]
        test = [i for i, st in enumerate(styles) if st == s and len(xs[i])]
        if not test:
            continue
        sub = ([xs[i] for i in train], [kinds[i] for i in train])
        rec = train_movement_recogniser([clips[i] for i in train], lam, sub, offset)
        for i in test:
            rated[i] = rec.rate_windows(xs[i])[0]
            pw = np.asarray(rec.types)[rec.predict_proba(xs[i]).argmax(axis=1)]
            win_right += int(np.sum(pw == kinds[i]))
            win_all += len(xs[i])
    confusion = {t: dict.fromkeys(types, 0) for t in types}
    for i, got in rated.items():
        confusion[kinds[i]][got] = confusion[kinds[i]].get(got, 0) + 1
    recall = {
        t: (confusion[t][t] / n if (n := sum(confusion[t].values())) else float("nan"))
        for t in types
    }
    right = sum(rated[i] == kinds[i] for i in rated)
    return {
        "split": SPLITS[by],
        "clips": len(rated),
        "accuracy": right / len(rated) if rated else float("nan"),
        "window_accuracy": win_right / win_all if win_all else float("nan"),
        "recall": recall,
        "confusion": confusion,
        "too_short": [clips[i].name for i in range(len(clips)) if not len(xs[i])],
        "wrong": [f"{clips[i].name} as {rated[i]}" for i in sorted(rated) if rated[i] != kinds[i]],
    }
