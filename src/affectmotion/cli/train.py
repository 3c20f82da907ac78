"""``affectmotion train``: fit the representation and train an FCRBM on a corpus.

    affectmotion train --corpus bandai-walk --data DIR --out model.npz [--config paper]
        [--epochs N] [--hidden 400 --factors 300 --order 6 --cd-steps k] [--resume]
        [--seed S] [--device cpu|cuda] [--fps 30] [--holdout auto|none|PATTERN...]
        [--balance/--no-balance] [--phases] [--context-constant] [--time-scale R ...]

Settings come from a TOML config (``paper`` by default, ``small`` for smoke runs, or a file);
flags override it. The model file is a checkpoint written every ``checkpoint_every`` epochs;
``--resume`` continues an interrupted run from it and ends with the same weights as an
uninterrupted run. A JSON-lines log (one line per epoch) goes next to it. At the end the seed
windows are vetted (:mod:`affectmotion.training.seeds`, ``[data] vet_seconds``): only those
the trained model walks on from are kept. The work is :func:`affectmotion.training.train` and
:func:`affectmotion.training.resume`; this module only reads the flags.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from affectmotion.cli import common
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


def _explicit(args: argparse.Namespace) -> dict[tuple[str, str], object]:
    """The config settings the flags given set."""
    out = {}
    for flag, where in _OVERRIDES.items():
        value = getattr(args, flag, None)
        if value is not None:
            out[where] = value
    return out


def _say(line: str) -> None:
    print(line, file=sys.stderr)


def cmd_train(args: argparse.Namespace) -> int:
    from affectmotion.training import load_config, resume, train
    from affectmotion.training.config import DEFAULT_CONFIG

    out = Path(args.out)
    progress = not args.quiet
    log = Path(args.log) if args.log else out.with_name(out.stem + ".log.jsonl")
    run = {"data_root": args.data, "log": log, "backend": args.backend, "device": args.device}
    run |= {"progress": progress, "say": _say if progress else None}
    run |= common.options(args, "allow_outside", "allow_duplicates")
    if args.resume:
        ckpt = resume(out, overrides=_explicit(args), corpus=args.corpus, **run)
    else:
        if not args.corpus:
            raise ConfigError("--corpus NAME is required (unless --resume)")
        if out.exists() and not args.force:
            raise ConfigError(
                f"{out} exists: pass --resume to continue that run or --force to overwrite it"
            )
        config = load_config(args.config or DEFAULT_CONFIG).with_overrides(_explicit(args))
        if args.seed is not None:
            run["seed"] = args.seed
        ckpt = train(args.corpus, config, out=out, **run)
    history = ckpt.history
    last = history[-1] if history else {}
    summary = f"{out}: {len(history)} epochs"
    if "recon_error" in last:
        summary += f", reconstruction error {last['recon_error']:.4f}"
    evals = [h for h in history if "heldout_one_step" in h]
    if evals:
        e = evals[-1]
        summary += (
            f", held-out one-step error {e['heldout_one_step']:.4f} "
            f"(repeat-last {e['heldout_repeat_last']:.4f}, epoch {e['epoch']})"
        )
    print(summary)
    return 0


DESCRIPTION = (
    "Fit the representation on a corpus and train an FCRBM by contrastive divergence. Settings "
    "come from --config (default: the paper's, 'paper'; 'small' for quick runs; or a TOML "
    "file); flags override them. The model file is a checkpoint, rewritten every "
    "checkpoint_every epochs; --resume continues an interrupted run."
)


def register(subparsers: common.Subparsers) -> None:
    help_ = "train an FCRBM on a corpus"
    p = common.add_command(subparsers, "train", cmd_train, help=help_, description=DESCRIPTION)
    p.add_argument("--corpus", metavar="NAME", help="bandai-walk, bandai-all, moda-bvh, ...")
    common.add_data_option(p)
    common.add_manifest_options(p)
    common.add_out_option(p, "checkpoint file to write", metavar="MODEL")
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
    common.add_seed_option(p, None, "random seed (default 0)")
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
    common.add_quiet_option(p, "no progress bar or summary on stderr")
