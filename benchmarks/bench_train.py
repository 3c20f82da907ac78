"""Training benchmark at the paper's sizes, against a plain NumPy FCRBM, plus a quality report.

    python benchmarks/bench_train.py [--data DIR] [--quality-epochs 200] [--json out.json]

1. Throughput (s/epoch, frames/s) for CD-1 and CD-10 on bandai-walk's training rows (D from
   the corpus, H=400, F=300, N=6, batch 100): affectmotion's FCRBM (NumPy float32, and PyTorch
   on the CPU if installed) and ``PlainFCRBM`` below, a straightforward transcription of the
   equations (every conditional and statistic computed from scratch, as in a first
   implementation) in the same float32 with the same random draws. Both are checked to
   compute the same update before timing.
2. Peak memory of one epoch (tracemalloc) for both, and for orders N = 3, 6, 12.
3. Cost against corpus size: 10k, 20k, 40k frames.
4. Quality on bandai-walk's held-out clips: one-step error and a 300-frame free run from the
   same seed for the FCRBM (paper settings, and without noise on the past), the
   context-in-the-biases CRBM, a least-squares linear AR model of the same order, and
   repeat-last-frame. Every number is printed, whichever way it falls. ``--model CKPT`` scores
   a trained checkpoint instead (its representation and held-out clips), next to the baselines.

Times are wall-clock seconds unless ``--cpu-time``; on a shared machine they are noisy, so
each figure is the best of ``--repeats`` runs.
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

from _common import Clock, add_clock_option, clock_of
from affectmotion.affect import ContextCoding
from affectmotion.corpus import load_corpus
from affectmotion.model import CRBM, CRBMConfig, LinearAR, RepeatLast
from affectmotion.model.backend import get_backend, torch_available
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import TrainConfig, Trainer, TrainingSet, seed_windows
from affectmotion.training.dataset import prepare_data
from affectmotion.training.trainer import one_step_error, repeat_last_error

H, F, N, BATCH = 400, 300, 6, 100


# -- the plain baseline --------------------------------------------------------------------
def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class PlainFCRBM:
    """The FCRBM written straightforwardly: each conditional recomputes the dynamic biases, the
    positive and negative statistics are computed separately, each from scratch."""

    AUTOREGRESSIVE = ("Ap", "Av")
    BIASES = ("a", "b")

    def __init__(self, params: dict[str, np.ndarray]) -> None:
        self.params = {k: np.array(v, dtype=np.float32) for k, v in params.items()}

    def hidden_probs(self, v, p, z):
        P = self.params
        yF = z @ P["Wy"]
        b_hat = P["b"] + ((p @ P["Bp"]) * yF) @ P["Bh"].T
        return _sigmoid(b_hat + ((v @ P["Wv"]) * yF) @ P["Wh"].T)

    def visible_mean(self, h, p, z):
        P = self.params
        yF = z @ P["Wy"]
        a_hat = P["a"] + ((p @ P["Ap"]) * yF) @ P["Av"].T
        return a_hat + ((h @ P["Wh"]) * yF) @ P["Wv"].T

    def statistics(self, v, h, p, z):
        P = self.params
        yF = z @ P["Wy"]
        pA, pB = p @ P["Ap"], p @ P["Bp"]
        d = v - (P["a"] + (pA * yF) @ P["Av"].T)
        vF, hF = v @ P["Wv"], h @ P["Wh"]
        return {
            "Wv": v.T @ (hF * yF),
            "Wh": h.T @ (vF * yF),
            "Wy": z.T @ (vF * hF + (d @ P["Av"]) * pA + (h @ P["Bh"]) * pB),
            "Av": d.T @ (pA * yF),
            "Ap": p.T @ ((d @ P["Av"]) * yF),
            "Bh": h.T @ (pB * yF),
            "Bp": p.T @ ((h @ P["Bh"]) * yF),
            "a": d.sum(0),
            "b": h.sum(0),
        }

    def cd(self, v, p, z, rng, k):
        u = rng.random((k, len(v), self.params["b"].shape[0]), dtype=np.float32)
        h0 = self.hidden_probs(v, p, z)
        pos = self.statistics(v, h0, p, z)
        h = h0
        for step in range(k):
            vk = self.visible_mean((h > u[step]).astype(np.float32), p, z)
            h = self.hidden_probs(vk, p, z)
        neg = self.statistics(vk, h, p, z)
        return {name: pos[name] - neg[name] for name in pos}

    def train_epoch(self, data: TrainingSet, cfg: TrainConfig, rng, epoch: int, vel) -> None:
        order = data.epoch_order(rng, cfg.balance)
        mom = cfg.momentum_at(epoch)
        for s in range(0, len(order), cfg.batch_size):
            v, p, z = data.batch(order[s : s + cfg.batch_size])
            p = p + np.float32(cfg.past_noise_std) * rng.standard_normal(p.shape, np.float32)
            stats = self.cd(v, p, z, rng, cfg.cd_steps)
            for name, W in self.params.items():
                lr = cfg.lr_autoregressive if name in self.AUTOREGRESSIVE else cfg.lr
                wd = 0.0 if name in self.BIASES else cfg.weight_decay
                vel[name] = mom * vel[name] + lr * (stats[name] / len(v) - wd * W)
                self.params[name] = W + vel[name]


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
def throughput(data: TrainingSet, D: int, repeats: int, out: dict, clock: Clock) -> None:
    print(f"\n== throughput: D={D} H={H} F={F} N={N} batch={BATCH}, {data.n_frames} frames/epoch")
    mcfg = FCRBMConfig(D, data.coding.n_inputs, H, F, N)
    # the two implementations compute the same update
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
    rows = []
    for k in (1, 10):
        cfg = TrainConfig(epochs=1, eval_every=0, checkpoint_every=0, balance=False, cd_steps=k)
        t_fast, t_plain = math.inf, math.inf
        for _ in range(repeats):  # interleaved, so that both see the same machine load
            t_fast = min(t_fast, clock.time(fast_epoch(mcfg, data, cfg)))
            t_plain = min(t_plain, clock.time(plain_epoch(mcfg, data, cfg)))
        rec = {
            "cd_steps": k,
            "fast_s_per_epoch": t_fast,
            "plain_s_per_epoch": t_plain,
            "fast_frames_per_s": data.n_frames / t_fast,
            "plain_frames_per_s": data.n_frames / t_plain,
            "ratio": t_fast / t_plain,
        }
        if torch_available():
            torch_cpu = get_backend("torch", "cpu")
            t_torch = clock.best_of(fast_epoch(mcfg, data, cfg, torch_cpu), repeats)
            rec["torch_cpu_s_per_epoch"] = t_torch
        rows.append(rec)
        extra = (
            f", torch-cpu {rec['torch_cpu_s_per_epoch']:.2f} s"
            if "torch_cpu_s_per_epoch" in rec
            else ""
        )
        print(
            f"CD-{k:<2d} fast {t_fast:6.2f} s/epoch ({rec['fast_frames_per_s']:7.0f} frames/s)"
            f" | plain {t_plain:6.2f} s/epoch ({rec['plain_frames_per_s']:7.0f} frames/s)"
            f" | ratio {rec['ratio']:.2f}{extra}"
        )
    out["throughput"] = rows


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
        throughput(prep.train, D, args.repeats, out, clock)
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
