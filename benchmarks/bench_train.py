"""Training benchmark at the paper's sizes, against a plain NumPy FCRBM, plus a quality report.

    python benchmarks/bench_train.py [--data DIR] [--quality-epochs 200] [--json out.json]

1. Throughput (microseconds per training frame) for CD-1 and CD-10 on bandai-walk's training
   rows (D from the corpus, H=400, F=300, N=6, batch 100): affectmotion's FCRBM (NumPy float32)
   against the plain reference ``../shared/bench/naive_fcrbm.py`` (``--reference``; the paper's
   equations in NumPy, each product once per batch) in the same process, interleaved round by
   round, and the ratio project / reference; then the torch backend (``--device``, default
   the CPU when PyTorch is installed). Before timing, the project's update is checked against
   ``PlainFCRBM`` below, a straightforward transcription of the equations in the same float32
   with the same random draws.
2. Peak memory of one epoch (tracemalloc) for both, and for orders N = 3, 6, 12.
3. Cost against corpus size: 10k, 20k, 40k frames.
4. Quality on bandai-walk's held-out clips: one-step error and a 300-frame free run from the
   same seed for the FCRBM (paper settings, and without noise on the past), the
   context-in-the-biases CRBM, a least-squares linear AR model of the same order, and
   repeat-last-frame. Every number is printed, whichever way it falls. ``--model CKPT`` scores
   a trained checkpoint instead (its representation and held-out clips), next to the baselines.

Times are wall-clock seconds unless ``--cpu-time``; on a shared machine they are noisy, so
the throughput gives each side's median and best of ``--repeats`` interleaved rounds, the other
figures the best of ``--repeats`` runs. ``OPENBLAS_NUM_THREADS`` applies to both sides.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

from _common import (
    Clock,
    add_clock_option,
    add_reference_option,
    clock_of,
    load_reference,
    ratio_line,
    reference_path,
)
from _plain import PlainFCRBM
from affectmotion.affect import ContextCoding
from affectmotion.corpus import load_corpus
from affectmotion.errors import ConfigError
from affectmotion.model import CRBM, CRBMConfig, LinearAR, RepeatLast
from affectmotion.model.backend import get_backend, torch_available
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import TrainConfig, Trainer, TrainingSet, seed_windows
from affectmotion.training.dataset import prepare_data
from affectmotion.training.trainer import one_step_error, repeat_last_error

H, F, N, BATCH = 400, 300, 6, 100


# -- helpers -------------------------------------------------------------------------------
def fast_epoch(model_cfg: FCRBMConfig, data: TrainingSet, cfg: TrainConfig, backend=None):
    def run() -> None:
        rng = np.random.default_rng(0)
        model = FCRBM.init(model_cfg, rng, backend)
        Trainer(model, data, cfg, rng, progress=False).run()

    return run


def plain_epoch(model_cfg: FCRBMConfig, data: TrainingSet, cfg: TrainConfig):
    def run() -> None:
        rng = np.random.default_rng(0)
        plain = PlainFCRBM(FCRBM.init(model_cfg, rng).to_arrays())
        vel = {k: np.zeros_like(v) for k, v in plain.params.items()}
        plain.train_epoch(data, cfg, rng, 0, vel)

    return run


def peak_memory(fn) -> float:
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return (peak - base) / 2**20


def subset(data: TrainingSet, frames: int) -> TrainingSet:
    """Whole training clips (cycled if needed) until about ``frames`` target frames."""
    clips, names, zones, total, i = [], [], [], 0, 0
    while total < frames:
        j = i % len(data.names)
        rows, z = data.clip_rows(j), data.coding.decode(data.clip_z(j))
        clips.append((rows, z))
        names.append(f"{data.names[j]}#{i}")
        zones.append(data.zones[j])
        total += max(len(rows) - data.order, 0)
        i += 1
    return TrainingSet.from_clips(clips, names, data.order, zones, data.coding)


def motion_stats(x: np.ndarray) -> tuple[float, float]:
    """Mean frame-to-frame change and mean per-dimension std of a (T, D) run."""
    return float(np.abs(np.diff(x, axis=0)).mean()), float(x.std(0).mean())


def free_run_report(model, held: TrainingSet, frames: int, rng) -> dict:
    errs, speed_ratio, std_ratio, bad = [], [], [], 0
    for i in range(len(held.names)):
        rows, z = held.clip_rows(i), held.clip_z(i)
        if len(rows) <= held.order:
            continue
        seed = rows[: held.order]
        ctx = np.repeat(z[held.order - 1 : held.order], frames, 0)
        if hasattr(model, "xp"):
            gen = model.generate(seed, ctx, rng, n_gibbs=30)
        else:
            gen = model.generate(seed, ctx, rng)
        if not np.isfinite(gen).all() or np.abs(gen).max() > 1e3:
            bad += 1
            continue
        truth = rows[held.order :]
        n = min(len(truth), frames)
        errs.append(float(np.mean((gen[:n] - truth[:n]) ** 2)))
        real_speed, real_std = motion_stats(truth)
        tail = gen[-100:]
        s, sd = motion_stats(tail)
        speed_ratio.append(s / real_speed)
        std_ratio.append(sd / real_std)
    return {
        "free_run_mse_vs_truth": float(np.mean(errs)) if errs else math.nan,
        "last100_speed_ratio": float(np.mean(speed_ratio)) if speed_ratio else math.nan,
        "last100_std_ratio": float(np.mean(std_ratio)) if std_ratio else math.nan,
        "diverged_runs": bad,
    }


# -- sections ------------------------------------------------------------------------------
def throughput(data: TrainingSet, D: int, args, out: dict, clock: Clock, naive) -> None:
    """The project's epoch against the plain reference's (``naive``: the imported
    naive_fcrbm.py) per training frame, interleaved round by round in this process."""
    repeats = args.repeats
    print(f"\n== throughput: D={D} H={H} F={F} N={N} batch={BATCH}, {data.n_frames} frames/epoch")
    mcfg = FCRBMConfig(D, data.coding.n_inputs, H, F, N)
    # the project's update is that of the equations written out plainly (PlainFCRBM)
    cfg = TrainConfig(epochs=1, eval_every=0, checkpoint_every=0, balance=False, cd_steps=2)
    small = subset(data, 1000)
    rng = np.random.default_rng(0)
    fast = FCRBM.init(mcfg, rng)
    plain = PlainFCRBM(fast.to_arrays())
    Trainer(fast, small, cfg, rng, progress=False).run()
    vel = {k: np.zeros_like(v) for k, v in plain.params.items()}
    plain.train_epoch(small, cfg, _advanced_rng(mcfg), 0, vel)
    diff = max(float(np.abs(fast.params[k] - plain.params[k]).max()) for k in fast.params)
    print(f"fast vs plain weights after one epoch: max |diff| = {diff:.2e}")
    assert diff < 1e-4, "the plain baseline does not compute the same update"
    out["fast_vs_plain_max_weight_diff"] = diff
    # the reference drops the first N of every 1000 frames: about as many targets as ours
    ref_frames = math.ceil(data.n_frames * 1000 / (1000 - N))
    print(
        f"reference: {args.reference_file} train --frames {ref_frames} --dims {D} --epochs 1 "
        f"(interleaved, {repeats} rounds, {clock.name})"
    )
    backends = []
    if args.device and args.device != "cpu":
        try:
            backends.append((f"torch-{args.device}", get_backend("torch", args.device)))
        except ConfigError as exc:
            raise SystemExit(f"--device {args.device}: {exc}") from None
    elif torch_available() and not args.no_torch:
        backends.append(("torch-cpu", get_backend("torch", "cpu")))
    rows = []
    for k in (1, 10):
        cfg = TrainConfig(epochs=1, eval_every=0, checkpoint_every=0, balance=False, cd_steps=k)
        ours, ref = [], []
        for _ in range(repeats):  # interleaved, so that both see the same machine load
            ours.append(1e6 * clock.time(fast_epoch(mcfg, data, cfg)) / data.n_frames)
            ref.append(1e6 * _reference_epoch(naive, ref_frames, D, k, clock))
        rec = {
            "cd_steps": k,
            "project_us_per_frame": ours,
            "reference_us_per_frame": ref,
            "project_s_per_epoch": float(np.median(ours)) * data.n_frames / 1e6,
            "ratio": float(np.median(ours) / np.median(ref)),
        }
        print(ratio_line(f"CD-{k:<2d} us/frame", ours, ref, "us/frame"))
        for name, backend in backends:
            t = clock.best_of(fast_epoch(mcfg, data, cfg, backend), repeats)
            rec[f"{name}_s_per_epoch"] = t
            print(f"       {name}: {t:.2f} s/epoch ({1e6 * t / data.n_frames:.1f} us/frame)")
        rows.append(rec)
    out["throughput"] = rows


def _reference_epoch(naive, frames: int, D: int, k: int, clock: Clock) -> float:
    """Seconds per training frame of one epoch of the reference (its own wall-clock timing of
    the epoch; on the CPU clock the whole call, set-up included)."""
    if clock.name == "wall clock":
        spe, n = naive.train(frames, D, 1, k)
        return spe / n
    box = {}
    t = clock.time(lambda: box.setdefault("r", naive.train(frames, D, 1, k)))
    return t / box["r"][1]


def _advanced_rng(mcfg: FCRBMConfig) -> np.random.Generator:
    """A generator in the state the trainer's is in after FCRBM.init (same draws)."""
    rng = np.random.default_rng(0)
    FCRBM.init(mcfg, rng)
    return rng


