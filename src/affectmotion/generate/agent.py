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
``generate(checkpoint, schedule, count=B, rng=seed)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.generate.sampler import (
    DEFAULT_GIBBS,
    DEFAULT_GUARD,
    DEFAULT_INIT_NOISE,
    Sampler,
    pick_seed,
    root_start_of_end,
    seed_rows_from_motion,
    stream_rngs,
)
from affectmotion.representation.expmap import expmap_to_matrices
from affectmotion.representation.root import RootStart, yaw_matrices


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


@dataclass
class Poses:
    """One frame of every agent of a crowd: the fields of :class:`Pose` with a leading axis."""

    frame: np.ndarray
    context: np.ndarray
    rows: np.ndarray
    root_position: np.ndarray
    heading: np.ndarray
    root_rotation: np.ndarray
    positions: np.ndarray
    channels: np.ndarray | None = None
    rotations: np.ndarray | None = None
    quaternions: np.ndarray | None = None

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


# -- per-frame decoding ----------------------------------------------------------------------
@dataclass
class _RootState:
    psi: np.ndarray  # (B,) heading
    x: np.ndarray  # (B,) ground x
    z: np.ndarray  # (B,) ground z
    channels: np.ndarray | None  # (B, C) last emitted BVH channels


class PoseDecoder:
    """The representation's inverse for one frame of many agents at a time, integrating each
    agent's root incrementally: the same numbers as ``Representation.inverse_transform`` of
    each agent's whole sequence.

    BVH models: the local rotations come straight from the rows' exp maps (and the mover's
    from its tilt under the agent's integrated heading), the mover's translation from its
    integrated ground position; each Euler triple is the equivalent nearest the agent's previous
    frame. Position models: each frame goes through the representation's own inverse placed at
    the origin facing +Z (its root deltas zeroed), then is turned and moved."""

    ROOT_FEATURES = ("root.heading_delta", "root.velocity.side", "root.velocity.forward")

    def __init__(self, representation: Any) -> None:
        rep = representation
        if rep is None or not hasattr(rep, "keep_"):
            raise ConfigError("the checkpoint has no fitted representation: cannot make poses")
        self.rep = rep
        self.kind = rep.kind_
        names = list(rep.all_names_)
        kept = list(rep.dim_names_)
        for n in self.ROOT_FEATURES:
            if n not in names:
                raise ConfigError(f"the representation has no {n!r} feature: cannot make poses")
        # the root deltas: their raw columns, and their rows' dimensions where they are kept
        self.delta_cols = [names.index(n) for n in self.ROOT_FEATURES]
        self.delta_dims = [kept.index(n) for n in self.ROOT_FEATURES if n in kept]
        if self.kind == "positions":
            self.names = list(rep.point_names_)
            return
        sk = rep.skeleton_
        self.sk = sk
        self.names = list(sk.names)
        self.mover = int(rep.mover_)
        self.mover_pos_cols = sk.position_columns(self.mover)
        self.orders: dict[str, list[int]] = {}
        for j in range(sk.n_joints):
            if sk.rotation_order(j):
                self.orders.setdefault(sk.rotation_order(j), []).append(j)
        self.order_cols = {
            o: np.array([sk.rotation_columns(j) for j in js]) for o, js in self.orders.items()
        }
        # what does not change from frame to frame: the held channels, the local rotations
        # they give (joints whose rotation is not a feature) and the mover's ancestors
        self.held = np.zeros(sk.n_channels)
        self.held[rep.held_cols_] = rep.held_values_
        self.rest_rotations = sk.local_rotations(self.held[None])[0]
        rw, pw = sk.world_transforms(self.held[None])
        parent = int(sk.parents[self.mover])
        self.anc_rot = rw[0, parent] if parent >= 0 else np.eye(3)
        self.anc_pos = pw[0, parent] if parent >= 0 else np.zeros(3)
        self.rot_joints = list(rep.rot_joints_)

    def _n_points(self) -> int:
        return self.sk.n_joints + len(self.sk.end_parents)

    def start_state(self, starts: Sequence[RootStart]) -> _RootState:
        return _RootState(
            psi=np.array([s.heading for s in starts], np.float64),
            x=np.array([s.x for s in starts], np.float64),
            z=np.array([s.z for s in starts], np.float64),
            channels=None,
        )

    def decode(
        self, rows: np.ndarray, state: _RootState, integrate: np.ndarray | None = None
    ) -> tuple[dict[str, np.ndarray | None], _RootState]:
        """Pose arrays of one new frame per agent and the updated state. ``integrate`` (B,)
        bool: False places the frame at the state's position (an anchor), True (default)
        moves it by its root deltas first."""
        rows = np.asarray(rows, np.float64)
        B = len(rows)
        move = np.ones(B, bool) if integrate is None else np.asarray(integrate, bool)
        raw = self.rep.unstandardise(rows)
        d = raw[:, self.delta_cols]
        # the same integration as representation.root.integrate_ground, one frame at a time
        psi = state.psi + np.where(move, d[:, 0], 0.0)
        c, s = np.cos(psi), np.sin(psi)
        gx = state.x + np.where(move, c * d[:, 1] + s * d[:, 2], 0.0)
        gz = state.z + np.where(move, -s * d[:, 1] + c * d[:, 2], 0.0)
        if self.kind == "positions":
            # every agent's frame at the origin facing +Z, then turned and moved
            local = rows.copy()
            for k in self.delta_dims:
                local[:, k] = -self.rep.mean_[k] / self.rep.std_[k]
            base = self.rep.inverse_transform(local)
            yaw = yaw_matrices(psi)
            shift = np.stack([gx, np.zeros(B), gz], axis=1)
            pos = base.positions @ np.swapaxes(yaw, 1, 2) + shift[:, None]
            out = {
                "root_position": pos[:, 0].copy(),
                "heading": psi,
                "root_rotation": yaw,
                "positions": pos,
            }
            return out, _RootState(psi, gx, gz, None)
        sk = self.sk
        # straight from the exp maps to local rotation matrices (the representation's inverse
        # without its Euler round trip), the mover's placed by the integrated root
        rot = np.broadcast_to(self.rest_rotations, (B, sk.n_joints, 3, 3)).copy()
        n_rot = 3 * len(self.rot_joints)
        local = expmap_to_matrices(raw[:, 7 : 7 + n_rot].reshape(B, -1, 3))
        rot[:, self.rot_joints] = self.rep.ref_rotations_ @ local  # exp maps are relative
        r_world = yaw_matrices(psi) @ expmap_to_matrices(raw[:, 4:7])
        rot[:, self.mover] = self.anc_rot.T @ r_world
        x_world = np.stack([gx, raw[:, 3], gz], axis=1)
        values = np.broadcast_to(self.held, (B, sk.n_channels)).copy()
        values[:, self.mover_pos_cols] = (x_world - self.anc_pos) @ self.anc_rot
        # each Euler triple: the equivalent nearest the previous frame's (as_euler's on the first)
        prev = state.channels
        for order, joints in self.orders.items():
            cols = self.order_cols[order]
            values[:, cols] = _continuous_euler_step(
                rot[:, joints], order, None if prev is None else prev[:, cols]
            )
        rw, pw = sk.world_transforms(values, rot_local=rot)
        if len(sk.end_parents):
            ends = pw[:, sk.end_parents] + np.einsum(
                "beij,ej->bei", rw[:, sk.end_parents], sk.end_offsets
            )
            pw = np.concatenate([pw, ends], axis=1)
        quats = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(B, -1, 4)
        out = {
            "root_position": pw[:, self.mover].copy(),
            "heading": psi,
            "root_rotation": rw[:, self.mover].copy(),
            "positions": pw,
            "channels": values,
            "rotations": rot,
            "quaternions": quats,
        }
        return out, _RootState(psi, gx, gz, values)


