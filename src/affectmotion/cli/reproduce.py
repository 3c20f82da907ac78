"""``affectmotion reproduce paper``: rerun the paper's Section V and report next to its claims."""

from __future__ import annotations

import argparse
from pathlib import Path

from affectmotion.cli.argtypes import positive_float, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="rerun the paper's experiments (Section V)",
        description="Rerun Section V of Alemi, Li & Pasquier (ACII 2015): expressivity, "
        "transitions, extrapolation, and the validation (study kit with 10 generated and 12 "
        "recorded clips, scored by automatic raters). Writes report.md and report.json.",
    )
    p.add_argument("what", choices=["paper"], help="what to reproduce")
    p.add_argument("--data", default=None, help="data root (default: ../shared/data)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    p.add_argument(
        "--transition-model",
        default=None,
        help="checkpoint for V.B, trained longer as in the paper (default: the shipped "
        "2000-epoch model bandai-walk-2000 without --model, else --model)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--clips-per-zone", type=positive_int, default=3)
    p.add_argument("--seconds", type=positive_float, default=8.0, help="length of generated clips")
    p.add_argument("--no-study", action="store_true", help="skip rendering the study kit")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from affectmotion.apps.reproduce import reproduce_paper

    reproduce_paper(
        args.data,
        Path(args.out),
        args.model,
        seed=args.seed,
        clips_per_zone=args.clips_per_zone,
        seconds=args.seconds,
        study=not args.no_study,
        progress=not args.quiet,
        transition_model=args.transition_model,
    )
    print(f"wrote {Path(args.out) / 'report.md'} and report.json")
    return 0
