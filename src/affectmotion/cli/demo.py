"""``affectmotion demo``: nine zones, four transitions, an exaggerated pair; no data needed."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="generate and render the demo (nine zones, transitions, exaggeration)",
        description="Generate the nine affective zones (3x3 grid), the paper's four Fig. 5 "
        "transitions (strips and videos) and an exaggerated pair (arousal +-1.5) with the "
        "shipped pretrained model; writes BVH, renders and an index.html.",
    )
    p.add_argument("--out", default="affectmotion-demo", help="output folder")
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    p.add_argument("--frames", type=int, default=180, help="frames per zone clip (30 fps)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--video", choices=["mp4", "gif"], default="mp4", help="video format")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from affectmotion.apps.demo import run_demo
    from affectmotion.errors import ConfigError

    if args.frames < 30:
        raise ConfigError(f"--frames must be at least 30, got {args.frames}")
    res = run_demo(
        Path(args.out),
        args.model,
        frames=args.frames,
        seed=args.seed,
        video=args.video,
        progress=not args.quiet,
    )
    print(
        f"demo written to {res.out_dir.resolve()} in {res.seconds:.1f} s: "
        f"{len(res.bvh)} BVH files, {len(res.renders)} renders; open {res.index.resolve()}"
    )
    return 0
