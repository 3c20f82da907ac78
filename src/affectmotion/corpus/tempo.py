"""The ``tempo`` label (beyond the paper): each clip's walking speed, as a context dimension.

Within one affect zone the takes walk at very different speeds (the two Bandai "not-confident"
takes: 48 and 136 cm/s), so a model conditioned on valence and arousal alone learns several
gaits per state and keeps whichever its seed or history started in: commanded arousal then moves
the speed in steps, and a transition can leave the old gait running. Giving the model the
clip's speed as one more context unit takes that choice away from the history. A caller who
gives only valence and arousal gets the tempo of the training zones, interpolated
(:class:`~affectmotion.affect.AffectTable`); one who gives ``tempo`` sets the pace.

The value is a z-score over the labelled clips' mean walking speeds (0: the corpus average,
+1: one standard deviation faster), so it is on the scale of the affect values whatever the
corpus's length unit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from affectmotion.affect import AffectTable, ContextCoding, level_of
from affectmotion.corpus.clip import TIME_SCALE, Clip, time_scaled
from affectmotion.errors import ConfigError
from affectmotion.mocap.kinematics import walking_speed

TEMPO = "tempo"


@dataclass(frozen=True)
class TempoScale:
    """How tempo values map to walking speed: ``speed = mean + tempo * std`` (units/s)."""

    mean: float
    std: float

    def speed(self, tempo: float | np.ndarray) -> float | np.ndarray:
        return self.mean + np.asarray(tempo) * self.std

    def to_dict(self) -> dict:
        return {"mean": self.mean, "std": self.std}

    @classmethod
    def from_dict(cls, d: dict) -> TempoScale:
        return cls(float(d["mean"]), float(d["std"]))


def clip_speed(clip: Clip) -> float:
    """A clip's mean root ground speed (units/s)."""
    if clip.motion.n_frames < 2:
        raise ConfigError(f"{clip.name or 'clip'}: {clip.motion.n_frames} frame(s), no speed")
    return float(walking_speed(clip.motion).mean())


def add_tempo(clips: Sequence[Clip], scale: TempoScale | None = None) -> TempoScale:
    """Label every clip with its tempo (in place) on ``scale``, by default the scale of the
    affect-labelled clips' speeds; returns the scale."""
    own = [c.name for c in clips if TEMPO in c.labels]
    if own:
        raise ConfigError(
            f"clip {own[0]} already has a {TEMPO!r} label (a corpus column?): the measured tempo "
            "context would replace it; rename that column"
        )
    speeds = {id(c): clip_speed(c) for c in clips}
    if scale is None:
        labelled = np.array([speeds[id(c)] for c in clips if c.labelled])
        if len(labelled) < 2 or labelled.std() <= 0:
            raise ConfigError(
                f"the tempo label needs at least two affect-labelled clips of different "
                f"speeds, got {len(labelled)}"
            )
        scale = TempoScale(float(labelled.mean()), float(labelled.std()))
    for c in clips:
        c.labels[TEMPO] = (speeds[id(c)] - scale.mean) / scale.std
    return scale


def with_copies(
    clips: Sequence[Clip], rates: Sequence[float], tempo: bool
) -> tuple[list[Clip], TempoScale | None]:
    """``clips`` and a copy of each played at every rate (:func:`time_scaled`); with ``tempo``
    all of them labelled on the scale of the recorded clips' speeds (so a copy played faster
    has a higher tempo than its take), and that scale (else None)."""
    copies = time_scaled(clips, [float(r) for r in rates])
    scale = None
    if tempo:
        scale = add_tempo(clips)
        add_tempo(copies, scale)
    return [*clips, *copies], scale


def tempo_table(clips: Sequence[Clip]) -> AffectTable:
    """The mean tempo of each affect zone of ``clips`` (labelled by :func:`add_tempo`), a
    zone without clips filled by the additive fit, bounded by the slowest and the fastest
    clip. Time-scaled copies (:func:`~affectmotion.corpus.clip.time_scaled`) do not count:
    the affect implies the paces that were recorded, and an exaggerated state none slower or
    faster than a recorded take; the copies only teach the model to walk at other paces when
    asked."""
    by_zone: dict[tuple[int, int], list[float]] = {}
    for c in clips:
        if c.labelled and TEMPO in c.labels and TIME_SCALE not in c.labels:
            key = (level_of(c.valence), level_of(c.arousal))
            by_zone.setdefault(key, []).append(float(c.labels[TEMPO]))
    every = [x for xs in by_zone.values() for x in xs]
    if not every:
        raise ConfigError("no recorded affect-labelled clip has a tempo label")
    means = {k: float(np.mean(x)) for k, x in by_zone.items()}
    return AffectTable.from_zone_means(means, min(every), max(every))


def with_tempo_table(coding: ContextCoding, clips: Sequence[Clip]) -> ContextCoding:
    """``coding`` with the tempo implied by the zones of ``clips`` (see :func:`tempo_table`)."""
    return replace(coding, implied={**coding.implied, TEMPO: tempo_table(clips)})


def label_like(
    coding: ContextCoding, stored: Mapping[str, float] | None, clips: Sequence[Clip]
) -> None:
    """Give ``clips`` the tempo labels a model with context ``coding`` was trained with, on its
    own ``stored`` scale (its checkpoint's ``meta.tempo_scale``), if the context has a tempo;
    nothing otherwise."""
    if TEMPO not in coding.names:
        return
    if stored is None:
        raise ConfigError("the model's context has a tempo but its file holds no tempo scale")
    add_tempo(clips, TempoScale.from_dict(stored))
