"""``affectmotion evaluate``: score a model, or any set of motion files, against the recordings.

    affectmotion evaluate --model M [--corpus NAME] [--data DIR] --out DIR [--seed S]
        [--clips-per-zone N] [--seconds T] [--holdout-zone Z] [--baselines LIST] [--crbm CKPT]
        [--mlp CKPT]
    affectmotion evaluate --files A/*.bvh [B/*.csv ...] [--labels labels.csv] [--corpus NAME]
        [--data DIR] --out DIR [--seed S]
    affectmotion evaluate --model M --movements [TYPE ...] [--corpus NAME] [--data DIR] --out DIR
        [--seed S] [--clips-per-zone N] [--seconds T] [--transitions N]

Both write ``report.json`` and a self-contained ``report.html`` in ``--out``, plus the affect
recogniser (``recogniser.npz``, reusable with ``--recogniser``): see
:mod:`affectmotion.evaluate.protocols`, which does the work (the generation options left out
take its defaults); ``--movements``, a model with a movement context per movement type and
zone: :mod:`affectmotion.evaluate.movement_protocol`.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from affectmotion.atomic import check_writable
from affectmotion.cli import common
from affectmotion.cli.argtypes import positive_float as _positive_float
from affectmotion.cli.argtypes import positive_int as _positive_int
from affectmotion.errors import ConfigError
from affectmotion.generate.smoothing import KINDS as SMOOTHING_KINDS

if TYPE_CHECKING:
    from affectmotion.evaluate.protocols import GenerationSettings


def _expand(patterns: list[str]) -> list[Path]:
    """Paths as given; a pattern the shell did not expand is globbed here."""
    out: list[Path] = []
    for p in patterns:
        if Path(p).exists():
            out.append(Path(p))
            continue
        hits = sorted(glob.glob(p))
        if not hits:
            raise ConfigError(f"--files: no file matches {p!r}")
        out += [Path(h) for h in hits]
    return out


def _generation(args: argparse.Namespace) -> GenerationSettings:
    """The generation settings the options give (the library's defaults for the others)."""
    from affectmotion.evaluate.protocols import GenerationSettings

    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(GenerationSettings)
        if getattr(args, f.name) is not None
    }
    if args.baselines is not None:
        given["baselines"] = tuple(b for b in args.baselines.split(",") if b)
    return GenerationSettings(**given)


#: the options of the walking evaluation that a movement evaluation does not take
_NOT_MOVEMENT = (
    "files", "labels", "name", "csv_fps", "skeleton", "holdout_zone", "holdout_epochs",
    "baselines", "crbm", "crbm_epochs", "mlp", "mlp_steps", "paper_frames",
)  # fmt: skip


