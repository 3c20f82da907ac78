"""The training entry points; every place that trains a model calls one of these.

- :func:`train`: an FCRBM on recorded clips or a corpus by a
  :class:`~affectmotion.training.config.RunConfig` (copies and tempo labels, held-out split,
  representation, weights, seed windows, CD training, seed vetting) -> a
  :class:`~affectmotion.model.checkpoint.Checkpoint` (``affectmotion train``);
- :func:`resume`: continue a run from its checkpoint file, to the weights an uninterrupted run
  ends with (``affectmotion train --resume``);
- :func:`train_without_zone`: a checkpoint's run again without one affect zone
  (``affectmotion evaluate --holdout-zone``);
- :func:`train_crbm_baseline`: the CRBM without gating on a checkpoint's training clips
  (``affectmotion evaluate --baselines crbm``);
- :func:`vet_again`: a trained checkpoint's seed windows vetted again
  (``affectmotion vet-seeds``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.atomic import check_writable, remove_stale_temps
from affectmotion.corpus import load_corpus
from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError, OutputError
from affectmotion.model.backend import Backend, get_backend
from affectmotion.model.checkpoint import (
    Checkpoint,
    CheckpointMeta,
    TrainState,
    load_checkpoint,
    save_checkpoint,
)
from affectmotion.model.crbm import CRBM, CRBMConfig
from affectmotion.model.fcrbm import FCRBM
from affectmotion.training.clips import (
    coding_of,
    load_clips,
    training_data_of,
    with_movement,
    with_tempo,
    with_training_copies,
    without_tempo,
)
from affectmotion.training.config import RunConfig, stored_config
from affectmotion.training.dataset import PreparedData, checkpoint_training_set, prepare_data
from affectmotion.training.seeds import (
    Vetting,
    recorded_clips,
    seed_candidates,
    with_vetted_seeds,
)
from affectmotion.training.trainer import Trainer

#: where a run's messages go (e.g. a line printer to stderr); None: nowhere
Say = Callable[[str], None] | None


def train(
    clips: Sequence[Clip] | str,
    config: RunConfig | None = None,
    *,
    data_root: str | Path | None = None,
    corpus: str | None = None,
    seed: int | np.random.Generator = 0,
    out: str | Path | None = None,
    log: str | Path | None = None,
    backend: str | Backend | None = None,
    device: str | None = None,
    progress: bool = False,
    say: Say = None,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> Checkpoint:
    """Train an FCRBM on the recorded ``clips`` by ``config`` (default: the paper's settings).

    ``clips`` is a list of clips, or a corpus (a built-in name under ``data_root`` or a
    manifest) loaded at ``data.fps`` (every phase of a faster recording with ``data.phases``);
    ``corpus`` names a list's corpus in ``meta``. The clips get their copies at
    ``data.time_scales`` and, with a tempo context, their tempo labels (in place); the clips
    without every context label are left out; ``data.holdout`` splits off the held-out clips;
    the representation is fitted on the training clips (a manifest's files outside its folder
    need ``allow_outside``, a file listed twice ``allow_duplicates``). The weights come from
    ``seed`` (an int,
    recorded in the checkpoint's config, or a Generator), which then drives the training. With
    ``out`` the checkpoint is written there every ``checkpoint_every`` epochs and at the end,
    with a JSON-lines ``log`` of the epochs if given. At the end the seed windows are vetted
    (``data.vet_seconds``): only those the trained model walks on from are kept."""
    config = config or RunConfig()
    xp = get_backend(backend, device)
    t0 = time.perf_counter()
    if isinstance(clips, str):
        rules = {"allow_outside": allow_outside, "allow_duplicates": allow_duplicates}
        corpus, clips = clips, load_clips(clips, data_root, config.data, progress, **rules)
    clips, scale = with_training_copies(clips, config.data)
    coding = with_movement(coding_of(config), clips)
    prep = prepare_data(clips, coding, config.model.order, holdout=config.data.holdout)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    model = FCRBM.init(config.model.fcrbm(prep.train.n_visible, coding.n_inputs), rng, xp)
    meta = CheckpointMeta(
        corpus=corpus,
        train_clips=prep.train_clips,
        heldout_clips=prep.heldout_clips,
        unlabelled_clips=prep.unlabelled,
        zone_frames=prep.train.zone_counts(),
    )
    if scale is not None:
        meta.tempo_scale = scale.to_dict()
        coding = with_tempo(coding, clips, prep.train_clips)
    meta.prepare_seconds = time.perf_counter() - t0
    record = config.to_dict()
    if not isinstance(seed, np.random.Generator):
        record["seed"] = int(seed)
    template = Checkpoint(
        model=model,
        representation=prep.representation,
        seeds=seed_candidates(prep.train, clips, config.data),
        context=coding,
        config=record,
        meta=meta,
    )
    return _fit(template, prep, clips, config, rng, out=out, log=log, progress=progress, say=say)


def resume(
    checkpoint_path: str | Path,
    *,
    overrides: Mapping[tuple[str, str], object] | None = None,
    corpus: str | None = None,
    data_root: str | Path | None = None,
    log: str | Path | None = None,
    backend: str | Backend | None = None,
    device: str | None = None,
    progress: bool = False,
    say: Say = None,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> Checkpoint:
    """Continue the run in ``checkpoint_path`` (rewritten as it goes) on the clips it was
    trained on, rebuilt from its corpus under ``data_root`` (a manifest by the rules
    ``allow_outside``, ``allow_duplicates``); it ends with the weights of an
    uninterrupted run. ``overrides`` (``{(section, key): value}``) may change ``epochs``,
    ``checkpoint_every`` and ``eval_every``; any other must repeat the run's own value, and
    ``corpus``, if given, its corpus."""
    path = Path(checkpoint_path)
    ckpt = load_checkpoint(path, get_backend(backend, device))
    state = ckpt.train_state
    if state is None:
        raise ConfigError(f"{path}: this checkpoint holds no training state to resume")
    config = stored_config(ckpt.config, str(path)).resumed(overrides or {})
    own = ckpt.meta.corpus
    if corpus and corpus != own:
        raise ConfigError(f"--resume: corpus {corpus!r} differs from {own!r}")
    rules = {"allow_outside": allow_outside, "allow_duplicates": allow_duplicates}
    where = f"--resume {path}"
    clips, prep = training_data_of(ckpt, corpus or own, data_root, config.data, where, **rules)
    template = dataclasses.replace(
        ckpt,
        seeds=seed_candidates(prep.train, clips, config.data),
        config={**config.to_dict(), "seed": int(ckpt.config.get("seed", 0))},
        meta=dataclasses.replace(ckpt.meta, seed_vetting=None),
        train_state=None,
    )
    return _fit(
        template, prep, clips, config, state.make_rng(),
        out=path, log=log, state=state, progress=progress, say=say,
    )  # fmt: skip


def _fit(
    template: Checkpoint,
    prep: PreparedData,
    clips: Sequence[Clip],
    config: RunConfig,
    rng: np.random.Generator,
    *,
    out: str | Path | None,
    log: str | Path | None,
    progress: bool,
    say: Say,
    state: TrainState | None = None,
) -> Checkpoint:
    """Train ``template.model`` on ``prep``, then keep the seed windows it walks on from."""
    cfg, xp = config.train, template.model.xp
    if out is not None:
        check_writable(out)  # a read-only or missing folder fails now, not after training
        stale = remove_stale_temps(out)  # this run is the one writer of ``out``
        if stale and say is not None:
            say(f"removed {len(stale)} stale temporary file(s) of {out} (an interrupted write)")
    if say is not None:
        held = prep.heldout.n_frames if prep.heldout is not None else 0
        say(
            f"training on {prep.train.n_frames} frames of {len(prep.train_clips)} clips "
            f"(D={prep.train.n_visible}, zones {prep.train.zone_counts()}), "
            f"held out {held} frames of {len(prep.heldout_clips)} clips; "
            f"{cfg.epochs} epochs, CD-{cfg.cd_steps}, backend {xp.name}/{xp.device}"
        )
    trainer = Trainer(
        template.model,
        prep.train,
        cfg,
        rng,
        heldout=prep.heldout,
        checkpoint_path=out,
        template=template,
        log_path=log,
        state=state,
        history=template.history if state is not None else (),
        progress=progress,
    )
    new_log = log is not None and not os.path.lexists(log)
    new_folders = [] if log is None else [f for f in Path(log).parents if not os.path.lexists(f)]
    try:
        trainer.run()
        trained = trainer.checkpoint()
        if xp.name != "numpy":  # vetted (and returned) on the CPU, as a loaded checkpoint is
            trained = dataclasses.replace(trained, model=trained.model.to(get_backend("numpy")))
        vetted, vetting = with_vetted_seeds(
            trained, clips, config.data.vet_seconds, progress=progress
        )
        if out is not None:
            save_checkpoint(out, vetted)
    except OutputError:
        if new_log:  # a run that cannot write its output leaves no log of its own behind
            with contextlib.suppress(OSError):
                os.unlink(log)
            for folder in new_folders:  # deepest first; only if empty
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise
    if say is not None:
        for line in vetting.lines():
            say(line)
    return vetted


def train_without_zone(
    checkpoint: Checkpoint,
    clips: Sequence[Clip],
    zone: str,
    rng: np.random.Generator,
    epochs: int | None = None,
    progress: bool = False,
) -> Checkpoint:
    """A new model trained like ``checkpoint`` (its settings, ``epochs`` if given, no held-out
    clips) on ``clips`` minus those of ``zone``. A tempo model's clips are labelled again on the
    kept clips' own tempo scale, and its tempo table is theirs (the zone's tempo from the
    additive fit): nothing of the held-out zone leaks in. ``meta.heldout_zone`` names it."""
    if zone not in ZONES:
        raise ConfigError(f"--holdout-zone: {zone!r} is not a zone code ({', '.join(ZONES)})")
    keep = [c for c in clips if c.zone is not None and c.zone != zone]
    if len(keep) == len([c for c in clips if c.zone is not None]):
        raise ConfigError(f"--holdout-zone {zone}: the corpus has no clip of that zone to hold out")
    if checkpoint.model.kind != "fcrbm":
        raise ConfigError("--holdout-zone retrains the FCRBM; the model given is not one")
    overrides: dict[tuple[str, str], object] = {("data", "holdout"): ["none"]}
    if epochs is not None:
        overrides["train", "epochs"] = int(epochs)
    config = stored_config(checkpoint.config, "the model's config").with_overrides(overrides)
    corpus = checkpoint.meta.corpus
    new = train(without_tempo(keep), config, seed=rng, corpus=corpus, progress=progress)
    return dataclasses.replace(new, meta=dataclasses.replace(new.meta, heldout_zone=zone))


def train_crbm_baseline(
    checkpoint: Checkpoint,
    clips: Sequence[Clip],
    rng: np.random.Generator,
    epochs: int,
    progress: bool = False,
) -> Checkpoint:
    """The CRBM without context gating (context only in the biases), trained by the project's
    Trainer on the checkpoint's training clips with its representation, hidden units, order
    and training settings (``epochs`` epochs), as a checkpoint sharing the model's seeds."""
    data = checkpoint_training_set(checkpoint, clips)
    config = stored_config(checkpoint.config, "the model's config")
    train_config = dataclasses.replace(config.train, epochs=int(epochs))
    ccfg = CRBMConfig(
        n_visible=data.n_visible,
        n_context=checkpoint.context.n_inputs,
        n_hidden=int(checkpoint.model.n_hidden),
        order=int(checkpoint.model.order),
    )
    model = CRBM.init(ccfg, rng)
    Trainer(model, data, train_config, rng, progress=progress).run()
    return dataclasses.replace(
        checkpoint,
        model=model,
        config={**checkpoint.config, "train": train_config.to_dict()},
        meta=dataclasses.replace(checkpoint.meta, baseline="crbm", epochs=int(epochs)),
        train_state=None,
    )


def vet_again(
    checkpoint: Checkpoint,
    *,
    data_root: str | Path | None,
    seconds: float,
    seed_balance: str | None = None,
    where: str = "the model",
    allow_outside: bool = False,
    allow_duplicates: bool = False,
    progress: bool = False,
) -> tuple[Checkpoint, Vetting]:
    """``checkpoint`` (weights unchanged) with the seed windows it walks on from for
    ``seconds``, against its recorded training clips from its corpus under ``data_root``. With
    ``seed_balance`` the candidate windows are chosen again from the training clips (copies
    included), shared equally among the values of that clip label; else its own windows are
    tried. A manifest corpus is read by the rules ``allow_outside``, ``allow_duplicates``;
    ``progress`` shows the vetting's progress bars."""
    rules = {"allow_outside": allow_outside, "allow_duplicates": allow_duplicates}
    corpus = checkpoint.meta.corpus
    names = checkpoint.meta.train_clips
    if not corpus or not names:
        raise ConfigError(f"{where}: the checkpoint does not name its training corpus and clips")
    candidates = None
    if seed_balance is None:
        clips = load_corpus(corpus, data_root, fps=float(checkpoint.representation.fps_), **rules)
    else:
        stored = dict(checkpoint.config.get("data", {}))
        checkpoint = dataclasses.replace(
            checkpoint,
            config={**checkpoint.config, "data": {**stored, "seed_balance": seed_balance}},
        )
        data = stored_config(checkpoint.config, where).data
        clips, prep = training_data_of(checkpoint, corpus, data_root, data, where, **rules)
        candidates = seed_candidates(prep.train, clips, data)
    if seconds > 0 and not recorded_clips(clips, names):
        raise ConfigError(
            f"{where}: corpus {corpus!r} under {data_root}: no recorded clip of the training "
            "set to take the reference from"
        )
    return with_vetted_seeds(checkpoint, clips, seconds, candidates, progress=progress)
