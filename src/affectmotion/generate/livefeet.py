"""Planted feet for live agents: the causal, frame-by-frame version of
:mod:`affectmotion.generate.feet`, which a :class:`~affectmotion.generate.agent.Crowd` applies to
each frame's poses.

Each new frame is decided from that frame and the ones before it only (no look-ahead; latency
0 frames): a foot point enters contact on the frame the
:class:`~affectmotion.mocap.contacts.ContactTracker` says so, and is pinned where it is then
(at the recorded planted height); the pin blends in over :data:`~affectmotion.generate.feet.
BLEND_SECONDS` (starting from where the foot is, so nothing jumps) and, when the contact ends or
the leg can no longer reach the pin or the model's foot has drifted :data:`~affectmotion.
generate.feet.MAX_DRIFT` from it, blends out over as long. The legs are solved as offline
(two-bone IK, knee within the recorded range, feet over the floor, swing clearance), on the
frame's world points; BVH models get new hip, knee and ankle rotations (matrices, quaternions,
Euler channels nearest the frame's own, so they stay continuous) and the forward kinematics of
them. Outside the holds the ankle and toe targets are low-passed causally like the rows
(:class:`~affectmotion.generate.smoothing.CausalFilter`'s filter), so the blends do not snap the
legs. Offline cleaning differs where only hindsight can help: it drops contacts shorter than the
minimum, pins a contact at its mean position and releases a pin before the leg runs out of reach.

Agents are matched to their state by identity (``keys``: one object per agent, e.g. the crowd's
members), so agents may join, leave or be reset between frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from affectmotion.generate.feet import (
    HOLD_MARGIN,
    MAX_DRIFT,
    TOE_REACH,
    FootReference,
    apply_to_rotations,
    blend_frames,
    consistent_pins,
    drift,
    foot_reference,
    foot_targets,
    smoothstep,
    solve_targets,
    swing_floor,
)
from affectmotion.generate.smoothing import CausalFilter, Smoothing
from affectmotion.mocap.contacts import ContactThresholds, ContactTracker, foot_indices
from affectmotion.mocap.kinematics import with_end_sites
from affectmotion.mocap.legik import leg_chains, leg_points, max_reach
from affectmotion.mocap.roles import RoleNotFoundError, find_roles
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.stepwise import FramePoses, StepwiseInverse


class LiveFeet:
    """Causal foot cleaning of B agents' frames (see the module's docstring)."""

    def __init__(
        self,
        steps: StepwiseInverse,
        reference: FootReference,
        fps: float,
        thresholds: ContactThresholds | None = None,
    ) -> None:
        self.parents = np.asarray(steps.point_parents)
        self.roles = find_roles(steps.point_names, self.parents)
        self.chains = leg_chains(self.roles, self.parents)
        self.skeleton = getattr(steps, "skeleton", None)
        self.ref, self.fps = reference, float(fps)
        self.feet = foot_indices(self.roles)
        self.step_size = 1.0 / (blend_frames(fps) + 1.0)
        self.tracker = ContactTracker(reference.leg, reference.planted, fps, thresholds)
        self.keys: list[object] = []
        self._empty(0)

    @classmethod
    def for_checkpoint(cls, checkpoint: Checkpoint, steps: StepwiseInverse) -> LiveFeet | None:
        """The cleaner of a checkpoint's agents; None where its seed windows give no
        reference or its skeleton has no two-bone legs."""
        ref = foot_reference(checkpoint)
        rep = checkpoint.representation
        if ref is None or rep is None:
            return None
        try:
            return cls(steps, ref, float(rep.fps_))
        except (ValueError, RoleNotFoundError):
            return None

    def _empty(self, n: int) -> None:
        self.phase = np.zeros((n, 4))
        self.pin = np.zeros((n, 4, 3))
        self.held = np.zeros((n, 4), bool)
        self.lost = np.zeros((n, 4), bool)
        self.tracker.prev, self.tracker.state = np.zeros((n, 4, 3)), np.zeros((n, 4), bool)
        # the rows' causal low-pass, one per foot point, for its targets outside the holds
        self.lp = [CausalFilter(Smoothing("causal"), self.fps, n, 3, np.float64) for _ in range(4)]

    def _low_pass(self, k: int, x: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        """Foot point ``k``'s targets ``x`` (B, 3) low-passed causally; a fresh agent's filter
        starts at rest on its target."""
        if fresh.any():
            self.lp[k].start(np.flatnonzero(fresh), x[fresh])
        return self.lp[k].step(x)

    def _align(self, keys: Sequence[object], feet: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        """Reorder the state to ``keys`` (new agents start clean); returns ``fresh`` with the
        new agents marked."""
        where = {id(k): i for i, k in enumerate(self.keys)}
        old = [where.get(id(k), -1) for k in keys]
        fresh = np.asarray(fresh, bool) | (np.array(old, dtype=np.int64) < 0)
        arrays = [
            self.phase, self.pin, self.held, self.lost, self.tracker.prev, self.tracker.state,
            *(f.state for f in self.lp),
        ]  # fmt: skip
        idx = np.array([max(i, 0) for i in old], dtype=np.int64)
        taken = [a[idx] if len(a) else np.zeros((len(keys), *a.shape[1:]), a.dtype) for a in arrays]
        self.phase, self.pin, self.held, self.lost, prev, state, *lp = taken
        for f, z in zip(self.lp, lp, strict=True):
            f.state = z
        prev[fresh], state[fresh] = feet[fresh], False
        self.phase[fresh], self.held[fresh], self.lost[fresh] = 0.0, False, False
        self.tracker.prev, self.tracker.state = prev, state
        self.keys = list(keys)
        return fresh

    def apply(self, frame: FramePoses, fresh: np.ndarray, keys: Sequence[object]) -> FramePoses:
        """The frame of every agent with its feet cleaned. ``fresh`` (B,) marks agents whose
        frame is their first since seeding; ``keys`` (B,) identify the agents."""
        points = np.asarray(frame.positions, dtype=np.float64)
        if len(points) == 0:
            self.keys = []
            self._empty(0)
            return frame
        feet = points[:, self.feet]
        fresh = self._align(keys, feet, fresh)
        speed = np.hypot(*(feet - self.tracker.prev)[..., [0, 2]].transpose(2, 0, 1))
        speed = np.where(fresh[:, None], 0.0, speed * self.fps / self.ref.leg)
        contact = self.tracker.step(feet, fresh)
        self.lost &= contact
        on = contact & ~self.lost
        shown = feet + smoothstep(self.phase)[..., None] * (self.pin - feet)
        onset = on & ~self.held
        shown[..., 1] = np.where(onset, self.ref.planted, shown[..., 1])
        self.pin = np.where(onset[..., None], shown, self.pin)
        self.held = on
        self.phase = np.clip(self.phase + np.where(on, self.step_size, -self.step_size), 0.0, 1.0)
        legs = []
        across = points[:, self.roles["hip_l"]] - points[:, self.roles["hip_r"]]
        for side, chain in enumerate(self.chains):
            ka, kt = 2 * side, 2 * side + 1
            hip, knee = points[:, chain.hip], points[:, chain.knee]
            ankle, toe = feet[:, ka], feet[:, kt]
            foot = np.linalg.norm(toe - ankle, axis=-1)
            reach = max_reach(hip, knee, ankle, self.ref.knee_range[1] - HOLD_MARGIN)
            # a pin the leg cannot reach is let go (it blends out from the next frame)
            slack = MAX_DRIFT * self.ref.leg
            toe_far = np.linalg.norm(self.pin[:, kt] - hip, axis=-1) > reach + TOE_REACH * foot
            toe_far |= drift(self.pin[:, kt], toe) > slack
            ankle_far = np.linalg.norm(self.pin[:, ka] - hip, axis=-1) > reach
            ankle_far |= drift(self.pin[:, ka], ankle) > slack
            self.lost[:, kt] |= on[:, kt] & toe_far
            self.lost[:, ka] |= on[:, ka] & ankle_far & ~on[:, kt]
            wa, wt = smoothstep(self.phase[:, ka]), smoothstep(self.phase[:, kt])
            pa = consistent_pins(self.pin[:, ka], self.pin[:, kt], wt, foot)
            floor = tuple(
                swing_floor(self.ref.floor[k], self.ref.planted[k], speed[:, k], w, self.ref.leg)
                for k, w in ((ka, wa), (kt, wt))
            )
            a, t = foot_targets(
                (hip, knee, ankle, toe),
                pa,
                self.pin[:, kt],
                wa,
                wt,
                floor,
                self.ref.knee_range[1] - HOLD_MARGIN,
            )
            # outside the holds the targets are low-passed like the rows (the pins' blends
            # would otherwise snap the leg); held, they are the pins exactly
            hold = np.maximum(wa, wt)[:, None]
            la, lt = self._low_pass(ka, a, fresh), self._low_pass(kt, t, fresh)
            a, t2 = la + hold * (a - la), lt + hold * (t - lt)
            a[:, 1] = np.maximum(a[:, 1], floor[0])
            d = t2 - a  # the toe a foot's length from the ankle, as foot_targets keeps it
            t = a + d * (foot / np.maximum(np.linalg.norm(d, axis=-1), 1e-12))[:, None]
            t[:, 1] = np.maximum(t[:, 1], floor[1])
            legs.append(solve_targets(points, chain, a, t, self.ref, across, side))
        return self._posed(frame, points, legs)

    def _posed(self, frame: FramePoses, points: np.ndarray, legs: list) -> FramePoses:
        if self.skeleton is None or frame.channels is None or frame.rotations is None:
            out = points
            for chain, leg in zip(self.chains, legs, strict=True):
                out = leg_points(out, self.parents, chain, leg.flex, leg.swing, leg.turn)
            return FramePoses(
                root_position=frame.root_position,
                heading=frame.heading,
                root_rotation=frame.root_rotation,
                positions=out,
            )
        sk = self.skeleton
        rot_world, _ = sk.world_transforms(frame.channels, rot_local=frame.rotations)
        values, joints, local = apply_to_rotations(sk, frame.channels, rot_world, self.chains, legs)
        rot = np.array(frame.rotations, copy=True)
        rot[:, joints] = local
        quats = np.array(frame.quaternions, copy=True)
        turned = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat()
        quats[:, joints] = turned.reshape(len(rot), len(joints), 4)
        rw, pw = sk.world_transforms(values, rot_local=rot)
        return FramePoses(
            root_position=frame.root_position,
            heading=frame.heading,
            root_rotation=frame.root_rotation,
            positions=with_end_sites(sk, rw, pw),
            channels=values,
            rotations=rot,
            quaternions=quats,
        )
