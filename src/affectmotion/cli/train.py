"""``affectmotion train``: fit the representation and train an FCRBM on a corpus.

    affectmotion train --corpus bandai-walk --data DIR --out model.npz [--config paper]
        [--epochs N] [--hidden 400 --factors 300 --order 6 --cd-steps k] [--resume]
        [--seed S] [--device cpu|cuda] [--fps 30] [--holdout auto|none|PATTERN...]
        [--balance/--no-balance] [--phases] [--context-constant] [--time-scale R ...]

Settings come from a TOML config (``paper`` by default, ``small`` for smoke runs, or a file);
flags override it. The model file is a checkpoint written every ``checkpoint_every`` epochs;
``--resume`` continues an interrupted run from it and ends with the same weights as an
uninterrupted run. A JSON-lines log (one line per epoch) goes next to it. At the end the seed
windows are vetted (:mod:`affectmotion.training.vetting`, ``[data] vet_seconds``): only those
the trained model walks on from are kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from affectmotion.cli.argtypes import non_negative_float as _non_negative_float
from affectmotion.cli.argtypes import non_negative_int as _non_negative_int
from affectmotion.cli.argtypes import positive_float as _positive_float
from affectmotion.cli.argtypes import positive_int as _positive_int
from affectmotion.errors import ConfigError

# flag -> (section, key) in the config
_OVERRIDES = {
    "hidden": ("model", "n_hidden"),
    "factors": ("model", "n_factors"),
    "order": ("model", "order"),
    "learn_R": ("model", "learn_R"),
    "context_constant": ("model", "context_constant"),
    "features": ("model", "n_features"),
    "epochs": ("train", "epochs"),
    "cd_steps": ("train", "cd_steps"),
    "batch_size": ("train", "batch_size"),
    "balance": ("train", "balance"),
    "past_noise": ("train", "past_noise_std"),
    "context_noise": ("train", "context_noise_std"),
    "checkpoint_every": ("train", "checkpoint_every"),
    "eval_every": ("train", "eval_every"),
    "fps": ("data", "fps"),
    "phases": ("data", "phases"),
    "holdout": ("data", "holdout"),
    "context": ("data", "context"),
    "time_scale": ("data", "time_scales"),
    "seed_balance": ("data", "seed_balance"),
}


def _load_clips(corpus: str, data: str | None, options: dict, progress: bool) -> tuple:
    """The corpus at the run's fps (with ``phases``, every phase of a faster recording; with
    ``time_scales``, a copy of every clip at each of those playing rates), and with ``tempo``
    among the context labels every clip labelled with its tempo and the tempo's scale (else
    None). The scale is the recorded clips', so a copy played faster gets a higher tempo."""
    from affectmotion.corpus import load_corpus, phase_shifted
    from affectmotion.corpus.tempo import TEMPO, with_copies

    fps = float(options.get("fps", 30.0))
    if options.get("phases"):
        clips = phase_shifted(load_corpus(corpus, data, fps=None, progress=progress), fps)
    else:
        clips = load_corpus(corpus, data, fps=fps, progress=progress)
    rates = options.get("time_scales") or ()
    return with_copies(clips, rates, TEMPO in options.get("context", ()))


def training_data_of(
    ckpt: Any, corpus: str, data: str | None, options: dict, where: str
) -> tuple[list, Any]:
    """The clips (copies included) and prepared data a checkpoint was trained on, rebuilt from
    its corpus with its representation and held-out split; refused (naming ``where``) when
    the corpus no longer has those clips."""
    from affectmotion.training.dataset import prepare_data

    clips, _scale = _load_clips(corpus, data, options, False)
    prep = prepare_data(
        clips,
        ckpt.context,
        int(ckpt.model.config.order),
        holdout=list(ckpt.meta.get("heldout_clips", [])) or ["none"],
        representation=ckpt.representation,
    )
    if prep.train_clips != list(ckpt.meta.get("train_clips", [])):
        raise ConfigError(f"{where}: corpus {corpus!r} no longer has the clips it was trained on")
    return clips, prep


