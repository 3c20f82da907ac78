"""Per-client agents and the tick loop that steps all of them.

A :class:`Hub` owns every connected browser's :class:`Session`. Once per tick (``1 / fps``
seconds, scheduled on absolute time so the rate does not drift) it moves each session's affect
a little towards what the browser commands, steps ALL agents in one batched computation, each
in its session's movement type and turn rate (one
:class:`~affectmotion.generate.agent.Crowd` with a member per active session, run in a worker
thread so the event loop keeps answering messages meanwhile), and queues each session's new
frame in its :class:`Outbox`. A slow reader only loses its own oldest frames.

The crowd is only changed by the tick loop, between steps: joining, leaving, pausing and
resetting set flags that the next tick applies. A paused session leaves the crowd (nothing is
computed for it) and rejoins where its figure stood, re-seeded from the zone nearest its state.
So does a held one (:attr:`Session.held`, e.g. a connection the server sees flooding): a
flooder costs no seeding and no step while it floods.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from affectmotion.apps.web import protocol
from affectmotion.apps.web.figure import figure_info
from affectmotion.corpus.movement import default_movement, movement_types
from affectmotion.corpus.tempo import TEMPO
from affectmotion.errors import ConfigError
from affectmotion.generate.agent import Crowd
from affectmotion.generate.sampler import DEFAULT_GIBBS, DEFAULT_GUARD
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.root import RootStart

#: Frames an outbox holds for a slow reader before the oldest are dropped.
OUTBOX_FRAMES = 8
#: Text messages an outbox holds (replies, notices) before the oldest are dropped.
OUTBOX_TEXTS = 64
#: How fast the affect an agent runs at follows the commanded one (units per second).
AFFECT_RATE = 1.5
#: Frames generated at start-up to describe the figure (height, ground level).
SAMPLE_FRAMES = 12
#: An agent whose root height strays more than this many figure heights from the normal, or
#: whose root moves more than this many heights per second, has left the model's range ...
STRAY_HEIGHTS = 1.0
STRAY_SPEED_HEIGHTS = 10.0
#: ... or one of whose points is farther than this many heights from the root ...
STRAY_REACH_HEIGHTS = 1.5
#: ... and is reset after this many seconds out of range.
STRAY_SECONDS = 0.5


class HubFull(Exception):
    """The server already serves its maximum number of clients."""


class Outbox:
    """What is waiting to be sent to one client: text messages first, then frames."""

    def __init__(self, max_frames: int = OUTBOX_FRAMES, max_texts: int = OUTBOX_TEXTS) -> None:
        self.frames: deque[bytes] = deque(maxlen=max_frames)
        self.texts: deque[str] = deque(maxlen=max_texts)
        self.dropped = 0
        self.closed = False
        self._ready = asyncio.Event()

    def put_frame(self, data: bytes) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append(data)
        self._ready.set()

    def put_text(self, text: str) -> None:
        self.texts.append(text)
        self._ready.set()

    def close(self) -> None:
        self.closed = True
        self._ready.set()

    async def take(self) -> tuple[list[str], list[bytes]] | None:
        """Wait for something to send: everything queued so far, or None once closed."""
        while not (self.texts or self.frames or self.closed):
            self._ready.clear()
            await self._ready.wait()
        if self.closed:
            return None
        texts, frames = list(self.texts), list(self.frames)
        self.texts.clear()
        self.frames.clear()
        return texts, frames


def _never() -> bool:
    return False


class Session:
    """One connected browser: the affect it commands, the affect its agent runs at, its
    movement type and turn rate, its generator, its frame counter and its outbox."""

    def __init__(self, sid: str, rng: np.random.Generator) -> None:
        self.id = sid
        self.rng = rng
        self.target = np.zeros(2, np.float64)  # commanded valence, arousal
        self.current = np.zeros(2, np.float64)  # what the agent runs at
        self.tempo_target: float | None = None  # commanded tempo; None: the affect's
        self.tempo: float | None = None  # the tempo the agent runs at; None: the affect's
        self.movement: str | None = None  # the movement type (a movement model's; else None)
        self.turn: float | None = None  # turn rate, degrees/s; None: never steered
        self.paused = False
        #: Asked each tick; True keeps the agent out of the crowd (no frames) meanwhile.
        self.held: Callable[[], bool] = _never
        self.gone = False
        self.reset_requested = False
        self.reset_reason = "agent reset"
        self.frame = 0
        self.frames_sent = 0
        self.resets = 0
        self.stray_frames = 0
        self.last_root: np.ndarray | None = None
        self.start = RootStart()  # where the agent (re)joins the crowd
        self.outbox = Outbox()

    def set_affect(self, valence: float, arousal: float) -> None:
        self.target[:] = (protocol.clamp(valence), protocol.clamp(arousal))

    def set_tempo(self, tempo: float | None) -> None:
        """Walk at ``tempo`` (None: at the tempo the affect implies)."""
        self.tempo_target = None if tempo is None else protocol.clamp(tempo, protocol.TEMPO_LIMIT)

    def follow_tempo(self, implied: float, max_step: float) -> None:
        """Move the running tempo towards the commanded one by at most ``max_step``, starting
        from the affect's tempo ``implied``; without a command it goes back to ``implied`` and
        then follows the affect again."""
        if self.tempo_target is None and self.tempo is None:
            return
        start = implied if self.tempo is None else self.tempo
        goal = implied if self.tempo_target is None else self.tempo_target
        if abs(goal - start) <= max_step:
            self.tempo = None if self.tempo_target is None else goal
        else:
            self.tempo = start + math.copysign(max_step, goal - start)

    def set_turn(self, turn: float) -> None:
        """Turn at ``turn`` degrees/s beyond what the model does (+ turns left)."""
        self.turn = protocol.clamp(turn, protocol.TURN_LIMIT)

    def request_reset(self, reason: str = "agent reset") -> None:
        self.reset_requested = True
        self.reset_reason = reason

    def follow(self, max_step: float) -> None:
        """Move the running affect towards the commanded one by at most ``max_step``."""
        d = self.target - self.current
        n = float(np.hypot(*d))
        self.current = self.target.copy() if n <= max_step else self.current + d * (max_step / n)


class Hub:
    """All sessions of one server, one batched crowd for their agents, and the tick loop.

    ``checkpoint`` is a loaded checkpoint (a model with a representation); ``fps`` the frame
    rate per agent; ``seed`` makes the agents' generators repeatable (each session gets the
    next child of one ``SeedSequence``); ``n_gibbs`` the Gibbs steps per frame; ``affect_rate``
    how fast an agent's state follows the pad (units per second)."""

    def __init__(
        self,
        checkpoint: Checkpoint,
        fps: float = 30.0,
        max_clients: int = 32,
        seed: int | None = None,
        n_gibbs: int | None = None,
        affect_rate: float = AFFECT_RATE,
        name: str = "model",
        guard: float | None = DEFAULT_GUARD,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps must be a positive number, got {fps}")
        if max_clients < 1:
            raise ConfigError(f"max_clients must be >= 1, got {max_clients}")
        if checkpoint.representation is None:
            raise ConfigError("this checkpoint has no representation: it cannot make poses")
        self.checkpoint = checkpoint
        self.fps = float(fps)
        self.max_clients = int(max_clients)
        self.n_gibbs = DEFAULT_GIBBS if n_gibbs is None else int(n_gibbs)
        self.affect_rate = float(affect_rate)
        self.name = name
        self.n_context = checkpoint.context.n_dims
        names = list(checkpoint.context.names)
        self._has_affect = "valence" in names and "arousal" in names
        implied = checkpoint.context.implied
        self._tempo_col = names.index(TEMPO) if self._has_affect and TEMPO in implied else None
        #: the movement types a client may choose (empty: the model has no movement context)
        self.movements = movement_types(checkpoint.context)
        self.default_movement = default_movement(checkpoint.context)
        # without valence/arousal names the pad drives the first dimensions
        self._affect_cols = list(range(min(2, self.n_context)))
        self._seeds = np.random.SeedSequence(seed)
        self._ids = itertools.count(1)
        self.guard = guard
        self.crowd = Crowd(checkpoint, 0, n_gibbs=self.n_gibbs, guard=guard)
        self.sessions: dict[str, Session] = {}
        self.members: list[Session] = []  # crowd order
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hub-step")
        self._wake: asyncio.Event | None = None
        self._running = False
        self.figure = self._describe_figure()
        # statistics
        self.ticks = 0
        self.late_ticks = 0
        self.frames_out = 0
        self.step_ms = deque(maxlen=300)

    # -- the figure -----------------------------------------------------------------------------
    def _describe_figure(self) -> dict[str, Any]:
        rep = self.checkpoint.representation
        sample = Crowd(
            self.checkpoint, 1, rng=np.random.default_rng(0), n_gibbs=self.n_gibbs, guard=self.guard
        )
        zero = np.zeros(self.n_context, np.float32)
        pos = np.stack([sample.step_context(zero).positions[0] for _ in range(SAMPLE_FRAMES)])
        P = pos.shape[1]
        steps = rep.stepwise()  # what the poses' points are
        names, parents, root = steps.point_names, steps.point_parents, steps.root_point
        if len(names) != P:  # not the layout expected: draw the points without bones
            names, parents, root = [f"p{i}" for i in range(P)], np.full(P, -1), 0
        self.n_points = P
        self.root_height = float(np.median(pos[:, root, 1]))
        info = figure_info(names, parents, pos, root)
        self._visible = np.setdiff1d(np.arange(P), info["hidden"]) if info["hidden"] else None
        return info

    def describe(self) -> str:
        cfg = self.checkpoint.model.config
        return (
            f"{self.checkpoint.representation.kind_} model, D={cfg.n_visible}, "
            f"H={cfg.n_hidden}, F={cfg.n_factors}, N={cfg.order}, {self.n_gibbs} Gibbs steps"
        )

    def hello(self, session: Session) -> dict[str, Any]:
        cfg = self.checkpoint.model.config
        return {
            "type": "hello",
            "protocol": protocol.PROTOCOL_VERSION,
            "session": session.id,
            "fps": self.fps,
            **self.figure,
            "affect": {"valence": float(session.target[0]), "arousal": float(session.target[1])},
            "limits": {
                "affect": protocol.AFFECT_LIMIT,
                "pad": protocol.PAD_LIMIT,
                "turn": protocol.TURN_LIMIT,
            },
            "context": list(self.checkpoint.context.names),
            "tempo": self._describe_tempo(session),
            "movements": list(self.movements) or None,
            "movement": session.movement,
            "turn": session.turn,
            "zones": sorted(self.checkpoint.seeds),
            "model": {
                "name": self.name,
                "kind": self.checkpoint.representation.kind_,
                "hidden": cfg.n_hidden,
                "factors": cfg.n_factors,
                "order": cfg.order,
                "gibbs": self.n_gibbs,
            },
        }

    @property
    def has_tempo(self) -> bool:
        """Whether the model has a tempo context a client may set."""
        return self._tempo_col is not None

    def _describe_tempo(self, session: Session) -> dict[str, Any] | None:
        if self._tempo_col is None:
            return None
        table = self.checkpoint.context.implied[TEMPO]
        scale = self.checkpoint.meta.tempo_scale or {}
        return {
            "lo": table.lo,
            "hi": table.hi,
            "mean": scale.get("mean"),
            "std": scale.get("std"),
            "value": session.tempo_target,
        }

    # -- membership -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.sessions)

    def join(self) -> Session:
        """A new session (its agent joins the crowd at the next tick); HubFull when full."""
        if len(self.sessions) >= self.max_clients:
            raise HubFull(f"the server already serves {self.max_clients} clients; try later")
        rng = np.random.default_rng(self._seeds.spawn(1)[0])
        session = Session(f"s{next(self._ids)}", rng)
        session.movement = self.default_movement
        self.sessions[session.id] = session
        if self._wake is not None:
            self._wake.set()
        return session

    def leave(self, session: Session) -> None:
        """Forget a session (its agent leaves the crowd at the next tick)."""
        session.gone = True
        self.sessions.pop(session.id, None)

    def _sync(self) -> None:
        """Apply joins, leaves, pauses and resets to the crowd (between steps only)."""
        for i in reversed(range(len(self.members))):
            s = self.members[i]
            if s.gone or s.paused or s.held():
                self.crowd.remove(i)
                del self.members[i]
        members = set(map(id, self.members))
        for s in self.sessions.values():
            if not s.paused and id(s) not in members and not s.held():
                self.crowd.add(s.rng, s.start)
                self.members.append(s)
        for i, s in enumerate(self.members):
            if s.reset_requested:
                s.reset_requested = False
                s.start = RootStart()
                s.stray_frames = 0
                s.last_root = None
                self.crowd.reset(i, s.start)
                s.resets += 1
                notice = {"type": "notice", "code": "reset", "message": s.reset_reason}
                s.outbox.put_text(json.dumps(notice))

    # -- stepping -------------------------------------------------------------------------------
    def set_movement(self, session: Session, movement: str | None) -> str:
        """Move ``session``'s agent in ``movement`` (None: the default type); the type set.
        ValueError for a name the model does not have (the caller answers the client)."""
        movement = self.default_movement if movement is None else movement
        if movement not in self.movements:
            raise ValueError(f"unknown movement {movement!r}; choose one of {self.movements}")
        session.movement = movement
        return movement

    def _step(
        self, values: np.ndarray, movement: list[str | None] | None, turn: list[float | None]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """One frame for every member (worker thread), each in its movement type and turn:
        positions (B, P, 3), root (B, 3), heading (B,), and the time it took in ms."""
        t0 = time.perf_counter()
        turns = turn if any(t is not None for t in turn) else None
        with np.errstate(over="ignore"):  # saturating sigmoids far outside the training range
            poses = self.crowd.step_context(values, movement, turns)
        ms = (time.perf_counter() - t0) * 1000.0
        return poses.positions, poses.root_position, poses.heading, ms

    def _values(self, tempo_step: float | None = None) -> np.ndarray:
        """The crowd's public context (B, L): valence and arousal where the checkpoint's
        context names them (else its first dimensions), implied dimensions (tempo) from their
        tables unless a session set its tempo, 0 in any other dimension. With ``tempo_step``
        (one tick's), each set tempo first moves that far on from the one it runs at (or from
        the affect's) towards the one asked (or back to the affect's)."""
        current = np.array([s.current for s in self.members], np.float32).reshape(-1, 2)
        if self._has_affect:
            values = self.checkpoint.context.from_affect(current[:, 0], current[:, 1])
            if self._tempo_col is not None:
                for s, row in zip(self.members, values, strict=True):
                    if tempo_step is not None:
                        s.follow_tempo(float(row[self._tempo_col]), tempo_step)
                    if s.tempo is not None:
                        row[self._tempo_col] = s.tempo
            return values
        values = np.zeros((len(self.members), self.n_context), np.float32)
        values[:, self._affect_cols] = current[:, : len(self._affect_cols)]
        return values

    async def tick(self) -> None:
        """One tick: follow the pads, step the crowd once, queue a frame per member."""
        self._sync()
        if not self.members:
            return
        step = self.affect_rate / self.fps
        for s in self.members:
            s.follow(step)
        members = list(self.members)
        values = self._values(tempo_step=step)
        movement = [s.movement for s in members] if self.movements else None
        turn = [s.turn for s in members]
        loop = asyncio.get_running_loop()
        pos, root, heading, ms = await loop.run_in_executor(
            self._executor, self._step, values, movement, turn
        )
        self.step_ms.append(ms)
        self.ticks += 1
        for i, s in enumerate(members):
            p = pos[i]
            if self._stray(s, p, root[i]):  # the model left its range: start this agent over
                v, a = s.current
                s.request_reset(
                    f"the model left its range at valence {v:.2f}, arousal {a:.2f}; agent reset"
                )
                continue
            s.start = RootStart(float(heading[i]), float(root[i, 0]), float(root[i, 2]))
            if s.gone or s.paused:
                continue
            v, a = (float(x) for x in s.current)
            s.outbox.put_frame(protocol.encode_frame(s.frame, v, a, ms, p))
            s.frame += 1
            s.frames_sent += 1
            self.frames_out += 1

    def _stray(self, s: Session, p: np.ndarray, root: np.ndarray) -> bool:
        """True when a session's agent has been out of range long enough to be reset (or
        produced NaN/inf); counts the frames it spends out of range. Hidden points (a static
        BVH root at the origin) are not part of the figure and are not checked."""
        if not (np.isfinite(p).all() and np.isfinite(root).all()):
            return True
        H = self.figure["height"]
        out = abs(float(root[1]) - self.root_height) > STRAY_HEIGHTS * H
        body = p[self._visible] if self._visible is not None else p
        out = out or float(np.abs(body - root).max()) > STRAY_REACH_HEIGHTS * H
        if s.last_root is not None:
            step = float(np.hypot(*(root[[0, 2]] - s.last_root[[0, 2]])))
            out = out or step > STRAY_SPEED_HEIGHTS * H / self.fps
        s.last_root = np.array(root, dtype=np.float64)
        s.stray_frames = s.stray_frames + 1 if out else 0
        return s.stray_frames > STRAY_SECONDS * self.fps

    async def run(self) -> None:
        """Tick at ``fps`` until :meth:`stop`; sleeps while nobody is connected."""
        self._running = True
        self._wake = asyncio.Event()
        loop = asyncio.get_running_loop()
        period = 1.0 / self.fps
        next_t = loop.time()
        try:
            while self._running:
                if not self.sessions and not self.members:
                    self._wake.clear()
                    await self._wake.wait()
                    next_t = loop.time()
                    continue
                await self.tick()
                next_t += period
                delay = next_t - loop.time()
                if delay < -period:  # more than a tick behind: do not try to catch up
                    self.late_ticks += 1
                    next_t = loop.time()
                    delay = 0.0
                await asyncio.sleep(max(delay, 0.0))
        finally:
            self._running = False

    def stop(self) -> None:
        self._running = False
        if self._wake is not None:
            self._wake.set()
        self._executor.shutdown(wait=False, cancel_futures=True)

    def status(self) -> dict[str, Any]:
        ms = np.asarray(self.step_ms, dtype=np.float64)
        return {
            "clients": len(self.sessions),
            "stepping": len(self.members),
            "fps": self.fps,
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "frames_out": self.frames_out,
            "step_ms_mean": float(ms.mean()) if ms.size else None,
            "step_ms_max": float(ms.max()) if ms.size else None,
            "dropped": sum(s.outbox.dropped for s in self.sessions.values()),
            "model": self.describe(),
        }
