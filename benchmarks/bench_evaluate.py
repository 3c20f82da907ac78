"""Evaluation benchmarks: the recogniser's held-out ceiling, metric sanity on recordings,
feature speed, and the time of the default model evaluation.

    python benchmarks/bench_evaluate.py recogniser [--seeds 5] [--sweep] [--data DIR]
    python benchmarks/bench_evaluate.py metrics [--data DIR]
    python benchmarks/bench_evaluate.py speed [--data DIR]
    python benchmarks/bench_evaluate.py protocol [--model M] [--data DIR] [--out DIR]
    python benchmarks/bench_evaluate.py all

``recogniser`` cross-validates the affect recogniser on ``bandai-walk`` grouped by take (the
corpus's groups) over several seeds, on all clips and on dataset-1 alone (the only clips whose
valence varies); ``--sweep`` also tries other ridge and logistic penalties. ``metrics`` prints
the ideals on recordings: FID/KID of two halves of a zone's takes against FID between zones,
foot skating of every recorded walk, NPSS within and between zones. ``protocol`` times the
whole default ``affectmotion evaluate --model M`` (8 clips x 9 zones of 8 s, 30 Gibbs steps,
4 transitions x 4 streams, repeat-last and linear-AR baselines). Without ``--model`` it builds a
checkpoint at the paper's sizes (H=400, F=300, N=6) with random weights around a 1-epoch
representation: the timing is the same as for a trained model of that size, the scores are not.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _common import add_clock_option, clock_of


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["recogniser", "metrics", "speed", "protocol", "all"])
    p.add_argument("--data", default=None, help="data root (default: ../shared/data)")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--sweep", action="store_true", help="try other recogniser penalties")
    p.add_argument("--model", help="checkpoint for 'protocol' (default: paper-size random)")
    p.add_argument("--out", default=None, help="report folder for 'protocol'")
    add_clock_option(p)
    args = p.parse_args()
    args.clock = clock_of(args)  # the clock of 'speed' and 'protocol'
    return args


def _corpus(data):
    from affectmotion.corpus import load_corpus

    return load_corpus("bandai-walk", data, labelled_only=True)


def bench_recogniser(args: argparse.Namespace) -> None:
    from affectmotion.affect import levels_of as level_of
    from affectmotion.affect import zone_code
    from affectmotion.evaluate.recogniser import cross_validate
    from affectmotion.evaluate.scoring import affect_scores, held_out_summary
    from affectmotion.evaluate.table import featurise

    table = featurise(_corpus(args.data))
    lab = table.labelled()
    print(f"bandai-walk: {lab.n_clips} labelled clips, {len(lab.x)} windows of 2 s (1 s hop)")
    names = [lab.names[c] for c in lab.clip]
    grid = [(1.0, 0.01)]
    if args.sweep:
        grid += [(a, lam) for a in (0.1, 10.0, 100.0) for lam in (0.01,)]
        grid += [(1.0, lam) for lam in (0.001, 0.1, 1.0)]
    for alpha, lam in grid:
        rows, rows1 = [], []
        for seed in range(args.seeds):
            ho = cross_validate(
                lab.x, lab.window_y, lab.window_groups, names, np.random.default_rng(seed),
                alpha=alpha, lam=lam,
            )  # fmt: skip
            s = held_out_summary(ho)["clips"]
            d1 = np.array([n.startswith("dataset-1") for n in ho.clip_ids])
            n_z = len({zone_code(*lv) for lv in level_of(ho.clip_true[d1])})
            s1 = affect_scores(ho.clip_true[d1], ho.clip_values[d1], ho.clip_levels[d1], n_z)
            rows.append(s)
            rows1.append(s1)

        def stat(rs, *path):
            v = []
            for r in rs:
                for p in path:
                    r = r[p]
                v.append(r)
            return f"{np.mean(v):.3f} +- {np.std(v):.3f}"

        print(f"\nridge alpha={alpha:g}, logistic lambda={lam:g}, {args.seeds} seeds (5 folds):")
        for label, rs in (("all clips", rows), ("dataset-1 only", rows1)):
            print(f"  {label}:")
            for dim in ("arousal", "valence"):
                print(
                    f"    {dim:8s} accuracy {stat(rs, dim, 'accuracy')}  balanced "
                    f"{stat(rs, dim, 'balanced_accuracy')}  Spearman {stat(rs, dim, 'spearman')}"
                    f"  MAE {stat(rs, dim, 'mae')}  (chance 0.333)"
                )
            print(f"    zone     accuracy {stat(rs, 'zone', 'accuracy')}  "
                  f"(chance {rs[0]['zone']['chance']:.3f})")  # fmt: skip


def bench_metrics(args: argparse.Namespace) -> None:
    from affectmotion.evaluate import metrics as M
    from affectmotion.evaluate.body import to_body
    from affectmotion.evaluate.table import featurise, window_coordinates
    from affectmotion.mocap.bvh import read_bvh
    from affectmotion.paths import find_data_root

    clips = _corpus(args.data)
    table = featurise(clips)
    z = (table.x - table.x.mean(0)) / table.x.std(0)
    zones = np.asarray(table.window_zones)
    groups = np.asarray(table.window_groups)
    rng = np.random.default_rng(0)
    print("feature-space distances (features standardised on bandai-walk):")
    for zone in ("NVHA", "NVNA", "NVLA"):
        g = np.unique(groups[zones == zone])
        half = set(rng.permutation(g)[: len(g) // 2])
        a = (zones == zone) & np.isin(groups, list(half))
        b = (zones == zone) & ~np.isin(groups, list(half))
        print(f"  {zone} half vs half of its takes: FID {M.frechet_distance(z[a], z[b]):.2f}, "
              f"KID {M.kernel_distance(z[a], z[b]):.3f}")  # fmt: skip
    for p, q in (("NVHA", "NVNA"), ("NVNA", "NVLA"), ("NVHA", "NVLA"), ("HVHA", "LVLA")):
        a, b = zones == p, zones == q
        print(f"  {p} vs {q}: FID {M.frechet_distance(z[a], z[b]):.2f}, "
              f"KID {M.kernel_distance(z[a], z[b]):.3f}")  # fmt: skip
    coords, cclip = window_coordinates(table)
    czones = np.asarray([table.zones[c] for c in cclip])
    for p, q in (("NVNA", "NVNA"), ("NVHA", "NVLA")):
        a, b = coords[czones == p], coords[czones == q]
        print(
            f"  NPSS {p} vs {q} (random window pairs): "
            f"{M.npss(a[rng.integers(len(a), size=300)], b[rng.integers(len(b), size=300)]):.4f}"
        )
    ratios = [M.foot_skating(b).ratio for b in table.bodies]
    print(
        f"foot skating ratio of the {len(ratios)} recorded bandai-walk clips: mean "
        f"{np.mean(ratios):.3f}, median {np.median(ratios):.3f}, max {np.max(ratios):.3f}"
    )
    root = find_data_root(args.data)
    moda = [
        M.foot_skating(to_body(read_bvh(p))).ratio
        for p in sorted((root / "moda/bvh").glob("*.bvh"))
    ]
    print(f"foot skating ratio of the MoDa BVH clips: {np.round(moda, 3).tolist()}")


def bench_speed(args: argparse.Namespace) -> None:
    from affectmotion.evaluate.body import to_body
    from affectmotion.evaluate.features import window_features

    clips = _corpus(args.data)
    clock, bodies, windows = args.clock, [], []
    t_body = clock.time(lambda: bodies.extend(to_body(c.motion) for c in clips))
    t_feat = clock.time(lambda: windows.extend(len(window_features(b).values) for b in bodies))
    n = sum(windows)
    frames = sum(b.n_frames for b in bodies)
    print(f"{len(clips)} clips, {frames} frames at 30 fps: to_body {t_body:.2f} s "
          f"(forward kinematics included), window features {t_feat:.2f} s for {n} windows "
          f"({frames / t_feat:.0f} frames/s)")  # fmt: skip


def _paper_size_checkpoint(data, folder: Path) -> Path:
    from affectmotion.cli.main import main
    from affectmotion.model import FCRBM, load_checkpoint, save_checkpoint

    small = folder / "one-epoch.npz"
    code = main(["train", "--corpus", "bandai-walk", "--config", "small", "--epochs", "1",
                 "--out", str(small), "--quiet", "--force"]
                + (["--data", str(data)] if data else []))  # fmt: skip
    if code:
        raise SystemExit(code)
    ck = load_checkpoint(small)
    cfg = dataclasses.replace(ck.model.config, n_hidden=400, n_factors=300)
    model = FCRBM.init(cfg, np.random.default_rng(0))
    path = folder / "paper-size-random.npz"
    save_checkpoint(path, dataclasses.replace(ck, model=model, train_state=None))
    return path


def bench_protocol(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(args.model) if args.model else _paper_size_checkpoint(args.data, Path(tmp))
        out = Path(args.out) if args.out else Path(tmp) / "report"
        cmd = [
            sys.executable,
            "-m",
            "affectmotion.cli",
            "evaluate",
            "--model",
            str(model),
            "--out",
            str(out),
            "--seed",
            "0",
        ] + (["--data", args.data] if args.data else [])
        print("running:", " ".join(cmd[2:]))  # fmt: skip
        t = args.clock.time(lambda: subprocess.run(cmd, check=True))
        print(f"default evaluation of {model.name}: {t:.1f} s ({args.clock.name})")


def main() -> None:
    args = _args()
    steps = {
        "recogniser": bench_recogniser,
        "metrics": bench_metrics,
        "speed": bench_speed,
        "protocol": bench_protocol,
    }
    for name, fn in steps.items():
        if args.what in (name, "all"):
            print(f"== {name}")
            fn(args)


if __name__ == "__main__":
    main()
