"""Generation benchmarks: speed at the paper's sizes, long-run stability, affect control and
transitions.

    python benchmarks/bench_generate.py speed [--threads 1] [--model M]
    python benchmarks/bench_generate.py stability --model M [--frames 18000] [--streams K]
    python benchmarks/bench_generate.py control --model M [--data DIR]
    python benchmarks/bench_generate.py tempo --model M      (a model with a tempo context)
    python benchmarks/bench_generate.py transitions --model M [--data DIR]
    python benchmarks/bench_generate.py all --model M

``speed`` times the paper's sizes (D=66 for Bandai, H=400, F=300, N=6, 30 Gibbs steps; random
weights unless ``--model``) for one stream and crowds of 16, 128 and 512 agents in their own
states (changing every frame) and in one state (total frames/s, latency per step), each against
the plain reference ``../shared/bench/naive_fcrbm.py gen --streams B`` (``--reference``; the
paper's equations in NumPy) in the same process, ``--rounds`` interleaved rounds, with the
speed-up; then ``Crowd.step`` with its decoded poses, as they are and with planted feet, beside
the model's rows alone (the shipped model unless ``--model``).
The other checks need a trained checkpoint; the training reference (joint ranges,
speeds, pose variance, largest frame-to-frame change) comes from the checkpoint's training clips.
``stability --streams K`` runs K streams per state, each seeded from its own pick of the
nearest zone's windows, and names the seeds of those that fail (a model can carry a take's
posture from its seed for ever). ``transitions`` takes the new state's speed band from 4
streams of it, since a state whose takes differ (NVLA's tired and exhausted walks) has no one
stream's pace.
``--threads N`` sets the BLAS thread count of both sides before NumPy loads (on a shared 2-core
machine, multi-threaded BLAS spins against the other processes: 1 thread is usually fastest).
Times are wall-clock seconds unless ``--cpu-time``.
"""

from __future__ import annotations

import argparse
import os
import sys

from _common import (
    WALL,
    add_clock_option,
    add_reference_option,
    clock_of,
    load_reference,
    ratio_line,
    reference_path,
)


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["speed", "stability", "control", "tempo", "transitions", "all"])
    p.add_argument("--model", help="trained checkpoint (required except for speed)")
    p.add_argument("--data", default=None, help="data root (default: ../shared/data)")
    p.add_argument("--frames", type=int, default=18000, help="frames per stability run")
    p.add_argument("--streams", type=int, default=1, help="stability streams per state")
    p.add_argument("--threads", type=int, default=None, help="BLAS threads (set before NumPy)")
    p.add_argument("--seconds", type=float, default=1.0, help="time per speed measurement")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds of each speed figure")
    add_reference_option(p)
    p.add_argument("--seed", type=int, default=0)
    add_clock_option(p)
    args = p.parse_args()
    args.reference_file = reference_path(args.reference) if args.what in ("speed", "all") else None
    return args


ARGS = _args() if __name__ == "__main__" else None
CLOCK = WALL if ARGS is None else clock_of(ARGS)
if ARGS is not None and ARGS.threads:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.threads)

import numpy as np  # noqa: E402

from affectmotion.affect import PAPER_TRANSITIONS, ZONES, zone_centre  # noqa: E402
from affectmotion.corpus.tempo import TEMPO, TempoScale  # noqa: E402
from affectmotion.generate import quality as Q  # noqa: E402
from affectmotion.generate.export import generation_motions  # noqa: E402
from affectmotion.generate.sampler import Sampler, generate, stream_rngs  # noqa: E402
from affectmotion.generate.schedule import constant, transition  # noqa: E402
from affectmotion.mocap import kinematics as K  # noqa: E402
from affectmotion.model.checkpoint import load_checkpoint  # noqa: E402
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig  # noqa: E402
from affectmotion.pretrained import default_model_path  # noqa: E402

CORNERS = {"HVHA+": (1.5, 1.5), "HVLA+": (1.5, -1.5), "LVHA+": (-1.5, 1.5), "LVLA+": (-1.5, -1.5)}


