"""Movement-type benchmarks of a model with a movement context (``bandai-locomotion``).

    python benchmarks/bench_movement.py types [--model M] [--seconds 8] [--seed 0]
    python benchmarks/bench_movement.py transitions [--model M]
    python benchmarks/bench_movement.py path [--model M] [--radius 400]
    python benchmarks/bench_movement.py quality [--model M]
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_movement.py crowd [--agents 10 30 60]

``types``: per movement type, the recordings' root velocity relative to where the figure faces
(the shoulder line's normal, :mod:`affectmotion.evaluate.movement`: forward, side: + the
figure's left, cm/s) and speed, then one generated clip per recorded zone (its centre's valence
and arousal) in that movement: how many move in the type's direction (forward, back, left,
right: by sectors, :data:`~affectmotion.evaluate.movement.FORWARD_SECTOR_DEG`) and how many lie
in the type's speed band (the recorded takes' slowest to fastest, widened by 20%); and the
root's net travel relative to the shoulder line's mean facing (:func:`_across`): how many lie
within 15 degrees of the recordings' range for that type. ``transitions``: walk ->
run -> walk and walk -> walk-left -> walk, 4 s each (cuts, the switch blended:
:mod:`affectmotion.generate.switching`), 4 seeds: the seconds until the 1-s
moving speed reaches the slowest recorded run (or the side velocity half the recorded side
steps'), each segment's mean speed (side velocity) over its last 3 s, and the lowest 1-s
speed (a freeze would show as about 0), at ``--state V A`` (default 0 0). ``path``: the
agent's path follower
(``Agent.step(..., target=...)``) on a figure-8 of two circles of ``--radius`` cm, every
recorded zone, 60 s: root distance to the path (mean, 95th percentile, max, cm); with
``--movement`` (e.g. ``walk-left``) the agent names that type (a side step along the path).
``quality``: per type, 2 clips of 8 s per recorded zone: mean jerk (``evaluate/smoothness.py``)
over the recordings' of that type (all zones pooled; the zone whose clips have the highest
ratio to that pooled figure), and the share of 1-s windows whose joint speed is under a tenth
of the type's recorded one. ``crowd``: the live agents with movement and steering, stepped as one
:class:`~affectmotion.generate.agent.Crowd` on one core (one BLAS thread): N agents, agent ``i``
in its own state (the recorded zones' centres in turn, 0.1 higher in both each round), its
own movement type (the model's types in turn, each agent moving on to the next every
``--switch-seconds``, so the switch blends are timed too) and its own path follower on the
figure-8 (``--radius``) giving its target every frame; ``--seconds`` of frames after 1 s of
warm-up, on the wall clock: frames per second, ms per frame (mean, 95th percentile), the
cores used (CPU time over wall time: 1 or less is one core) and whether that is real time
(``--fps``, 30). ``--separate`` steps N separate
:class:`~affectmotion.generate.agent.Agent` objects one after the other instead.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from affectmotion.affect import zone_centre
from affectmotion.corpus import load_corpus
from affectmotion.corpus.movement import MOVEMENT, movement_types
from affectmotion.evaluate.movement import DIRECTION, facing_offset, root_motion, shoulder_heading
from affectmotion.generate.export import generation_motions
from affectmotion.generate.following import generate_switching
from affectmotion.generate.sampler import generate
from affectmotion.generate.schedule import movement_cuts
from affectmotion.mocap.roles import find_roles
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import resolve_model

RECORDED = ["HVHA", "HVNA", "NVHA", "NVNA", "NVLA", "LVHA", "LVNA", "LVLA"]
WIDEN = 0.2


def _recordings(data: str | None) -> tuple[dict, float]:
    clips = load_corpus("bandai-locomotion", data)
    offset = facing_offset([c.motion for c in clips if c.labels[MOVEMENT] == "walk"])
    by_type: dict[str, list] = {}
    for c in clips:
        by_type.setdefault(str(c.labels[MOVEMENT]), []).append(root_motion(c.motion, offset))
    return by_type, offset


def _across(motion, lo: int = 0, hi: int | None = None) -> float:
    """The root's net travel over frames ``lo:hi`` less the shoulder line's facing (circular
    mean), degrees, + the figure's left: walks read about 0, side steps 20-60 (the shoulders
    turn part way towards the travel), walk-back about 180."""
    pos = motion.positions(include_end_sites=True)[lo:hi]
    roles = find_roles(motion.skeleton.point_names(True))
    facing = np.angle(np.mean(np.exp(1j * shoulder_heading(motion)[lo:hi])))
    return _wrap_deg(np.degrees(_travel(pos[:, roles["pelvis"]]) - facing))


def _travel(points: np.ndarray) -> float:
    """Direction of a point's net ground travel (radians, 0 = +Z, + turns left)."""
    d = points[-1] - points[0]
    return float(np.arctan2(d[0], d[2]))


