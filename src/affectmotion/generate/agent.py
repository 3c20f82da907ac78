"""A live controller: agents that walk one frame per call in whatever affective state they are
told, for a game loop, a behaviour model or the browser view.

``Agent(checkpoint).step(valence, arousal)`` returns a :class:`Pose` the caller can use at once:
local joint rotations (matrices, quaternions and the BVH Euler channels, continuous from frame to
frame), the root transform (world position, heading, world rotation) and the world joint
positions. The agent keeps its own history (the model's last N frames and its integrated root).
A :class:`Crowd` steps many agents in one batched computation.

An agent is seeded on its first step, from the checkpoint's zone nearest the state it is first
asked for, with its own generator; it then draws exactly the random numbers a stream of
:func:`~affectmotion.generate.sampler.generate` draws. So an agent (or a crowd of B agents) given
the same seed and, frame by frame, the same states as a schedule produces exactly the frames of
``generate(checkpoint, schedule, count=B, rng=seed, smoothing=S)`` with the crowd's own
smoothing ``S`` (``causal`` by default for agents, which cannot look ahead; ``generate``'s
default is the zero-phase filter).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from affectmotion.corpus.movement import movement_types
from affectmotion.errors import ConfigError
from affectmotion.generate.export import rows_to_motion
from affectmotion.generate.livefeet import LiveFeet
from affectmotion.generate.sampler import UNSET, Sampler, Unset, sampler_for, stream_rngs
from affectmotion.generate.seeding import pick_seed, root_start_of_end, seed_rows_from_motion
from affectmotion.generate.smoothing import CausalFilter, Smoothing, smoothing_of
from affectmotion.generate.steering import Steering, Targets, Turns
from affectmotion.generate.switching import Movements, MovementSwitch, movement_kinds
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.root import RootStart
from affectmotion.representation.stepwise import FramePoses, StepwiseInverse


# -- poses -----------------------------------------------------------------------------------
@dataclass
class Pose:
    """One frame of one agent.

    ``positions`` (P, 3) world joint positions (BVH models: every joint then every end site, in
    the order of ``Skeleton.point_names(True)``); ``root_position`` (3,) and ``heading``
    (radians about +Y, 0 faces +Z) of the root, ``root_rotation`` (3, 3) its world rotation.
    BVH models also give, per joint of the skeleton, ``rotations`` (J, 3, 3) local rotation
    matrices, ``quaternions`` (J, 4) the same as (x, y, z, w), and ``channels`` (C,) the BVH
    channel values (degrees, continuous from the previous frame). ``row`` is the model's row,
    ``context`` the public state the frame was generated in, ``frame`` its index."""

    frame: int
    context: np.ndarray
    row: np.ndarray
    root_position: np.ndarray
    heading: float
    root_rotation: np.ndarray
    positions: np.ndarray
    channels: np.ndarray | None = None
    rotations: np.ndarray | None = None
    quaternions: np.ndarray | None = None


@dataclass(kw_only=True)
class Poses(FramePoses):
    """One frame of every agent of a crowd: the fields of :class:`Pose` with a leading axis
    (the representation's :class:`~affectmotion.representation.stepwise.FramePoses`, and per
    agent its ``frame`` index, public ``context`` and model ``rows``)."""

    frame: np.ndarray
    context: np.ndarray
    rows: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> Pose:
        def pick(x: np.ndarray | None) -> np.ndarray | None:
            return None if x is None else x[i]

        return Pose(
            frame=int(self.frame[i]),
            context=self.context[i],
            row=self.rows[i],
            root_position=self.root_position[i],
            heading=float(self.heading[i]),
            root_rotation=self.root_rotation[i],
            positions=self.positions[i],
            channels=pick(self.channels),
            rotations=pick(self.rotations),
            quaternions=pick(self.quaternions),
        )


# -- agents ----------------------------------------------------------------------------------
@dataclass
class Member:
    """One agent of a crowd, beyond its row of the crowd's batched arrays: its generator, where
    its trajectory starts, whether it is seeded, the zone and source of its seed, the seed's
    last row (``anchor``: the frame its trajectory is integrated from) and, in a recording
    crowd, every row it generated since it was seeded and the turn its steering added to each
    (radians; 0 where it was not steered)."""

    rng: np.random.Generator
    start: RootStart
    anchor: np.ndarray
    seeded: bool = False
    zone: str | None = None
    source: str = ""
    rows: list[np.ndarray] = field(default_factory=list)
    turns: list[float] = field(default_factory=list)


class Crowd:
    """Many agents stepped together: ``step(valence, arousal)`` takes one state per agent (or
    one for all) and returns :class:`Poses`.

    ``rng`` (a Generator or an int seed) gives agent ``i`` the generator of stream ``i`` of
    :func:`~affectmotion.generate.sampler.generate`; ``starts`` the RootStart of each agent (default
    the origin facing +Z; with ``seed_motion`` where that clip ends); ``record`` keeps every
    generated row (for :meth:`rows` / :meth:`motion`).

    Per agent the crowd keeps a :class:`Member` (``members``) and a row of its batched arrays:
    ``past`` (B, N*D) the model rows the next frame is conditioned on, ``frames`` (B,) frames
    generated since seeding, and ``track`` (the representation's
    :class:`~affectmotion.representation.stepwise.RootTrack`: where each agent stands).

    Each agent may name a movement type, turn rate and target at every step (:meth:`step`):
    ``switch`` (:class:`~affectmotion.generate.switching.MovementSwitch`) and ``steering``
    (:class:`~affectmotion.generate.steering.Steering`) keep their state, one row per agent.

    ``smoothing`` filters what the agents show (``causal``, the default: a low-pass with about
    one frame of delay and no look-ahead, see :mod:`~affectmotion.generate.smoothing`;
    ``none``: the model's own frames); the model is always conditioned on its raw frames.
    ``feet`` (default True) plants the feet of the poses, causally (0 frames of latency; see
    :mod:`~affectmotion.generate.livefeet`); False gives the decoded frames as they are."""

    def __init__(
        self,
        checkpoint: Checkpoint,
        n_agents: int = 1,
        rng: np.random.Generator | int | Sequence[np.random.Generator] | None = None,
        n_gibbs: int | Unset = UNSET,
        init_noise: float | Unset = UNSET,
        seed_motion: Motion | PointMotion | None = None,
        starts: Sequence[RootStart] | None = None,
        record: bool = False,
        sampler: Sampler | None = None,
        poses: bool = True,
        guard: float | Unset | None = UNSET,
        smoothing: Smoothing | str | None = "causal",
        feet: bool = True,
    ) -> None:
        if int(n_agents) < 0:
            raise ConfigError(f"a crowd needs >= 0 agents, got {n_agents}")
        n = int(n_agents)
        self.checkpoint = checkpoint
        self.coding = checkpoint.context
        self.sampler = sampler_for(checkpoint, sampler, n_gibbs, init_noise, guard, "Crowd")
        self.order, self.D = self.sampler.order, self.sampler.n_visible
        self.L = self.coding.n_dims
        self.steps: StepwiseInverse | None = None
        if poses:
            if checkpoint.representation is None:
                raise ConfigError("the checkpoint has no fitted representation: cannot make poses")
            self.steps = checkpoint.representation.stepwise()
        # planted feet, decided frame by frame (generate/livefeet.py); None: the decoded frames
        self.feet = LiveFeet.for_checkpoint(checkpoint, self.steps) if feet and self.steps else None
        self.record = bool(record)
        self._seed_clip: tuple[np.ndarray, RootStart] | None = None
        if seed_motion is not None:
            self._seed_clip = (
                seed_rows_from_motion(checkpoint, seed_motion),
                root_start_of_end(checkpoint, seed_motion),
            )
        rngs = stream_rngs(rng, n)
        starts = list(starts) if starts is not None else [self._default_start()] * n
        if len(starts) != n:
            raise ConfigError(f"{n} agents need {n} starts, got {len(starts)}")
        self.members = [
            Member(g, st, self._no_anchor()) for g, st in zip(rngs, starts, strict=True)
        ]
        self.past = np.zeros((n, self.order * self.D), np.float32)
        self.frames = np.zeros(n, np.int64)
        self.track = self.steps.start(starts) if self.steps is not None else None
        self._last_values = np.zeros((n, self.L), np.float32)
        self.smoothing = smoothing_of(smoothing)
        if self.smoothing.kind == "zero-phase":
            raise ConfigError("a live crowd cannot look ahead: use smoothing 'causal' or 'none'")
        self.filter: CausalFilter | None = None
        if self.smoothing.kind == "causal":
            self.filter = CausalFilter(self.smoothing, checkpoint.fps, n, self.D)
        self.types = movement_types(self.coding)
        self.switch = MovementSwitch(checkpoint, self.order * self.D, n)
        self.steering = Steering(checkpoint.fps, n, self.types)

    def _default_start(self) -> RootStart:
        return self._seed_clip[1] if self._seed_clip is not None else RootStart()

    def _no_anchor(self) -> np.ndarray:
        return np.zeros(self.D, np.float32)

    # -- membership ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.members)

    @property
    def names(self) -> tuple[str, ...]:
        """The context dimensions a state has, in order (valence, arousal, ...)."""
        return tuple(self.coding.names)

    @property
    def zones(self) -> list[str | None]:
        """The zone each agent was seeded from (None before its first step or for a clip)."""
        return [m.zone for m in self.members]

    def _check_index(self, index: int) -> None:
        if not 0 <= index < len(self):
            raise IndexError(f"no agent {index} in a crowd of {len(self)}")

    def add(self, rng: np.random.Generator, start: RootStart | None = None) -> int:
        """Add an agent with its own generator; returns its index."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"a new agent needs a numpy Generator, got {type(rng).__name__}")
        start = start or self._default_start()
        self.members.append(Member(rng, start, self._no_anchor()))
        self.past = np.concatenate([self.past, np.zeros((1, self.order * self.D), np.float32)])
        self.frames = np.append(self.frames, 0)
        if self.filter is not None:
            self.filter.append()
        if self.track is not None:
            self.track = self.track.append(start)
        self.switch.append()
        self.steering.append()
        return len(self) - 1

    def remove(self, index: int) -> None:
        """Remove agent ``index`` (later agents move down by one)."""
        self._check_index(index)
        keep = np.arange(len(self)) != index
        del self.members[index]
        self.past, self.frames = self.past[keep], self.frames[keep]
        if self.filter is not None:
            self.filter.keep(keep)
        if self.track is not None:
            self.track = self.track.take(keep)
        self.switch.keep(keep)
        self.steering.keep(keep)

    def reset(self, index: int, start: RootStart | None = None) -> None:
        """Re-seed agent ``index`` at its next step (from a fresh window, its generator going
        on) and put it back at ``start`` (default: its original start)."""
        self._check_index(index)
        m = self.members[index]
        if start is not None:
            m.start = start
        m.seeded = False
        m.rows, m.turns = [], []
        self.frames[index] = 0
        self.steering.clear(index)

    # -- stepping -----------------------------------------------------------------------------
    def _values(self, values: ArrayLike) -> np.ndarray:
        v = np.asarray(values, dtype=np.float32)
        n = len(self)
        if self.coding.implied and v.shape[-1:] == (len(self.coding.commanded),):
            v = self.coding.complete(v, self.coding.commanded)  # implied dimensions (tempo)
        if v.ndim == 1 and v.shape == (self.L,):
            v = np.broadcast_to(v, (n, self.L))
        if v.shape != (n, self.L):
            raise ConfigError(
                f"expected {self.L} values ({', '.join(self.names)}) per agent for {n} agents, "
                f"got shape {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise ConfigError("affect values must be finite numbers")
        return np.ascontiguousarray(v)

    def _seed(self, values: np.ndarray) -> None:
        todo = [i for i, m in enumerate(self.members) if not m.seeded]
        for i in todo:
            m = self.members[i]
            if self._seed_clip is not None:
                rows, m.zone, m.source = self._seed_clip[0], None, "seed clip"
            else:
                rows, m.zone, m.source = pick_seed(self.checkpoint, values[i], m.rng)
            self.past[i] = rows.reshape(-1)
            m.anchor = np.array(rows[-1], np.float32)
            m.seeded = True
        if todo and self.filter is not None:
            self.filter.start(todo, np.stack([self.members[i].anchor for i in todo]))
        if todo and self.steps is not None and self.track is not None:
            # place each new agent's last seed frame at its start: the anchor of its trajectory
            anchors = np.stack([self.members[i].anchor for i in todo])
            fresh = self.steps.start([self.members[i].start for i in todo])
            _, placed = self.steps.step(anchors, fresh, np.zeros(len(todo), bool))
            self.track.put(np.array(todo), placed)

    def step_rows(self, values: ArrayLike, movement: Movements = None) -> np.ndarray:
        """Advance every agent one frame in the public states ``values`` (B, L) or (L,), in the
        movement types ``movement`` names (see :meth:`step`); returns the new rows (B, D),
        smoothed as the crowd's ``smoothing`` says, without making poses."""
        kinds = movement_kinds(self.coding, movement, len(self))
        return self._step_rows(self._values(values), kinds)

    def _step_rows(self, v: np.ndarray, kinds: np.ndarray) -> np.ndarray:
        v = self.switch.take(v, kinds, self.past, self.frames)  # may blend the histories
        self._last_values = v
        if len(self) == 0:
            return np.zeros((0, self.D), np.float32)
        if not all(m.seeded for m in self.members):
            self._seed(v)
        rows = self.sampler.step(self.past, self.coding.encode(v), [m.rng for m in self.members])
        D = self.D
        self.past[:, :-D] = self.past[:, D:]
        self.past[:, -D:] = rows
        self.frames += 1
        if self.filter is not None:
            rows = self.filter.step(rows)
        if self.record:
            for m, row in zip(self.members, rows, strict=True):
                m.rows.append(row.copy())
        return rows

    def step_context(
        self, values: ArrayLike, movement: Movements = None, turn: Turns = None,
        target: Targets = None,
    ) -> Poses:  # fmt: skip
        """Advance every agent one frame in the public states ``values`` (B, L) or (L,), with
        the movement types, turn rates and targets of :meth:`step`."""
        if self.steps is None or self.track is None:
            raise RuntimeError("this crowd was made with poses=False: use step_rows")
        n = len(self)
        v, kinds = self._values(values), movement_kinds(self.coding, movement, n)
        rates = self.steering.command(turn, target, kinds, self.types)  # picks types in kinds
        rows = self._step_rows(v, kinds)
        if n == 0:
            return self._poses(self.steps.empty(), np.zeros((0, self.D), np.float32))
        frame, self.track = self.steps.step(rows, self.track)
        if self.feet is not None:
            frame = self.feet.apply(frame, self.frames == 1, self.members)
        frame, turned = self.steering.apply(frame, rates, kinds)
        if self.record:
            for m, t in zip(self.members, turned.tolist(), strict=True):
                m.turns.append(t)
        return self._poses(frame, rows)

    def _poses(self, frame: FramePoses, rows: np.ndarray) -> Poses:
        return Poses(frame=self.frames - 1, context=self._last_values, rows=rows, **vars(frame))

    def step(
        self, valence: ArrayLike, arousal: ArrayLike, *extra: ArrayLike,
        movement: Movements = None, turn: Turns = None, target: Targets = None,
    ) -> Poses:  # fmt: skip
        """Advance every agent one frame; each argument is one value for all agents or one
        per agent (extra context dimensions follow in the checkpoint's order; implied ones,
        such as tempo, may be left out).

        ``movement`` names the movement type of a model with a movement context (``walk``,
        ``run``, ``walk-left``, ...; :mod:`affectmotion.corpus.movement`): one name, or a name
        or None (the state's own units) per agent; a change of an agent's named type blends its
        history into a recorded window of the new type over 10 frames
        (:mod:`affectmotion.generate.switching`). ``turn`` (degrees/s, + turns left; a number,
        or one or None per agent, an array NaN) turns an agent's path and heading beyond what
        the model does; ``target`` ((x, z), or one or None per agent, an array (B, 2) NaN
        rows) steers towards that point instead and, where no movement is named, picks walk,
        a side step or walk-back for a model with a movement context
        (:mod:`affectmotion.generate.steering`). An agent given a turn or a target stays
        steered (turn 0 when given none) until it is reset."""
        n = len(self)
        cols = [
            np.broadcast_to(np.asarray(x, np.float32), (n,)) for x in (valence, arousal, *extra)
        ]
        if len(cols) not in (self.L, len(self.coding.commanded)):
            raise ConfigError(
                f"this model's context has {self.L} dimensions ({', '.join(self.names)}), "
                f"got {len(cols)} values"
            )
        values = np.stack(cols, axis=1) if n else np.zeros((0, len(cols)))
        return self.step_context(values, movement, turn, target)

    # -- what was generated -------------------------------------------------------------------
    def rows(self, index: int) -> np.ndarray:
        """Every row agent ``index`` generated since it was seeded (needs ``record=True``)."""
        if not self.record:
            raise ConfigError("this crowd does not record its rows: make it with record=True")
        r = self.members[index].rows
        return np.stack(r) if r else np.zeros((0, self.D), np.float32)

    def turns(self, index: int) -> np.ndarray:
        """The turn (radians) agent ``index``'s steering added at each of its :meth:`rows`
        (needs ``record=True``)."""
        if not self.record:
            raise ConfigError("this crowd does not record its rows: make it with record=True")
        return np.array(self.members[index].turns, np.float64)

    def motion(self, index: int, name: str = "agent") -> Motion | PointMotion:
        """Agent ``index``'s recorded frames as a motion (the poses it returned, before their
        live foot cleaning; :func:`~affectmotion.generate.feet.clean_feet` cleans it offline)."""
        m = self.members[index]
        return rows_to_motion(self.checkpoint, self.rows(index), m.anchor, m.start, name)


class Agent:
    """One agent: ``step(valence, arousal) -> Pose``, at whatever rate the caller runs.

    The same as a :class:`Crowd` of one (``crowd`` is it); with the same ``rng`` and the same
    states it produces exactly the frames of ``generate(checkpoint, schedule, rng=rng,
    smoothing="causal")`` (or of ``smoothing="none"`` when it is made with that).
    ``stream=i`` gives it the generator of stream ``i`` of that ``rng`` (agent ``i`` of a crowd,
    clip ``i`` of ``generate(..., count=C)``)."""

    def __init__(
        self,
        checkpoint: Checkpoint,
        rng: np.random.Generator | int | None = None,
        n_gibbs: int | Unset = UNSET,
        init_noise: float | Unset = UNSET,
        seed_motion: Motion | PointMotion | None = None,
        start: RootStart | None = None,
        record: bool = False,
        sampler: Sampler | None = None,
        stream: int = 0,
        smoothing: Smoothing | str | None = "causal",
        feet: bool = True,
    ) -> None:
        if int(stream) < 0:
            raise ConfigError(f"stream must be >= 0, got {stream}")
        self.crowd = Crowd(
            checkpoint,
            1,
            stream_rngs(rng, int(stream) + 1)[-1:],
            n_gibbs,
            init_noise,
            seed_motion,
            None if start is None else [start],
            record,
            sampler,
            smoothing=smoothing,
            feet=feet,
        )

    @property
    def frame(self) -> int:
        """Frames generated so far (since the last reset)."""
        return int(self.crowd.frames[0])

    @property
    def zone(self) -> str | None:
        """The zone the agent was seeded from (None before its first step or for a clip)."""
        return self.crowd.members[0].zone

    @property
    def history(self) -> np.ndarray:
        """The model rows the next frame is conditioned on, ``(N, D)`` oldest first."""
        return self.crowd.past[0].reshape(self.crowd.order, self.crowd.D).copy()

    def step(
        self,
        valence: float,
        arousal: float,
        *extra: float,
        movement: str | None = None,
        turn: float | None = None,
        target: Sequence[float] | None = None,
    ) -> Pose:
        """The next frame, generated in this state (extra context values follow in the
        checkpoint's order; an implied one, such as a tempo model's tempo, may be left out),
        with the ``movement`` type, ``turn`` rate (degrees/s) or ``target`` (x, z) of
        :meth:`Crowd.step` (its crowd's ``switch`` and ``steering`` hold their state)."""
        aim = None if target is None else [target]
        poses = self.crowd.step(valence, arousal, *extra, movement=movement, turn=turn, target=aim)
        return poses[0]

    @property
    def position(self) -> np.ndarray | None:
        """The steered ground position (x, z) of the last pose, None before the agent was
        steered (given a turn or a target) and stepped."""
        return self.crowd.steering.where(0)

    def reset(self, start: RootStart | None = None) -> None:
        """Start over from a fresh seed window at the next step."""
        self.crowd.reset(0, start)

    def rows(self) -> np.ndarray:
        """Every row generated since the last reset (needs ``record=True``)."""
        return self.crowd.rows(0)

    def turns(self) -> np.ndarray:
        """The turn (radians) the steering added to each of :meth:`rows` (``record=True``)."""
        return self.crowd.turns(0)

    def motion(self, name: str = "agent") -> Motion | PointMotion:
        """The recorded frames as a motion (needs ``record=True``)."""
        return self.crowd.motion(0, name)