# -- speed -------------------------------------------------------------------------------------
def _paper_coding(states: np.ndarray) -> np.ndarray:
    """The paper's context coding, value + 2, of valence/arousal states (B, 2)."""
    return (states + np.float32(2.0)).astype(np.float32)


def _checkpoint_coding(ckpt):
    """A checkpoint's coding of valence/arousal states (B, 2), implied dimensions and the
    constant unit included."""
    coding = ckpt.context

    def encode(states: np.ndarray) -> np.ndarray:
        return coding.encode(coding.complete(states, ("valence", "arousal")))

    return encode


def speed(
    model: FCRBM, seconds: float, seed: int, naive, rounds: int, encode=_paper_coding
) -> dict:
    """Frames per second of the project's sampler and of the plain reference (``naive``: the
    imported naive_fcrbm.py ``gen``), interleaved round by round: one stream, and crowds of B
    agents in their own states (changing every frame) and in one state."""
    cfg = model.config
    D, H, F, N = cfg.n_visible, cfg.n_hidden, cfg.n_factors, cfg.order
    print(f"speed: D={D} H={H} F={F} N={N}, 30 Gibbs steps + mean field, float32, {CLOCK.name}")
    print(
        f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'default')}"
        f", {os.cpu_count()} CPUs; reference: {ARGS.reference_file if ARGS else '?'} gen "
        f"--dims {D} --gibbs 30 --streams B; {rounds} interleaved rounds of {seconds:g} s"
    )
    rng = np.random.default_rng(seed)
    sampler = Sampler(model, n_gibbs=30)
    past1 = rng.standard_normal((1, N, D)).astype(np.float32)
    out: dict = {}
    print("  (frames/s of model rows, each side's median over rounds (best); ratio = speed-up)")
    for B in (1, 16, 128, 512):
        pastB = np.repeat(past1, B, axis=0)
        zB = encode(rng.uniform(-1.5, 1.5, size=(B, 2)).astype(np.float32))
        own = sampler.streams(pastB, stream_rngs(seed, B))
        one = sampler.streams(pastB, stream_rngs(seed, B))
        own.step(zB), one.step(zB[0])  # warm: caches, and numba's loop loaded where installed
        ours, shared, ref, lat = [], [], [], []
        for _ in range(rounds):
            t = np.array(CLOCK.calls(lambda st=own, z=zB: st.step(z), seconds, 2))
            ours.append(B / t.mean())
            lat.extend(t)
            t = np.array(CLOCK.calls(lambda st=one, z=zB[0]: st.step(z), seconds, 2))
            shared.append(B / t.mean())
            ref.append(_reference_fps(naive, D, B, seconds))
        lat = np.array(lat)
        label = "one stream" if B == 1 else f"{B:4d} agents, own states"
        print("  " + ratio_line(label, ours, ref, "frames/s"))
        if B > 1:
            print("  " + ratio_line(f"{B:4d} agents, one state", shared, ref, "frames/s"))
        print(
            f"      latency per step median {np.median(lat) * 1e3:.3f} ms, p99 "
            f"{np.percentile(lat, 99) * 1e3:.3f} ms ({B / np.median(lat) / 30:.0f} agents in "
            "real time at 30 fps)"
        )
        out[B] = {"own": ours, "one": shared, "reference": ref}
    return out


def _reference_fps(naive, D: int, B: int, seconds: float) -> float:
    """The reference's frames per second with B streams, over about ``seconds`` (its own
    wall-clock figure; on the CPU clock the whole call is timed)."""
    rate = naive.gen(2, D, 30, B)  # a short run to size the measured one
    frames = max(2, round(seconds * rate / B))
    if CLOCK.name == "wall clock":
        return float(naive.gen(frames, D, 30, B))
    return frames * B / CLOCK.time(lambda: naive.gen(frames, D, 30, B))