def _wrap_deg(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


def _band(rec: list) -> tuple[float, float]:
    speeds = [r.speed for r in rec]
    return min(speeds) * (1 - WIDEN), max(speeds) * (1 + WIDEN)


def types(ckpt, args) -> None:
    rec, offset = _recordings(args.data)
    fps = ckpt.fps
    n = int(args.seconds * fps)
    print(f"facing offset (shoulder normal - travel, forward walks): {np.degrees(offset):.1f} deg")
    print(
        "| type | recorded fwd / side / speed (cm/s) | generated fwd / side / speed | "
        "direction | speed band | in band | travel - shoulders (deg): recorded | generated "
        "| within 15 |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    clips = load_corpus("bandai-locomotion", args.data)
    for m in movement_types(ckpt.context):
        r = rec.get(m, [])
        lo, hi = _band(r)
        got, across = [], []
        for k, zone in enumerate(RECORDED):
            v, a = zone_centre(zone)
            gen = generate(ckpt, movement_cuts(ckpt, v, a, [(0, m)]), n, rng=args.seed + k)
            motion = generation_motions(ckpt, gen)[0]
            got.append(root_motion(motion, offset))
            across.append(_across(motion, int(fps)))
        ok = sum(g.direction == DIRECTION.get(m) for g in got)
        band = sum(lo <= g.speed <= hi for g in got)
        ra = np.array([_across(c.motion) for c in clips if c.labels[MOVEMENT] == m])
        if m == "walk-back":  # about 180: measured the other way round
            ra, across = np.mod(ra, 360), np.mod(across, 360)
        near = sum(ra.min() - 15 <= x <= ra.max() + 15 for x in across)

        def mean(xs: list, key: str) -> str:
            return f"{np.mean([getattr(x, key) for x in xs]):.0f}"

        print(
            f"| {m} | {mean(r, 'forward')} / {mean(r, 'side')} / {mean(r, 'speed')} | "
            f"{mean(got, 'forward')} / {mean(got, 'side')} / {mean(got, 'speed')} | "
            f"{ok}/{len(got)} {DIRECTION.get(m)} | {lo:.0f}-{hi:.0f} | {band}/{len(got)} | "
            f"{ra.min():.0f} to {ra.max():.0f} | {np.min(across):.0f} to {np.max(across):.0f} | "
            f"{near}/{len(got)} |"
        )


def _window_stats(motion, offset: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """1-s sliding (speed, side velocity) at every frame from 1 s on."""
    w = int(fps)
    sp, sd = [], []
    for t in range(w, motion.n_frames):
        r = root_motion(motion.slice(t - w, t), offset)
        sp.append(r.speed)
        sd.append(r.side)
    return np.array(sp), np.array(sd)


def transitions(ckpt, args) -> None:
    rec, offset = _recordings(args.data)
    fps = ckpt.fps
    seg = int(4 * fps)
    v, a = args.state
    for first, then in (("walk", "run"), ("walk", "walk-left")):
        if then == "run":  # the slowest recorded run
            goal, what = min(r.speed for r in rec[then]), "speed"
        else:  # half the recorded side steps' mean side velocity
            goal, what = 0.5 * float(np.mean([r.side for r in rec[then]])), "side velocity"
        reach, lowest, segs, across, turned = [], [], [], [], []
        for s in range(args.seeds):
            sched = movement_cuts(ckpt, v, a, [(0, first), (seg, then), (2 * seg, first)])
            gen = generate_switching(ckpt, sched, 3 * seg, rng=args.seed + s)
            m = generation_motions(ckpt, gen)[0]
            sp, sd = _window_stats(m, offset, fps)
            t0 = seg - int(fps)  # index of the window ending at the cut
            after = sp[t0 : t0 + seg] if then == "run" else sd[t0 : t0 + seg]
            hit = np.flatnonzero(after >= goal)
            reach.append(hit[0] / fps if len(hit) else np.inf)
            lowest.append(float(sp.min()))
            segs.append([root_motion(m.slice(k * seg + 30, (k + 1) * seg), offset)
                         for k in range(3)])  # fmt: skip
            # facing-free: the travel after the cut against the walk's before it, and against
            # the shoulder line (the head's heading is no facing for the sad style)
            hips = m.positions(include_end_sites=True)[:, find_roles(
                m.skeleton.point_names(True))["pelvis"]]  # fmt: skip
            turned.append(_wrap_deg(np.degrees(
                _travel(hips[seg + 30 : 2 * seg]) - _travel(hips[seg - 60 : seg]))))  # fmt: skip
            across.append(_across(m, seg + 30, 2 * seg))
        key = "speed" if then == "run" else "side"
        mean = [np.mean([getattr(x[k], key) for x in segs]) for k in range(3)]
        print(
            f"({v:g}, {a:g}) {first} -> {then} -> {first}: {what} reaches {goal:.0f} after "
            + ", ".join(f"{x:.2f}" for x in reach)
            + f" s ({args.seeds} seeds); mean {key} in the 3 segments (last 3 s each) "
            + " / ".join(f"{x:.0f}" for x in mean)
            + " cm/s; lowest 1-s speed "
            + ", ".join(f"{x:.0f}" for x in lowest)
            + f"; {then}'s travel (last 3 s) turned from the walk's "
            + ", ".join(f"{x:.0f}" for x in turned)
            + " deg, less the shoulder line's facing "
            + ", ".join(f"{x:.0f}" for x in across)
            + " deg (+ left)"
        )


def path(ckpt, args) -> None:
    """The path follower on a figure-8, every recorded zone: distance to the path, and the
    poses the agent shows (causal smoothing, planted feet, steered) scored like the
    motion-quality criteria: jerk over the recorded walks of the same zone and foot skating
    against theirs."""
    from affectmotion.evaluate import smoothness as S
    from affectmotion.evaluate.body import to_body
    from affectmotion.evaluate.metrics import foot_skating
    from affectmotion.generate.agent import Agent
    from affectmotion.generate.steering import PathFollower, figure_eight, path_distance
    from affectmotion.mocap.positions import PointMotion

    fps = ckpt.fps
    pts = figure_eight(args.radius)
    n = int(args.path_seconds * fps)
    walks = _zone_walks(ckpt, args.data)
    move = f", movement {args.movement}" if args.movement else ""
    print(f"figure-8 of two {args.radius:g} cm circles, {args.path_seconds:g} s per zone{move}")
    print(
        "| zone | mean distance (cm) | 95th pct | max | laps | mean speed (cm/s) | jerk ratio "
        "(the zone's recorded walks) | foot skating (recorded) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for k, zone in enumerate(RECORDED):
        v, a = zone_centre(zone)
        agent = Agent(ckpt, rng=args.seed + k)
        steps = agent.crowd.steps
        follower = PathFollower(pts, loop=True)
        xz, points = [], []
        for _ in range(n):
            pos = xz[-1] if xz else (0.0, 0.0)
            pose = agent.step(v, a, movement=args.movement, target=follower.target(pos))
            xz.append(np.asarray(pose.root_position, np.float64)[[0, 2]])
            points.append(np.asarray(pose.positions, np.float64))
        xz = np.array(xz)
        d = path_distance(xz, pts)
        speed = np.linalg.norm(np.diff(xz, axis=0), axis=1).mean() * fps
        laps = follower.progress / len(follower.points)
        shown = PointMotion(steps.point_names, steps.point_parents, np.stack(points), fps)
        body = to_body(shown, fps)
        rec = walks.get(zone, [])
        jerk = S.ratio(S.mean_jerk([body]), S.mean_jerk(rec)) if rec else float("nan")
        skate = foot_skating(body).ratio
        rec_skate = np.mean([foot_skating(b).ratio for b in rec]) if rec else float("nan")
        print(
            f"| {zone} | {d.mean():.0f} | {np.percentile(d, 95):.0f} | {d.max():.0f} | "
            f"{laps:.2f} | {speed:.0f} | {jerk:.2f} | {skate:.3f} ({rec_skate:.3f}) |"
        )


def _zone_walks(ckpt, data: str | None) -> dict[str, list]:
    """The recorded walks of the checkpoint's corpus (bandai-locomotion's walk takes, or the
    walking corpus for a walking model) as bodies, by zone."""
    from affectmotion.affect import zone_of
    from affectmotion.evaluate.body import to_body

    corpus = "bandai-locomotion" if movement_types(ckpt.context) else "bandai-walk"
    out: dict[str, list] = {}
    for c in load_corpus(corpus, data):
        lab = c.labels
        if lab.get(MOVEMENT, "walk") != "walk" or lab.get("valence") is None:
            continue
        out.setdefault(zone_of(lab["valence"], lab["arousal"]), []).append(to_body(c.motion))
    return out


def quality(ckpt, args) -> None:
    """Per type, 2 clips of 8 s per recorded zone: jerk over the type's recordings (zones
    pooled, and the zone with the highest ratio), the stalled share; then per type and zone the
    clips' joint speed over the zone's own recorded take of that type (a glide, the root moving
    while the pose barely does, shows as a low figure)."""
    from affectmotion.affect import zone_of
    from affectmotion.evaluate import smoothness as S
    from affectmotion.evaluate.body import to_body

    clips = load_corpus("bandai-locomotion", args.data)
    print("| type | jerk ratio, zones pooled | highest zone | stalled 1-s windows |")
    print("| --- | --- | --- | --- |")
    liveness = {}
    for m in movement_types(ckpt.context):
        rec = [(to_body(c.motion), c.labels) for c in clips if c.labels[MOVEMENT] == m]
        rj, rs = S.mean_jerk([b for b, _ in rec]), S.mean_joint_speed([b for b, _ in rec])
        bodies, per, live = [], [], []
        for k, zone in enumerate(RECORDED):
            v, a = zone_centre(zone)
            gen = generate(ckpt, movement_cuts(ckpt, v, a, [(0, m)]), 240, count=2, rng=k)
            b = [to_body(x) for x in generation_motions(ckpt, gen)]
            bodies += b
            per.append((S.ratio(S.mean_jerk(b), rj), zone))
            own = [r for r, lab in rec if zone_of(lab["valence"], lab["arousal"]) == zone]
            live.append(S.ratio(S.mean_joint_speed(b), S.mean_joint_speed(own)))
        liveness[m] = live
        hi, zone = max(per)
        print(
            f"| {m} | {S.ratio(S.mean_jerk(bodies), rj):.2f} | {zone} {hi:.2f} | "
            f"{S.stalled_share(bodies, rs):.2f} |"
        )
    print("\njoint speed over the zone's own recorded take")
    print("| type | " + " | ".join(RECORDED) + " |")
    print("| --- |" + " --- |" * len(RECORDED))
    for m, live in liveness.items():
        print(f"| {m} | " + " | ".join(f"{x:.2f}" for x in live) + " |")


def crowd(ckpt, args) -> None:
    from affectmotion.apps.web.threads import limit_blas_threads
    from affectmotion.generate.agent import Agent, Crowd
    from affectmotion.generate.steering import PathFollower, figure_eight

    limit_blas_threads(1)
    fps = ckpt.fps
    types = movement_types(ckpt.context) or (None,)
    pts = figure_eight(args.radius)
    warm, n_frames, every = int(fps), int(args.seconds * fps), int(args.switch_seconds * fps)
    how = "separate Agents" if args.separate else "one Crowd"
    kinds = ", ".join(map(str, types))
    print(f"{how}, 1 BLAS thread, {args.seconds:g} s of frames after 1 s of warm-up; "
          f"types {kinds}, switching every {args.switch_seconds:g} s")  # fmt: skip
    print("| agents | frames/s | ms per frame (mean / 95th pct) | cores (CPU time / wall) | "
          f"real time at {args.fps:g} fps |")  # fmt: skip
    print("| --- | --- | --- | --- | --- |")
    best = 0
    for n in args.agents:
        state = np.array([zone_centre(RECORDED[i % len(RECORDED)]) for i in range(n)])
        state = state + 0.1 * (np.arange(n) // len(RECORDED))[:, None]
        followers = [PathFollower(pts, loop=True) for _ in range(n)]
        where = np.zeros((n, 2))
        if args.separate:
            agents = [Agent(ckpt, rng=args.seed, stream=i) for i in range(n)]
        else:
            group = Crowd(ckpt, n, rng=args.seed)
        took = []
        for t in range(warm + n_frames):
            if t == warm:
                cpu0 = time.process_time()
            t0 = time.perf_counter()
            target = np.array([f.target(p) for f, p in zip(followers, where, strict=True)])
            moves = [types[(i + t // every) % len(types)] for i in range(n)]
            if args.separate:
                for i, a in enumerate(agents):
                    pose = a.step(*state[i], movement=moves[i], target=target[i])
                    where[i] = pose.root_position[[0, 2]]
            else:
                poses = group.step(state[:, 0], state[:, 1], movement=moves, target=target)
                where = poses.root_position[:, [0, 2]].astype(np.float64)
            took.append(time.perf_counter() - t0)
        cores = (time.process_time() - cpu0) / float(np.sum(took[warm:]))
        took = np.array(took[warm:])
        rate = len(took) / took.sum()
        real = rate >= args.fps
        best = max(best, n) if real else best
        print(f"| {n} | {rate:.1f} | {1e3 * took.mean():.1f} / "
              f"{1e3 * np.percentile(took, 95):.1f} | {cores:.2f} | "
              f"{'yes' if real else 'no'} |")  # fmt: skip
    print(f"most agents in real time of those tried: {best}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["types", "transitions", "path", "quality", "crowd"])
    p.add_argument("--model", default="bandai-locomotion")
    p.add_argument("--data", default=None)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--path-seconds", dest="path_seconds", type=float, default=60.0)
    p.add_argument("--radius", type=float, default=400.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, default=4, help="transitions: seeds per transition")
    p.add_argument("--state", type=float, nargs=2, default=(0.0, 0.0), help="valence arousal")
    p.add_argument("--movement", help="path: the movement type named (default: the pick's)")
    p.add_argument("--agents", type=int, nargs="+", default=[10, 30, 60], help="crowd: sizes")
    p.add_argument("--fps", type=float, default=30.0, help="crowd: the real-time rate")
    p.add_argument("--switch-seconds", dest="switch_seconds", type=float, default=4.0)
    p.add_argument("--separate", action="store_true", help="crowd: separate Agents instead")
    args = p.parse_args()
    ckpt = load_checkpoint(resolve_model(args.model))
    run = {"types": types, "transitions": transitions, "path": path, "quality": quality,
           "crowd": crowd}  # fmt: skip
    run[args.what](ckpt, args)


if __name__ == "__main__":
    main()
