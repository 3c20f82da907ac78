"""``affectmotion render``: BVH / position CSV files to stick-figure GIF, MP4 or PNG strips."""

from __future__ import annotations

import argparse

from affectmotion.cli.common import (
    Subparsers,
    add_command,
    add_out_option,
    add_quiet_option,
    options,
)

EPILOG = """\
examples:
  affectmotion render walk.bvh --out walk.mp4
  affectmotion render walk.bvh --out walk.png --every 16 --labels affect.csv
  affectmotion render HVHA.bvh NVNA.bvh LVLA.bvh --out zones.gif --titles happy neutral sad
  affectmotion render z1.bvh ... z9.bvh --out zones.png --grid 3x3
"""


def register(subparsers: Subparsers) -> None:
    help_ = "render motion files to GIF/MP4 videos or PNG frame strips"
    p = add_command(subparsers, "render", run, help=help_, epilog=EPILOG)
    p.add_argument("inputs", nargs="+", metavar="IN", help="BVH or position CSV file(s)")
    add_out_option(p, "output file: .gif, .mp4 or .png (frame strip)")
    p.add_argument("--titles", nargs="+", help="one title per input (default: the file names)")
    p.add_argument("--no-titles", action="store_true", help="draw no titles")
    p.add_argument(
        "--grid",
        help="panel layout RxC, e.g. 3x3 (default: near-square for video, one column for PNG)",
    )
    p.add_argument("--every", type=int, default=16, help="PNG strips: draw every K-th frame")
    p.add_argument(
        "--fps",
        type=float,
        help="video frame rate (default: the clip's, 30 for 120 fps captures); clips are "
        "resampled so they play in real time. It is also the frame rate of position CSVs "
        "without a sidecar (.csv.json), which state none (else 120)",
    )
    p.add_argument(
        "--skel",
        metavar="FILE",
        help="bone graph (.skel) of position CSVs (default: the sidecar's, else the .skel "
        "beside the CSV)",
    )
    p.add_argument("--start", type=int, default=0, help="first frame to render")
    p.add_argument("--frames", type=int, help="number of frames to render (default: all)")
    p.add_argument(
        "--size",
        help="panel size WxH for video (default 640x480 for one clip); for PNG strips the "
        "height sets the figure height",
    )
    p.add_argument("--label", help="caption written at the bottom (e.g. 'v=+0.8 a=-0.5')")
    p.add_argument(
        "--labels",
        nargs="+",
        metavar="FILE",
        help="per-frame labels for PNG strips, one .csv/.npy per input: columns of values (a "
        "header row names them, e.g. valence,arousal)",
    )
    p.add_argument(
        "--view",
        default="three-quarter",
        choices=["three-quarter", "front", "side", "back"],
        help="video camera view",
    )
    p.add_argument("--no-ground", action="store_true", help="plain background, no ground plane")
    add_quiet_option(p, "no progress bar")


def run(args: argparse.Namespace) -> int:
    """Draw stick-figure skeletons on a moving checkered ground with a camera that follows the
    figure (GIF/MP4), or as a frame strip of every k-th frame spaced along the walking path
    (PNG). Several inputs are drawn side by side with titles."""
    from affectmotion.apps.render import render_files

    titles = [""] * len(args.inputs) if args.no_titles else args.titles
    chosen = options(args, "labels", "start", "frames", "grid", "fps", "size", "every", "label")
    done = render_files(
        args.inputs,
        args.out,
        skeleton=args.skel,
        csv_fps=args.fps,
        titles=titles,
        view=args.view,
        ground=not args.no_ground,
        progress=not args.quiet,
        **chosen,
    )
    clips = f"{done.n_clips} clip{'s' if done.n_clips > 1 else ''}"
    print(f"wrote {done.path} ({clips}, {done.n_frames} frames)")
    return 0