def _with_tempo(coding: Any, clips: list, train_clips: list[str], scale: Any, meta: dict) -> Any:
    """The coding with the tempo implied by the training clips' zones, and the speed scale in
    ``meta``; the coding unchanged without a tempo dimension."""
    from affectmotion.corpus.tempo import with_tempo_table

    if scale is None:
        return coding
    names = set(train_clips)
    meta["tempo_scale"] = scale.to_dict()
    return with_tempo_table(coding, [c for c in clips if c.name in names])


def _vet_seeds(out: Path, prep: Any, clips: list, run: Any, progress: bool) -> None:
    """Keep the seed windows the trained model walks on from (all of each zone's candidates
    tried again, also after ``--resume``), in the checkpoint at ``out``."""
    from affectmotion.model.checkpoint import load_checkpoint, save_checkpoint
    from affectmotion.training.dataset import seed_candidates
    from affectmotion.training.vetting import with_vetted_seeds

    candidates = seed_candidates(prep.train, clips, run.data)
    ckpt, vetting = with_vetted_seeds(load_checkpoint(out), clips, candidates)
    save_checkpoint(out, ckpt)
    if progress:
        for line in vetting.lines():
            print(line, file=sys.stderr)


def _explicit(args: argparse.Namespace) -> dict[tuple[str, str], Any]:
    out = {}
    for flag, where in _OVERRIDES.items():
        value = getattr(args, flag, None)
        if value is not None:
            out[where] = value
    return out


def _run_config(args: argparse.Namespace) -> Any:
    from affectmotion.training.trainer import RunConfig, TrainConfig, load_config

    base = load_config(args.config or "paper")
    model, train, data = dict(base.model), base.train.to_dict(), dict(base.data)
    sections = {"model": model, "train": train, "data": data}
    for (section, key), value in _explicit(args).items():
        sections[section][key] = value
    return RunConfig(model=model, train=TrainConfig.from_dict(train), data=data)


def _log_path(args: argparse.Namespace, out: Path) -> Path:
    if args.log:
        return Path(args.log)
    return out.with_name(out.stem + ".log.jsonl")


def _check_resume_overrides(args: argparse.Namespace, stored: dict) -> None:
    """On --resume only --epochs (and bookkeeping) may change; the rest must match."""
    allowed = {("train", "epochs"), ("train", "checkpoint_every"), ("train", "eval_every")}
    for (section, key), value in _explicit(args).items():
        if (section, key) in allowed:
            continue
        old = stored.get(section, {}).get(key)
        if old != value and not (isinstance(old, list) and list(value) == old):
            raise ConfigError(
                f"--resume: {key}={value!r} differs from the run being resumed ({key}={old!r})"
            )


