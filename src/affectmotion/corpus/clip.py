"""Labelled clips (a motion with its affect and other labels) and their augmented copies."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from affectmotion.affect import zone_of
from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.resample import integer_ratio, resample
from affectmotion.mocap.skeleton import Motion

#: the label of a copy made by :func:`time_scaled`: its playing rate
TIME_SCALE = "time_scale"


@dataclass
class Clip:
    """A motion with its labels.

    ``labels`` holds ``valence`` and ``arousal`` (floats in [-1, 1], or ``None`` when the clip has
    no affect label) and any extra labels (``style``, ``content``, ``dataset``...); ``group`` names
    the take or actor, for splits that keep a group on one side; ``zone`` is derived.
    """

    motion: Motion | PointMotion
    labels: dict[str, float | str | None] = field(default_factory=dict)
    name: str = ""
    group: str = ""

    @property
    def valence(self) -> float | None:
        v = self.labels.get("valence")
        return None if v is None else float(v)

    @property
    def arousal(self) -> float | None:
        a = self.labels.get("arousal")
        return None if a is None else float(a)

    @property
    def labelled(self) -> bool:
        return self.valence is not None and self.arousal is not None

    @property
    def zone(self) -> str | None:
        if not self.labelled:
            return None
        return zone_of(self.valence, self.arousal)

    @property
    def n_frames(self) -> int:
        return self.motion.n_frames


def phase_shifted(clips: Sequence[Clip], fps: float) -> list[Clip]:
    """Every clip at ``fps``; a clip recorded at k times that rate gives k clips, one per start
    frame (``name``, ``name@1`` ... ``name@k-1``, labelled ``phase``, in the clip's group so a
    held-out split keeps them together). Training data augmentation: MoDa's 120 fps takes give
    four times the 30 fps windows."""
    out: list[Clip] = []
    for clip in clips:
        k = integer_ratio(clip.motion, fps) or 1
        group = clip.group or clip.name
        for i in range(k):
            name = clip.name if i == 0 else f"{clip.name}@{i}"
            labels = {**clip.labels, "phase": float(i)} if k > 1 else dict(clip.labels)
            motion = resample(clip.motion, fps, phase=i)
            out.append(replace(clip, motion=motion, labels=labels, name=name, group=group))
    return out


def time_scaled(clips: Sequence[Clip], rates: Sequence[float]) -> list[Clip]:
    """A copy of every clip played ``rate`` times as fast, for each rate (beyond the paper):
    the poses resampled by slerp at ``rate`` source frames per output frame, at the clip's own
    fps, so the walk's cadence and speed scale by ``rate`` and its path stays the same.
    Named ``name@x<rate>``, labelled :data:`TIME_SCALE`, in the clip's group so a held-out split
    keeps them together. Training data augmentation: with rates around 1 each affect state is
    seen at several paces, so a tempo context can move the pace of every state, not only of
    those recorded at several. Point (position) motions are interpolated linearly."""
    bad = [r for r in rates if not (np.isfinite(r) and 0.25 <= r <= 4.0) or r == 1.0]
    if bad:
        raise ConfigError(
            f"time scale {bad[0]:g}: rates must lie in [0.25, 4] and differ from 1 "
            "(the original clips are kept anyway)"
        )
    out: list[Clip] = []
    for rate in rates:
        for clip in clips:
            m = clip.motion
            if m.n_frames < 2:
                continue
            motion = resample(replace(m, fps=m.fps * rate), m.fps)
            out.append(
                replace(
                    clip,
                    motion=motion,
                    labels={**clip.labels, TIME_SCALE: float(rate)},
                    name=f"{clip.name}@x{rate:g}",
                    group=clip.group or clip.name,
                )
            )
    return out
