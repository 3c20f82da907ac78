"""Steering (beyond the paper): a turn-rate control on the body-centric root and a path follower.

The model walks in its own body frame; steering adds a heading of its own on top. A turn rate
``w`` (degrees/s, + turns left: heading 0 faces +Z, 90 faces +X) adds ``w / fps`` to every
frame's heading change, so the root's path, its heading and the whole figure turn with it while
the model's own rows (and so its gait, its affect and its history) stay what it made. Offline
that is :func:`steer_rows` (the heading-change column of the rows); live it is
:class:`Steering`, which turns each pose about its root by the turn accumulated so far and moves
it along its own steered path: integrating ``x_t = x_{t-1} + R(psi_t + theta_t) v_t`` is the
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
to a point close behind or beside it, as a game controller would). The model cannot stand,
so an agent that has reached a fixed point circles it (model card).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from affectmotion.errors import ConfigError
from affectmotion.mocap.kinematics import yaw_matrices
from affectmotion.model.checkpoint import Checkpoint

P = TypeVar("P")
#: the travel direction of each movement type relative to where the figure faces (degrees)
TRAVEL = {"walk": 0.0, "run": 0.0, "dash": 0.0, "walk-back": 180.0, "walk-left": 90.0,
          "walk-right": -90.0}  # fmt: skip
MAX_TURN = 90.0  # degrees/s
GAIN = 2.0  # turn rate per radian of heading error, 1/s
HELD = 10  # frames a target stays put before it counts as fixed (side steps, backing off)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _yaw(theta: float) -> np.ndarray:
    return yaw_matrices(np.array([theta]))[0]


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


class Steering:
    """One live agent's steering: the turn accumulated so far (``theta``, radians), its
    steered ground position and the model's last root position."""

    def __init__(self, fps: float, max_turn: float = MAX_TURN, gain: float = GAIN) -> None:
        self.fps = float(fps)
        self.max_turn, self.gain = float(max_turn), float(gain)
        self.theta = 0.0
        self.position: np.ndarray | None = None  # steered (x, z)
        self._model: np.ndarray | None = None  # the model's last (x, z)
        self._track: list[np.ndarray] = []
        self.heading = 0.0  # steered hips heading of the last pose
        self.movement = "walk"
        self.turns: list[float] = []  # the turn (radians) added at each frame
        self._target: np.ndarray | None = None
        self._held = 0  # frames the target has not moved

    def travel(self) -> float | None:
        """Direction of the root's steered velocity over the last half second (radians, 0 =
        +Z), None while it has not moved."""
        if len(self._track) < 2:
            return None
        d = self._track[-1] - self._track[0]
        if float(np.hypot(*d)) < 1e-6:
            return None
        return math.atan2(float(d[0]), float(d[1]))

    def towards(
        self, target: Sequence[float], types: Sequence[str] = (), near: float = 150.0
    ) -> tuple[float, str | None]:
        """(turn rate in degrees/s, movement type or None) that steer towards ``target``
        (x, z); a movement only when ``types`` (the model's) has the one it picks."""
        if self.position is None:
            return 0.0, None
        d = np.asarray(target, np.float64) - self.position
        dist = float(np.hypot(*d))
        if dist < 1e-6:
            return 0.0, None
        target = np.asarray(target, np.float64)
        moved = self._target is None or float(np.hypot(*(target - self._target))) > 1.0
        self._held = 0 if moved else self._held + 1
        self._target = target
        want = math.atan2(float(d[0]), float(d[1]))
        travel = self.travel()
        offset = math.radians(TRAVEL.get(self.movement, 0.0))
        if travel is None:
            travel = self.heading + offset
        facing = travel - offset
        pick = "walk"
        if dist < near and self._held >= HELD:  # a fixed target, not a path's look-ahead
            a = math.degrees(_wrap(want - facing))
            pick = "walk-back" if abs(a) > 120 else "walk" if abs(a) < 60 else (
                "walk-left" if a > 0 else "walk-right")  # fmt: skip
        movement = pick if pick in types else None
        offset = math.radians(TRAVEL.get(movement or self.movement, 0.0))
        err = _wrap(want - (facing + offset))
        turn = float(np.clip(math.degrees(self.gain * err), -self.max_turn, self.max_turn))
        return turn, movement

    def apply(self, pose: P, turn: float, movement: str | None = None) -> P:
        """``pose`` (a :class:`~affectmotion.generate.agent.Pose`) turned by ``turn``
        degrees/s more than the model turned, about its root, on the steered path."""
        p: Any = pose
        model = np.asarray(p.root_position, np.float64)[[0, 2]]
        if self.position is None:
            self.position = model.copy()
            dtheta = 0.0
        else:
            dtheta = math.radians(float(turn)) / self.fps
            self.theta += dtheta
            self.position = self.position + _yaw(self.theta)[np.ix_([0, 2], [0, 2])] @ (
                model - self._model
            )
        self.turns.append(dtheta)
        self._model = model
        self._track = [*self._track[-int(self.fps // 2) :], self.position.copy()]
        if movement is not None:
            self.movement = movement
        R = _yaw(self.theta)
        root = np.asarray(p.root_position, np.float64)
        new_root = np.array([self.position[0], root[1], self.position[1]])
        positions = (np.asarray(p.positions, np.float64) - root) @ R.T + new_root
        self.heading = float(p.heading) + self.theta
        return dataclasses.replace(
            p,
            root_position=new_root.astype(np.asarray(p.root_position).dtype),
            heading=self.heading,
            root_rotation=(R @ np.asarray(p.root_rotation, np.float64)).astype(
                np.asarray(p.root_rotation).dtype
            ),
            positions=positions.astype(np.asarray(p.positions).dtype),
        )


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
