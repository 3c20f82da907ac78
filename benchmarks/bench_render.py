"""Time the renderer: 300 frames of a real Bandai walk to MP4 and GIF (640x480), plus a strip.

Run: ``.venv/bin/python benchmarks/bench_render.py [--data DIR] [--frames 300] [--size 640x480]``.
Prints one line per output with the time (wall clock, CPU time with ``--cpu-time``), frames
per second and file size.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import add_clock_option, clock_of
from affectmotion.apps.render import load_render_clip, render_clips, render_strip
from affectmotion.apps.render.draw import FrameRenderer
from affectmotion.apps.render.grid import parse_size
from affectmotion.paths import find_data_root


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", help="data root (default: $AFFECTMOTION_DATA or ../shared/data)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--grid", action="store_true", help="also time a 3x3 grid video")
    add_clock_option(ap)
    args = ap.parse_args()
    clock = clock_of(args)
    root = find_data_root(args.data)
    size = parse_size(args.size)
    # The first dataset-1 walk with enough frames (the sad and tired walks are long).
    paths = sorted((root / "bandai/dataset-1/data").glob("dataset-1_walk_*.bvh"))
    clip = None
    for path in paths:
        c = load_render_clip(path)
        if c.n_frames >= args.frames:
            clip = c.slice(0, args.frames)
            break
    if clip is None:
        raise SystemExit(f"no Bandai walk with {args.frames} frames under {root}")
    print(f"clip: {path.name}, {clip.n_frames} frames at {clip.fps:.2f} fps, {size[0]}x{size[1]}")

    ren = FrameRenderer(clip, size)
    t = clock.time(lambda: [ren.frame(i) for i in range(clip.n_frames)])
    print(f"draw only : {t:6.2f} s  ({clip.n_frames / t:6.1f} frames/s)")

    with tempfile.TemporaryDirectory() as tmp:
        for suffix in (".mp4", ".gif"):
            out = Path(tmp) / f"bench{suffix}"
            t = clock.time(lambda out=out: render_clips([clip], out, size=size, progress=False))
            kb = out.stat().st_size / 1024
            print(
                f"{suffix[1:]:10s}: {t:6.2f} s  ({clip.n_frames / t:6.1f} frames/s, {kb:,.0f} KiB)"
            )
        out = Path(tmp) / "strip.png"
        print(f"strip png : {clock.time(lambda: render_strip(clip, out, every=16)):6.2f} s")
        if args.grid:
            clips = [load_render_clip(p).slice(0, min(150, clip.n_frames)) for p in paths[:9]]
            out = Path(tmp) / "grid.mp4"
            t = clock.time(lambda: render_clips(clips, out, grid="3x3", progress=False))
            n = max(c.n_frames for c in clips)
            print(f"3x3 mp4   : {t:6.2f} s  ({n} frames of 1084x814, {n / t:6.1f} frames/s)")


if __name__ == "__main__":
    main()