def pose_speed(ckpt, seconds: float, seed: int) -> None:
    """What a game loop gets: ``Crowd.step`` (model rows and decoded poses: rotations,
    quaternions, Euler channels, root transform, world positions) of a trained checkpoint,
    decoded as they are (``feet=False``) and with planted feet (the default), beside
    ``Crowd.step_rows`` (the model's rows alone) of the same crowd."""
    from affectmotion.generate.agent import Crowd

    print(
        "  crowd with poses (Crowd.step: rows + rotations, channels, root, positions; median "
        "step, and as a multiple of the model's rows alone):"
    )
    rng = np.random.default_rng(seed)
    for B in (1, 16, 128, 512):
        state = rng.uniform(-1.5, 1.5, size=(B, 2))
        v, a = state[:, 0], state[:, 1]
        values = np.stack([v, a], axis=1)
        times = {}
        for feet in (False, True):
            crowd = Crowd(ckpt, B, rng=seed, feet=feet)
            crowd.step(v, a)  # seeded
            t = CLOCK.calls(lambda c=crowd, v=v, a=a: c.step(v, a), seconds, 2)
            times[feet] = float(np.median(t))
        r = np.median(CLOCK.calls(lambda c=crowd, x=values: c.step_rows(x), seconds, 2))
        plain, planted = times[False], times[True]
        print(
            f"    {B:4d} agents: rows {r * 1e3:7.2f} ms | decoded {plain * 1e3:7.2f} ms "
            f"({plain / r:4.2f}x, {B / plain:6.0f} frames/s) | with planted feet "
            f"{planted * 1e3:7.2f} ms ({planted / r:4.2f}x, {B / planted:6.0f} frames/s, "
            f"{B / planted / 30:5.0f} agents in real time at 30 fps)"
        )


def paper_model(seed: int) -> FCRBM:
    cfg = FCRBMConfig(n_visible=66, n_context=2, n_hidden=400, n_factors=300, order=6)
    m = FCRBM.init(cfg, np.random.default_rng(seed))
    for k in m.params:
        m.params[k] *= np.float32(3.0)
    return m


# -- quality -----------------------------------------------------------------------------------
def training_motions(ckpt, data: str | None) -> list:
    """The recorded motions the checkpoint was trained on."""
    from affectmotion.corpus import load_corpus

    corpus = ckpt.meta.corpus
    if not corpus:
        raise SystemExit("the checkpoint does not name its training corpus (meta.corpus)")
    fps = float(ckpt.representation.fps_)
    clips = load_corpus(corpus, data, fps=fps)
    names = set(ckpt.meta.train_clips or [c.name for c in clips])
    return [c.motion for c in clips if c.name in names]


def training_reference(ckpt, motions: list) -> Q.Reference:
    """The reference statistics of the checkpoint's training motions (printed)."""
    corpus = ckpt.meta.corpus
    t0 = CLOCK.now()
    ref = Q.reference(motions)
    print(
        f"training reference from {len(motions)} clips of {corpus} ({CLOCK.now() - t0:.0f}"
        f" s): speed {ref.speed:.1f}/s, joint speed {ref.joint_speed:.1f}/s, per-second pose "
        f"variance {ref.variance:.1f}, largest per-frame joint change {ref.max_change:.2f}"
    )
    return ref


def states() -> dict[str, tuple[float, float]]:
    out = {z: zone_centre(z) for z in ZONES}
    out.update(CORNERS)
    return out


