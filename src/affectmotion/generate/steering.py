"""Steering (beyond the paper): a turn-rate control on the body-centric root and a path follower.

The model walks in its own body frame; steering adds a heading of its own on top. A turn rate
``w`` (degrees/s, + turns left: heading 0 faces +Z, 90 faces +X) adds ``w / fps`` to every
frame's heading change, so the root's path, its heading and the whole figure turn with it while
the model's own rows (and so its gait, its affect and its history) stay what it made. Offline
that is :func:`steer_rows` (the heading-change column of the rows); live it is
:class:`Steering` (every agent of a :class:`~affectmotion.generate.agent.Crowd` at once, in
arrays), which turns each pose about its root by the turn accumulated so far and moves it along
its own steered path: integrating ``x_t = x_{t-1} + R(psi_t + theta_t) v_t`` is the
same as rotating each model step ``x_t - x_{t-1}`` by ``theta_t``. Only the root transform
(``root_position``, ``heading``, ``root_rotation``) and the world ``positions`` of a live pose
are steered; its local joint rotations and BVH channels are the model's (the root joint's
included), so a client that poses a rig from them places the root from ``root_position``,
``heading`` and ``root_rotation``.

The path follower (:class:`PathFollower`) picks a target a look-ahead distance along a path of
(x, z) waypoints from the root's progress; :meth:`Steering.towards` turns the travel direction
(the root's velocity over the last half second) towards a target at a rate proportional to the
angle, up to a limit, and suggests a movement type for a model with a movement context:
``walk`` while the target moves (a path's look-ahead point) or is far; for a target that has
stayed put for :data:`HELD` frames within ``near`` of the root, a side step, ``walk-back`` or
``walk`` by the target's angle from where the figure faces (so an agent backs off or side-steps
to a point close behind or beside it, as a game controller would). An agent that names its
movement type keeps it, and is steered so that that type's travel goes towards the target (a
named ``walk-left`` side-steps along a path, facing across it). The model cannot stand,
so an agent that has reached a fixed point circles it (model card).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from affectmotion.errors import ConfigError
from affectmotion.mocap.kinematics import yaw_matrices
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.stepwise import FramePoses

#: the travel direction of each movement type relative to where the figure faces (degrees)
TRAVEL = {"walk": 0.0, "run": 0.0, "dash": 0.0, "walk-back": 180.0, "walk-left": 90.0,
          "walk-right": -90.0}  # fmt: skip
MAX_TURN = 90.0  # degrees/s
GAIN = 2.0  # turn rate per radian of heading error, 1/s
HELD = 10  # frames a target stays put before it counts as fixed (side steps, backing off)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """atan2 of each pair by the C library's (numpy's SIMD arctan2 can differ in its last
    bit: this keeps the steered frames those of plain float arithmetic, bit for bit)."""
    return np.array(list(map(math.atan2, y.tolist(), x.tolist())), np.float64)


def heading_column(checkpoint: Checkpoint) -> tuple[int, float]:
    """(column of the heading change in the model's rows, radians per row unit)."""
    rep = checkpoint.representation
    keep = list(np.flatnonzero(rep.keep_)) if rep is not None else []
    if rep is None or getattr(rep, "layout_", None) is None or 0 not in keep:
        raise ConfigError("this model's rows have no heading change: it cannot be steered")
    k = keep.index(0)
    return k, float(rep.std_[k])


def steer_rows(checkpoint: Checkpoint, rows: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """Model rows ``(T, D)`` with ``turn`` (T,) radians added to each frame's heading change."""
    k, std = heading_column(checkpoint)
    out = np.array(rows, dtype=np.float32, copy=True)
    out[:, k] += (np.asarray(turn, np.float64) / std).astype(np.float32)
    return out


#: the turn rates a crowd's agents are given: None, one for all, or one (or None) per agent
Turns = float | Sequence[float | None] | np.ndarray | None
#: the targets a crowd's agents are given: None, one (x, z) for all, or one (or None) per agent
Targets = Sequence[float] | Sequence[Sequence[float] | None] | np.ndarray | None


def turn_rates(turn: Turns, n: int) -> np.ndarray | None:
    """The turn rate (degrees/s) of each of ``n`` agents, NaN where none is given, from
    ``turn``: None (none), one number for all, or per agent a number or None (an array: NaN)."""
    if turn is None:
        return None
    if np.ndim(turn) == 0:
        if not math.isfinite(float(turn)):  # type: ignore[arg-type]
            raise ConfigError(f"a turn rate must be a finite number (degrees/s), got {turn}")
        return np.full(n, float(turn))  # type: ignore[arg-type]
    if isinstance(turn, np.ndarray):
        out = turn.astype(np.float64)
    else:
        out = np.array([np.nan if t is None else float(t) for t in turn], np.float64)
    if out.shape != (n,) or np.isinf(out).any():
        raise ConfigError(f"{n} agents need {n} finite turn rates (or one for all), got {turn}")
    return out


def target_points(target: Targets, n: int) -> np.ndarray | None:
    """The target (x, z) of each of ``n`` agents, NaN rows where none is given, from
    ``target``: None (none), one (x, z) for all, or per agent an (x, z) or None (an array
    ``(n, 2)``: NaN rows)."""
    if target is None:
        return None
    if isinstance(target, np.ndarray) and target.shape == (n, 2):
        out = target.astype(np.float64)
        if np.isinf(out).any() or (np.isnan(out).any(axis=1) != np.isnan(out).all(axis=1)).any():
            raise ConfigError("targets must be finite (x, z) points (a NaN row: no target)")
        return out
    one = len(target) == 2 and all(isinstance(t, int | float | np.number) for t in target)
    given = [target] * n if one else list(target)
    if len(given) != n:
        raise ConfigError(f"{n} agents need {n} (x, z) targets (or one for all), got {len(given)}")
    out = np.full((n, 2), np.nan)
    for i, t in enumerate(given):
        if t is not None:
            p = np.asarray(t, np.float64)
            if p.shape != (2,) or not np.isfinite(p).all():
                raise ConfigError(f"a target is a finite (x, z) point, got {t!r}")
            out[i] = p
    return out


#: the pick of :meth:`Steering.towards` for a fixed target, by code
PICKS = ("walk", "walk-back", "walk-left", "walk-right")


class Steering:
    """The steering of every agent of a crowd, in arrays with one row per agent: ``on``
    whether it is steered (it was given a turn or a target since it joined), ``theta`` the
    turn accumulated so far (radians), ``position`` its steered ground position (x, z; NaN
    before its first steered frame), ``model`` the model's last root (x, z), ``heading`` the
    steered heading of its last pose, ``offset`` the travel direction of its movement type
    relative to its facing (radians, :data:`TRAVEL`), ``track`` its last steered positions
    (``count`` of them, newest last) and its last ``target`` with the frames it has stayed put
    (``held``). Every method works on the rows ``index`` of the agents it is given."""

    def __init__(
        self,
        fps: float,
        n: int = 0,
        types: Sequence[str] = (),
        max_turn: float = MAX_TURN,
        gain: float = GAIN,
    ) -> None:
        self.fps = float(fps)
        # the travel direction of each of the model's movement types (radians), NaN for none
        self.travel_of = np.radians([*(TRAVEL.get(m, 0.0) for m in types), np.nan])
        self.max_turn, self.gain = float(max_turn), float(gain)
        self.kept = max(int(self.fps // 2), 1) + 1  # positions of the last half second
        self.on = np.zeros(n, bool)
        for name, value in self._blank(n).items():
            setattr(self, name, value)

    def _blank(self, n: int) -> dict[str, np.ndarray]:
        nan2 = np.full((n, 2), np.nan)
        return {"theta": np.zeros(n), "position": nan2, "model": nan2.copy(),
                "heading": np.zeros(n), "offset": np.zeros(n),
                "track": np.zeros((n, self.kept, 2)), "count": np.zeros(n, np.int64),
                "target": nan2.copy(), "held": np.zeros(n, np.int64)}  # fmt: skip

    def append(self) -> None:
        """One more agent, not steered yet."""
        self.on = np.append(self.on, False)
        for name, value in self._blank(1).items():
            setattr(self, name, np.concatenate([getattr(self, name), value]))

    def keep(self, keep: np.ndarray) -> None:
        """Keep only the agents where ``keep`` (B,) is True."""
        for name in ("on", *self._blank(0)):
            setattr(self, name, getattr(self, name)[keep])

    def clear(self, index: int) -> None:
        """Agent ``index`` starts its steering over (a reset agent): no turn, no position."""
        for name, value in self._blank(1).items():
            getattr(self, name)[index] = value[0]

    def where(self, index: int) -> np.ndarray | None:
        """Agent ``index``'s steered ground position (x, z), None before its first frame."""
        p = self.position[index]
        return None if np.isnan(p[0]) else p.copy()

    def travel(self, index: np.ndarray) -> np.ndarray:
        """Direction of each agent's steered velocity over the last half second (radians, 0 =
        +Z), NaN where it has not moved."""
        c = self.count[index]
        first = self.track[index, np.clip(self.kept - c, 0, self.kept - 1)]
        d = self.track[index, -1] - first
        ok = (c >= 2) & (np.hypot(d[:, 0], d[:, 1]) >= 1e-6)
        return np.where(ok, _atan2(d[:, 0], d[:, 1]), np.nan)

    def towards(
        self,
        index: np.ndarray,
        targets: np.ndarray,
        types: Sequence[str] = (),
        near: float = 150.0,
        named: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(turn rates in degrees/s, movement types or -1) that steer agents ``index``
        towards ``targets`` (len(index), 2) of (x, z); a type (an index into ``types``, the
        model's) only where ``types`` has the one picked. An agent whose type is ``named``
        (indices into ``types``, -1: none) is steered so that that type's travel (a side
        step's, walk-back's) goes towards the target."""
        index = np.asarray(index, np.int64)
        turn = np.zeros(len(index))
        kind = np.full(len(index), -1, np.int64)
        d = np.asarray(targets, np.float64) - self.position[index]
        dist = np.hypot(d[:, 0], d[:, 1])
        go = np.flatnonzero(~np.isnan(dist) & (dist >= 1e-6))
        if not len(go):
            return turn, kind
        i, d, dist, target = index[go], d[go], dist[go], np.asarray(targets, np.float64)[go]
        prev = self.target[i]
        moved = np.isnan(prev[:, 0]) | (np.hypot(*(target - prev).T) > 1.0)
        self.held[i] = np.where(moved, 0, self.held[i] + 1)
        self.target[i] = target
        want = _atan2(d[:, 0], d[:, 1])
        travel, offset = self.travel(i), self.offset[i]
        facing = np.where(np.isnan(travel), self.heading[i] + offset, travel) - offset
        a = np.degrees(_wrap(want - facing))
        code = np.where(np.abs(a) > 120, 1, np.where(np.abs(a) < 60, 0, np.where(a > 0, 2, 3)))
        code = np.where((dist < near) & (self.held[i] >= HELD), code, 0)  # a fixed target
        of_pick = np.array([list(types).index(p) if p in types else -1 for p in PICKS])
        kind[go] = of_pick[code]
        picked = kind[go] >= 0
        offset = np.where(picked, np.radians([TRAVEL[p] for p in PICKS])[code], offset)
        if named is not None:  # the named type's travel, not the pick's
            own = np.asarray(named, np.int64)[go]
            offset = np.where(own >= 0, self.travel_of[own], offset)
        err = _wrap(want - (facing + offset))
        turn[go] = np.clip(np.degrees(self.gain * err), -self.max_turn, self.max_turn)
        return turn, kind

    def command(
        self, turn: Turns, target: Targets, kinds: np.ndarray, types: Sequence[str]
    ) -> np.ndarray | None:
        """Take one frame's turns and targets for every agent: those given one are steered
        from now on; those given a target get the turn towards it (instead of a turn given)
        and, where ``kinds`` (B,) names no type (-1), the type :meth:`towards` picks (set in
        ``kinds``). Returns the turn rates (B,) (degrees/s, NaN: none), None if none."""
        n = len(self.on)
        rates, targets = turn_rates(turn, n), target_points(target, n)
        if rates is not None:
            self.on |= ~np.isnan(rates)
        if targets is not None:
            aim = np.flatnonzero(~np.isnan(targets[:, 0]))
            self.on[aim] = True
            rate, pick = self.towards(aim, targets[aim], types, named=kinds[aim])
            rates = np.full(n, np.nan) if rates is None else rates
            rates[aim] = rate
            kinds[aim] = np.where(kinds[aim] >= 0, kinds[aim], pick)
        return rates

    def apply(
        self, frame: FramePoses, turn: np.ndarray | None, kinds: np.ndarray
    ) -> tuple[FramePoses, np.ndarray]:
        """``frame`` with the poses of the steered agents turned by ``turn`` (B,) (degrees/s,
        NaN or None: 0) more than the model turned, about their roots, on their steered paths;
        ``kinds`` (B,) the movement type each named (an index into ``types``, -1: none, the
        one it had). Returns the new frame and the turn added to each agent (radians)."""
        added = np.zeros(len(self.on))
        index = np.flatnonzero(self.on)
        if not len(index):
            return frame, added
        turn = np.zeros(len(index)) if turn is None else np.nan_to_num(turn[index])
        offset = self.travel_of[kinds[index]]
        root = np.asarray(frame.root_position[index], np.float64)
        model = root[:, [0, 2]]
        first = np.isnan(self.position[index, 0])
        dtheta = np.where(first, 0.0, np.radians(np.asarray(turn, np.float64)) / self.fps)
        theta = self.theta[index] + dtheta
        R = yaw_matrices(theta)
        ground = np.ascontiguousarray(R[:, ::2, ::2])  # the yaws' (x, z) parts
        step = (ground @ (model - self.model[index])[..., None])[..., 0]
        position = np.where(first[:, None], model, self.position[index] + step)
        self.theta[index], self.position[index], self.model[index] = theta, position, model
        self.track[index] = np.concatenate([self.track[index, 1:], position[:, None]], axis=1)
        self.count[index] = np.minimum(self.count[index] + 1, self.kept)
        self.offset[index] = np.where(np.isnan(offset), self.offset[index], offset)
        self.heading[index] = np.asarray(frame.heading[index], np.float64) + theta
        new_root = np.stack([position[:, 0], root[:, 1], position[:, 1]], axis=1)
        rel = np.asarray(frame.positions[index], np.float64) - root[:, None]
        out = {"positions": rel @ R.transpose(0, 2, 1) + new_root[:, None],
               "heading": self.heading[index], "root_position": new_root,
               "root_rotation": R @ np.asarray(frame.root_rotation[index], np.float64)}  # fmt: skip
        for name, value in out.items():
            whole = np.array(getattr(frame, name), copy=True)
            whole[index] = value
            out[name] = whole
        added[index] = dtheta
        return dataclasses.replace(frame, **out), added


class PathFollower:
    """A path of (x, z) waypoints (``loop``: closed), resampled every ``step`` units; its
    :meth:`target` is the point ``lookahead`` beyond the root's progress along it."""

    def __init__(
        self,
        waypoints: np.ndarray | Sequence[Sequence[float]],
        lookahead: float = 60.0,
        loop: bool = False,
        step: float = 5.0,
    ) -> None:
        w = np.asarray(waypoints, np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2 or not np.all(np.isfinite(w)):
            raise ConfigError(f"a path needs at least 2 finite (x, z) waypoints, got {w.shape}")
        if loop:
            w = np.concatenate([w, w[:1]])
        pts = [w[0]]
        for a, b in itertools.pairwise(w):
            n = max(1, math.ceil(np.hypot(*(b - a)) / step))
            pts.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
        self.points = np.array(pts)
        self.loop = bool(loop)
        self.lookahead = float(lookahead)
        self.step = float(step)
        self.progress = 0  # index of the nearest point reached so far (keeps rising on a loop)

    def target(self, position: Sequence[float]) -> tuple[float, float]:
        """The target for a root at ``position`` (x, z): progress moves to the nearest point
        within the next 2 look-aheads, then the target is a look-ahead further on."""
        n = len(self.points)
        ahead = int(2 * self.lookahead / self.step) + 1
        idx = self.progress + np.arange(ahead)
        idx = idx % n if self.loop else np.minimum(idx, n - 1)
        d = np.hypot(*(self.points[idx] - np.asarray(position, np.float64)).T)
        self.progress += int(np.argmin(d))
        k = self.progress + int(self.lookahead / self.step)
        k = k % n if self.loop else min(k, n - 1)
        return float(self.points[k, 0]), float(self.points[k, 1])

    @property
    def done(self) -> bool:
        """An open path's end is reached (a loop is never done)."""
        return not self.loop and self.progress >= len(self.points) - 1


def read_path(path: str | Path) -> np.ndarray:
    """(x, z) waypoints ``(K, 2)`` from a CSV with a header ``x,z``; errors name the line."""
    from affectmotion.corpus.labels import finite_number

    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the path ({exc})") from None
    rows = [(i, ln) for i, ln in enumerate(lines, 1) if ln.strip() and not ln.startswith("#")]
    if not rows or [c.strip().lower() for c in rows[0][1].split(",")] != ["x", "z"]:
        raise ConfigError(f"{path}:1: the path's header must be x,z")
    out = []
    for i, ln in rows[1:]:
        cells = ln.split(",")
        if len(cells) != 2:
            raise ConfigError(f"{path}:{i}: expected 2 values (x,z), got {len(cells)}")
        out.append([finite_number(c, f"{path}:{i}: {n}") for c, n in zip(cells, "xz", strict=True)])
    if len(out) < 2:
        raise ConfigError(f"{path}: a path needs at least 2 waypoints, got {len(out)}")
    return np.array(out)


def figure_eight(radius: float, n: int = 72) -> np.ndarray:
    """A figure-8 of two circles of ``radius`` touching at the origin (x, z), starting at the
    origin heading +Z: first the circle on the +X side, then the one on the -X side (the
    heading is continuous where they touch)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    left = np.stack([radius * (1 - np.cos(t)), radius * np.sin(t)], axis=1)
    right = np.stack([-radius * (1 - np.cos(t)), radius * np.sin(t)], axis=1)
    return np.concatenate([left, right])


def path_distance(xz: np.ndarray, points: np.ndarray, loop: bool = True) -> np.ndarray:
    """Each root position's distance (T,) to the polyline through ``points`` (closed with
    ``loop``)."""
    pts = np.concatenate([points, points[:1]]) if loop else np.asarray(points)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    rel = np.asarray(xz, np.float64)[:, None, :] - a[None]
    t = np.clip((rel * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(np.asarray(xz)[:, None] - nearest, axis=-1).min(axis=1)


def turn_per_frame(
    turn: float | None, schedule_path: str | Path | None, n_frames: int, fps: float
) -> np.ndarray | None:
    """The turn (radians per frame, (n_frames,)) of ``--turn`` (degrees/s) or of a schedule
    file's ``turn`` column (degrees/s, interpolated like the other columns; held outside);
    None when neither gives one."""
    from affectmotion.generate.schedule import read_schedule

    if schedule_path is not None:
        sched = read_schedule(schedule_path)
        if "turn" in sched.names:
            if turn is not None:
                raise ConfigError("--turn and the schedule's turn column: give one or the other")
            rate = sched.select(["turn"]).values(n_frames)[:, 0].astype(np.float64)
            return np.radians(rate) / fps
    if turn is None:
        return None
    return np.full(n_frames, math.radians(float(turn)) / fps)
