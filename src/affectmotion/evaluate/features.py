"""Per-window kinematic and postural descriptors of a :class:`~affectmotion.evaluate.body.Body`.

Features are computed on the role points only (so thumbs, fingers, extra spine joints and end
sites do not change them) over sliding windows (2 s, 1 s hop) of a body in metres at 30 fps.
Heights are relative to a per-window floor (the lowest foot point in the window) and divided by
the body's ``size`` (leg + trunk + neck/head chain length, a posture-independent stature proxy).
Angles are in degrees, speeds in m/s. The Laban efforts follow Larboulette & Gibet (2015, "A
review of computable expressive descriptors of human motion"): Weight = peak kinetic energy,
Time = mean acceleration, Flow = mean jerk (all mass-weighted over the body), Space = directness
of the head's and hands' paths (1 = straight line).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from affectmotion.errors import ConfigError
from affectmotion.evaluate.body import (
    DEFAULT_FPS,
    Body,
    body_coordinates,
    heading_frames,
    segment_length,
    to_body,
)
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion

WINDOW_S = 2.0
HOP_S = 1.0
MIN_WINDOW_S = 1.0

# Segment mass fractions (after de Leva 1996) lumped at the role points that move with them.
MASS_WEIGHTS = {
    "pelvis": 0.142,
    "spine": 0.139,
    "chest": 0.216,
    "head": 0.081,
    "elbow_l": 0.027,
    "elbow_r": 0.027,
    "wrist_l": 0.022,
    "wrist_r": 0.022,
    "knee_l": 0.100,
    "knee_r": 0.100,
    "ankle_l": 0.061,
    "ankle_r": 0.061,
}

#: Every feature, in column order, with a one-line description (units in brackets).
FEATURES: dict[str, str] = {
    "speed": "mean horizontal speed of the pelvis [m/s]",
    "turn_rate": "mean absolute change of facing direction [deg/s]",
    "cadence": "steps per minute from the periodicity of the distance between the feet (0: none)",
    "stride_length": "distance covered in one stride (two steps) [m] (0 without a gait)",
    "step_height": "mean lift of the feet above their lowest point [body sizes]",
    "pelvis_bounce": "standard deviation of the pelvis height [body sizes]",
    "joint_speed_mean": "mean speed of the body points [m/s]",
    "joint_speed_p90": "90th percentile of the speed of the body points [m/s]",
    "accel_mean": "mean acceleration magnitude of the body points [m/s^2]",
    "accel_p90": "90th percentile of the acceleration magnitude [m/s^2]",
    "jerk_mean": "mean jerk magnitude of the body points [m/s^3]",
    "jerk_p90": "90th percentile of the jerk magnitude [m/s^3]",
    "qom": "quantity of motion: mass-weighted mean speed relative to the pelvis [m/s]",
    "hand_speed": "mean speed of the hands relative to the pelvis [m/s]",
    "foot_speed": "mean speed of the feet relative to the pelvis [m/s]",
    "expansion_volume": "mean volume of the body's bounding box in its own frame [body sizes^3]",
    "expansion_width": "mean sideways extent of the body [body sizes]",
    "hand_distance": "mean distance between the hands [body sizes]",
    "hand_reach": "mean distance of the hands from the chest [arm lengths]",
    "head_inclination": "forward tilt of the neck-to-head line from vertical [deg] (down > 0)",
    "trunk_flexion": "forward lean of the pelvis-to-neck line from vertical [deg]",
    "shoulder_height": "mean shoulder height above the floor [body sizes]",
    "shoulder_drop": "mean height of the neck above the shoulders [body sizes] (shrug < usual)",
    "hand_height": "mean hand height above the floor [body sizes]",
    "arm_swing": "forward range of the hands relative to the shoulders [arm lengths]",
    "elbow_flexion": "mean elbow bend [deg] (0 = straight arm)",
    "knee_flexion": "mean knee bend [deg] (0 = straight leg)",
    "effort_weight": "Laban Weight: peak mass-weighted kinetic energy per kg [J/kg]",
    "effort_time": "Laban Time: mean mass-weighted acceleration [m/s^2]",
    "effort_space": "Laban Space: directness of the head and hand paths [0-1]",
    "effort_flow": "Laban Flow: mean mass-weighted jerk [m/s^3]",
}
FEATURE_NAMES: list[str] = list(FEATURES)


@dataclass
class FrameSignals:
    """Whole-clip per-frame quantities the window features aggregate."""

    pos: np.ndarray  # (F, U, 3) unique role points
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    rel_speed: np.ndarray  # (F, U) speed relative to the pelvis
    weights: np.ndarray  # (U,) mass fraction per unique point
    unique: list[int]  # point index of each unique role point
    slot: dict[str, int]  # role -> column in the unique arrays
    left: np.ndarray
    forward: np.ndarray
    heading: np.ndarray  # (F,) unwrapped facing angle, radians


def frame_signals(body: Body) -> FrameSignals:
    unique, slot, vel, acc, jerk = body.kinematics()
    pos = body.positions[:, unique]
    rel_speed = np.linalg.norm(vel - vel[:, slot["pelvis"]][:, None], axis=-1)
    weights = np.zeros(len(unique))
    for r, w in MASS_WEIGHTS.items():
        weights[slot[r]] += w
    weights /= weights.sum()
    left, forward = heading_frames(body)
    heading = np.unwrap(np.arctan2(forward[:, 0], forward[:, 2]))
    return FrameSignals(
        pos, vel, acc, jerk, rel_speed, weights, unique, slot, left, forward, heading
    )


# -- windows -------------------------------------------------------------------------------------
def window_starts(
    n_frames: int,
    fps: float,
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
    min_window_s: float = MIN_WINDOW_S,
) -> tuple[np.ndarray, int]:
    """Start frames of the windows and the window length in frames.

    A clip shorter than a window but at least ``min_window_s`` long gives one window covering
    the whole clip (its length is then the clip's); a shorter clip gives none.
    """
    win = round(window_s * fps)
    hop = max(1, round(hop_s * fps))
    if win < 2:
        raise ConfigError(f"window of {window_s} s is too short at {fps} fps")
    if n_frames >= win:
        return np.arange(0, n_frames - win + 1, hop, dtype=np.int64), win
    if n_frames >= max(2, round(min_window_s * fps)):
        return np.zeros(1, dtype=np.int64), n_frames
    return np.zeros(0, dtype=np.int64), win


def _angle_from_vertical(v: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Signed angle (deg) of vectors ``v`` from +Y towards ``forward``, per frame."""
    return np.degrees(np.arctan2(np.einsum("fk,fk->f", v, forward), v[:, 1]))


def _joint_angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Bend at ``b`` (deg): 0 when a-b-c is a straight line."""
    u, w = a - b, c - b
    cos = np.einsum("fk,fk->f", u, w) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-12
    )
    return 180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _step_period(signal: np.ndarray, fps: float) -> float:
    """Period (s) of the strongest step-like periodicity (0.25-1.2 s) in ``signal``, 0 if none."""
    x = signal - signal.mean()
    n = len(x)
    energy = float(np.dot(x, x))
    if n < 8 or energy < 1e-10:
        return 0.0
    lo = max(2, int(np.floor(0.25 * fps)))
    hi = min(int(np.ceil(1.2 * fps)), int(0.75 * n))
    if hi <= lo + 1:
        return 0.0
    full = np.correlate(x, x, mode="full")[n - 1 :]
    counts = np.arange(n, 0, -1)
    ac = (full / counts) / (energy / n)  # unbiased, 1 at lag 0
    lags = np.arange(lo, hi + 1)
    vals = ac[lo : hi + 1]
    peaks = [i for i in range(1, len(vals) - 1) if vals[i] >= vals[i - 1] and vals[i] > vals[i + 1]]
    if not peaks:
        return 0.0
    best = max(vals[i] for i in peaks)
    if best < 0.3:
        return 0.0
    i = next(i for i in peaks if vals[i] >= 0.8 * best)
    y0, y1, y2 = vals[i - 1], vals[i], vals[i + 1]
    denom = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / denom if abs(denom) > 1e-12 else 0.0
    return float((lags[i] + np.clip(shift, -0.5, 0.5)) / fps)


def _window_vector(
    body: Body, sig: FrameSignals, a: int, b: int, arm_len: float, coords: np.ndarray
) -> list[float]:
    fps, size = body.fps, body.size
    s = sig.slot
    pos, vel = sig.pos[a:b], sig.vel[a:b]
    acc, jerk = sig.acc[a:b], sig.jerk[a:b]
    forward, left = sig.forward[a:b], sig.left[a:b]
    pelvis = pos[:, s["pelvis"]]
    n = b - a
    speed_all = np.linalg.norm(vel, axis=-1)
    acc_all = np.linalg.norm(acc, axis=-1)
    jerk_all = np.linalg.norm(jerk, axis=-1)
    w = sig.weights

    pelvis_v = vel[:, s["pelvis"]]
    speed = float(np.mean(np.hypot(pelvis_v[:, 0], pelvis_v[:, 2])))
    heading = sig.heading[a:b]
    turn = float(np.degrees(np.mean(np.abs(np.gradient(heading) * fps)))) if n > 1 else 0.0

    feet = pos[:, [s["ankle_l"], s["ankle_r"], s["toe_l"], s["toe_r"]]]
    floor = float(feet[..., 1].min())
    d = pos[:, s["ankle_l"]] - pos[:, s["ankle_r"]]
    gap = np.hypot(d[:, 0], d[:, 2])
    period = _step_period(gap, fps)
    cadence = 60.0 / period if period > 0 else 0.0
    stride = speed * 2.0 * period if period > 0 else 0.0
    step_height = (
        float(
            np.mean(
                [pos[:, s[f"ankle_{x}"], 1].max() - pos[:, s[f"ankle_{x}"], 1].min() for x in "lr"]
            )
        )
        / size
    )
    bounce = float(np.std(pelvis[:, 1])) / size

    rel = sig.rel_speed[a:b]
    qom = float(np.mean(rel @ w))
    hand_speed = float(np.mean(rel[:, [s["wrist_l"], s["wrist_r"]]]))
    foot_speed = float(np.mean(rel[:, [s["ankle_l"], s["ankle_r"]]]))

    c = coords[a:b]  # (n, R, 3) body frame, all roles
    extent = c.max(axis=1) - c.min(axis=1)
    volume = float(np.mean(np.prod(extent, axis=1))) / size**3
    width = float(np.mean(extent[:, 0])) / size
    wl, wr = pos[:, s["wrist_l"]], pos[:, s["wrist_r"]]
    chest = pos[:, s["chest"]]
    hand_distance = float(np.mean(np.linalg.norm(wl - wr, axis=1))) / size
    reach = (
        float(np.mean(np.linalg.norm(wl - chest, axis=1) + np.linalg.norm(wr - chest, axis=1)) / 2)
        / arm_len
    )

    neck = pos[:, s["neck"]]
    top = pos[:, s["head_top"]] if body.roles["head_top"] != body.roles["head"] else None
    head_vec = (top if top is not None else pos[:, s["head"]]) - neck
    head_incl = float(np.mean(_angle_from_vertical(head_vec, forward)))
    trunk = float(np.mean(_angle_from_vertical(neck - pelvis, forward)))
    shoulders = (pos[:, s["shoulder_l"], 1] + pos[:, s["shoulder_r"], 1]) / 2
    shoulder_height = float(np.mean(shoulders) - floor) / size
    shoulder_drop = float(np.mean(neck[:, 1] - shoulders)) / size
    hand_height = float(np.mean((wl[:, 1] + wr[:, 1]) / 2) - floor) / size
    swing = []
    for x in "lr":
        fwd = np.einsum("fk,fk->f", pos[:, s[f"wrist_{x}"]] - pos[:, s[f"shoulder_{x}"]], forward)
        swing.append(np.percentile(fwd, 95) - np.percentile(fwd, 5))
    arm_swing = float(np.mean(swing)) / arm_len
    elbow = float(
        np.mean(
            [
                _joint_angle(
                    pos[:, s[f"shoulder_{x}"]], pos[:, s[f"elbow_{x}"]], pos[:, s[f"wrist_{x}"]]
                )
                for x in "lr"
            ]
        )
    )
    knee = float(
        np.mean(
            [
                _joint_angle(pos[:, s[f"hip_{x}"]], pos[:, s[f"knee_{x}"]], pos[:, s[f"ankle_{x}"]])
                for x in "lr"
            ]
        )
    )

    energy = (speed_all**2) @ w / 2.0
    weight_eff = float(energy.max())
    time_eff = float(np.mean(acc_all @ w))
    flow_eff = float(np.mean(jerk_all @ w))
    direct = []
    for r in ("head", "wrist_l", "wrist_r"):
        p = pos[:, s[r]]
        path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
        chord = float(np.linalg.norm(p[-1] - p[0]))
        direct.append(chord / path if path > 1e-9 else 1.0)
    space_eff = float(np.mean(direct))
    del left
    return [
        speed,
        turn,
        cadence,
        stride,
        step_height,
        bounce,
        float(np.mean(speed_all)),
        float(np.percentile(speed_all, 90)),
        float(np.mean(acc_all)),
        float(np.percentile(acc_all, 90)),
        float(np.mean(jerk_all)),
        float(np.percentile(jerk_all, 90)),
        qom,
        hand_speed,
        foot_speed,
        volume,
        width,
        hand_distance,
        reach,
        head_incl,
        trunk,
        shoulder_height,
        shoulder_drop,
        hand_height,
        arm_swing,
        elbow,
        knee,
        weight_eff,
        time_eff,
        space_eff,
        flow_eff,
    ]


@dataclass
class WindowFeatures:
    """Feature rows of one clip: ``values`` ``(W, K)``, window ``starts`` (frames) and length."""

    values: np.ndarray
    starts: np.ndarray
    length: int
    fps: float
    names: list[str] = field(default_factory=lambda: list(FEATURE_NAMES))

    @property
    def centres_s(self) -> np.ndarray:
        """Window centres in seconds from the clip start."""
        return (self.starts + self.length / 2.0) / self.fps


def window_features(
    body: Body,
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
    min_window_s: float = MIN_WINDOW_S,
) -> WindowFeatures:
    """Features of every window of a body (see :data:`FEATURES`); ``(0, K)`` if it is too short."""
    starts, win = window_starts(body.n_frames, body.fps, window_s, hop_s, min_window_s)
    if len(starts) == 0:
        return WindowFeatures(np.zeros((0, len(FEATURE_NAMES))), starts, win, body.fps)
    sig = frame_signals(body)
    coords = body_coordinates(body)
    pos = body.positions
    arm_len = float(
        np.mean(
            [
                segment_length(pos, body.roles, f"shoulder_{x}", f"elbow_{x}")
                + segment_length(pos, body.roles, f"elbow_{x}", f"wrist_{x}")
                for x in "lr"
            ]
        )
    )
    arm_len = max(arm_len, 1e-6)
    rows = [_window_vector(body, sig, int(a), int(a) + win, arm_len, coords) for a in starts]
    values = np.asarray(rows, dtype=np.float64)
    if not np.all(np.isfinite(values)):
        bad = sorted({FEATURE_NAMES[k] for k in np.flatnonzero(~np.isfinite(values).all(0))})
        raise ConfigError(f"motion {body.name!r}: non-finite features ({', '.join(bad)})")
    return WindowFeatures(values, starts, win, body.fps)


def motion_features(
    motion: Motion | PointMotion,
    fps: float = DEFAULT_FPS,
    units: str = "auto",
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
) -> WindowFeatures:
    """Shortcut: :func:`to_body` then :func:`window_features`."""
    return window_features(to_body(motion, fps, units), window_s, hop_s)