def _continuous_euler_step(mats: np.ndarray, order: str, prev: np.ndarray | None) -> np.ndarray:
    """Euler angles (degrees) of ``(B, k, 3, 3)`` rotations, each the equivalent nearest
    ``prev`` (B, k, 3): the same rule as :func:`affectmotion.mocap.rotations.continuous_euler`."""
    B, k = mats.shape[:2]
    base = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_euler(order, degrees=True)
    base = base.reshape(B, k, 3)
    if prev is None:
        return base
    twin = base + np.array([180.0, 0.0, 180.0])
    twin[..., 1] = -base[..., 1] if order[0] == order[2] else 180.0 - base[..., 1]
    cands = np.stack([base, twin])
    cands = cands + 360.0 * np.round((prev[None] - cands) / 360.0)
    dist = np.abs(cands - prev[None]).sum(axis=-1)  # (2, B, k)
    pick = np.argmin(dist, axis=0)
    return np.where(pick[..., None] == 1, cands[1], cands[0])


# -- agents ----------------------------------------------------------------------------------
class Crowd:
    """Many agents stepped together: ``step(valence, arousal)`` takes one state per agent (or
    one for all) and returns :class:`Poses`.

    ``rng`` (a Generator or an int seed) gives agent ``i`` the generator of stream ``i`` of
    :func:`~affectmotion.generate.sampler.generate`; ``starts`` the RootStart of each agent (default
    the origin facing +Z; with ``seed_motion`` where that clip ends); ``record`` keeps every
    generated row (for :meth:`rows` / :meth:`motion`)."""

    def __init__(
        self,
        checkpoint: Any,
        n_agents: int = 1,
        rng: np.random.Generator | int | Sequence[np.random.Generator] | None = None,
        n_gibbs: int = DEFAULT_GIBBS,
        init_noise: float = DEFAULT_INIT_NOISE,
        seed_motion: Any = None,
        starts: Sequence[RootStart] | None = None,
        record: bool = False,
        sampler: Sampler | None = None,
        poses: bool = True,
        guard: float | None = DEFAULT_GUARD,
    ) -> None:
        if int(n_agents) < 0:
            raise ConfigError(f"a crowd needs >= 0 agents, got {n_agents}")
        n = int(n_agents)
        self.checkpoint = checkpoint
        self.coding = checkpoint.context
        self.sampler = sampler or Sampler.for_checkpoint(checkpoint, n_gibbs, init_noise, guard)
        self.order, self.D = self.sampler.order, self.sampler.n_visible
        self.L = self.coding.n_dims
        self.make_poses = bool(poses)
        self.decoder = PoseDecoder(checkpoint.representation) if poses else None
        self.record = bool(record)
        self._seed_clip_rows = None
        self._seed_clip_start = None
        if seed_motion is not None:
            self._seed_clip_rows = seed_rows_from_motion(checkpoint, seed_motion)
            self._seed_clip_start = root_start_of_end(checkpoint, seed_motion)
        self.rngs: list[np.random.Generator] = stream_rngs(rng, n)
        default = self._seed_clip_start or RootStart()
        self.starts: list[RootStart] = list(starts) if starts is not None else [default] * n
        if len(self.starts) != n:
            raise ConfigError(f"{n} agents need {n} starts, got {len(self.starts)}")
        self.past = np.zeros((n, self.order * self.D), np.float32)
        self.seeded = np.zeros(n, bool)
        self.frames = np.zeros(n, np.int64)
        self.zones: list[str | None] = [None] * n
        self.sources: list[str] = [""] * n
        self.anchors = np.zeros((n, self.D), np.float32)
        self._state = self.decoder.start_state(self.starts) if self.decoder else None
        self._rows: list[list[np.ndarray]] = [[] for _ in range(n)]

    # -- membership ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.rngs)

    @property
    def names(self) -> tuple[str, ...]:
        """The context dimensions a state has, in order (valence, arousal, ...)."""
        return tuple(self.coding.names)

    def add(self, rng: np.random.Generator, start: RootStart | None = None) -> int:
        """Add an agent with its own generator; returns its index."""
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("a new agent needs a numpy Generator")
        self.rngs.append(rng)
        self.starts.append(start or self._seed_clip_start or RootStart())
        self.past = np.concatenate([self.past, np.zeros((1, self.order * self.D), np.float32)])
        self.seeded = np.append(self.seeded, False)
        self.frames = np.append(self.frames, 0)
        self.zones.append(None)
        self.sources.append("")
        self.anchors = np.concatenate([self.anchors, np.zeros((1, self.D), np.float32)])
        self._rows.append([])
        if self._state is not None:
            s = self._state
            st = self.starts[-1]
            ch = s.channels
            if ch is not None:
                ch = np.concatenate([ch, np.zeros((1, ch.shape[1]))])
            self._state = _RootState(
                np.append(s.psi, st.heading), np.append(s.x, st.x), np.append(s.z, st.z), ch
            )
        return len(self.rngs) - 1

    def remove(self, index: int) -> None:
        """Remove agent ``index`` (later agents move down by one)."""
        n = len(self)
        if not 0 <= index < n:
            raise ConfigError(f"no agent {index} in a crowd of {n}")
        keep = np.arange(n) != index
        del self.rngs[index], self.starts[index], self.zones[index], self.sources[index]
        del self._rows[index]
        self.past, self.seeded, self.frames = self.past[keep], self.seeded[keep], self.frames[keep]
        self.anchors = self.anchors[keep]
        if self._state is not None:
            s = self._state
            ch = None if s.channels is None else s.channels[keep]
            self._state = _RootState(s.psi[keep], s.x[keep], s.z[keep], ch)

    def reset(self, index: int, start: RootStart | None = None) -> None:
        """Re-seed agent ``index`` at its next step (from a fresh window, its generator going
        on) and put it back at ``start`` (default: its original start)."""
        if not 0 <= index < len(self):
            raise ConfigError(f"no agent {index} in a crowd of {len(self)}")
        if start is not None:
            self.starts[index] = start
        self.seeded[index] = False
        self.frames[index] = 0
        self._rows[index] = []

    # -- stepping -----------------------------------------------------------------------------
    def _values(self, values: Any) -> np.ndarray:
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
        todo = np.flatnonzero(~self.seeded)
        for i in todo:
            if self._seed_clip_rows is not None:
                rows, zone, source = self._seed_clip_rows, None, "seed clip"
            else:
                rows, zone, source = pick_seed(self.checkpoint, values[i], self.rngs[i])
            self.past[i] = rows.reshape(-1)
            self.anchors[i] = rows[-1]
            self.zones[i], self.sources[i] = zone, source
            self.seeded[i] = True
        if len(todo) and self.decoder is not None:
            # place each new agent's last seed frame at its start: the anchor of its trajectory
            st = self._state
            idx = todo
            fresh = self.decoder.start_state([self.starts[i] for i in idx])
            sub = _RootState(fresh.psi, fresh.x, fresh.z, None)
            _out, new = self.decoder.decode(self.anchors[idx], sub, np.zeros(len(idx), bool))
            st.psi[idx], st.x[idx], st.z[idx] = new.psi, new.x, new.z
            if new.channels is not None:
                if st.channels is None:
                    st.channels = np.zeros((len(self), new.channels.shape[1]))
                st.channels[idx] = new.channels

    def step_rows(self, values: Any) -> np.ndarray:
        """Advance every agent one frame in the public states ``values`` (B, L) or (L,);
        returns the new model rows (B, D) without making poses."""
        v = self._values(values)
        self._last_values = v
        if len(self) == 0:
            return np.zeros((0, self.D), np.float32)
        if not self.seeded.all():
            self._seed(v)
        rows = self.sampler.step(self.past, self.coding.encode(v), self.rngs)
        D = self.D
        self.past[:, :-D] = self.past[:, D:]
        self.past[:, -D:] = rows
        self.frames += 1
        if self.record:
            for i in range(len(self)):
                self._rows[i].append(rows[i].copy())
        return rows

    def step_context(self, values: Any) -> Poses:
        """Advance every agent one frame in the public states ``values`` (B, L) or (L,)."""
        if self.decoder is None:
            raise ConfigError("this crowd was made with poses=False: use step_rows")
        rows = self.step_rows(values)
        if len(self) == 0:
            return self._empty_poses()
        out, self._state = self.decoder.decode(rows, self._state)
        return Poses(frame=self.frames - 1, context=self._last_values, rows=rows, **out)

    def _empty_poses(self) -> Poses:
        P = (
            len(self.decoder.names)
            if self.decoder.kind == "positions"
            else (self.decoder._n_points())
        )
        bvh = self.decoder.kind != "positions"
        J = len(self.decoder.names)
        C = self.decoder.sk.n_channels if bvh else 0
        return Poses(
            frame=np.zeros(0, np.int64),
            context=np.zeros((0, self.L), np.float32),
            rows=np.zeros((0, self.D), np.float32),
            root_position=np.zeros((0, 3)),
            heading=np.zeros(0),
            root_rotation=np.zeros((0, 3, 3)),
            positions=np.zeros((0, P, 3)),
            channels=np.zeros((0, C)) if bvh else None,
            rotations=np.zeros((0, J, 3, 3)) if bvh else None,
            quaternions=np.zeros((0, J, 4)) if bvh else None,
        )

    def step(self, valence: Any, arousal: Any, *extra: Any) -> Poses:
        """Advance every agent one frame; each argument is one number for all agents or one
        per agent (extra context dimensions follow in the checkpoint's order; implied ones,
        such as tempo, may be left out)."""
        n = len(self)
        cols = [
            np.broadcast_to(np.asarray(x, np.float32), (n,)) for x in (valence, arousal, *extra)
        ]
        if len(cols) not in (self.L, len(self.coding.commanded)):
            raise ConfigError(
                f"this model's context has {self.L} dimensions ({', '.join(self.names)}), "
                f"got {len(cols)} values"
            )
        return self.step_context(np.stack(cols, axis=1) if n else np.zeros((0, len(cols))))

    # -- what was generated -------------------------------------------------------------------
    def rows(self, index: int) -> np.ndarray:
        """Every row agent ``index`` generated since it was seeded (needs ``record=True``)."""
        if not self.record:
            raise ConfigError("this crowd does not record its rows: make it with record=True")
        r = self._rows[index]
        return np.stack(r) if r else np.zeros((0, self.D), np.float32)

    def motion(self, index: int, name: str = "agent") -> Any:
        """Agent ``index``'s recorded frames as a motion (the same as the poses it returned)."""
        from affectmotion.generate.export import rows_to_motion

        return rows_to_motion(
            self.checkpoint, self.rows(index), self.anchors[index], self.starts[index], name
        )


