"""Can the FCRBM learn Bandai's gestures (bow, bye, byebye, guide)? Measured (issue 22).

    python benchmarks/bench_gestures.py [--data DIR] [--seed 0] [--epochs 300]
        [--hidden 200 --factors 150] [--context-noise 0.3] [--model M] [--keep DIR]
        [--phase] [--folds] [--seeds 3] [--takes] [--only start|mid]

1. A manifest (in a temporary folder, or ``--keep DIR``) of Bandai dataset-1's bow, bye,
   byebye and guide takes of the 8 affect-annotated styles: valence and arousal from the
   annotation, ``movement`` = the gesture. Printed: frames per gesture and style, and per
   gesture the takes that start standing and then act, the seconds standing before the
   action, the action, the seconds after, and how many training windows (6 standing frames,
   then one) start the action against how many stay standing.
2. An FCRBM trained on it as the ``bandai-locomotion`` model was (200 hidden, 150 factors,
   constant context unit, context noise 0.3, past noise 0.5, order 6, ``--context valence
   arousal movement``, no held-out clip, seed windows balanced over the gestures and unvetted:
   the vetting probes walking), ``--epochs`` epochs; or ``--model M``, such a checkpoint.
3. Replays, ``--seeds`` clips per take: from every take's first 6 frames, its own style and
   gesture, the take's length + 2 s (the model's frames, zero-phase smoothing, feet not
   planted), measured against the recording: the action curve (bow: trunk pitch, hips ->
   neck against the vertical, degrees; bye, byebye, guide: the higher hand over the shoulder,
   cm), its largest excursion from the seed's last frame and its correlation with the
   recorded curve, in time and at the best lag within -1..+2 s (the action reproduced: half
   the recorded excursion or more and r >= 0.5; counted over the takes that start standing
   and act); the nearest recording of the same style by DTW over body-frame hand, elbow, head
   and chest positions ("stand", the seed's last pose held, scored the same way); the joint
   speed during the take against the recording's, and in the 2 s after it against the
   recording's last 0.5 s (frozen: under a quarter; moving on: over 3 times); the hips' drift.
   Then the same from a mid-action window (the 6 frames before a third of the take), against
   the rest of the recording (there the seed pose alone already names the gesture).
4. Commands: from every take's first 6 frames, each of the 4 gestures commanded in turn
   (style kept): how often the nearest recording is the commanded gesture (a model blind to
   the gesture scores 25%), and the commanded action's excursion against the recorded one.
5. ``--phase``: the same with a phase context, time since the take started over its recorded
   duration (0..1, held at 1 after). The manifest gives one label per clip, so each take is
   cut into 10 segments written as BVH files (each with the 6 frames before it, so that every
   training window of the take is seen once) labelled with their mean phase; generation ramps
   the phase 0 -> 1 over the recorded length. A piecewise-constant stand-in for a per-frame
   context, which the corpus tools do not have.
6. ``--folds``: held-out takes instead of replays of trained ones: 4 trainings, fold k
   without style i's gesture (i + k) mod 4 (8 takes), scored on those takes.

Run under ``nice -n 15`` with ``OPENBLAS_NUM_THREADS=1`` on a shared machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.movement import movement_types, unit_name
from affectmotion.generate.export import generation_motions
from affectmotion.generate.sampler import generate
from affectmotion.generate.schedule import Schedule
from affectmotion.mocap.bvh import write_bvh
from affectmotion.mocap.files import read_motion
from affectmotion.mocap.kinematics import heading_of_rotations, yaw_matrices
from affectmotion.mocap.resample import resample
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.paths import find_data_root
from affectmotion.training import load_config, train

GESTURES = ("bow", "bye", "byebye", "guide")
STYLES = ("happy", "proud", "active", "normal", "tired", "angry", "not-confident", "sad")
FPS = 30.0
ORDER = 6
EXTRA = int(2 * FPS)  # generated beyond the take's length
POSE_JOINTS = ("Head", "Chest", "LowerArm_L", "LowerArm_R", "Hand_L", "Hand_R")
LAG = (int(FPS), int(2 * FPS))  # the action may come up to 1 s early or 2 s late
SEGMENTS = 10  # --phase: segments per take
#: an action counts as recorded when its curve moves this far (cm for the hand, degrees for bow)
RECORDED_ACTION = {"bow": 10.0, "bye": 10.0, "byebye": 10.0, "guide": 10.0}


# -- data --------------------------------------------------------------------------------------
def takes(data: Path) -> list[dict]:
    """The gesture takes of the annotated styles: path, gesture, style, valence, arousal,
    motion (30 fps)."""
    table = read_annotation()
    d1 = data / "bandai" / "dataset-1" / "data"
    out = []
    for g in GESTURES:
        for s in STYLES:
            p = d1 / f"dataset-1_{g}_{s}_001.bvh"
            v, a = table[s]
            out.append(
                {"path": p, "gesture": g, "style": s, "valence": v, "arousal": a,
                 "motion": resample(read_motion(p), FPS)}
            )  # fmt: skip
    return out


def write_manifest(rows: list[dict], folder: Path) -> Path:
    """``manifest.csv``: path (absolute), valence, arousal, movement, style (+ phase)."""
    phase = "phase" in rows[0]
    lines = ["path,valence,arousal,movement,style" + (",phase" if phase else "")]
    for r in rows:
        line = f"{r['path']},{r['valence']:g},{r['arousal']:g},{r['gesture']},{r['style']}"
        lines.append(line + (f",{r['phase']:.4f}" if phase else ""))
    path = folder / ("manifest-phase.csv" if phase else "manifest.csv")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def segment_rows(recs: list[dict], folder: Path) -> list[dict]:
    """--phase: each take cut into SEGMENTS BVH files (each with the ORDER frames before it),
    labelled with the segment's mean phase (time since the start / the take's length)."""
    out = []
    for r in recs:
        m: Motion = r["motion"]
        n = m.n_frames
        cuts = np.linspace(ORDER, n, SEGMENTS + 1).round().astype(int)
        for k in range(SEGMENTS):
            lo, hi = cuts[k], cuts[k + 1]
            if hi <= lo:
                continue
            p = folder / f"{r['gesture']}_{r['style']}_{k:02d}.bvh"
            write_bvh(p, m.slice(lo - ORDER, hi))
            out.append({**r, "path": p, "phase": float((lo + hi - 1) / 2 / n)})
    return out


def frame_table(recs: list[dict]) -> None:
    """Frames per gesture and style."""
    print("\nframes (30 fps) per gesture and style")
    print("| gesture | " + " | ".join(STYLES) + " | all |")
    print("| --- |" + " --- |" * (len(STYLES) + 1))
    for g in GESTURES:
        n = [r["motion"].n_frames for r in recs if r["gesture"] == g]
        print(f"| {g} | " + " | ".join(map(str, n)) + f" | {sum(n)} |")
    total = sum(r["motion"].n_frames for r in recs)
    print(f"all: {len(recs)} takes, {total} frames ({total / FPS:.0f} s)")


# -- training ----------------------------------------------------------------------------------
def train_model(manifest: Path, out: Path, args: argparse.Namespace, phase: bool):
    context = ["valence", "arousal", "movement"] + (["phase"] if phase else [])
    config = load_config("paper").with_overrides(
        {
            ("model", "n_hidden"): args.hidden,
            ("model", "n_factors"): args.factors,
            ("model", "context_constant"): True,
            ("train", "epochs"): args.epochs,
            ("train", "past_noise_std"): 0.5,
            ("train", "context_noise_std"): args.context_noise,
            ("data", "context"): context,
            ("data", "holdout"): ["none"],
            ("data", "seed_balance"): "movement",
            ("data", "vet_seconds"): 0.0,
        }
    )
    t0 = time.perf_counter()
    ckpt = train(str(manifest), config, seed=args.seed, out=out, allow_outside=True)
    last = ckpt.history[-1] if ckpt.history else {}
    print(
        f"trained {args.epochs} epochs ({args.hidden} hidden, {args.factors} factors, context "
        f"noise {args.context_noise:g}) in "
        f"{time.perf_counter() - t0:.0f} s, "
        f"reconstruction error {last.get('recon_error', float('nan')):.4f} -> {out}"
    )
    return ckpt


# -- features ----------------------------------------------------------------------------------
def body(m: Motion) -> dict[str, np.ndarray]:
    """Body-frame (hips' ground position and heading removed) positions (F, 3) of the named
    joints, cm, Y up."""
    names = list(m.skeleton.names)
    rot, pos = m.skeleton.world_transforms(m.values)
    h = names.index("Hips")
    psi = np.unwrap(heading_of_rotations(rot[:, h]))
    rel = pos - pos[:, h : h + 1] * np.array([1.0, 0.0, 1.0])
    rel = np.einsum("fij,fpj->fpi", np.swapaxes(yaw_matrices(psi), 1, 2), rel)
    out = {n: rel[:, names.index(n)] for n in (*POSE_JOINTS, "Hips", "Neck", "UpperArm_R")}
    out["ground"] = pos[:, h][:, [0, 2]]
    out["all"] = rel
    return out


def action_curve(b: dict, gesture: str) -> np.ndarray:
    """Bow: trunk pitch (hips -> neck against the vertical, degrees, + forward); the others:
    the higher hand's height over the right shoulder (cm)."""
    if gesture == "bow":
        v = b["Neck"] - b["Hips"]
        return np.degrees(np.arctan2(v[:, 2], v[:, 1]))
    return np.maximum(b["Hand_L"][:, 1], b["Hand_R"][:, 1]) - b["UpperArm_R"][:, 1]


def pose_seq(b: dict) -> np.ndarray:
    """(F, 18): body-frame positions of POSE_JOINTS relative to the hips."""
    return np.concatenate([b[n] - b["Hips"] for n in POSE_JOINTS], axis=1)


def joint_speed(b: dict) -> np.ndarray:
    """Mean body-frame joint speed per frame step (F - 1,), cm/s."""
    return np.linalg.norm(np.diff(b["all"], axis=0), axis=2).mean(axis=1) * FPS


def dtw(a: np.ndarray, b: np.ndarray) -> float:
    """DTW distance of two (T, D) sequences: mean Euclidean frame distance on the best path."""
    cost = np.linalg.norm(a[:, None] - b[None], axis=2).tolist()
    m = len(cost[0])
    inf = float("inf")
    prev = [(0.0, 0)] + [(inf, 0)] * m  # (accumulated cost, path length) of row i - 1
    for row in cost:
        cur = [(inf, 0)]
        for j in range(1, m + 1):
            best = min(prev[j - 1], prev[j], cur[j - 1])
            cur.append((best[0] + row[j - 1], best[1] + 1))
        prev = cur
    total, steps = prev[m]
    return total / steps


def starts_standing(r: dict) -> bool:
    """Whether a take starts standing: the hands under the shoulders (bow: the trunk pitch
    under 15 degrees) at its first frame."""
    c = action_curve(body(r["motion"]), r["gesture"])
    return bool(c[0] <= (15.0 if r["gesture"] == "bow" else 0.0))


def timing_table(recs: list[dict]) -> None:
    """Per gesture, from the recordings: how many takes start standing (the hands under the
    shoulders; bow: the trunk under 15 degrees) and then act (an excursion of at least
    RECORDED_ACTION), the seconds standing before the action (its curve's excursion from
    frame 0 over a fifth of its largest, at least 5), the action's length, the seconds after
    it, and the training windows (ORDER frames of standing history, then a frame) that start
    the action against those that stay standing, before and after."""
    print("\nthe takes' timing (s, median) and the windows that start an action")
    print("| gesture | takes starting standing, with an action | standing before | action | "
          "standing after "
          "| windows starting the action / standing windows |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for g in GESTURES:
        before, during, after, stand = [], [], [], 0
        for r in (r for r in recs if r["gesture"] == g):
            if not starts_standing(r):
                continue
            c = action_curve(body(r["motion"]), g)
            exc = np.abs(c - c[0])
            act = np.flatnonzero(exc > max(0.2 * exc.max(), 5.0))
            if not len(act) or exc.max() < RECORDED_ACTION[g]:
                continue  # no action to speak of (not-confident's fidgets)
            on, off = act[0], act[-1]
            before.append(on / FPS)
            during.append((off - on + 1) / FPS)
            after.append((len(c) - 1 - off) / FPS)
            stand += max(on - ORDER, 0) + max(len(c) - 1 - off - ORDER, 0)
        n = len(before)
        print(
            f"| {g} | {n} of 8 | {np.median(before):.1f} | {np.median(during):.1f} | "
            f"{np.median(after):.1f} | {n} / {stand} |"
        )


# -- generation and scores ---------------------------------------------------------------------
def schedule(ckpt, r: dict, gesture: str, total: int, offset: int) -> Schedule:
    """Style ``r``'s valence and arousal and ``gesture`` held (and, with a phase context, the
    phase ramping from ``offset / total`` to 1 over the ``total``-frame take's rest, then held)."""
    types = movement_types(ckpt.context)
    names = ["valence", "arousal", *(unit_name(m) for m in types)]
    row = [r["valence"], r["arousal"], *(float(m == gesture) for m in types)]
    if "phase" not in ckpt.context.names:
        return Schedule(np.array([0]), np.array([row]), tuple(names))
    end = max(total - offset - 1, 1)
    points = [[*row, offset / total], [*row, 1.0]]
    return Schedule(np.array([0, end]), np.array(points), (*names, "phase"))


def _corr(gen: np.ndarray, rec: np.ndarray, lag: int) -> float:
    """Pearson r of the recorded curve and the generated one ``lag`` frames later (earlier
    when negative; the overlap only); 0 where either is flat."""
    a, b = (gen[lag : lag + len(rec)], rec) if lag >= 0 else (gen, rec[-lag:])
    k = min(len(a), len(b))
    a, b = a[:k], b[:k]
    return float(np.corrcoef(a, b)[0, 1]) if a.std() > 1e-6 and b.std() > 1e-6 else 0.0


def run_clip(ckpt, seed_take: dict, target: dict, start: int, seed: int) -> dict:
    """Generate from ``seed_take``'s frames [start - ORDER, start) with ``target``'s gesture
    (same style) for the rest of ``target`` + EXTRA frames; measured against ``target``'s
    frames from ``start``."""
    m: Motion = target["motion"]
    g_name = target["gesture"]
    rest = m.n_frames - start
    window = seed_take["motion"].slice(start - ORDER, start)
    sched = schedule(ckpt, target, g_name, m.n_frames, start)
    gen = generate(ckpt, sched, rest + EXTRA, rng=seed, seed_motion=window)
    g, rec = body(generation_motions(ckpt, gen, feet=False)[0]), body(m)
    curve_g, curve_r = action_curve(g, g_name), action_curve(rec, g_name)
    base = float(action_curve(body(window), g_name)[-1])
    sp_g, sp_r = joint_speed(g), joint_speed(rec)
    a, b = curve_g[:rest], curve_r[start:]
    lags = {lag: _corr(curve_g, b, lag) for lag in range(-LAG[0], LAG[1] + 1)}
    best = max(lags, key=lags.get)
    return {
        "corr": lags[0],
        "corr_lag": lags[best],
        "lag": best / FPS,
        "exc_rec": float(np.abs(b - curve_r[start - 1]).max()),
        "exc_gen": float(np.abs(a - base).max()),
        "exc_all": float(np.abs(curve_g - base).max()),
        "end_rec": float(b[-1] - curve_r[start - 1]),
        "end_gen": float(curve_g[-1] - base),
        "pose": pose_seq(g)[:rest],
        "speed_gen": float(sp_g[: rest - 1].mean()),
        "speed_rec": float(sp_r[start:].mean()),
        "tail_speed": float(sp_g[rest:].mean()),
        "rec_end_speed": float(sp_r[-15:].mean()),
        "drift": float(np.linalg.norm(g["ground"][-1] - g["ground"][0])),
        "stand": np.repeat(pose_seq(body(window))[-1:], rest, axis=0),
    }


def nearest(pose: np.ndarray, recs: list[dict], style: str, start_of: dict) -> tuple[str, dict]:
    """The gesture of the same style's recording nearest ``pose`` by DTW (each recording from
    the frame ``start_of[gesture]``), and every distance."""
    d = {}
    for r in recs:
        if r["style"] == style:
            p = pose_seq(body(r["motion"]))[start_of[r["gesture"]] :]
            d[r["gesture"]] = dtw(pose[::2], p[::2])  # every other frame: 15 fps
    return min(d, key=d.get), d


def start_frame(r: dict, where: str) -> int:
    """Where generation starts in a take: after its first ORDER frames, or at a third."""
    return ORDER if where == "start" else max(ORDER, r["motion"].n_frames // 3)


def replay(
    ckpt, recs: list[dict], targets: list[dict], seeds: int, seed: int, where: str, show: bool
) -> dict[str, list]:
    """Every take of ``targets`` generated from its own frames at ``where`` with its own style
    and gesture, ``seeds`` times, scored against ``recs`` (:func:`print_replay` sums up)."""
    if show:
        print(f"\n{where}: | take | excursion rec / gen | end rec / gen | r | nearest | joint "
              "speed rec / gen, tail / rec end (cm/s) | drift cm |")  # fmt: skip
    rows: dict[str, list] = {g: [] for g in GESTURES}
    for r in targets:
        k = recs.index(r)
        starts = {q["gesture"]: start_frame(q, where) for q in recs if q["style"] == r["style"]}
        for j in range(seeds):
            s = run_clip(ckpt, r, r, starts[r["gesture"]], seed + 1000 * j + k)
            s["counted"] = where != "start" or starts_standing(r)
            s["near"], _ = nearest(s["pose"], recs, r["style"], starts)
            s["stand_near"], _ = nearest(s["stand"], recs, r["style"], starts)
            rows[r["gesture"]].append(s)
            if show and j == 0:
                print(
                    f"| {r['gesture']} {r['style']} | {s['exc_rec']:.0f} / {s['exc_gen']:.0f} | "
                    f"{s['end_rec']:.0f} / {s['end_gen']:.0f} | {s['corr']:.2f} | {s['near']} | "
                    f"{s['speed_rec']:.1f} / {s['speed_gen']:.1f}, {s['tail_speed']:.1f} / "
                    f"{s['rec_end_speed']:.1f} | {s['drift']:.0f} |"
                )
    return rows


def print_replay(rows: dict[str, list], where: str, seeds: int, what: str = "own") -> None:
    """Per gesture: how often the action is reproduced (among takes whose recorded excursion
    is >= RECORDED_ACTION, and from the start only those starting standing: its curve's
    excursion at least half the recorded one and r >= 0.5, in time, or at the best lag within
    -1..+2 s), the nearest recording, speeds, what follows the take (its last 2 s' joint speed
    under a quarter of the recording's last 0.5 s: frozen; over 3 times: moving on) and whether
    the curve ends (2 s after the take) within 10 cm or degrees of the recording's end."""
    title = "first 6 frames (standing)" if where == "start" else "mid-action window (at 1/3)"
    print(f"\n## {what} take, own gesture, from its {title}; {seeds} seeds per take")
    print(
        "\n| gesture | clips with a recorded action (from the start: of takes starting "
        "standing) | action reproduced: in time / -1..+2 s "
        "(median lag s) | r, median | nearest "
        "recording own gesture: generated / stand | joint speed in the take, generated / "
        "recorded (median) | after the take: frozen / still / moving on | ends within 10 of "
        "the recorded end | drift cm (max) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for g, xs in rows.items():
        acted = [x for x in xs if x["exc_rec"] >= RECORDED_ACTION[g] and x["counted"]]
        done = sum(x["exc_gen"] >= 0.5 * x["exc_rec"] and x["corr"] >= 0.5 for x in acted)
        late = [x for x in acted if x["exc_all"] >= 0.5 * x["exc_rec"] and x["corr_lag"] >= 0.5]
        speed = np.median([x["speed_gen"] / max(x["speed_rec"], 1e-6) for x in xs])
        tail = [x["tail_speed"] / max(x["rec_end_speed"], 1.0) for x in xs]
        states = [sum(t < 0.25 for t in tail), sum(0.25 <= t <= 3 for t in tail)]
        states.append(len(tail) - sum(states))
        print(
            f"| {g} | {len(acted)} of {len(xs)} | {done} / {len(late)} of {len(acted)} "
            f"({np.median([x['lag'] for x in late]) if late else float('nan'):+.1f}) | "
            f"{np.median([x['corr'] for x in xs]):.2f} | "
            f"{sum(x['near'] == g for x in xs)} / {sum(x['stand_near'] == g for x in xs)} of "
            f"{len(xs)} | {speed:.2f} | {' / '.join(map(str, states))} | "
            f"{sum(abs(x['end_gen'] - x['end_rec']) <= 10 for x in xs)} of {len(xs)} | "
            f"{max(x['drift'] for x in xs):.0f} |"
        )


def command(ckpt, recs: list[dict], seed: int) -> None:
    """From every take's first 6 frames, each gesture commanded in turn (the take's style):
    the nearest recording (same style, DTW) against the commanded gesture, and the commanded
    gesture's action curve excursion (generated / recorded, median)."""
    print("\n## every take's first 6 frames, each gesture commanded (style kept)")
    print("| commanded | " + " | ".join(f"nearest {g}" for g in GESTURES) + " | excursion "
          "generated / recorded (median) |")  # fmt: skip
    print("| --- |" + " --- |" * (len(GESTURES) + 1))
    starts = {g: ORDER for g in GESTURES}
    right = total = 0
    for i, g in enumerate(GESTURES):
        counts = dict.fromkeys(GESTURES, 0)
        ratios = []
        for k, r in enumerate(recs):
            target = next(q for q in recs if q["style"] == r["style"] and q["gesture"] == g)
            s = run_clip(ckpt, r, target, ORDER, seed + 100 * i + k)
            near, _ = nearest(s["pose"], recs, r["style"], starts)
            counts[near] += 1
            ratios.append(s["exc_gen"] / max(s["exc_rec"], 1.0))
        right, total = right + counts[g], total + len(recs)
        print(f"| {g} | " + " | ".join(str(counts[q]) for q in GESTURES)
              + f" | {np.median(ratios):.2f} |")  # fmt: skip
    print(f"commanded gesture nearest: {right} of {total} ({right / total:.0%}; chance 25%)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="data root (default: $AFFECTMOTION_DATA)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=300)
    ap.add_argument("--context-noise", type=float, default=0.3)
    ap.add_argument("--hidden", type=int, default=200)
    ap.add_argument("--factors", type=int, default=150)
    ap.add_argument("--model", default=None, help="a checkpoint trained on the gestures")
    ap.add_argument("--keep", default=None, help="write the manifest and model here")
    ap.add_argument("--phase", action="store_true", help="also train and score with a phase")
    ap.add_argument("--seeds", type=int, default=3, help="clips per take (replays)")
    ap.add_argument("--takes", action="store_true", help="print a line per take")
    ap.add_argument("--folds", action="store_true", help="score held-out takes (4 folds)")
    ap.add_argument("--only", choices=("start", "mid"), default=None)
    args = ap.parse_args()
    recs = takes(find_data_root(args.data))
    frame_table(recs)
    timing_table(recs)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        wheres = [args.only] if args.only else ["start", "mid"]
        for phase in [False, True] if args.phase else [False]:
            print(f"\n# model: gesture context{' + phase' if phase else ''}")
            if args.folds:
                held_out(recs, folder, args, phase, wheres)
                continue
            if args.model and not phase:
                ckpt = load_checkpoint(args.model)
            else:
                rows = segment_rows(recs, folder) if phase else recs
                manifest = write_manifest(rows, folder)
                name = "gestures-phase.npz" if phase else "gestures.npz"
                ckpt = train_model(manifest, folder / name, args, phase)
            for where in wheres:
                rows = replay(ckpt, recs, recs, args.seeds, args.seed, where, args.takes)
                print_replay(rows, where, args.seeds)
            if not args.only or args.only == "start":
                command(ckpt, recs, args.seed)


def fold_of(r: dict) -> int:
    """--folds: the fold holding take ``r`` out, (gesture index - style index) mod 4."""
    return (GESTURES.index(r["gesture"]) - STYLES.index(r["style"])) % len(GESTURES)


def held_out(recs: list[dict], folder: Path, args: argparse.Namespace, phase: bool,
             wheres: list[str]) -> None:  # fmt: skip
    """--folds: 4 trainings, fold k holding out style i's gesture (i + k) mod 4 (so each
    held-out take's style and gesture are both seen in other takes); the held-out takes'
    replays summed over the folds."""
    rows: dict[str, dict[str, list]] = {w: {g: [] for g in GESTURES} for w in wheres}
    for k in range(len(GESTURES)):
        n = len(GESTURES)
        out = [
            r for r in recs if GESTURES.index(r["gesture"]) == (STYLES.index(r["style"]) + k) % n
        ]
        fold = folder / f"fold{k}"
        fold.mkdir(exist_ok=True)
        kept = [r for r in recs if r not in out]
        manifest = write_manifest(segment_rows(kept, fold) if phase else kept, fold)
        ckpt = train_model(manifest, fold / "gestures.npz", args, phase)
        for w in wheres:
            for g, xs in replay(ckpt, recs, out, args.seeds, args.seed, w, args.takes).items():
                rows[w][g].extend(xs)
    for w in wheres:
        print_replay(rows[w], w, args.seeds, "held-out")


if __name__ == "__main__":
    main()
