"""Planted feet for generated motion, offline: :func:`clean_feet` takes a generated
:class:`~affectmotion.mocap.skeleton.Motion` or :class:`~affectmotion.mocap.positions.PointMotion`
and holds each contact's ankle and toe (:func:`~affectmotion.mocap.contacts.detect_contacts`) at
the contact's mean ground position and the recorded planted height, the hip-knee-ankle chain
solved analytically (:mod:`affectmotion.mocap.legik`, knee within the recorded range, the foot
keeping its orientation). Pins blend in and out over :data:`BLEND_SECONDS` (smoothstep) and are
let go early where holding them would strain the leg (out of reach, or drifted :data:`MAX_DRIFT`);
feet stay above the recordings' lowest height and, swinging, :data:`CLEARANCE` above the planted
one; outside the holds the new leg rotations are low-passed like the rows. Rotation motions
change only hip, knee and ankle rotations, point motions only leg points; no bone changes length.
:class:`FootReference` holds what the recordings say (:func:`foot_reference`: from a checkpoint's
seed windows); :func:`write_contacts` writes the labels (``x.contacts.csv``). The causal version
for live agents is :mod:`affectmotion.generate.livefeet`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import filtfilt

from affectmotion.atomic import atomic_write_text
from affectmotion.generate.smoothing import Smoothing
from affectmotion.mocap.contacts import (
    ContactThresholds,
    FootContacts,
    detect_contacts,
    foot_indices,
    leg_length,
    planted_heights,
    runs,
)
from affectmotion.mocap.legik import (
    LegChain,
    above_floor,
    hinge_axes,
    knee_angles,
    leg_chains,
    leg_points,
    max_reach,
    rotation_between,
    solve_leg,
    within_reach,
)
from affectmotion.mocap.positions import PointMotion, with_bone_lengths
from affectmotion.mocap.roles import RoleMap, RoleNotFoundError, roles_for
from affectmotion.mocap.skeleton import Motion, Skeleton
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.stepwise import euler_step

#: how long a pin takes to blend in or out (seconds; 4 frames at 30 fps)
BLEND_SECONDS = 0.13
#: how high above its planted height a swinging foot point passes at least (leg lengths; Bandai
#: 2 cm: recorded swing feet pass 2-3 cm above the floor), reached between these horizontal
#: speeds (leg lengths per second)
CLEARANCE = 0.025
CLEARANCE_SPEEDS = (0.3, 1.0)
#: how far beyond the ankle's reach a planted toe may be held, in foot lengths (the heel lifts)
TOE_REACH = 0.8
#: a pin is let go where the model's foot has drifted this far from it (leg lengths; Bandai
#: 3.2 cm): holding it longer would strain the leg, which then snaps when let go
MAX_DRIFT = 0.04
#: a held foot is reached with the knee at most this many degrees short of its straightest
HOLD_MARGIN = 0.5
#: the straightest interior knee angle ever allowed (degrees), whatever the recordings say
STRAIGHTEST_KNEE = 179.0


@dataclass(frozen=True)
class FootReference:
    """What recordings say about the feet of a skeleton, in its file units.

    ``leg`` hip-to-ankle length; ``planted`` (4,) and ``floor`` (4,) the planted (low
    percentile) and lowest heights of ankle_l, toe_l, ankle_r, toe_r; ``knee_range`` the
    interior knee angle range in degrees (180 = straight); ``hinge_sign`` (2,) per leg, the
    sign of the knee's bending axis along the left-right axis."""

    leg: float
    planted: np.ndarray
    floor: np.ndarray
    knee_range: tuple[float, float]
    hinge_sign: np.ndarray


def figure_points(motion: Motion | PointMotion) -> np.ndarray:
    """``(F, P, 3)`` world points of a motion (BVH: joints, then end sites)."""
    if isinstance(motion, PointMotion):
        return np.asarray(motion.positions, dtype=np.float64)
    return motion.positions(include_end_sites=True)


