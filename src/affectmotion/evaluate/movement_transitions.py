"""Transition times between movement types (issue 22): walk -> run -> walk and walk ->
walk-left -> walk through the live agents' switch
(:func:`~affectmotion.generate.following.generate_switching`: the history blended into a
recorded window of the new type), per zone: the seconds after the first cut until the 1-s root
speed reaches the slowest recorded run (the side velocity half the recorded side steps' mean),
after the cut back until it is half way back, each segment's mean and the lowest 1-s speed (a
freeze shows as about 0), as ``benchmarks/bench_movement.py transitions`` measures them.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from affectmotion.affect import ZONES, zone_centre
from affectmotion.corpus.movement import movement_types
from affectmotion.evaluate.movement import frame_velocity
from affectmotion.evaluate.movement_scoring import Log, MovementSettings, TypeRecordings
from affectmotion.generate.export import generation_motions
from affectmotion.generate.following import generate_switching
from affectmotion.generate.schedule import movement_cuts
from affectmotion.model.checkpoint import Checkpoint

#: the transitions measured: (first type, second type), each 3 segments first -> second -> first
TRANSITIONS = (("walk", "run"), ("walk", "walk-left"))


def sliding_root(motion, offset: float, fps: float) -> np.ndarray:
    """``(F - w, 3)`` the mean forward, side velocity and ground speed over the 1-s window ending
    at each frame from 1 s on (units/s)."""
    v = frame_velocity(motion, offset)
    w = max(1, round(fps))
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(v, axis=0)])
    return (c[w:] - c[:-w]) / w


def _first(mask: np.ndarray, fps: float) -> float | None:
    hit = np.flatnonzero(mask)
    return float(hit[0] / fps) if len(hit) else None


def _goals(recorded: Mapping[str, TypeRecordings], then: str) -> tuple[str, float]:
    """What a switch into ``then`` is measured by: (column of :func:`sliding_root`, the goal in
    units/s): a side step's, half its recordings' mean side velocity; any other type's, the
    slowest recorded take's speed (its speed band's lower edge)."""
    if then in ("walk-left", "walk-right"):
        return "side", 0.5 * float(np.mean([r.side for r in recorded[then].roots]))
    return "speed", min(r.speed for r in recorded[then].roots)


def transition_times(
    checkpoint: Checkpoint,
    recorded: Mapping[str, TypeRecordings],
    offset: float,
    zones_of: Mapping[str, set[str]],
    asked: set[str],
    ms: MovementSettings,
    seed: int,
    scale: float,
    log: Log | None = None,
) -> list[dict[str, object]]:
    """Per transition of :data:`TRANSITIONS` (both types among the ``asked`` ones and the
    recordings) and zone where both were recorded (``zones_of``; ``ms.zones`` where given):
    ``ms.transitions`` streams of three ``ms.segment_s`` segments, first -> then ->
    first, the switch through the live agents; the seconds after each cut until the goal is
    reached (:func:`_goals`; None: never) and, after the cut back, until the 1-s figure is half
    way back from the switched segment's mean to the first segment's (None: the switched
    segment never exceeded the first), the mean of each segment after its first second and the
    lowest 1-s speed, in cm/s (``scale``: the motions' unit in metres)."""
    types = movement_types(checkpoint.context)
    fps = float(checkpoint.fps)
    seg, w = round(ms.segment_s * fps), max(1, round(fps))
    cm = scale * 100.0
    out = []
    for k, (first, then) in enumerate(TRANSITIONS):
        if not {first, then} <= set(types) & asked & set(recorded):
            continue
        zones = [z for z in ZONES if z in zones_of[first] & zones_of[then]]
        if ms.zones is not None:
            zones = [z for z in zones if z in {x.upper() for x in ms.zones}]
        key, goal = _goals(recorded, then)
        col = {"speed": 2, "side": 1}[key]
        sign = 1.0 if goal >= 0 or key == "speed" else -1.0
        if log is not None:
            log(f"transitions {first} -> {then} -> {first}: {len(zones)} zones x {ms.transitions}")
        for zone in zones:
            v, a = zone_centre(zone)
            sched = movement_cuts(checkpoint, v, a, [(0, first), (seg, then), (2 * seg, first)])
            stream_seed = np.random.default_rng([seed, 1000 + k, ZONES.index(zone)])
            gen = generate_switching(
                checkpoint, sched, 3 * seg, ms.transitions, int(stream_seed.integers(2**31)),
                smoothing=ms.smoothing,
            )  # fmt: skip
            into, back, lowest, segments = [], [], [], []
            for m in generation_motions(checkpoint, gen, feet=False):
                s = sliding_root(m, offset, fps)
                x = s[:, col] * sign
                fv = frame_velocity(m, offset)[:, col] * sign
                means = [float(fv[j * seg + w : (j + 1) * seg].mean()) for j in range(3)]
                half = 0.5 * (means[0] + means[1])  # half way back from the switched segment
                into.append(_first(x[seg - w : 2 * seg - w] >= abs(goal), fps))
                back.append(_first(x[2 * seg - w :] <= half, fps) if means[1] > means[0] else None)
                lowest.append(float(s[:, 2].min()) * cm)
                segments.append([v * sign * cm for v in means])
            out.append(
                {
                    "transition": f"{first} -> {then} -> {first}",
                    "zone": zone,
                    "streams": int(ms.transitions),
                    "measure": "side velocity" if key == "side" else "speed",
                    "goal": goal * cm,
                    "reach_s": into,
                    "back_s": back,
                    "reach_max_s": None if None in into else max(into),
                    "back_max_s": None if None in back else max(back),
                    "segments": np.mean(segments, axis=0).tolist(),
                    "lowest_speed": min(lowest),
                }
            )
    return out
