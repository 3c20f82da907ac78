"""Offline clips made by a live :class:`~affectmotion.generate.agent.Agent`, returned as
generations that export like any other: ``generate --path`` (one clip that follows a path of
(x, z) waypoints, steered by :mod:`~affectmotion.generate.steering`'s path follower, the
steering in its rows' heading change) and schedules whose movement type changes
(:func:`generate_switching`, the switch blended by :mod:`~affectmotion.generate.switching`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affectmotion.corpus.movement import movement_types
from affectmotion.generate.agent import Agent
from affectmotion.generate.sampler import Generation, Sampler
from affectmotion.generate.schedule import Schedule, context_array
from affectmotion.generate.smoothing import Smoothing, smooth_rows, smoothing_of
from affectmotion.generate.steering import PathFollower, read_path, steer_rows
from affectmotion.generate.switching import movement_index
from affectmotion.model.checkpoint import Checkpoint


def follow_path(
    checkpoint: Checkpoint,
    schedule: Schedule,
    n_frames: int,
    path: str | Path | np.ndarray,
    rng: int | np.random.Generator | None = None,
    movement: str | None = None,
    sampler: Sampler | None = None,
    lookahead: float = 60.0,
) -> Generation:
    """One clip that follows ``path`` (a CSV of x,z waypoints or an array ``(K, 2)``) in the
    states of ``schedule`` (a :class:`~affectmotion.generate.schedule.Schedule` over the
    checkpoint's context): a live :class:`~affectmotion.generate.agent.Agent` (causal
    smoothing) steered towards the path's look-ahead point every frame, for ``n_frames`` or
    until the path's end. Returns a :class:`~affectmotion.generate.sampler.Generation` whose
    rows carry the steering in their heading change (:func:`steer_rows`)."""
    waypoints = read_path(path) if isinstance(path, str | Path) else np.asarray(path)
    follower = PathFollower(waypoints, lookahead)
    values = context_array(checkpoint, schedule, n_frames, 1)[0]
    types = movement_types(checkpoint.context)
    kinds = movement_index(checkpoint, values) if types else None
    agent = Agent(checkpoint, rng=rng, record=True, sampler=sampler, feet=False)
    used = []
    for t in range(n_frames):
        pos = agent.position
        target = follower.target((0.0, 0.0) if pos is None else pos)
        move = movement or (types[int(kinds[t])] if types else None)  # the schedule's type
        pose = agent.step(*values[t], movement=move, target=target)
        used.append(pose.context)
        if follower.done:
            break
    member = agent.crowd.members[0]
    rows = steer_rows(checkpoint, agent.rows(), agent.turns())
    order = int(checkpoint.model.order)
    return Generation(
        rows=rows[None],
        seed_rows=np.repeat(member.anchor[None, None], order, axis=1),
        context=np.array(used, np.float32)[None],
        zones=[member.zone],
        sources=[member.source],
        starts=[member.start],
    )


def generate_switching(
    checkpoint: Checkpoint,
    schedule: Schedule,
    n_frames: int,
    count: int = 1,
    rng: int | np.random.Generator | None = None,
    sampler: Sampler | None = None,
    smoothing: Smoothing | str | None = "zero-phase",
) -> Generation:
    """``count`` clips in the states of ``schedule`` whose movement type changes: stream ``i``
    is a live :class:`~affectmotion.generate.agent.Agent` of generator stream ``i`` stepped in
    each frame's movement type (the largest unit; the switch blended, :class:`MovementSwitch`),
    its raw rows then smoothed as ``smoothing`` says."""
    values = context_array(checkpoint, schedule, n_frames, 1)[0]
    kinds = movement_index(checkpoint, values)
    types = movement_types(checkpoint.context)
    if isinstance(rng, np.random.Generator):
        rng = int(rng.integers(2**32))
    raw, seeds, zones, sources, starts = [], [], [], [], []
    for i in range(int(count)):
        agent = Agent(checkpoint, rng=rng, stream=i, record=True, sampler=sampler,
                      smoothing="none", feet=False)  # fmt: skip
        for t in range(n_frames):
            agent.step(*values[t], movement=types[int(kinds[t])])
        m = agent.crowd.members[0]
        raw.append(agent.rows())
        seeds.append(np.repeat(m.anchor[None], int(checkpoint.model.order), axis=0))
        zones.append(m.zone)
        sources.append(m.source)
        starts.append(m.start)
    raw_rows, seed_rows = np.stack(raw), np.stack(seeds)
    sm = smoothing_of(smoothing)
    return Generation(
        rows=smooth_rows(raw_rows, seed_rows, checkpoint.fps, sm),
        seed_rows=seed_rows,
        context=np.broadcast_to(values[None], (int(count), *values.shape)).copy(),
        zones=zones,
        sources=sources,
        starts=starts,
        raw_rows=raw_rows,
        smoothing=sm,
    )
