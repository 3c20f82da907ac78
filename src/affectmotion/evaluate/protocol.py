"""Evaluation protocols: featurise labelled clips, train the recogniser, score clip sets.

:func:`featurise` turns clips (corpus :class:`~affectmotion.corpus.Clip` objects or bare motions
with labels) into a :class:`ClipFeatures` table: one row per window, with the clip, group and
labels of each. The recogniser is trained on recorded clips only (:func:`train_recogniser`); its
held-out accuracy (:func:`held_out_summary`) is the ceiling any generated set is compared with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from affectmotion.errors import ConfigError
from affectmotion.evaluate import metrics as M
from affectmotion.evaluate.features import (
    DEFAULT_FPS,
    FEATURE_NAMES,
    HOP_S,
    WINDOW_S,
    Body,
    to_body,
    window_features,
)
from affectmotion.evaluate.recogniser import (
    LEVELS,
    AffectRecogniser,
    HeldOut,
    cross_validate,
    level_of,
    zone_code,
)


@dataclass
class ClipFeatures:
    """Window features of a set of clips.

    Attributes:
        x: ``(N, K)`` window features.
        clip: ``(N,)`` index of each window's clip.
        names, groups, zones: per clip.
        y: ``(C, 2)`` valence and arousal per clip (NaN where unlabelled).
        bodies: per clip, the :class:`Body` (metres, common fps) the features came from.
        starts: per clip, window start frames.
    """

    x: np.ndarray
    clip: np.ndarray
    names: list[str]
    groups: list[str]
    zones: list[str | None]
    y: np.ndarray
    bodies: list[Body] = field(repr=False)
    starts: list[np.ndarray] = field(repr=False)
    window_s: float = WINDOW_S
    hop_s: float = HOP_S

    @property
    def n_clips(self) -> int:
        return len(self.names)

    @property
    def window_y(self) -> np.ndarray:
        return self.y[self.clip]

    @property
    def window_groups(self) -> list[str]:
        return [self.groups[c] for c in self.clip]

    @property
    def window_zones(self) -> list[str | None]:
        return [self.zones[c] for c in self.clip]

    def subset(self, clips: Sequence[int]) -> ClipFeatures:
        """The table restricted to some clips (renumbered in the given order)."""
        clips = list(clips)
        rows = [np.flatnonzero(self.clip == c) for c in clips]
        new_clip = (
            np.concatenate([np.full(len(r), i, dtype=np.int64) for i, r in enumerate(rows)])
            if rows
            else np.zeros(0, dtype=np.int64)
        )
        idx = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        return ClipFeatures(
            self.x[idx],
            new_clip,
            [self.names[c] for c in clips],
            [self.groups[c] for c in clips],
            [self.zones[c] for c in clips],
            self.y[clips] if clips else self.y[:0],
            [self.bodies[c] for c in clips],
            [self.starts[c] for c in clips],
            self.window_s,
            self.hop_s,
        )

    def labelled(self) -> ClipFeatures:
        return self.subset([c for c in range(self.n_clips) if np.all(np.isfinite(self.y[c]))])


def featurise(
    clips: Sequence,
    fps: float = DEFAULT_FPS,
    units: str = "auto",
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
    progress: bool = False,
    desc: str = "features",
) -> ClipFeatures:
    """Window features of clips (corpus ``Clip`` objects: ``.motion``, ``.labels``, ``.name``,
    ``.group``). Clips too short for a window keep their entry but contribute no rows."""
    xs, clip_idx, names, groups, zones, ys, bodies, starts = [], [], [], [], [], [], [], []
    for i, c in enumerate(tqdm(clips, desc, disable=not progress, leave=False)):
        body = to_body(c.motion, fps, units, name=c.name)
        wf = window_features(body, window_s, hop_s)
        xs.append(wf.values)
        clip_idx.append(np.full(len(wf.values), i, dtype=np.int64))
        names.append(c.name)
        groups.append(str(c.group or c.name))
        v, a = c.labels.get("valence"), c.labels.get("arousal")
        labelled = v is not None and a is not None
        ys.append([float(v), float(a)] if labelled else [np.nan, np.nan])
        zones.append(zone_code(level_of(float(v)), level_of(float(a))) if labelled else None)
        bodies.append(body)
        starts.append(wf.starts)
    k = len(FEATURE_NAMES)
    return ClipFeatures(
        np.concatenate(xs) if xs else np.zeros((0, k)),
        np.concatenate(clip_idx) if clip_idx else np.zeros(0, dtype=np.int64),
        names,
        groups,
        zones,
        np.asarray(ys, dtype=np.float64).reshape(-1, 2),
        bodies,
        starts,
        window_s,
        hop_s,
    )


def train_recogniser(table: ClipFeatures, **kwargs: object) -> AffectRecogniser:
    """Fit the recogniser on the labelled windows of ``table``."""
    lab = table.labelled()
    if len(lab.x) == 0:
        raise ConfigError("no labelled windows to train the affect recogniser on")
    rec = AffectRecogniser(
        feature_names=list(FEATURE_NAMES),
        settings={"window_s": table.window_s, "hop_s": table.hop_s, "fps": DEFAULT_FPS},
        **kwargs,
    )
    return rec.fit(lab.x, lab.window_y)


def held_out(table: ClipFeatures, rng: np.random.Generator, n_folds: int = 5) -> HeldOut:
    """Grouped cross-validation of the recogniser on the labelled clips of ``table``."""
    lab = table.labelled()
    return cross_validate(
        lab.x, lab.window_y, lab.window_groups, [lab.names[c] for c in lab.clip], rng, n_folds
    )


def affect_scores(
    true: np.ndarray, pred_values: np.ndarray, pred_levels: np.ndarray
) -> dict[str, object]:
    """Accuracy (plain and balanced), chance, confusion, Spearman and MAE per dimension, and zone
    accuracy, for clip-level true values ``(C, 2)`` against predictions."""
    out: dict[str, object] = {}
    tl = level_of(true)
    for d, dim in enumerate(("valence", "arousal")):
        present = np.unique(tl[:, d])
        out[dim] = {
            "accuracy": M.accuracy(tl[:, d], pred_levels[:, d]),
            "balanced_accuracy": M.balanced_accuracy(tl[:, d], pred_levels[:, d]),
            "chance": 1.0 / len(present) if len(present) else float("nan"),
            "confusion": M.confusion_matrix(tl[:, d], pred_levels[:, d], LEVELS).tolist(),
            "spearman": M.spearman(true[:, d], pred_values[:, d]),
            "mae": M.mae(true[:, d], pred_values[:, d]),
            "n": len(tl),
        }
    tz = [zone_code(*r) for r in tl]
    pz = [zone_code(*r) for r in pred_levels]
    out["zone"] = {"accuracy": M.accuracy(tz, pz), "chance": 1.0 / max(1, len(set(tz)))}
    return out


def held_out_summary(ho: HeldOut) -> dict[str, object]:
    """Clip- and window-level scores of a held-out evaluation."""
    clip = affect_scores(ho.clip_true, ho.clip_values, ho.clip_levels)
    return {"clips": clip, "n_clips": len(ho.clip_ids), "n_windows": len(ho.window_values)}