def memory(data: TrainingSet, D: int, out: dict) -> None:
    print(
        "\n== peak memory of one CD-1 epoch (tracemalloc, MiB; the fast trainer holds weights, "
        "momentum, this batch's statistics and a last-good snapshot of weights and momentum "
        "for the divergence guard)"
    )
    few = subset(data, 3000)
    cfg = TrainConfig(epochs=1, eval_every=0, checkpoint_every=0, balance=False)
    recs = []
    for order in (3, 6, 12):
        mcfg = FCRBMConfig(D, data.coding.n_inputs, H, F, order)
        d = TrainingSet.from_clips(
            [(few.clip_rows(i), few.coding.decode(few.clip_z(i))) for i in range(len(few.names))],
            order=order,
        )
        fast = peak_memory(fast_epoch(mcfg, d, cfg))
        plain = peak_memory(plain_epoch(mcfg, d, cfg))
        params_mb = sum(int(np.prod(s)) for s in mcfg.param_shapes().values()) * 4 / 2**20
        window_mb = BATCH * order * D * 4 / 2**20
        recs.append(
            {
                "order": order,
                "fast_peak_mib": fast,
                "plain_peak_mib": plain,
                "params_mib": params_mb,
                "batch_past_window_mib": window_mb,
            }
        )
        print(
            f"N={order:2d}: fast {fast:6.1f}  plain {plain:6.1f}  (one copy of the parameters "
            f"{params_mb:.2f}; one batch's past window {window_mb:.2f})"
        )
    out["memory"] = recs