def stability(ckpt, ref: Q.Reference, frames: int, seed: int, streams: int = 1) -> bool:
    """Every state's ``streams`` independent streams (one batch, each seeded from its own pick
    of the nearest zone's windows) must stay bounded, walking and moving; a state's line shows
    its worst stream and names the seed windows of those that fail."""
    print(
        f"stability: {frames} frames ({frames / ckpt.representation.fps_ / 60:.1f} min) each, "
        f"{streams} stream{'s' if streams > 1 else ''} per state"
    )
    ok_all, n_bad_all = True, 0
    for name, (v, a) in states().items():
        t0 = CLOCK.now()
        with np.errstate(all="ignore"):
            gen = generate(ckpt, constant(v, a), frames, count=streams, rng=seed, progress=False)
        checks, speeds, failed = [], [], []
        for i, m in enumerate(generation_motions(ckpt, gen)):
            if not np.all(np.isfinite(gen.rows[i])):
                bad = int(np.argmax(~np.isfinite(gen.rows[i]).all(axis=1)))
                failed.append(f"{gen.sources[i]} (DIVERGED: NaN/inf from frame {bad})")
                continue
            s = Q.stability(m, ref)
            checks.append(s)
            speeds.append(K.walking_speed(m).mean())
            if not s.ok:
                failed.append(gen.sources[i])
        ok = not failed
        ok_all &= ok
        n_bad_all += len(failed)
        line = f"  {name:6s} ({v:+.1f}, {a:+.1f}): {'ok  ' if ok else 'FAIL'} "
        if streams > 1:
            line += f"{streams - len(failed)} of {streams} streams, "
        if checks:
            line += (
                f"worst excursion {max(c.worst_excess for c in checks):6.2f} of the 3x box, "
                f"slowest second {min(c.min_speed for c in checks):5.2f} x training speed, "
                f"stillest second {min(c.min_variance for c in checks):5.2f} x training "
                f"variance, mean speed {np.mean(speeds):6.1f}/s "
            )
        print(line + f"({CLOCK.now() - t0:.0f} s)")
        if failed:
            print(f"         failing streams' seeds: {', '.join(failed)}")
    total = len(states()) * streams
    print(f"stability: {'all ok' if ok_all else 'NOT all ok'} ({total - n_bad_all} of {total})")
    return ok_all


def control(ckpt, seed: int, frames: int = 900, warm: int = 90, count: int = 16) -> bool:
    """Mean walking and joint speed at arousal -1.5 ... +1.5 for valence -1, 0, +1. The mean is
    over ``count`` streams, each seeded from its own pick of the zone's windows: a zone recorded
    by two sets that walk differently (dataset-1's tired, dataset-2's exhausted) needs enough
    streams that both take part."""
    arousals = np.linspace(-1.5, 1.5, 7)
    print(
        f"control: mean walking speed / mean joint speed (units/s) over {frames} frames after "
        f"{warm} of warm-up, {count} streams each"
    )
    print("  valence | " + " ".join(f"a={a:+.1f}".rjust(13) for a in arousals))
    ok_all = True
    for v in (-1.0, 0.0, 1.0):
        speeds, jspeeds = [], []
        for a in arousals:
            with np.errstate(all="ignore"):
                gen = generate(ckpt, constant(v, a), warm + frames, count=count, rng=seed)
            ws, js = [], []
            for m in generation_motions(ckpt, gen) if np.all(np.isfinite(gen.rows)) else []:
                m = m.slice(warm, m.n_frames)
                ws.append(K.walking_speed(m).mean())
                js.append(K.joint_speed(m).mean())
            speeds.append(float(np.mean(ws)) if ws else float("nan"))
            jspeeds.append(float(np.mean(js)) if js else float("nan"))
        walk_up, joint_up = bool(np.all(np.diff(speeds) > 0)), bool(np.all(np.diff(jspeeds) > 0))
        ok_all &= walk_up and joint_up
        cells = " ".join(f"{s:6.1f}/{j:6.1f}" for s, j in zip(speeds, jspeeds, strict=True))
        verdict = "monotonic" if walk_up and joint_up else "NOT monotonic"
        parts = f"walking {'up' if walk_up else 'NOT'}, joints {'up' if joint_up else 'NOT'}"
        print(f"  {v:+7.1f} | {cells}  {verdict} ({parts})")
        table = ckpt.context.implied.get(TEMPO)
        if table is not None:  # what the tempo unit asked for, as a walking speed
            asked = TempoScale.from_dict(ckpt.meta.tempo_scale).speed(
                table(np.full_like(arousals, v), arousals)
            )
            print("   tempo  | " + " ".join(f"{x:6.1f}".rjust(13) for x in asked))
    return ok_all


