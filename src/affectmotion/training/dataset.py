"""From corpus clips to training sets: the TrainingSet of standardised rows, the held-out split,
the fitted representation.

Held-out split: ``holdout`` is a list of fnmatch patterns matched against clip names and groups,
``["none"]``, or ``["auto"]``: about every tenth group (in name order) goes to the held-out side,
skipping a group whose removal would leave an affect zone with fewer than two training clips or
less than half of its clips (so zones recorded only twice, like Bandai dataset-1's, stay whole).
A group never straddles the split.

A clip needs more frames than the model's order (``order + 1``: one target with its N-frame
past) to add anything to training; shorter labelled clips are refused by :func:`prepare_data`
with one error naming them all (never silently counted as clips that add no frames).
"""

from __future__ import annotations

import fnmatch
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation import Representation
from affectmotion.training.config import DataConfig, ModelConfig


class TrainingSet:
    """Clips of standardised rows with their context, indexed by frames that have N
    predecessors in their own clip.

    ``rows`` (T, D) float32 all clips end to end, ``z`` (T, L) float32 the model context of
    every frame (the coding's offset applied), ``starts`` (n_clips + 1) clip boundaries,
    ``valid`` the row indices usable as targets, ``frame_zone`` the zone index of each."""

    def __init__(
        self,
        rows: np.ndarray,
        z: np.ndarray,
        starts: np.ndarray,
        names: Sequence[str],
        zones: Sequence[str | None],
        order: int,
        coding: ContextCoding,
    ) -> None:
        self.rows = np.ascontiguousarray(rows, dtype=np.float32)
        self.z = np.ascontiguousarray(z, dtype=np.float32)
        self.starts = np.asarray(starts, dtype=np.int64)
        self.names = list(names)
        self.zones = [None if zn is None else str(zn) for zn in zones]
        self.order = int(order)
        self.coding = coding
        if self.rows.ndim != 2 or self.z.shape != (len(self.rows), coding.n_inputs):
            raise ValueError("rows must be (T, D) and z (T, L)")
        valid, clip_of = [], []
        for i in range(len(self.names)):
            s, e = int(self.starts[i]), int(self.starts[i + 1])
            if e - s > self.order:
                valid.append(np.arange(s + self.order, e))
                clip_of.append(np.full(e - s - self.order, i))
        self.valid = np.concatenate(valid) if valid else np.zeros(0, dtype=np.int64)
        self.clip_of = np.concatenate(clip_of) if clip_of else np.zeros(0, dtype=np.int64)
        self.zone_names = sorted({zn or "-" for zn in self.zones})
        zone_index = {zn: i for i, zn in enumerate(self.zone_names)}
        clip_zone = np.array([zone_index[zn or "-"] for zn in self.zones], dtype=np.int64)
        self.frame_zone = clip_zone[self.clip_of] if len(self.clip_of) else self.clip_of
        self._offsets = np.arange(-self.order, 0)

    @classmethod
    def from_clips(
        cls,
        clips: Sequence[tuple[np.ndarray, np.ndarray]],
        names: Sequence[str] | None = None,
        order: int = ModelConfig.order,
        zones: Sequence[str | None] | None = None,
        coding: ContextCoding | None = None,
    ) -> TrainingSet:
        """``clips``: (rows (F_i, D), context (L,) or (F_i, L)) with the context in PUBLIC
        values (valence, arousal in [-1, 1]); the coding adds its offset."""
        if not clips:
            raise ValueError("no training clips")
        L = int(np.asarray(clips[0][1]).shape[-1])
        coding = coding or ContextCoding(names=tuple(f"c{i}" for i in range(L)))
        names = list(names) if names is not None else [f"clip{i}" for i in range(len(clips))]
        zones = list(zones) if zones is not None else [None] * len(clips)
        if not (len(names) == len(zones) == len(clips)):
            raise ValueError("one name and one zone per clip")
        rows, zs, starts = [], [], [0]
        D = None
        for (r, c), name in zip(clips, names, strict=True):
            r = np.asarray(r, dtype=np.float32)
            if r.ndim != 2 or (D is not None and r.shape[1] != D):
                raise ValueError(f"clip {name}: rows of shape {r.shape}, expected (F, {D})")
            D = r.shape[1]
            c = np.asarray(c, dtype=np.float32)
            c = np.broadcast_to(c, (len(r), coding.n_dims)) if c.ndim == 1 else c
            if c.shape != (len(r), coding.n_dims):
                raise ValueError(f"clip {name}: context of shape {c.shape} for {len(r)} frames")
            rows.append(r)
            zs.append(coding.encode(c))
            starts.append(starts[-1] + len(r))
        rows_all, z_all = np.concatenate(rows), np.concatenate(zs)
        return cls(rows_all, z_all, np.array(starts), names, zones, order, coding)

    @property
    def n_frames(self) -> int:
        return len(self.valid)

    @property
    def n_visible(self) -> int:
        return self.rows.shape[1]

    def clip_rows(self, i: int) -> np.ndarray:
        return self.rows[self.starts[i] : self.starts[i + 1]]

    def clip_z(self, i: int) -> np.ndarray:
        return self.z[self.starts[i] : self.starts[i + 1]]

    def batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Target rows ``v`` (B, D), pasts ``p`` (B, N*D, oldest first), contexts ``z`` (B, L)
        for row indices ``idx`` (from ``valid``). Only this batch's past is materialised."""
        idx = np.asarray(idx)
        p = self.rows[idx[:, None] + self._offsets].reshape(len(idx), -1)
        return self.rows[idx], p, self.z[idx]

    def epoch_order(self, rng: np.random.Generator, balance: bool = False) -> np.ndarray:
        """This epoch's target frames in random order (as many as there are valid frames).

        With ``balance`` every zone gets the same share: a zone with few frames is repeated
        (whole shuffled passes, then a partial one), a zone with many is subsampled."""
        n = len(self.valid)
        if not balance or len(self.zone_names) < 2:
            return self.valid[rng.permutation(n)]
        present = [g for g in range(len(self.zone_names)) if np.any(self.frame_zone == g)]
        share = n // len(present)
        parts = []
        for g in present:
            members = self.valid[self.frame_zone == g]
            reps = math.ceil(share / len(members))
            picks = np.concatenate([members[rng.permutation(len(members))] for _ in range(reps)])
            parts.append(picks[:share])
        out = np.concatenate(parts)
        return out[rng.permutation(len(out))]

    def zone_counts(self) -> dict[str, int]:
        return {zn: int(np.sum(self.frame_zone == g)) for g, zn in enumerate(self.zone_names)}

    def eval_indices(self, max_frames: int) -> np.ndarray:
        """Up to ``max_frames`` valid frames spread evenly (deterministic)."""
        if max_frames <= 0 or len(self.valid) <= max_frames:
            return self.valid
        pick = np.linspace(0, len(self.valid) - 1, max_frames).round().astype(np.int64)
        return self.valid[np.unique(pick)]


