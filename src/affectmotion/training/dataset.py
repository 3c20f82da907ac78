"""From corpus clips to training sets: labelled clips, the held-out split, the fitted
representation, standardised rows with their context, the seed windows.

Held-out split: ``holdout`` is a list of fnmatch patterns matched against clip names and groups,
``["none"]``, or ``["auto"]``: about every tenth group (in name order) goes to the held-out side,
skipping a group whose removal would leave an affect zone with fewer than two training clips or
less than half of its clips (so zones recorded only twice, like Bandai dataset-1's, stay whole).
A group never straddles the split.
"""

from __future__ import annotations

import fnmatch
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from affectmotion.affect import ContextCoding
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import SeedSet
from affectmotion.training.trainer import TrainingSet


@dataclass
class PreparedData:
    """The training and held-out sets of a corpus, and the representation fitted on it."""

    train: TrainingSet
    heldout: TrainingSet | None
    representation: Any
    train_clips: list[str]
    heldout_clips: list[str]
    unlabelled: list[str] = field(default_factory=list)


def _group(clip: Any) -> str:
    return str(getattr(clip, "group", "") or clip.name)


def _zone(clip: Any, coding: ContextCoding) -> str:
    z = getattr(clip, "zone", None)
    return str(z) if z else "-".join(f"{x:g}" for x in coding.values_from_labels(clip.labels))


def auto_holdout(clips: Sequence[Any], coding: ContextCoding, every: int = 10) -> set[str]:
    """Names of the clips in the automatically held-out groups (see the module docstring)."""
    groups = sorted({_group(c) for c in clips})
    zone_total = Counter(_zone(c, coding) for c in clips)
    remaining = Counter(zone_total)
    held: set[str] = set()
    for i, g in enumerate(groups):
        if i % every != every - 1:
            continue
        members = [c for c in clips if _group(c) == g]
        loss = Counter(_zone(c, coding) for c in members)
        ok = all(
            remaining[z] - n >= 2 and remaining[z] - n >= zone_total[z] / 2 for z, n in loss.items()
        )
        if ok:
            remaining -= loss
            held.update(c.name for c in members)
    return held


def split_holdout(
    clips: Sequence[Any], holdout: Sequence[str], coding: ContextCoding
) -> tuple[list[Any], list[Any]]:
    """(training clips, held-out clips) for a holdout spec (patterns, "auto" or "none")."""
    spec = [str(s) for s in holdout] or ["none"]
    if spec == ["none"]:
        return list(clips), []
    if spec == ["auto"]:
        names = auto_holdout(clips, coding)
    else:
        names = {
            c.name
            for c in clips
            if any(fnmatch.fnmatch(c.name, p) or fnmatch.fnmatch(_group(c), p) for p in spec)
        }
        if not names:
            raise ConfigError(f"--holdout {' '.join(spec)} matches no clip name or group")
        groups = {_group(c) for c in clips if c.name in names}
        names = {c.name for c in clips if _group(c) in groups}  # whole groups only
    train = [c for c in clips if c.name not in names]
    held = [c for c in clips if c.name in names]
    if not train:
        raise ConfigError(f"--holdout {' '.join(spec)} leaves no training clips")
    return train, held


def rows_of(
    clips: Sequence[Any], representation: Any, coding: ContextCoding, order: int
) -> TrainingSet:
    """A TrainingSet of clips transformed by a fitted representation."""
    data = [
        (representation.transform(c.motion), coding.values_from_labels(c.labels, c.name))
        for c in clips
    ]
    return TrainingSet.from_clips(
        data,
        names=[c.name for c in clips],
        order=order,
        zones=[getattr(c, "zone", None) for c in clips],
        coding=coding,
    )


def prepare_data(
    clips: Sequence[Any],
    coding: ContextCoding,
    order: int,
    holdout: Sequence[str] = ("auto",),
    representation: Any = None,
) -> PreparedData:
    """Keep the clips that carry every context label, split off the held-out clips, fit the
    representation on the training clips (unless one is given) and transform both sides."""
    labelled = [c for c in clips if coding.has_labels(c.labels)]
    unlabelled = [c.name for c in clips if not coding.has_labels(c.labels)]
    if not labelled:
        raise ConfigError(
            f"no clip has the context label(s) {', '.join(coding.names)} "
            f"({len(clips)} clips without them)"
        )
    train, held = split_holdout(labelled, holdout, coding)
    if representation is None:
        from affectmotion.representation import Representation

        representation = Representation().fit([c.motion for c in train])
    return PreparedData(
        train=rows_of(train, representation, coding, order),
        heldout=rows_of(held, representation, coding, order) if held else None,
        representation=representation,
        train_clips=[c.name for c in train],
        heldout_clips=[c.name for c in held],
        unlabelled=unlabelled,
    )


def seed_candidates(
    train: TrainingSet, clips: Sequence[Any], data: Mapping[str, Any]
) -> dict[str, SeedSet]:
    """The seed windows of a training set by a run's ``[data]`` settings: ``seeds_per_zone``
    per zone (default 16), shared equally among the values of the clip label named by
    ``seed_balance`` (e.g. ``dataset``: each recording set seeds a zone as often; empty or
    absent: no balance)."""
    label = str(data.get("seed_balance", "") or "")
    sets = {c.name: c.labels.get(label) for c in clips} if label else None
    return train.seed_windows(int(data.get("seeds_per_zone", 16)), sets)
