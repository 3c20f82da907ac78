"""``affectmotion reproduce paper``: rerun the paper's Section V and report next to its claims."""

from __future__ import annotations

import argparse
from pathlib import Path

from affectmotion.cli import common
from affectmotion.cli.argtypes import positive_float, positive_int

TRANSITION_MODEL_HELP = (
    "checkpoint for V.B, trained longer as in the paper (default: the shipped 2000-epoch model "
    "bandai-walk-2000 without --model, else --model)"
)


def register(subparsers: common.Subparsers) -> None:
    help_ = "rerun the paper's experiments (Section V)"
    p = common.add_command(subparsers, "reproduce", run, help=help_)
    p.add_argument("what", choices=["paper"], help="what to reproduce")
    common.add_data_option(p)
    common.add_out_option(p, "output folder", metavar="DIR")
    common.add_model_option(p)
    p.add_argument("--transition-model", metavar="M", help=TRANSITION_MODEL_HELP)
    common.add_seed_option(p, 0, "random seed (default 0)")
    p.add_argument("--clips-per-zone", type=positive_int, default=3)
    p.add_argument("--seconds", type=positive_float, default=8.0, help="length of generated clips")
    p.add_argument("--no-study", action="store_true", help="skip rendering the study kit")
    common.add_quiet_option(p)


def run(args: argparse.Namespace) -> int:
    """Rerun Section V of Alemi, Li & Pasquier (ACII 2015): expressivity, transitions,
    extrapolation, and the validation (study kit with 10 generated and 12 recorded clips, scored
    by automatic raters). Writes report.md and report.json."""
    from affectmotion.apps.reproduce import reproduce_paper

    chosen = common.options(args, "seed", "clips_per_zone", "seconds", "transition_model")
    out = Path(args.out)
    reproduce_paper(
        args.data, out, args.model, study=not args.no_study, progress=not args.quiet, **chosen
    )
    print(f"wrote {out / 'report.md'} and report.json")
    return 0