def reference_of(positions: np.ndarray, roles: RoleMap) -> FootReference:
    """The :class:`FootReference` of recorded (or any) ``(F, P, 3)`` points."""
    feet = positions[:, foot_indices(roles)]
    angles, signs = [], []
    across = positions[:, roles["hip_l"]] - positions[:, roles["hip_r"]]
    for s in ("l", "r"):
        hip, knee, ankle = (positions[:, roles[f"{p}_{s}"]] for p in ("hip", "knee", "ankle"))
        angles.append(knee_angles(hip, knee, ankle))
        signs.append(hinge_axes(hip, knee, ankle, across)[0] @ _unit(across[0]))
    a = np.concatenate(angles)
    return FootReference(
        leg=leg_length(positions, roles),
        planted=planted_heights(feet),
        floor=feet[..., 1].min(axis=0),
        knee_range=(float(a.min()), float(min(a.max(), STRAIGHTEST_KNEE))),
        hinge_sign=np.sign(np.array(signs)),
    )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def foot_reference(checkpoint: Checkpoint) -> FootReference | None:
    """The recordings' :class:`FootReference` from a checkpoint's seed windows (recorded
    frames); None without a representation or seeds, or where the skeleton's legs are not
    two-bone chains."""
    rep = checkpoint.representation
    windows = [s.windows.reshape(-1, s.windows.shape[-1]) for s in checkpoint.seeds.values()]
    windows = [w for w in windows if len(w)]
    if rep is None or not windows:
        return None
    recorded = rep.inverse_transform(np.concatenate(windows, axis=0))
    roles = roles_for(recorded)
    points = figure_points(recorded)
    try:
        leg_chains(roles, _point_parents(recorded))
    except ValueError:
        return None
    return reference_of(points, roles)


def _point_parents(motion: Motion | PointMotion) -> np.ndarray:
    if isinstance(motion, PointMotion):
        return motion.parents
    return motion.skeleton.point_parents(True)


def speeds(x: np.ndarray, fps: float) -> np.ndarray:
    """``(F,)`` horizontal speed of a point's ``(F, 3)`` track (central differences)."""
    if len(x) < 2:
        return np.zeros(len(x))
    return np.hypot(*np.gradient(x[:, [0, 2]], axis=0).T) * fps


def blend_frames(fps: float) -> int:
    """Frames a pin blends in or out over at ``fps`` (at least 1)."""
    return max(1, round(BLEND_SECONDS * fps))


def smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def pins(
    x: np.ndarray, contact: np.ndarray, height: float, blend: int
) -> tuple[np.ndarray, np.ndarray]:
    """Offline pins of one foot point: ``(F, 3)`` where it is held and ``(F,)`` how much (1 in
    a contact, blending in over ``blend`` frames before it and out over as many after it). A
    contact's pin is its mean ground position, at ``height``."""
    n, out = len(x), blend
    pin, w = x.copy(), np.zeros(n)
    for a, b in runs(contact):
        p = x[a:b].mean(axis=0)
        p[1] = height
        lo, hi = max(0, a - blend), min(n, b + out)
        f = np.arange(lo, hi)
        ramp = np.minimum((f - (a - blend - 1)) / (blend + 1.0), ((b + out) - f) / (out + 1.0))
        wf = smoothstep(np.minimum(ramp, 1.0))
        better = wf > w[lo:hi]
        w[lo:hi] = np.where(better, wf, w[lo:hi])
        pin[lo:hi] = np.where(better[:, None], p, pin[lo:hi])
    return pin, w


