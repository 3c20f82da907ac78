"""Movement-type measures of a clip: where its root goes relative to where the figure faces.

For a clip, the root's ground velocity rotated into the frame of the way the figure faces at
each frame (forward, and side = the figure's left), averaged over the clip, its speed and its
turn rate; and the movement direction that velocity reads as (forward, back, left, right),
which is what ``walk``, ``walk-back``, ``walk-left``/``walk-right`` and ``run``/``dash`` differ
in. The facing is the shoulder line's normal (:func:`shoulder_heading`), not the head's or the
hips' heading. Measured on the 56 Bandai locomotion takes: the shoulder line's 1-s mean heading
stays within 21 degrees in every take, while the head's swings by up to 1370 degrees
unwrapped in the sad side step (a hanging head's twist about the vertical is ill-defined) and
by 50-90 degrees in tired and not-confident walks; the recorded forward walks, runs and dashes
travel within 8 degrees of the shoulders' normal, the walk-backs within 5 degrees of its
opposite, and the side steps 20 to 60 degrees off it towards their side (the shoulders turn
part way towards the travel; the hips travel 7-58 degrees off their heading). A clip's
direction is therefore read by sectors (:data:`FORWARD_SECTOR_DEG`), not by the larger velocity
component. A skeleton's constant offset between the shoulder normal and the travel (a mirrored
left/right naming) is calibrated on forward walks (:func:`facing_offset`; Bandai's: 1.8
degrees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.mocap.kinematics import body_points, heading_of_rotations
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.roles import roles_for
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
    def angle(self) -> float:
        """The mean velocity's direction in the facing frame (degrees, 0 forward, + the left)."""
        return float(np.degrees(np.arctan2(self.side, self.forward)))

    @property
    def direction(self) -> str:
        """``forward`` or ``back`` within :data:`FORWARD_SECTOR_DEG` of straight ahead or behind,
        else ``left`` or ``right`` (the side steps' shoulders turn part way to their travel)."""
        a = self.angle
        if abs(a) <= FORWARD_SECTOR_DEG:
            return "forward"
        if abs(a) >= 180.0 - FORWARD_SECTOR_DEG:
            return "back"
        return "left" if a > 0 else "right"


#: how far off the facing (degrees) a travel still reads as forward (or back): the recorded
#: walks, runs and dashes travel within 8 degrees of the shoulders' normal and the walk-backs
#: within 5 of its opposite, the side steps 20-60 degrees off it (the 56 Bandai takes)
FORWARD_SECTOR_DEG = 14.0

#: where the figure faces: ``"shoulders"`` (the shoulder line's normal, the default),
#: ``"hips"`` (the moving root joint's heading, or a point cloud's hip line), or a joint's name
#: (its heading, e.g. ``"Head"``; the hips' where the skeleton has no such joint)
FACING = "shoulders"


def shoulder_heading(motion: Motion | PointMotion) -> np.ndarray:
    """``(F,)`` the heading of the shoulder line's ground-plane normal (radians, unwrapped; 0
    faces +Z): up x (right - left shoulder), the shoulders found by
    :func:`~affectmotion.mocap.roles.roles_for`."""
    roles = roles_for(motion)
    if isinstance(motion, Motion):
        pos = motion.positions(include_end_sites=True)
    else:
        pos = motion.positions
    line = pos[:, roles["shoulder_l"]] - pos[:, roles["shoulder_r"]]
    return np.unwrap(np.arctan2(-line[:, 2], line[:, 0]))


def _facing(motion: Motion | PointMotion, facing: str) -> tuple[np.ndarray, np.ndarray]:
    """The facing heading (F,) unwrapped (:data:`FACING`), and the root's ground track (F, 2)."""
    pos, psi, root = body_points(motion)
    ground = pos[:, root][:, [0, 2]]
    if facing == "shoulders":
        psi = shoulder_heading(motion)
    elif facing != "hips" and isinstance(motion, Motion) and facing in motion.skeleton.names:
        rot, _ = motion.skeleton.world_transforms(motion.values)
        psi = np.unwrap(heading_of_rotations(rot[:, motion.skeleton.names.index(facing)]))
    return np.asarray(psi, np.float64), np.asarray(ground, np.float64)


def facing_offset(motions: list[Motion | PointMotion], facing: str = FACING) -> float:
    """The facing heading (:data:`FACING`) minus the travel direction (radians), circular mean
    over forward walks ``motions``."""
    diffs = []
    for m in motions:
        psi, ground = _facing(m, facing)
        d = ground[-1] - ground[0]
        diffs.append(np.exp(1j * (psi.mean() - np.arctan2(d[0], d[1]))))
    return float(np.angle(np.mean(diffs)))


def root_motion(
    motion: Motion | PointMotion, offset: float = 0.0, facing: str = FACING
) -> RootMotion:
    """The :class:`RootMotion` of a clip (at least 2 frames), in the frame of the ``facing``
    heading (:data:`FACING`) less ``offset`` (:func:`facing_offset`)."""
    if motion.n_frames < 2:
        raise ValueError(f"{motion.n_frames} frame(s): no root motion")
    psi, ground = _facing(motion, facing)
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
    motion: Motion | PointMotion, offset: float = 0.0, facing: str = FACING
) -> np.ndarray:
    """``(F - 1, 3)`` the root's velocity between consecutive frames in the facing frame of
    :func:`root_motion` (forward, side; units/s) and its ground speed: the per-frame form, for
    sliding windows (a window's mean is :func:`root_motion`'s figures over it)."""
    if motion.n_frames < 2:
        raise ValueError(f"{motion.n_frames} frame(s): no root motion")
    psi, ground = _facing(motion, facing)
    d = ground_deltas(psi - offset, ground)[1:]
    fps = float(motion.fps)
    speed = np.linalg.norm(np.diff(ground, axis=0), axis=1) * fps
    return np.stack([d[:, 2] * fps, d[:, 1] * fps, speed], axis=1)
