"""``affectmotion demo``: nine zones, four transitions, an exaggerated pair; no data needed."""

from __future__ import annotations

import argparse
from pathlib import Path

from affectmotion.cli import common
from affectmotion.errors import ConfigError


def register(subparsers: common.Subparsers) -> None:
    help_ = "generate and render the demo (nine zones, transitions, exaggeration)"
    p = common.add_command(subparsers, "demo", run, help=help_)
    common.add_out_option(p, "output folder", default="affectmotion-demo", metavar="DIR")
    common.add_model_option(p)
    p.add_argument("--frames", type=int, default=180, help="frames per zone clip (30 fps)")
    common.add_seed_option(p, 0, "random seed")
    p.add_argument("--video", choices=["mp4", "gif"], default="mp4", help="video format")
    common.add_quiet_option(p)


def run(args: argparse.Namespace) -> int:
    """Generate the nine affective zones (3x3 grid), the paper's four Fig. 5 transitions (strips
    and videos) and an exaggerated pair (arousal +-1.5) with the shipped pretrained model;
    writes BVH, renders and an index.html."""
    from affectmotion.apps.demo import run_demo

    if args.frames < 30:
        raise ConfigError(f"--frames must be at least 30, got {args.frames}")
    chosen = common.options(args, "frames", "seed", "video")
    res = run_demo(Path(args.out), args.model, progress=not args.quiet, **chosen)
    print(
        f"demo written to {res.out_dir.resolve()} in {res.seconds:.1f} s: "
        f"{len(res.bvh)} BVH files, {len(res.renders)} renders; open {res.index.resolve()}"
    )
    return 0