def tempo_control(ckpt, seed: int, frames: int = 600, warm: int = 90, count: int = 4) -> bool:
    """A tempo model with the tempo given: walking speed at tempo -2 ... +2 in eight states."""
    if TEMPO not in ckpt.context.names:
        raise SystemExit("this model's context has no tempo (train --context ... tempo)")
    scale = TempoScale.from_dict(ckpt.meta.tempo_scale)
    tempos = np.linspace(-2.0, 2.0, 5)
    print(
        f"tempo: mean walking speed (units/s) over {frames} frames after {warm} of warm-up, "
        f"{count} streams each, at tempo " + ", ".join(f"{t:+.0f}" for t in tempos)
    )
    print("  asked   | " + " ".join(f"{scale.speed(t):6.0f}" for t in tempos))
    states = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 0), (0, 1), (1, 0), (1, 1)]
    rising = 0
    for v, a in states:
        speeds = []
        for t in tempos:
            state = constant(v, a, t, names=("valence", "arousal", TEMPO))
            with np.errstate(all="ignore"):
                gen = generate(ckpt, state, warm + frames, count=count, rng=seed)
            speeds.append(
                np.mean([K.walking_speed(m.slice(warm, m.n_frames)).mean() for m in
                         generation_motions(ckpt, gen)])
            )  # fmt: skip
        up = bool(np.all(np.diff(speeds) > 0))
        rising += up
        cells = " ".join(f"{x:6.0f}" for x in speeds)
        print(f"  {v:+.0f}, {a:+.0f}  | {cells}  {'rising' if up else 'NOT rising'}")
    print(f"tempo: speed rises with the tempo in {rising} of {len(states)} states")
    return rising == len(states)


def transitions(ckpt, ref: Q.Reference, seed: int) -> bool:
    fps = float(ckpt.representation.fps_)
    hold, ramp, after = round(5 * fps), round(2 * fps), round(10 * fps)
    pairs = [("LVLA", "HVHA"), ("HVHA", "LVLA"), ("NVLA", "NVHA"), ("NVHA", "NVLA")]
    pairs += [p for p in PAPER_TRANSITIONS if p not in pairs]  # the rest of Fig. 5
    print(
        f"transitions: hold 5 s, ramp 2 s, then 10 s; per-frame change limit {ref.max_change:.2f}"
    )
    ok_all = True
    for a, b in pairs:
        sa, sb = zone_centre(a), zone_centre(b)
        with np.errstate(all="ignore"):
            gen = generate(ckpt, transition(sa, sb, hold, ramp), hold + ramp + after, rng=seed)
            tgt = generate(ckpt, constant(*sb), 30 * round(fps), count=4, rng=seed + 1)
        if not (np.all(np.isfinite(gen.rows)) and np.all(np.isfinite(tgt.rows))):
            print(f"  {a} -> {b}: DIVERGED")
            ok_all = False
            continue
        m = generation_motions(ckpt, gen)[0]
        lo, hi = Q.speed_band(generation_motions(ckpt, tgt), skip=90)  # the new state's pace
        change = K.frame_change(m)[hold - 1 : hold + ramp]
        speed = K.walking_speed(m)
        win = round(fps)
        end = hold + ramp
        reached = None
        for t in range(end, len(speed) - win):
            if lo <= speed[t : t + win].mean() <= hi:
                reached = (t - end) / fps
                break
        ok = change.max() <= ref.max_change and reached is not None and reached <= 2.0
        ok_all &= ok
        # the 10 s after the ramp: does the new state keep walking and moving?
        after_ramp = Q.stability(m.slice(end, m.n_frames), ref)
        print(
            f"  {a} -> {b}: {'ok  ' if ok else 'FAIL'} largest change during the ramp "
            f"{change.max():.2f}; target speed band {lo:.0f}-{hi:.0f}/s reached "
            + (f"{reached:.1f} s after the ramp" if reached is not None else "never")
            + f"; afterwards stillest second {after_ramp.min_variance:.2f} x training variance"
            + ("" if after_ramp.moving else " (freezes)")
        )
    return ok_all