def scaling(data: TrainingSet, D: int, repeats: int, out: dict, clock: Clock) -> None:
    print("\n== cost against corpus size (CD-1, fast)")
    mcfg = FCRBMConfig(D, data.coding.n_inputs, H, F, N)
    cfg = TrainConfig(epochs=1, eval_every=0, checkpoint_every=0, balance=False)
    recs = []
    for frames in (10_000, 20_000, 40_000):
        d = subset(data, frames)
        t = clock.best_of(fast_epoch(mcfg, d, cfg), repeats)
        peak = peak_memory(fast_epoch(mcfg, d, cfg))
        rows_mib = d.rows.nbytes / 2**20
        recs.append(
            {
                "frames": d.n_frames,
                "s_per_epoch": t,
                "us_per_frame": 1e6 * t / d.n_frames,
                "peak_mib_beyond_rows": peak,
                "rows_mib": rows_mib,
            }
        )
        print(
            f"{d.n_frames:6d} frames: {t:6.2f} s/epoch, {1e6 * t / d.n_frames:6.1f} us/frame, "
            f"peak {peak:5.1f} MiB beyond the rows ({rows_mib:.1f} MiB)"
        )
    out["scaling"] = recs


def quality(
    prep,
    epochs: int,
    out: dict,
    save: Path | None,
    noises: list[float],
    crbm: bool,
    clock: Clock,
    trained: dict | None = None,
) -> None:
    """``trained``: name -> an already trained model, scored beside those trained here."""
    tr, held = prep.train, prep.heldout
    trains = bool(noises) or crbm
    print(
        f"\n== quality on bandai-walk held-out clips ({len(prep.heldout_clips)} clips, "
        f"{held.n_frames} frames)"
        + (f"; models trained {epochs} epochs on {tr.n_frames} frames" if trains else "")
    )
    D, L = tr.n_visible, tr.coding.n_inputs
    idx = held.valid
    res: dict = {"epochs": epochs, "heldout_clips": prep.heldout_clips}
    base = TrainConfig(epochs=epochs, eval_every=0, checkpoint_every=0)
    res["repeat_last"] = {"one_step": repeat_last_error(held, idx)}
    res["repeat_last"].update(free_run_report(RepeatLast(N), held, 300, np.random.default_rng(0)))
    lin = LinearAR.fit(tr)
    res["linear_ar"] = {"one_step": one_step_error(lin, held, idx, None)}
    res["linear_ar"].update(free_run_report(lin, held, 300, np.random.default_rng(0)))
    variants = {}
    for std in noises:
        label = "fcrbm_paper" if std == 1.0 else f"fcrbm_past_noise_{std:g}"
        variants[label] = ("fcrbm", replace(base, past_noise_std=std))
    if crbm:
        variants["crbm_paper"] = ("crbm", base)
    variants.update({name: ("trained", None) for name in trained or {}})
    for name, (kind, cfg) in variants.items():
        rng = np.random.default_rng(0)
        t = clock.now()
        if kind == "trained":
            model = trained[name]
        else:
            if kind == "fcrbm":
                model = FCRBM.init(FCRBMConfig(D, L, H, F, N), rng)
            else:
                model = CRBM.init(CRBMConfig(D, L, H, N), rng)
            Trainer(model, tr, cfg, rng, progress=True).run()
        secs = clock.now() - t
        r = {
            "train_seconds": secs,
            "one_step": one_step_error(model, held, idx, np.random.default_rng(1), n_gibbs=30),
            "one_step_mean_field": one_step_error(
                model, held, idx, np.random.default_rng(1), n_gibbs=0
            ),
        }
        r.update(free_run_report(model, held, 300, np.random.default_rng(2)))
        res[name] = r
        if save is not None and kind != "trained":
            from affectmotion.model.checkpoint import Checkpoint, CheckpointMeta, save_checkpoint

            save_checkpoint(
                save / f"{name}.npz",
                Checkpoint(
                    model=model,
                    representation=prep.representation,
                    seeds=seed_windows(tr, 16),
                    context=tr.coding,
                    config={"train": cfg.to_dict()},
                    meta=CheckpointMeta(corpus="bandai-walk"),
                ),
            )
    print(
        f"{'model':22s} {'one-step':>9s} {'1-step MF':>9s} {'run MSE':>9s} "
        f"{'speed':>7s} {'std':>7s} {'bad':>4s}"
    )
    for name, r in res.items():
        if not isinstance(r, dict):
            continue
        print(
            f"{name:22s} {r['one_step']:9.4f} {r.get('one_step_mean_field', math.nan):9.4f} "
            f"{r['free_run_mse_vs_truth']:9.4f} {r['last100_speed_ratio']:7.3f} "
            f"{r['last100_std_ratio']:7.3f} {r['diverged_runs']:4d}"
        )
    print(
        "(one-step: MSE per dim, standardised; run: 300 free-run frames from each clip's "
        "first 6; speed/std: last 100 generated frames relative to the real clip)"
    )
    out["quality"] = res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quality-epochs", type=int, default=200)
    ap.add_argument("--skip", nargs="*", default=[], help="throughput memory scaling quality")
    ap.add_argument("--json", default=None, help="write the figures here")
    add_clock_option(ap)
    ap.add_argument("--save-models", default=None, help="folder for the quality models")
    ap.add_argument(
        "--past-noise",
        type=float,
        nargs="+",
        default=[1.0, 0.0],
        help="train one FCRBM per noise std on the past (1 = the paper's)",
    )
    ap.add_argument("--no-crbm", action="store_true", help="skip the CRBM baseline")
    add_reference_option(ap)
    ap.add_argument(
        "--device",
        default=None,
        help="also time the torch backend on this device (cpu, cuda, cuda:N); by default "
        "torch on the cpu when PyTorch is installed",
    )
    ap.add_argument("--no-torch", action="store_true", help="do not time the torch backend")
    ap.add_argument(
        "--model",
        default=None,
        help="score this trained checkpoint on its held-out clips (quality only, trains nothing)",
    )
    args = ap.parse_args()
    clock = clock_of(args)
    threads = os.environ.get("OPENBLAS_NUM_THREADS")
    if threads and torch_available():
        import torch

        torch.set_num_threads(int(threads))  # the same thread count for both libraries
    out: dict = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "clock": clock.name,
    }
    t0 = clock.now()
    clips = load_corpus("bandai-walk", args.data, progress=True)
    trained = None
    if args.model:
        # the checkpoint's own representation and held-out clips; no models trained here
        from affectmotion.corpus.tempo import label_like
        from affectmotion.model.checkpoint import load_checkpoint

        ckpt = load_checkpoint(args.model)
        label_like(ckpt.context, ckpt.meta.tempo_scale, clips)
        trained = {f"checkpoint ({len(ckpt.history)} ep)": ckpt.model}
        prep = prepare_data(
            clips,
            ckpt.context,
            ckpt.model.order,
            holdout=list(ckpt.meta.heldout_clips or ["auto"]),
            representation=ckpt.representation,
        )
        args.skip = [*args.skip, "throughput", "memory", "scaling"]
        args.past_noise, args.no_crbm = [], True
    else:
        prep = prepare_data(clips, ContextCoding(), N, holdout=["auto"])
    D = prep.train.n_visible
    print(
        f"bandai-walk: D={D}, {prep.train.n_frames} training frames, "
        f"{prep.heldout.n_frames} held-out frames ({clock.now() - t0:.1f} s)"
    )
    if "throughput" not in args.skip:
        args.reference_file = reference_path(args.reference)
        throughput(prep.train, D, args, out, clock, load_reference(args.reference_file))
    if "memory" not in args.skip:
        memory(prep.train, D, out)
    if "scaling" not in args.skip:
        scaling(prep.train, D, args.repeats, out, clock)
    if "quality" not in args.skip:
        save = Path(args.save_models) if args.save_models else None
        if save:
            save.mkdir(parents=True, exist_ok=True)
        noise, crbm = args.past_noise, not args.no_crbm
        quality(prep, args.quality_epochs, out, save, noise, crbm, clock, trained)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