class Agent:
    """One agent: ``step(valence, arousal) -> Pose``, at whatever rate the caller runs.

    The same as a :class:`Crowd` of one (``crowd`` is it); with the same ``rng`` and the same
    states it produces exactly the frames of ``generate(checkpoint, schedule, rng=rng)``.
    ``stream=i`` gives it the generator of stream ``i`` of that ``rng`` (agent ``i`` of a crowd,
    clip ``i`` of ``generate(..., count=C)``)."""

    def __init__(
        self,
        checkpoint: Any,
        rng: np.random.Generator | int | None = None,
        n_gibbs: int = DEFAULT_GIBBS,
        init_noise: float = DEFAULT_INIT_NOISE,
        seed_motion: Any = None,
        start: RootStart | None = None,
        record: bool = False,
        sampler: Sampler | None = None,
        stream: int = 0,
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
        )

    @property
    def frame(self) -> int:
        """Frames generated so far (since the last reset)."""
        return int(self.crowd.frames[0])

    @property
    def zone(self) -> str | None:
        """The zone the agent was seeded from (None before its first step or for a clip)."""
        return self.crowd.zones[0]

    @property
    def history(self) -> np.ndarray:
        """The model rows the next frame is conditioned on, ``(N, D)`` oldest first."""
        return self.crowd.past[0].reshape(self.crowd.order, self.crowd.D).copy()

    def step(self, valence: float, arousal: float, *extra: float) -> Pose:
        """The next frame, generated in this state (extra context values follow in the
        checkpoint's order; an implied one, such as a tempo model's tempo, may be left out)."""
        return self.crowd.step(valence, arousal, *extra)[0]

    def reset(self, start: RootStart | None = None) -> None:
        """Start over from a fresh seed window at the next step."""
        self.crowd.reset(0, start)

    def rows(self) -> np.ndarray:
        return self.crowd.rows(0)

    def motion(self, name: str = "agent") -> Any:
        return self.crowd.motion(0, name)
