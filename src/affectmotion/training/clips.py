"""The clips a run trains on: the corpus at the run's frame rate (every phase of a faster
recording with ``phases``), time-scaled copies (``time_scales``) and, with ``tempo`` among the
context labels, every clip's tempo label and the coding's tempo table; and the clips and
prepared data a checkpoint was trained on, rebuilt from its corpus.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from affectmotion.affect import ContextCoding
from affectmotion.corpus import load_corpus, phase_shifted
from affectmotion.corpus.clip import Clip
from affectmotion.corpus.movement import (
    MOVEMENT,
    add_movement_units,
    corpus_movements,
    expand_context,
    with_movement_table,
)
from affectmotion.corpus.tempo import TEMPO, TempoScale, with_copies, with_tempo_table
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.training.config import DataConfig, RunConfig
from affectmotion.training.dataset import PreparedData, prepare_data


def load_clips(
    corpus: str,
    data_root: str | Path | None,
    data: DataConfig,
    progress: bool = False,
    *,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> list[Clip]:
    """The recorded clips of ``corpus`` at ``data.fps`` (with ``data.phases``, every phase of
    a faster recording); ``allow_outside``, ``allow_duplicates``: a manifest's rules."""
    rules = {"allow_outside": allow_outside, "allow_duplicates": allow_duplicates}
    if data.phases:
        clips = load_corpus(corpus, data_root, fps=None, progress=progress, **rules)
        return phase_shifted(clips, data.fps)
    return load_corpus(corpus, data_root, fps=data.fps, progress=progress, **rules)


def with_training_copies(
    clips: Sequence[Clip], data: DataConfig
) -> tuple[list[Clip], TempoScale | None]:
    """``clips`` and their copies at ``data.time_scales``; with ``tempo`` in ``data.context``
    every one labelled with its tempo (in place) on the recorded clips' scale (so a copy played
    faster gets a higher tempo than its take), and that scale (else None). With ``movement``
    in ``data.context`` every one also gets its one-hot movement units (in place)."""
    out, scale = with_copies(clips, data.time_scales, TEMPO in data.context)
    if MOVEMENT in data.context:
        add_movement_units(out, corpus_movements(out))
    return out, scale


def without_tempo(clips: Sequence[Clip]) -> list[Clip]:
    """Copies of ``clips`` without their tempo labels (to measure them again on other clips)."""
    return [
        dataclasses.replace(c, labels={k: x for k, x in c.labels.items() if k != TEMPO})
        for c in clips
    ]


def coding_of(config: RunConfig) -> ContextCoding:
    """The context coding a run's config asks for (its tempo table still to be filled in)."""
    return ContextCoding(names=config.data.context, constant=config.model.context_constant)


def with_movement(coding: ContextCoding, clips: Sequence[Clip]) -> ContextCoding:
    """``coding`` with its ``movement`` name replaced by one implied unit per movement type of
    ``clips`` (``walk`` the default where they have it); ``coding`` itself without one."""
    if MOVEMENT not in coding.names:
        return coding
    names = expand_context(coding.names, corpus_movements(clips))
    return with_movement_table(dataclasses.replace(coding, names=names))


def with_tempo(
    coding: ContextCoding, clips: Sequence[Clip], train_clips: Sequence[str]
) -> ContextCoding:
    """``coding`` with the tempo implied by the zones of the training clips among ``clips``."""
    names = set(train_clips)
    return with_tempo_table(coding, [c for c in clips if c.name in names])


def training_data_of(
    checkpoint: Checkpoint,
    corpus: str,
    data_root: str | Path | None,
    data: DataConfig,
    where: str,
    *,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> tuple[list[Clip], PreparedData]:
    """The clips (copies included) and prepared data ``checkpoint`` was trained on, rebuilt
    from ``corpus`` by ``data`` with its representation and held-out split; refused (naming
    ``where``) when the corpus no longer has those clips. ``allow_outside``,
    ``allow_duplicates``: a manifest's rules."""
    rules = {"allow_outside": allow_outside, "allow_duplicates": allow_duplicates}
    clips, _scale = with_training_copies(load_clips(corpus, data_root, data, **rules), data)
    prep = prepare_data(
        clips,
        checkpoint.context,
        int(checkpoint.model.order),
        holdout=list(checkpoint.meta.heldout_clips) or ["none"],
        representation=checkpoint.representation,
    )
    if prep.train_clips != list(checkpoint.meta.train_clips):
        raise ConfigError(f"{where}: corpus {corpus!r} no longer has the clips it was trained on")
    return clips, prep
