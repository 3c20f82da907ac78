"""Movement-type measures of a clip: where its root goes relative to where the figure faces.

For a clip, the root's ground velocity rotated into the frame of the way the figure faces at
each frame (forward, and side = the figure's left), averaged over the clip, its speed and its
turn rate; and the movement direction that velocity reads as (forward, back, left, right),
which is what ``walk``, ``walk-back``, ``walk-left``/``walk-right`` and ``run``/``dash`` differ
in. The facing is the head's heading, not the hips': in Bandai's side steps the hips turn about
70 degrees towards the travel while the head keeps facing the front (measured), so in the
hips' frame a side step reads as a forward walk. The head's heading at rest differs from the
way it faces by a skeleton-dependent offset, calibrated on forward walks
(:func:`facing_offset`: the head faces where a forward walk goes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.mocap.kinematics import body_points, heading_of_rotations
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion
from affectmotion.representation.root import ground_deltas

#: the direction each Bandai locomotion type moves in, in the body frame
DIRECTION = {
    "walk": "forward",
    "run": "forward",
    "dash": "forward",
    "walk-back": "back",
    "walk-left": "left",
    "walk-right": "right",
}


@dataclass(frozen=True)
class RootMotion:
    """A clip's mean root velocity in its heading frame (units/s: ``forward``, ``side``, +side
    the body's left), its mean ground speed, its mean absolute turn rate (degrees/s) and its
    net heading change (degrees)."""

    forward: float
    side: float
    speed: float
    turn_rate: float
    heading_change: float

    @property
    def direction(self) -> str:
        """``forward``, ``back``, ``left`` or ``right``: the larger velocity component's way."""
        if abs(self.forward) >= abs(self.side):
            return "forward" if self.forward > 0 else "back"
        return "left" if self.side > 0 else "right"


#: the joint whose heading is the way the figure faces (Bandai's skeleton)
FACING_JOINT = "Head"


def _facing(motion: Motion | PointMotion, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """The facing joint's heading (F,) unwrapped, and the root's ground track (F, 2)."""
    pos, psi, root = body_points(motion)
    ground = pos[:, root][:, [0, 2]]
    if isinstance(motion, Motion) and joint in motion.skeleton.names:
        rot, _ = motion.skeleton.world_transforms(motion.values)
        psi = np.unwrap(heading_of_rotations(rot[:, motion.skeleton.names.index(joint)]))
    return np.asarray(psi, np.float64), np.asarray(ground, np.float64)


def facing_offset(motions: list[Motion | PointMotion], joint: str = FACING_JOINT) -> float:
    """The facing joint's heading minus the travel direction (radians), circular mean over
    forward walks ``motions``."""
    diffs = []
    for m in motions:
        psi, ground = _facing(m, joint)
        d = ground[-1] - ground[0]
        diffs.append(np.exp(1j * (psi.mean() - np.arctan2(d[0], d[1]))))
    return float(np.angle(np.mean(diffs)))


def root_motion(
    motion: Motion | PointMotion, offset: float = 0.0, joint: str = FACING_JOINT
) -> RootMotion:
    """The :class:`RootMotion` of a clip (at least 2 frames), in the frame of the facing
    ``joint``'s heading less ``offset`` (:func:`facing_offset`)."""
    if motion.n_frames < 2:
        raise ValueError(f"{motion.n_frames} frame(s): no root motion")
    psi, ground = _facing(motion, joint)
    psi = psi - offset
    d = ground_deltas(psi, ground)[1:]
    fps = float(motion.fps)
    speed = np.linalg.norm(np.diff(ground, axis=0), axis=1) * fps
    return RootMotion(
        forward=float(d[:, 2].mean() * fps),
        side=float(d[:, 1].mean() * fps),
        speed=float(speed.mean()),
        turn_rate=float(np.degrees(np.abs(d[:, 0]).mean() * fps)),
        heading_change=float(np.degrees(d[:, 0].sum())),
    )


def frame_velocity(
    motion: Motion | PointMotion, offset: float = 0.0, joint: str = FACING_JOINT
) -> np.ndarray:
    """``(F - 1, 3)`` the root's velocity between consecutive frames in the facing frame of
    :func:`root_motion` (forward, side; units/s) and its ground speed: the per-frame form, for
    sliding windows (a window's mean is :func:`root_motion`'s figures over it)."""
    if motion.n_frames < 2:
        raise ValueError(f"{motion.n_frames} frame(s): no root motion")
    psi, ground = _facing(motion, joint)
    d = ground_deltas(psi - offset, ground)[1:]
    fps = float(motion.fps)
    speed = np.linalg.norm(np.diff(ground, axis=0), axis=1) * fps
    return np.stack([d[:, 2] * fps, d[:, 1] * fps, speed], axis=1)