def _movement(args: argparse.Namespace) -> int:
    """``--movements``: the movement evaluation (evaluate/movement_protocol.py)."""
    from affectmotion.evaluate.movement_protocol import evaluate_movement
    from affectmotion.evaluate.movement_scoring import MovementSettings
    from affectmotion.evaluate.protocols import EvaluationSettings
    from affectmotion.pretrained import resolve_model

    for key in _NOT_MOVEMENT:
        if getattr(args, key, None) is not None:
            flag = "no-paper-frames" if key == "paper_frames" else key.replace("_", "-")
            raise ConfigError(f"--{flag} does not go with --movements")
    model = resolve_model(args.model)
    given = {
        "clips_per_cell": args.clips_per_zone, "seconds": args.seconds, "gibbs": args.gibbs,
        "transitions": args.transitions, "smoothing": args.smoothing, "feet": args.feet,
        "types": tuple(args.movements) or None,
        "walking_reference": False if args.no_walking_reference else None,
    }  # fmt: skip
    if given["transitions"] is not None and given["transitions"] < 0:
        raise ConfigError("--transitions: give 0 (none) or more streams")
    ms = MovementSettings(**{k: v for k, v in given.items() if v is not None})
    parts = ["affectmotion", "evaluate", "--model", str(model), "--movements", *args.movements]
    for flag, value in (("--corpus", args.corpus), ("--data", args.data), ("--out", args.out),
                        ("--seed", args.seed), ("--clips-per-zone", ms.clips_per_cell),
                        ("--seconds", ms.seconds), ("--gibbs", ms.gibbs),
                        ("--transitions", ms.transitions), ("--smoothing", ms.smoothing),
                        ("--recogniser", args.recogniser)):  # fmt: skip
        if value is not None:
            parts += [flag, str(value)]
    parts += [] if ms.feet else ["--no-foot-ik"]
    parts += [] if ms.walking_reference else ["--no-walking-reference"]
    settings = EvaluationSettings(
        out=Path(args.out), corpus=args.corpus, data=args.data, seed=args.seed,
        recogniser=args.recogniser, progress=not args.quiet,
        command=" ".join(shlex.quote(p) for p in parts),
    )  # fmt: skip
    log = None if args.quiet else lambda text: print(text, file=sys.stderr)
    done = evaluate_movement(model, settings, ms, log)
    print("\n".join(done.summary_lines()))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from affectmotion.evaluate.protocols import (
        EvaluationSettings,
        default_baselines,
        evaluate_files,
        evaluate_model,
    )
    from affectmotion.pretrained import resolve_model

    if args.model and args.files:
        raise ConfigError("give either --model M or --files FILE... (not both)")
    check_writable(Path(args.out) / "report.json")  # an unwritable --out fails now, not at the end
    if args.movements is not None:
        return _movement(args)
    if args.no_walking_reference:
        raise ConfigError("--no-walking-reference goes with --movements")
    paths = _expand(args.files) if args.files else None
    model = None if paths else resolve_model(args.model)  # a clear error when none is installed
    gen = _generation(args)
    if model is not None and gen.baselines is None:
        gen = dataclasses.replace(gen, baselines=default_baselines(model))
    settings = EvaluationSettings(
        out=Path(args.out),
        corpus=args.corpus,
        data=args.data,
        seed=args.seed,
        recogniser=args.recogniser,
        progress=not args.quiet,
        command=_command_line(args, model, gen),
    )
    if paths:
        done = evaluate_files(paths, settings, args.labels, args.name, args.csv_fps, args.skeleton)
    else:
        log = None if args.quiet else lambda text: print(text, file=sys.stderr)
        done = evaluate_model(model, settings, gen, log)
    print("\n".join(done.summary_lines()))
    if done.overlap:
        print(
            f"warning: {len(done.overlap)} file(s) are part of {done.report['meta']['corpus']}; "
            "the recogniser saw them in training",
            file=sys.stderr,
        )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score a model or a set of motion files against the recordings",
        description="Automatic evaluation of affect control and motion quality. With --model, "
        "generate clips per zone (and transitions) from the model's seeds and score them; "
        "with --files, score any motion files. Writes report.json and report.html to --out.",
    )
    common.add_model_option(p, "checkpoint to evaluate, or a shipped model: {models}")
    p.add_argument("--files", nargs="+", metavar="FILE", help="motion files (.bvh, .csv)")
    p.add_argument(
        "--movements", nargs="*", metavar="TYPE",
        help="evaluate a model with a movement context per movement type (all its types, or "
        "those named) and recorded zone: movement and affect recognition, jerk, skating, "
        "transitions between types (defaults: 8 clips of 8 s per type and zone, 4 streams "
        "per transition and zone)",
    )  # fmt: skip
    p.add_argument("--labels", metavar="CSV", help="file,valence,arousal (or file,zone) per file")
    p.add_argument("--corpus", metavar="NAME", help="reference recordings (default: the "
                   "model's corpus, else bandai-walk)")  # fmt: skip
    p.add_argument("--data", metavar="DIR", default=None, help="data root")
    p.add_argument("--out", metavar="DIR", required=True, help="folder for the report")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--clips-per-zone",
        dest="clips_per_zone",
        type=_positive_int,
        help="generated clips per zone (default 8)",
    )
    p.add_argument("--seconds", type=_positive_float, help="length of each clip (default 8)")
    p.add_argument("--gibbs", type=_positive_int, help="Gibbs steps per frame (default 30)")
    p.add_argument(
        "--transitions", type=int, metavar="N",
        help="streams per transition schedule (default 4; 0: none)",
    )  # fmt: skip
    p.add_argument("--holdout-zone", dest="holdout_zone", metavar="Z",
                   help="retrain the model without zone Z and test generating it")  # fmt: skip
    p.add_argument(
        "--holdout-epochs",
        dest="holdout_epochs",
        type=_positive_int,
        default=None,
        help="epochs for the --holdout-zone model (default: the model's config)",
    )
    p.add_argument("--baselines",
                   help="comma-separated baselines: repeat-last, linear-ar (default both, and mlp "
                   "for the default model), "
                   "crbm (trains one; slow), mlp (the default model's shipped one, else trains "
                   "one, ~15 min) or '' for none")  # fmt: skip
    p.add_argument("--crbm", metavar="CKPT", help="a trained CRBM baseline checkpoint")
    p.add_argument(
        "--crbm-epochs",
        dest="crbm_epochs",
        type=_positive_int,
        help="epochs for the 'crbm' baseline trained here (default 10; it is saved as "
        "OUT/crbm.npz; a fair CRBM needs the FCRBM's training budget: train it once, then pass "
        "--crbm)",
    )
    p.add_argument("--mlp", metavar="CKPT", help="a trained MLP baseline checkpoint (adds "
                   "the mlp baseline)")  # fmt: skip
    p.add_argument(
        "--mlp-steps",
        dest="mlp_steps",
        type=_positive_int,
        help="train the 'mlp' baseline here for this many steps (default 16000 where no shipped "
        "one fits the model; saved as OUT/mlp.npz, reuse it with --mlp)",
    )
    p.add_argument(
        "--smoothing",
        choices=SMOOTHING_KINDS,
        help="output smoothing of every generated set, as in generate (default zero-phase; "
        "none: the paper's frames)",
    )
    p.add_argument(
        "--no-foot-ik",
        dest="feet",
        action="store_const",
        const=False,
        help="score every set's legs as the model made them (default: feet planted, as "
        "generate writes them)",
    )
    p.add_argument(
        "--no-paper-frames",
        dest="paper_frames",
        action="store_const",
        const=False,
        help="do not score the model's unsmoothed frames as one more set",
    )
    p.add_argument(
        "--no-walking-reference", dest="no_walking_reference", action="store_true",
        help="--movements: do not score the default walking model's walk alongside",
    )  # fmt: skip
    p.add_argument("--recogniser", metavar="NPZ", help="reuse a saved recogniser")
    p.add_argument("--name", help="name of the scored file set in the report")
    p.add_argument("--csv-fps", dest="csv_fps", type=_positive_float, default=None,
                   help="frame rate of position CSV files (default 120)")  # fmt: skip
    p.add_argument("--skeleton", metavar="SKEL", help=".skel file for position CSVs")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_evaluate)


_FLAGS = (
    "model", "files", "labels", "corpus", "data", "out", "seed", "clips_per_zone", "seconds",
    "gibbs", "transitions", "holdout_zone", "holdout_epochs", "baselines", "crbm", "crbm_epochs",
    "mlp", "mlp_steps", "smoothing", "recogniser",
    "name", "csv_fps", "skeleton",
)  # fmt: skip


def _command_line(args: argparse.Namespace, model: Path | None, gen: GenerationSettings) -> str:
    """The options this run used, as a command line (for the report): the model as resolved,
    the generation options with the values used."""
    effective = {**vars(args), **dataclasses.asdict(gen), "model": model}
    effective["baselines"] = ",".join(gen.baselines or ())
    parts = ["affectmotion", "evaluate"]
    for key in _FLAGS:
        value = effective.get(key)
        if value is None or value is False:
            continue
        if key == "files" and len(value) > 6:
            value = [*value[:6], f"... ({len(value)} files)"]
        flag = "--" + key.replace("_", "-")
        parts.append(flag)
        parts += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    parts += [flag for flag, on in (("--no-foot-ik", gen.feet), ("--no-paper-frames",
              gen.paper_frames)) if not on]  # fmt: skip
    return " ".join(shlex.quote(p) for p in parts)
