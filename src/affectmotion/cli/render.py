"""``affectmotion render``: BVH / position CSV files to stick-figure GIF, MP4 or PNG strips."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from affectmotion.errors import ConfigError

EPILOG = """\
examples:
  affectmotion render walk.bvh --out walk.mp4
  affectmotion render walk.bvh --out walk.png --every 16 --labels affect.csv
  affectmotion render HVHA.bvh NVNA.bvh LVLA.bvh --out zones.gif --titles happy neutral sad
  affectmotion render z1.bvh ... z9.bvh --out zones.png --grid 3x3
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render",
        help="render motion files to GIF/MP4 videos or PNG frame strips",
        description=(
            "Draw stick-figure skeletons on a moving checkered ground with a camera that follows "
            "the figure (GIF/MP4), or as a frame strip of every k-th frame spaced along the "
            "walking path (PNG). Several inputs are drawn side by side with titles."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("inputs", nargs="+", metavar="IN", help="BVH or position CSV file(s)")
    p.add_argument("--out", required=True, help="output file: .gif, .mp4 or .png (frame strip)")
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
        help="video frame rate (default: the clip's, 30 for "
        "120 fps captures); clips are resampled so they play in real time",
    )
    p.add_argument("--start", type=int, default=0, help="first frame to render")
    p.add_argument("--frames", type=int, help="number of frames to render (default: all)")
    p.add_argument(
        "--size",
        help="panel size WxH for video (default 640x480 for one clip); "
        "for PNG strips the height sets the figure height",
    )
    p.add_argument("--label", help="caption written at the bottom (e.g. 'v=+0.8 a=-0.5')")
    p.add_argument(
        "--labels",
        nargs="+",
        metavar="FILE",
        help="per-frame labels for PNG strips, one .csv/.npy per input: columns of "
        "values (a header row names them, e.g. valence,arousal)",
    )
    p.add_argument(
        "--view",
        default="three-quarter",
        choices=["three-quarter", "front", "side", "back"],
        help="video camera view",
    )
    p.add_argument("--no-ground", action="store_true", help="plain background, no ground plane")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def read_labels(path: str | Path, n_frames: int) -> dict[str, np.ndarray] | np.ndarray:
    """Per-frame labels from a ``.npy`` array or a CSV (optional header row of names)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: labels file not found")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: not a readable .npy array ({exc})") from None
        arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[0] != n_frames:
            raise ConfigError(f"{path}: labels must have {n_frames} rows, got shape {arr.shape}")
        return arr
    lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    if not lines:
        raise ConfigError(f"{path}: empty labels file")
    header = [c.strip() for c in lines[0].split(",")]
    try:
        [float(c) for c in header]
        names = None
    except ValueError:
        names, lines = header, lines[1:]
    rows = []
    for k, ln in enumerate(lines):
        try:
            rows.append([float(c) for c in ln.split(",")])
        except ValueError:
            raise ConfigError(
                f"{path}:{k + 1 + (names is not None)}: not numbers: {ln!r}"
            ) from None
    width = len(names) if names else len(rows[0]) if rows else 0
    if any(len(r) != width for r in rows) or not rows:
        raise ConfigError(f"{path}: every row needs {width} values")
    if len(rows) != n_frames:
        raise ConfigError(f"{path}: {len(rows)} label rows for a {n_frames}-frame clip")
    arr = np.array(rows)
    if names:
        return {n: arr[:, i] for i, n in enumerate(names)}
    return arr


def run(args: argparse.Namespace) -> int:
    from affectmotion.apps.render import load_render_clip, render_clips
    from affectmotion.apps.render.strip import slice_labels
    from affectmotion.apps.render.video import output_kind

    out = Path(args.out)
    kind = output_kind(out)
    if args.titles and len(args.titles) != len(args.inputs):
        raise ConfigError(f"--titles has {len(args.titles)} titles for {len(args.inputs)} inputs")
    if args.labels and len(args.labels) != len(args.inputs):
        raise ConfigError(f"--labels has {len(args.labels)} files for {len(args.inputs)} inputs")
    if args.labels and kind != "png":
        raise ConfigError("--labels is written under frame strips: use a .png output")
    if args.every < 1:
        raise ConfigError(f"--every must be a positive number of frames, got {args.every}")
    clips, labels = [], []
    for k, path in enumerate(args.inputs):
        title = "" if args.no_titles else (args.titles[k] if args.titles else None)
        clip = load_render_clip(path, title)
        lab = read_labels(args.labels[k], clip.n_frames) if args.labels else None
        if args.start or args.frames is not None:
            clip = clip.slice(args.start, args.frames)
            lab = slice_labels(lab, args.start, args.start + clip.n_frames)
        clips.append(clip)
        labels.append(lab)
    if len(clips) == 1 and kind == "png" and args.grid is None:
        from affectmotion.apps.render import render_strip
        from affectmotion.apps.render.grid import parse_size

        height = 300 if args.size is None else parse_size(args.size)[1]
        render_strip(
            clips[0], out, every=args.every, labels=labels[0], label=args.label, height=height
        )
    else:
        render_clips(
            clips,
            out,
            grid=args.grid,
            fps=args.fps,
            size=args.size,
            every=args.every,
            label=args.label,
            labels=labels if args.labels else None,
            view=args.view,
            ground=not args.no_ground,
            progress=not args.quiet,
        )
    frames = max(c.n_frames for c in clips)
    print(f"wrote {out} ({len(clips)} clip{'s' if len(clips) > 1 else ''}, {frames} frames)")
    return 0