def fig5_walking(ckpt, ref: Q.Reference, motions, seeds: int = 4) -> int:
    """The paper's Fig. 5 transitions (2 s hold, 3 s ramp, 6 s after), ``seeds`` runs each:
    how many keep walking upright after the ramp (moving and walking as in the stability check,
    and the figure's height at least 0.85 of the recordings')."""
    fps = float(ckpt.representation.fps_)
    hold, ramp, after = round(2 * fps), round(3 * fps), round(6 * fps)

    def height(m) -> np.ndarray:
        body, _ = K.body_frame(m, ref.root)
        return body[:, :, 1].max(axis=1) - body[:, :, 1].min(axis=1)

    tall = float(np.mean(np.concatenate([height(m) for m in motions])))
    print(f"Fig. 5 transitions: {hold / fps:.0f} s hold, {ramp / fps:.0f} s ramp, {seeds} seeds")
    good = 0
    for a, b in PAPER_TRANSITIONS:
        cells = []
        for seed in range(seeds):
            sched = transition(zone_centre(a), zone_centre(b), hold, ramp)
            with np.errstate(all="ignore"):
                gen = generate(ckpt, sched, hold + ramp + after, rng=seed)
            m = generation_motions(ckpt, gen)[0]
            rest = m.slice(hold + ramp, m.n_frames)
            s = Q.stability(rest, ref)
            h = float(height(rest).mean()) / tall
            ok = s.finite and s.walking and s.moving and h >= 0.85
            good += ok
            word = "walks" if ok else "FAIL "
            cells.append(f"{word} (height {h:.2f}, still {s.min_variance:.2f})")
        print(f"  {a} -> {b}: " + ", ".join(cells))
    print(f"  {good} of {len(PAPER_TRANSITIONS) * seeds} runs keep walking upright after the ramp")
    return good


def main() -> int:
    args = ARGS
    assert args is not None
    if args.what == "speed":
        ckpt = load_checkpoint(args.model or default_model_path())
        naive = load_reference(args.reference_file)
        if args.model:
            encode = _checkpoint_coding(ckpt)
            speed(ckpt.model, args.seconds, args.seed, naive, args.rounds, encode)
        else:
            speed(paper_model(args.seed), args.seconds, args.seed, naive, args.rounds)
        pose_speed(ckpt, args.seconds, args.seed)
        return 0
    if not args.model:
        print("--model CHECKPOINT is needed for this benchmark", file=sys.stderr)
        return 2
    ckpt = load_checkpoint(args.model)
    print(f"model {args.model}: {ckpt.model.config.to_dict()}, {len(ckpt.history)} epochs")
    if args.what in ("speed", "all"):
        naive = load_reference(args.reference_file)
        speed(paper_model(args.seed), args.seconds, args.seed, naive, args.rounds)
    results = {}
    needs_ref = args.what not in ("control", "tempo")
    motions = training_motions(ckpt, args.data) if needs_ref else []
    ref = training_reference(ckpt, motions) if needs_ref else None
    if args.what in ("stability", "all"):
        results["stability"] = stability(ckpt, ref, args.frames, args.seed, args.streams)
    if args.what in ("control", "all"):
        results["control"] = control(ckpt, args.seed)
    if args.what == "tempo" or (args.what == "all" and TEMPO in ckpt.context.names):
        results["tempo"] = tempo_control(ckpt, args.seed)
    if args.what in ("transitions", "all"):
        results["transitions"] = transitions(ckpt, ref, args.seed)
        walking = fig5_walking(ckpt, ref, motions)
        results["fig5 walking"] = walking == len(PAPER_TRANSITIONS) * 4
    print("summary: " + ", ".join(f"{k} {'ok' if v else 'NOT ok'}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
