"""Time to load and transform the whole ``bandai-walk`` corpus (~50,000 frames at 30 fps).

Stages, each timed on its own: read (parse every BVH), resample (to ``--fps``; at the native
30 fps this is a no-op, so 24 fps is also timed to show the slerp path), fit (the representation
on every clip), transform (every clip to float32 rows) and, as a check, inverse (rows back to
motions) with the worst joint error. Run::

    .venv/bin/python benchmarks/bench_load.py [--data DIR] [--repeat N] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

from affectmotion.corpus import load_corpus
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.resample import resample
from affectmotion.paths import find_data_root
from affectmotion.representation import Representation

CPU: dict[str, float] = {}  # process CPU seconds of the last timed call, by stage


def _timed(fn, stage: str = ""):
    """Run ``fn``; return its result and wall seconds (CPU seconds go to ``CPU[stage]``, which
    a machine shared with other work does not inflate the way it inflates wall time)."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    CPU[stage] = time.process_time() - c0
    return out, time.perf_counter() - t0


def run_once(files: list[Path], fps: float) -> dict[str, float]:
    motions, t_read = _timed(lambda: [read_bvh(p) for p in files], "read")
    clips, t_res = _timed(lambda: [resample(m, fps) for m in motions], "resample")
    _, t_res24 = _timed(lambda: [resample(m, 24.0) for m in motions], "resample_24fps")
    rep, t_fit = _timed(lambda: Representation().fit(clips), "fit")
    rows, t_tr = _timed(lambda: [rep.transform(c) for c in clips], "transform")

    def inverse():
        return [
            rep.inverse_transform(r, start=rep.root_start(c), skeleton=c.skeleton)
            for r, c in zip(rows, clips, strict=True)
        ]

    restored, t_inv = _timed(inverse, "inverse")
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
        **{f"cpu_{k}": v for k, v in CPU.items() if k},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=None, help="data root (default ../shared/data)")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs; the best time per stage is kept")
    ap.add_argument("--profile", action="store_true", help="print the top functions by time")
    args = ap.parse_args(argv)
    root = find_data_root(args.data)
    # the bandai-walk corpus: dataset-1 walk (both takes) and dataset-2 walk
    files = sorted((root / "bandai/dataset-1/data").glob("dataset-1_walk_*.bvh"))
    files += sorted((root / "bandai/dataset-2-walk/data").glob("dataset-2_walk_*.bvh"))
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(run_once, files, args.fps)
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(15)
    runs = [run_once(files, args.fps) for _ in range(max(1, args.repeat))]
    best = {k: min(r[k] for r in runs) for k in runs[0]}
    print(
        f"bandai-walk: {best['clips']} clips, {best['frames']} frames at {args.fps:g} fps, "
        f"{best['dims']} dims; best of {len(runs)} runs"
    )
    stages = ["read", "resample", "fit", "transform"]
    for k in [*stages, "resample_24fps", "inverse"]:
        rate = best["frames"] / best[k] if best[k] > 0 else float("inf")
        print(
            f"  {k:15s} {best[k]:7.3f} s wall {best['cpu_' + k]:7.3f} s CPU  ({rate:,.0f} frames/s)"
        )
    total = sum(best[k] for k in stages)
    cpu = sum(best["cpu_" + k] for k in stages)
    print(f"  {'load+transform':15s} {total:7.3f} s wall {cpu:7.3f} s CPU  (all four)")
    print(f"  round-trip worst joint error: {best['worst_error_cm']:.2e} cm")
    _, t_corpus = _timed(lambda: load_corpus("bandai-walk", data_root=root, fps=args.fps))
    print(f"  load_corpus('bandai-walk') as a whole: {t_corpus:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