def drift(pin: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``(F,)`` ground distance between a point's pins and where the model puts it."""
    return np.hypot(pin[:, 0] - x[:, 0], pin[:, 2] - x[:, 2])


def dilate(mask: np.ndarray, k: int) -> np.ndarray:
    """``mask`` (F,) grown by ``k`` frames on each side (any length, even under 2k + 1)."""
    return np.convolve(mask.astype(float), np.ones(2 * k + 1))[k : k + len(mask)] > 0


def within(contact: np.ndarray, ok: np.ndarray, blend: int, min_frames: int) -> np.ndarray:
    """A point's contacts ``(F,)`` without the frames where its pin is out of the leg's reach
    (``ok`` False) and ``blend`` frames either side of them (so the release has blended out
    when the pin could no longer be held), nor the pieces left shorter than ``min_frames``."""
    lost = contact & ~ok
    if not lost.any():
        return contact
    near = dilate(lost, blend)
    out = contact & ~near
    for a, b in runs(out):
        if b - a < min_frames:
            out[a:b] = False
    return out


def consistent_pins(
    pin_ankle: np.ndarray, pin_toe: np.ndarray, w_toe: np.ndarray, foot: np.ndarray
) -> np.ndarray:
    """Ankle pins ``(N, 3)`` moved, as the toe's pin comes in (weight ``w_toe``), onto the
    sphere of the foot's length ``foot`` (N,) about the toe's pin, so a foot planted by both
    points holds both exactly (the ankle and toe pins are means of different frames)."""
    d = pin_ankle - pin_toe
    on_sphere = pin_toe + d * (foot / np.maximum(np.linalg.norm(d, axis=-1), 1e-12))[:, None]
    return pin_ankle + w_toe[:, None] * (on_sphere - pin_ankle)


def foot_targets(
    legs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    pin_ankle: np.ndarray,
    pin_toe: np.ndarray,
    w_ankle: np.ndarray,
    w_toe: np.ndarray,
    floor: tuple[np.ndarray, np.ndarray],
    straightest: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Where the ankle goes and where the toe goes, ``(N, 3)`` each, from the animated hip,
    knee, ankle and toe ``legs``, the pins and their weights: a pinned ankle is held; a pinned
    toe alone holds the toe with the foot as animated; a pinned toe whose ankle the leg cannot
    reach (the knee at most ``straightest`` degrees) lifts the heel about the toe; no point goes
    under its ``floor`` (ankle, toe: (N,) heights each, see :func:`swing_floor`)."""
    hip, knee, ankle, toe = legs
    foot = toe - ankle
    wa, wt = w_ankle[:, None], w_toe[:, None]
    a = ankle + wa * (pin_ankle - ankle) + (1.0 - wa) * wt * (pin_toe - foot - ankle)
    a[:, 1] = np.maximum(a[:, 1], floor[0])
    t = (1.0 - wt) * (a + foot) + wt * pin_toe
    t[:, 1] = np.maximum(t[:, 1], floor[1])
    length = np.linalg.norm(foot, axis=-1)
    held = w_toe > 0
    # a held toe keeps the ankle a foot's length away (the blend of two ankle targets need not)
    d = a - t
    on_sphere = t + d * (length / np.maximum(np.linalg.norm(d, axis=-1), 1e-12))[:, None]
    a = a + wt * (on_sphere - a)
    if held.any():
        reach = max_reach(hip, knee, ankle, straightest)
        lifted = within_reach(hip[held], reach[held], a[held], t[held], length[held])
        a[held] += wt[held] * (lifted - a[held])  # as much as the toe is held
    a[:, 1] = np.maximum(a[:, 1], floor[0])  # the ankle over the floor, whatever moved it
    direction = t - a
    direction *= (length / np.maximum(np.linalg.norm(direction, axis=-1), 1e-12))[:, None]
    return a, a + above_floor(a, direction, floor[1])


def swing_floor(
    lowest: float, planted: float, speed: np.ndarray, pinned: np.ndarray, leg: float
) -> np.ndarray:
    """``(N,)`` the lowest height a foot point may have: the recordings' ``lowest``, and while
    it swings (horizontal ``speed`` (N,) in leg lengths per second, over
    :data:`CLEARANCE_SPEEDS`) up to :data:`CLEARANCE` leg lengths above its ``planted`` height,
    so a swinging foot clears the floor as recorded feet do instead of skimming it; none of
    that lift where it is pinned (``pinned`` (N,): the pin's weight)."""
    lo, hi = CLEARANCE_SPEEDS
    lift = CLEARANCE * leg * smoothstep((np.asarray(speed) - lo) / (hi - lo))
    return np.maximum(lowest, planted + lift * (1.0 - np.asarray(pinned)))


@dataclass
class LegSolution:
    """One leg's IK for N frames: the knee ``flex``, the hip ``swing`` and the foot's world
    ``turn`` (N, 3, 3)."""

    flex: np.ndarray
    swing: np.ndarray
    turn: np.ndarray


def solve_targets(
    points: np.ndarray,
    chain: LegChain,
    ankle_target: np.ndarray,
    toe_target: np.ndarray,
    reference: FootReference,
    across: np.ndarray,
    side: int,
) -> LegSolution:
    """The IK of one leg of ``(N, P, 3)`` points for the given ankle and toe targets."""
    hip, knee, ankle = points[:, chain.hip], points[:, chain.knee], points[:, chain.ankle]
    hinge = across * reference.hinge_sign[side]
    hinge /= np.maximum(np.linalg.norm(hinge, axis=-1, keepdims=True), 1e-12)
    flex, swing = solve_leg(hip, knee, ankle, ankle_target, reference.knee_range, hinge)
    if chain.toe == chain.ankle:
        turn = np.broadcast_to(np.eye(3), flex.shape).copy()
    else:
        new_ankle = hip + np.einsum(
            "nij,nj->ni", swing, knee - hip + np.einsum("nij,nj->ni", flex, ankle - knee)
        )
        turn = rotation_between(points[:, chain.toe] - ankle, toe_target - new_ankle)
    return LegSolution(flex, swing, turn)


def apply_to_rotations(
    skeleton: Skeleton,
    values: np.ndarray,
    rot_world: np.ndarray,
    chains: tuple[LegChain, LegChain],
    legs: list[LegSolution],
) -> tuple[np.ndarray, list[int], np.ndarray]:
    """The legs' solutions applied to the hip, knee and ankle rotations of a skeleton's frames
    ``values`` (world rotations ``rot_world``): the new channel values ``(N, C)`` (each Euler
    triple the equivalent nearest the old one, so angles stay continuous), the joints changed
    and their new local rotations ``(N, k, 3, 3)``."""
    values = np.array(values, dtype=np.float64, copy=True)
    joints, mats = [], []
    for chain, leg in zip(chains, legs, strict=True):
        parent = int(skeleton.parents[chain.hip])
        hip_w = leg.swing @ rot_world[:, chain.hip]
        knee_w = leg.swing @ leg.flex @ rot_world[:, chain.knee]
        ankle_w = leg.turn @ rot_world[:, chain.ankle]
        parent_w = rot_world[:, parent] if parent >= 0 else np.eye(3)
        joints += [chain.hip, chain.knee, chain.ankle]
        mats += [
            np.swapaxes(parent_w, -1, -2) @ hip_w,
            np.swapaxes(hip_w, -1, -2) @ knee_w,
            np.swapaxes(knee_w, -1, -2) @ ankle_w,
        ]
    local = np.stack(mats, axis=1)
    for order in {skeleton.rotation_order(j) for j in joints}:
        pick = [k for k, j in enumerate(joints) if skeleton.rotation_order(j) == order]
        cols = np.array([skeleton.rotation_columns(joints[k]) for k in pick])
        if len(order) != 3:
            raise ValueError(
                f"joint {skeleton.names[joints[pick[0]]]!r} has no 3 rotation channels"
            )
        values[:, cols] = euler_step(local[:, pick], order, values[:, cols])
    return values, joints, local


def smooth_leg_channels(
    skeleton: Skeleton,
    values: np.ndarray,
    chains: tuple[LegChain, LegChain],
    holds: list[np.ndarray],
    fps: float,
    knee_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """The hip, knee and ankle rotation channels of each leg low-passed as generated rows are
    (:mod:`~affectmotion.generate.smoothing`, zero-phase) except where its foot is held
    (``holds``: (N,) pin weight per leg, 1 = held exactly): the pins' blends otherwise put back
    the jerk the rows' smoothing took out (a toe-off snaps the leg within a few frames), and a
    held foot stays exactly where it planted; where the smoothed knee would leave ``knee_range``
    (degrees), that leg keeps the exact solution (a frame either side blends)."""
    if len(values) < 2:
        return values
    b, a = Smoothing("zero-phase").coefficients(fps)
    out = np.array(values, dtype=np.float64, copy=True)
    for chain, hold in zip(chains, holds, strict=True):
        cols = np.concatenate(
            [skeleton.rotation_columns(j) for j in (chain.hip, chain.knee, chain.ankle)]
        )
        exact = out[:, cols]
        smooth = filtfilt(b, a, exact, axis=0, padlen=min(3 * len(a), len(out) - 1))
        w = hold
        for _ in range(2 if knee_range is not None else 1):
            out[:, cols] = smooth + w[:, None] * (exact - smooth)
            if knee_range is None:
                break
            pos = Motion(skeleton, out, fps).positions()
            angle = knee_angles(pos[:, chain.hip], pos[:, chain.knee], pos[:, chain.ankle])
            bad = (angle < knee_range[0]) | (angle > knee_range[1])
            if not bad.any():
                break
            w = np.maximum(hold, dilate(bad, 2).astype(float))
    return out


@dataclass
class CleanedFeet:
    """A motion with its feet cleaned, and the contacts found in it."""

    motion: Motion | PointMotion
    contacts: FootContacts


def leg_setup(
    motion: Motion | PointMotion,
) -> tuple[RoleMap, tuple[LegChain, LegChain]]:
    """The roles and two-bone legs of a motion (ValueError where the legs are not chains)."""
    roles = roles_for(motion)
    chains = leg_chains(roles, _point_parents(motion))
    if isinstance(motion, Motion):
        j = motion.skeleton.n_joints
        if any(max(c.hip, c.knee, c.ankle) >= j for c in chains):
            raise ValueError("the hip, knee and ankle must be joints of the skeleton")
    return roles, chains


def clean_feet(
    motion: Motion | PointMotion,
    reference: FootReference | None = None,
    thresholds: ContactThresholds | None = None,
) -> CleanedFeet:
    """The motion with planted feet (see the module's docstring) and its contacts.

    ``reference``: the recordings' (:func:`foot_reference`; default: the clip's own figures).
    """
    roles, chains = leg_setup(motion)
    points = figure_points(motion)
    if len(points) == 0:
        return CleanedFeet(motion, FootContacts(np.zeros((0, 4), bool)))
    ref = reference or reference_of(points, roles)
    contacts = detect_contacts(points, roles, motion.fps, leg=ref.leg, thresholds=thresholds)
    blend = blend_frames(motion.fps)
    across = points[:, roles["hip_l"]] - points[:, roles["hip_r"]]
    legs, holds, labels = [], [], contacts.points.copy()
    min_frames = max(1, round((thresholds or ContactThresholds()).min_seconds * motion.fps))
    for side, chain in enumerate(chains):
        ka, kt = 2 * side, 2 * side + 1
        ankle, toe = points[:, chain.ankle], points[:, chain.toe]
        hip, foot = points[:, chain.hip], np.linalg.norm(toe - ankle, axis=-1)
        reach = max_reach(hip, points[:, chain.knee], ankle, ref.knee_range[1] - HOLD_MARGIN)
        for _ in range(2):  # pins are means of their contacts: trim, then pin again
            pa, wa = pins(ankle, labels[:, ka], ref.planted[ka], blend)
            pt, wt = pins(toe, labels[:, kt], ref.planted[kt], blend)
            near_t = drift(pt, toe) <= MAX_DRIFT * ref.leg
            near_a = drift(pa, ankle) <= MAX_DRIFT * ref.leg
            toe_ok = (np.linalg.norm(pt - hip, axis=-1) <= reach + TOE_REACH * foot) & near_t
            ankle_ok = near_a & (
                (np.linalg.norm(pa - hip, axis=-1) <= reach) | (labels[:, kt] & toe_ok)
            )
            labels[:, kt] = within(labels[:, kt], toe_ok, blend, min_frames)
            labels[:, ka] = within(labels[:, ka], ankle_ok, blend, min_frames)
        pa, wa = pins(ankle, labels[:, ka], ref.planted[ka], blend)
        pt, wt = pins(toe, labels[:, kt], ref.planted[kt], blend)
        pa = consistent_pins(pa, pt, wt, foot)
        floor = tuple(
            swing_floor(ref.floor[k], ref.planted[k], speeds(x, motion.fps) / ref.leg, w, ref.leg)
            for x, k, w in ((ankle, ka, wa), (toe, kt, wt))
        )
        leg = (points[:, chain.hip], points[:, chain.knee], ankle, toe)
        a, t = foot_targets(leg, pa, pt, wa, wt, floor, ref.knee_range[1] - HOLD_MARGIN)
        legs.append(solve_targets(points, chain, a, t, ref, across, side))
        holds.append(np.maximum(wa, wt))
    if isinstance(motion, PointMotion):
        out = points
        for chain, leg in zip(chains, legs, strict=True):
            out = leg_points(out, motion.parents, chain, leg.flex, leg.swing, leg.turn)
        cleaned: Motion | PointMotion = PointMotion(
            list(motion.names), motion.parents, out, motion.fps, motion.name, motion.source
        )
    else:
        sk = motion.skeleton
        rot_world, _ = sk.world_transforms(motion.values)
        values, _, _ = apply_to_rotations(sk, motion.values, rot_world, chains, legs)
        limit = (ref.knee_range[0], ref.knee_range[1])
        values = smooth_leg_channels(sk, values, chains, holds, motion.fps, limit)
        cleaned = Motion(sk, values, motion.fps, motion.name, motion.source)
    return CleanedFeet(cleaned, FootContacts(labels))


def clean_motions(
    motions: list[Motion | PointMotion],
    reference: FootReference | None,
    lengths: np.ndarray | None = None,
) -> tuple[list[Motion | PointMotion], list[FootContacts] | None]:
    """:func:`clean_feet` of generated motions with the recordings' ``reference``; a point
    motion is first put on the skeleton's bone ``lengths`` (see
    :func:`~affectmotion.mocap.positions.with_bone_lengths`), which the cleaning keeps. Where
    there is no reference or the skeleton has no two-bone legs, the motions as they are and
    None."""
    if reference is None or not motions:
        return motions, None
    try:
        leg_setup(motions[0])
    except (ValueError, RoleNotFoundError):
        return motions, None
    out, labels = [], []
    for m in motions:
        if isinstance(m, PointMotion) and lengths is not None and m.n_frames:
            m = with_bone_lengths(m, lengths)
        cleaned = clean_feet(m, reference)
        out.append(cleaned.motion)
        labels.append(cleaned.contacts)
    return out, labels


def contacts_path(path: str | Path) -> Path:
    """The contact labels beside an output file: ``x.bvh`` -> ``x.contacts.csv``."""
    p = Path(path)
    return p.with_name(p.stem + ".contacts.csv")


def write_contacts(path: str | Path, contacts: FootContacts) -> Path:
    """The per-frame contact labels as CSV, atomically: a header
    ``frame,left,right,left_ankle,left_toe,right_ankle,right_toe`` and one 0/1 row a frame."""
    cols = contacts.columns()
    header = "frame," + ",".join(cols)
    table = np.column_stack([np.arange(contacts.n_frames), *cols.values()])
    lines = [header, *(",".join(str(int(v)) for v in row) for row in table)]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)
