"""Time to load and transform the whole ``bandai-walk`` corpus (~50,000 frames at 30 fps).

Stages, each timed on its own: read (parse every BVH), resample (to ``--fps``; at the native
30 fps this is a no-op, so 24 fps is also timed to show the slerp path), fit (the representation
on every clip), transform (every clip to float32 rows) and, as a check, inverse (rows back to
motions) with the worst joint error. Times are wall-clock seconds unless ``--cpu-time``. Run::

    .venv/bin/python benchmarks/bench_load.py [--data DIR] [--repeat N] [--profile] [--cpu-time]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from _common import WALL, Clock, add_clock_option, clock_of
from affectmotion.corpus import load_corpus
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.resample import resample
from affectmotion.paths import find_data_root
from affectmotion.representation import Representation

T = TypeVar("T")


def _timed(fn: Callable[[], T], clock: Clock) -> tuple[T, float]:
    """``fn()`` and the seconds it took."""
    t0 = clock.now()
    out = fn()
    return out, clock.now() - t0


def run_once(files: list[Path], fps: float, clock: Clock = WALL) -> dict[str, float]:
    motions, t_read = _timed(lambda: [read_bvh(p) for p in files], clock)
    clips, t_res = _timed(lambda: [resample(m, fps) for m in motions], clock)
    _, t_res24 = _timed(lambda: [resample(m, 24.0) for m in motions], clock)
    rep, t_fit = _timed(lambda: Representation().fit(clips), clock)
    rows, t_tr = _timed(lambda: [rep.transform(c) for c in clips], clock)

    def inverse():
        return [
            rep.inverse_transform(r, start=rep.root_start(c), skeleton=c.skeleton)
            for r, c in zip(rows, clips, strict=True)
        ]

    restored, t_inv = _timed(inverse, clock)
    body = np.setdiff1d(np.arange(clips[0].skeleton.n_joints + 5), rep.ancestors_)
    worst = max(
        float(np.linalg.norm(b.positions(True) - c.positions(True), axis=-1)[:, body].max())
        for b, c in zip(restored, clips, strict=True)
    )
    return {
        "clips": len(clips),
        "frames": sum(c.n_frames for c in clips),
        "dims": rep.n_dims_,
        "read": t_read,
        "resample": t_res,
        "resample_24fps": t_res24,
        "fit": t_fit,
        "transform": t_tr,
        "inverse": t_inv,
        "worst_error_cm": worst,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=None, help="data root (default ../shared/data)")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs; the best time per stage is kept")
    ap.add_argument("--profile", action="store_true", help="print the top functions by time")
    add_clock_option(ap)
    args = ap.parse_args(argv)
    clock = clock_of(args)
    root = find_data_root(args.data)
    # the bandai-walk corpus: dataset-1 walk (both takes) and dataset-2 walk
    files = sorted((root / "bandai/dataset-1/data").glob("dataset-1_walk_*.bvh"))
    files += sorted((root / "bandai/dataset-2-walk/data").glob("dataset-2_walk_*.bvh"))
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(run_once, files, args.fps, clock)
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(15)
    runs = [run_once(files, args.fps, clock) for _ in range(max(1, args.repeat))]
    best = {k: min(r[k] for r in runs) for k in runs[0]}
    print(
        f"bandai-walk: {best['clips']} clips, {best['frames']} frames at {args.fps:g} fps, "
        f"{best['dims']} dims; best of {len(runs)} runs, seconds of {clock.name}"
    )
    stages = ["read", "resample", "fit", "transform"]
    for k in [*stages, "resample_24fps", "inverse"]:
        rate = best["frames"] / best[k] if best[k] > 0 else float("inf")
        print(f"  {k:15s} {best[k]:7.3f} s  ({rate:,.0f} frames/s)")
    total = sum(best[k] for k in stages)
    print(f"  {'load+transform':15s} {total:7.3f} s  (all four)")
    print(f"  round-trip worst joint error: {best['worst_error_cm']:.2e} cm")
    _, t_corpus = _timed(lambda: load_corpus("bandai-walk", data_root=root, fps=args.fps), clock)
    print(f"  load_corpus('bandai-walk') as a whole: {t_corpus:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