@dataclass
class PreparedData:
    """The training and held-out sets of a corpus, and the representation fitted on it."""

    train: TrainingSet
    heldout: TrainingSet | None
    representation: Representation
    train_clips: list[str]
    heldout_clips: list[str]
    unlabelled: list[str] = field(default_factory=list)


def _group(clip: Clip) -> str:
    return str(getattr(clip, "group", "") or clip.name)


def _zone(clip: Clip, coding: ContextCoding) -> str:
    z = getattr(clip, "zone", None)
    return str(z) if z else "-".join(f"{x:g}" for x in coding.values_from_labels(clip.labels))


def auto_holdout(clips: Sequence[Clip], coding: ContextCoding, every: int = 10) -> set[str]:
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
    clips: Sequence[Clip], holdout: Sequence[str], coding: ContextCoding
) -> tuple[list[Clip], list[Clip]]:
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
    clips: Sequence[Clip], representation: Representation, coding: ContextCoding, order: int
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
    clips: Sequence[Clip],
    coding: ContextCoding,
    order: int,
    holdout: Sequence[str] = DataConfig.holdout,
    representation: Representation | None = None,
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
    short = [c for c in labelled if c.n_frames <= order]
    if short:
        names = ", ".join(f"{c.motion.source or c.name} ({c.n_frames})" for c in short[:10])
        more = f" and {len(short) - 10} more" if len(short) > 10 else ""
        raise ConfigError(
            f"{len(short)} clip(s) have no more frames than the model's order {order} and "
            f"would add no training frames: {names}{more}; each needs at least {order + 1} "
            "frames at the training frame rate: remove them from the corpus"
        )
    train, held = split_holdout(labelled, holdout, coding)
    if representation is None:
        representation = Representation().fit([c.motion for c in train])
    return PreparedData(
        train=rows_of(train, representation, coding, order),
        heldout=rows_of(held, representation, coding, order) if held else None,
        representation=representation,
        train_clips=[c.name for c in train],
        heldout_clips=[c.name for c in held],
        unlabelled=unlabelled,
    )


def checkpoint_training_set(checkpoint: Checkpoint, clips: Sequence[Clip]) -> TrainingSet:
    """The TrainingSet of a checkpoint's training clips among ``clips`` (all of them if it names
    none), in its representation, coding and order."""
    names = set(checkpoint.meta.train_clips)
    data = clips_set(checkpoint, [c for c in clips if not names or c.name in names])
    if data is None:
        raise ConfigError("none of the checkpoint's training clips is in the corpus given")
    return data


def clips_set(checkpoint: Checkpoint, clips: Sequence[Clip]) -> TrainingSet | None:
    """The TrainingSet of ``clips`` in a checkpoint's representation, coding and order (None
    for no clips)."""
    if not clips:
        return None
    prep = prepare_data(
        clips,
        checkpoint.context,
        int(checkpoint.model.order),
        holdout=["none"],
        representation=checkpoint.representation,
    )
    return prep.train