def cmd_train(args: argparse.Namespace) -> int:
    from affectmotion.affect import ContextCoding
    from affectmotion.model.backend import get_backend
    from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
    from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
    from affectmotion.training.dataset import prepare_data, seed_candidates
    from affectmotion.training.trainer import RunConfig, TrainConfig, Trainer

    out = Path(args.out)
    backend = get_backend(args.backend, args.device)
    progress = not args.quiet
    state = None
    history: list[dict] = []
    if args.resume:
        ckpt = load_checkpoint(out, backend)
        if ckpt.train_state is None:
            raise ConfigError(f"{out}: this checkpoint holds no training state to resume")
        stored = ckpt.config
        _check_resume_overrides(args, stored)
        train_cfg = dict(stored["train"])
        for key in ("epochs", "checkpoint_every", "eval_every"):
            if getattr(args, key, None) is not None:
                train_cfg[key] = getattr(args, key)
        run = RunConfig(
            model=dict(stored["model"]),
            train=TrainConfig.from_dict(train_cfg),
            data=dict(stored["data"]),
        )
        corpus = args.corpus or ckpt.meta.get("corpus")
        if args.corpus and args.corpus != ckpt.meta.get("corpus"):
            raise ConfigError(
                f"--resume: corpus {args.corpus!r} differs from {ckpt.meta.get('corpus')!r}"
            )
        seed = int(stored.get("seed", 0))
        coding = ckpt.context
        clips, prep = training_data_of(ckpt, corpus, args.data, run.data, f"--resume {out}")
        model = ckpt.model
        state = ckpt.train_state
        history = ckpt.history
        template = dataclasses.replace(ckpt, train_state=None)
        train_rng = state.make_rng()
    else:
        if not args.corpus:
            raise ConfigError("--corpus NAME is required (unless --resume)")
        if out.exists() and not args.force:
            raise ConfigError(
                f"{out} exists: pass --resume to continue that run or --force to overwrite it"
            )
        run = _run_config(args)
        seed = int(args.seed if args.seed is not None else 0)
        corpus = args.corpus
        names = tuple(run.data.get("context", ["valence", "arousal"]))
        coding = ContextCoding(names=names, constant=bool(run.model.get("context_constant", False)))
        t0 = time.perf_counter()
        clips, scale = _load_clips(corpus, args.data, run.data, progress)
        order = int(run.model.get("order", 6))
        prep = prepare_data(clips, coding, order, holdout=run.data.get("holdout", ["auto"]))
        rng = np.random.default_rng(seed)
        mcfg = FCRBMConfig(
            n_visible=prep.train.n_visible,
            n_context=coding.n_inputs,
            n_hidden=int(run.model.get("n_hidden", 400)),
            n_factors=int(run.model.get("n_factors", 300)),
            order=order,
            learn_R=bool(run.model.get("learn_R", False)),
            n_features=run.model.get("n_features"),
        )
        model = FCRBM.init(mcfg, rng, backend)
        seeds = seed_candidates(prep.train, clips, run.data)
        meta = {
            "corpus": corpus,
            "train_clips": prep.train_clips,
            "heldout_clips": prep.heldout_clips,
            "unlabelled_clips": prep.unlabelled,
            "zone_frames": prep.train.zone_counts(),
        }
        coding = _with_tempo(coding, clips, prep.train_clips, scale, meta)
        meta["prepare_seconds"] = time.perf_counter() - t0
        template = Checkpoint(
            model=model,
            representation=prep.representation,
            seeds=seeds,
            context=coding,
            config={**run.to_dict(), "seed": seed},
            meta=meta,
        )
        state = None
        # the Trainer continues with the generator that initialised the weights
        train_rng = rng
    cfg: TrainConfig = run.train
    if progress:
        held = prep.heldout.n_frames if prep.heldout is not None else 0
        print(
            f"training on {prep.train.n_frames} frames of {len(prep.train_clips)} clips "
            f"(D={prep.train.n_visible}, zones {prep.train.zone_counts()}), "
            f"held out {held} frames of {len(prep.heldout_clips)} clips; "
            f"{cfg.epochs} epochs, CD-{cfg.cd_steps}, backend {backend.name}/{backend.device}",
            file=sys.stderr,
        )
    trainer = Trainer(
        model,
        prep.train,
        cfg,
        train_rng,
        heldout=prep.heldout,
        checkpoint_path=out,
        template=template,
        log_path=_log_path(args, out),
        state=state,
        history=history,
        progress=progress,
    )
    result = trainer.run()
    _vet_seeds(out, prep, clips, run, progress)
    last = result.history[-1] if result.history else {}
    summary = f"{out}: {result.epochs_done} epochs"
    if "recon_error" in last:
        summary += f", reconstruction error {last['recon_error']:.4f}"
    evals = [h for h in result.history if "heldout_one_step" in h]
    if evals:
        e = evals[-1]
        summary += (
            f", held-out one-step error {e['heldout_one_step']:.4f} "
            f"(repeat-last {e['heldout_repeat_last']:.4f}, epoch {e['epoch']})"
        )
    print(summary)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train an FCRBM on a corpus",
        description="Fit the representation on a corpus and train an FCRBM by contrastive "
        "divergence. Settings come from --config (default: the paper's, 'paper'; 'small' for "
        "quick runs; or a TOML file); flags override them. The model file is a checkpoint, "
        "rewritten every checkpoint_every epochs; --resume continues an interrupted run.",
    )
    p.add_argument("--corpus", metavar="NAME", help="bandai-walk, bandai-all, moda-bvh, ...")
    p.add_argument("--data", metavar="DIR", default=None, help="data root")
    p.add_argument("--out", metavar="MODEL", required=True, help="checkpoint file to write")
    p.add_argument(
        "--config", metavar="FILE", default=None, help="paper (default), small, or a .toml"
    )
    p.add_argument("--epochs", type=_non_negative_int, default=None)
    p.add_argument("--hidden", type=_positive_int, default=None, help="hidden units H")
    p.add_argument("--factors", type=_positive_int, default=None, help="factors F")
    p.add_argument("--order", type=_positive_int, default=None, help="past frames N")
    p.add_argument("--cd-steps", dest="cd_steps", type=_positive_int, default=None)
    p.add_argument("--batch-size", dest="batch_size", type=_positive_int, default=None)
    p.add_argument(
        "--learn-R",
        dest="learn_R",
        action="store_true",
        default=None,
        help="learn features y = z R instead of y = z",
    )
    p.add_argument("--features", type=_positive_int, default=None, help="Fy with --learn-R")
    p.add_argument(
        "--context-constant",
        dest="context_constant",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="append a context unit fixed at 1, so the factor gates are affine in the affect "
        "instead of proportional to it (beyond the paper; default off)",
    )
    p.add_argument(
        "--past-noise",
        dest="past_noise",
        type=_non_negative_float,
        default=None,
        help="std of the noise added to the past in training (paper: 1)",
    )
    p.add_argument(
        "--context-noise",
        dest="context_noise",
        type=_non_negative_float,
        default=None,
        help="std of the noise added to each window's context in training (beyond the paper; "
        "default 0)",
    )
    p.add_argument("--checkpoint-every", dest="checkpoint_every", type=_non_negative_int)
    p.add_argument("--eval-every", dest="eval_every", type=_non_negative_int)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N")
    p.add_argument(
        "--backend",
        choices=["numpy", "torch"],
        default=None,
        help="numpy (default on cpu) or torch (implied by --device cuda)",
    )
    p.add_argument("--fps", type=_positive_float, default=None, help="resample to this rate")
    p.add_argument(
        "--phases",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a clip recorded at k times --fps gives k training clips, one per start frame "
        "(default off)",
    )
    p.add_argument(
        "--holdout",
        nargs="+",
        metavar="PATTERN",
        default=None,
        help="held-out clips: auto (default), none, or clip-name/group patterns",
    )
    p.add_argument(
        "--context",
        nargs="+",
        metavar="LABEL",
        default=None,
        help="context labels (default: valence arousal); 'tempo' adds each clip's walking "
        "speed, which generation then takes from the affect unless it is given (beyond the "
        "paper)",
    )
    p.add_argument(
        "--seed-balance",
        metavar="LABEL",
        default=None,
        help="share each zone's seed windows equally among the values of this clip label "
        "(a manifest column such as actor; the configs: dataset, the Bandai recording set; "
        "'' for none)",
    )
    p.add_argument(
        "--time-scale",
        dest="time_scale",
        nargs="+",
        type=_positive_float,
        metavar="RATE",
        default=None,
        help="also train on a copy of every clip played RATE times as fast, for each RATE "
        "(e.g. 0.8 1.2; with the tempo context each state is then seen at several paces; "
        "beyond the paper, default none)",
    )
    p.add_argument(
        "--balance",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="give every affect zone the same share of an epoch (default on)",
    )
    p.add_argument(
        "--log", metavar="FILE", default=None, help="JSON-lines log (default MODEL.log.jsonl)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary on stderr")
    p.set_defaults(func=cmd_train)
