"""The features table of a set of clips: one row per window, with each window's clip, and each
clip's name, group (take or file), labels and zone.

:func:`featurise` turns clips (corpus :class:`~affectmotion.corpus.Clip` objects, generated clips,
or anything with a motion, labels, a name and a group) into a :class:`ClipFeatures` table. Clips
too short for a window keep their entry but contribute no rows; clips whose positions are not
finite (a diverged generation) are left out and listed in ``invalid``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from tqdm import tqdm

from affectmotion.affect import zone_of
from affectmotion.errors import ConfigError
from affectmotion.evaluate.body import DEFAULT_FPS, Body, body_coordinates, to_body
from affectmotion.evaluate.features import FEATURE_NAMES, HOP_S, WINDOW_S, window_features
from affectmotion.evaluate.roles import RoleNotFoundError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion


class LabelledMotion(Protocol):
    """What :func:`featurise` reads of a clip (a corpus ``Clip`` is one)."""

    @property
    def motion(self) -> Motion | PointMotion: ...

    @property
    def labels(self) -> Mapping[str, object]: ...

    @property
    def name(self) -> str: ...

    @property
    def group(self) -> str | None: ...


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
    invalid: list[str] = field(default_factory=list)
    invalid_zones: list[str | None] = field(default_factory=list)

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
            list(self.invalid),
            list(self.invalid_zones),
        )

    def labelled(self) -> ClipFeatures:
        return self.subset([c for c in range(self.n_clips) if np.all(np.isfinite(self.y[c]))])


def featurise(
    clips: Sequence[LabelledMotion],
    fps: float = DEFAULT_FPS,
    units: str = "auto",
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
    progress: bool = False,
    desc: str = "features",
) -> ClipFeatures:
    """Window features of clips (``.motion``, ``.labels``, ``.name``, ``.group``: see
    :class:`LabelledMotion`). Clips too short for a window keep their entry but contribute no
    rows; clips with non-finite positions (a diverged generation) are left out and listed in
    ``invalid``."""
    xs, clip_idx, names, groups, zones, ys, bodies, starts = [], [], [], [], [], [], [], []
    invalid, invalid_zones = [], []
    for c in tqdm(clips, desc, disable=not progress, leave=False):
        try:
            body = to_body(c.motion, fps, units, name=c.name)
            broken = not np.all(np.isfinite(body.positions)) or np.abs(body.positions).max() > 1e6
        except RoleNotFoundError as exc:  # say which clip (a file's group is its path)
            raise RoleNotFoundError(f"{c.group or c.name}: {exc}") from None
        except ConfigError:  # no finite frame at all: the size (and unit) is undefined
            broken = True
        if broken:
            invalid.append(c.name)
            v, a = c.labels.get("valence"), c.labels.get("arousal")
            ok = v is not None and a is not None
            invalid_zones.append(zone_of(float(v), float(a)) if ok else None)
            continue
        wf = window_features(body, window_s, hop_s)
        xs.append(wf.values)
        clip_idx.append(np.full(len(wf.values), len(names), dtype=np.int64))
        names.append(c.name)
        groups.append(str(c.group or c.name))
        v, a = c.labels.get("valence"), c.labels.get("arousal")
        labelled = v is not None and a is not None
        ys.append([float(v), float(a)] if labelled else [np.nan, np.nan])
        zones.append(zone_of(float(v), float(a)) if labelled else None)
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
        invalid,
        invalid_zones,
    )


def window_coordinates(table: ClipFeatures) -> tuple[np.ndarray, np.ndarray]:
    """``(W, T, D)`` body-frame role coordinates of every full-length window (for NPSS), and
    the clip of each."""
    win = round(table.window_s * DEFAULT_FPS)
    out, clip = [], []
    for c in range(table.n_clips):
        body = table.bodies[c]
        if body.n_frames < win:
            continue
        coords = body_coordinates(body).reshape(body.n_frames, -1)
        for s in table.starts[c]:
            if s + win <= body.n_frames:
                out.append(coords[s : s + win])
                clip.append(c)
    if not out:
        return np.zeros((0, win, 0)), np.zeros(0, dtype=np.int64)
    return np.asarray(out), np.asarray(clip, dtype=np.int64)
