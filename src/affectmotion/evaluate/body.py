"""A motion as a body: joint positions in metres (Y up) at a common frame rate, with the points'
semantic roles, and its smoothed derivatives and heading frame.

:func:`to_body` turns a BVH :class:`~affectmotion.mocap.skeleton.Motion` or a
:class:`~affectmotion.mocap.positions.PointMotion` into a :class:`Body`: positions in metres,
resampled to 30 fps, with the roles of :mod:`affectmotion.evaluate.roles`. Units are detected from
the body's size (Bandai: cm, MoDa: inches) unless given. Kinematics are differentiated with a
Savitzky-Golay filter (7 frames at 30 fps, cubic), so jerk is the derivative of a local cubic fit
rather than a third finite difference of raw samples. The body's ``size`` (leg + trunk +
neck/head chain length) is a posture-independent stature proxy.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TypeVar

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from affectmotion.errors import ConfigError
from affectmotion.evaluate.roles import ROLES, RoleMap, roles_for
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion

DEFAULT_FPS = 30.0

#: metres per unit of each supported length unit
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
# Typical leg + trunk + head chain length of an adult, metres (Bandai ~1.3, MoDa ~1.5-1.75).
_TYPICAL_SIZE_M = 1.5

T = TypeVar("T")


@dataclass
class Body:
    """Joint positions in metres (Y up) at ``fps``, with the roles of the points.

    Attributes:
        positions: ``(F, P, 3)`` metres.
        fps: frames per second.
        roles: which point plays each role.
        name: the clip's name.
        units: the unit the source was in (``"cm"``, ``"in"``, ...).
        size: leg + trunk + head chain length in metres (a stature proxy).
    """

    positions: np.ndarray
    fps: float
    roles: RoleMap
    name: str = ""
    units: str = "m"
    size: float = field(default=0.0)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise ValueError(f"positions must be (frames, points, 3), got {self.positions.shape}")
        if self.size <= 0:
            self.size = body_size(self.positions, self.roles)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def role(self, role: str) -> np.ndarray:
        """``(F, 3)`` positions of one role."""
        return self.positions[:, self.roles[role]]

    def cached(self, key: Hashable, compute: Callable[[], T]) -> T:
        """``compute()``, worked out on the first call with this ``key`` and kept with the body
        (for quantities derived from its positions, which do not change)."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def kinematics(self) -> tuple[list[int], dict[str, int], np.ndarray, np.ndarray, np.ndarray]:
        """The distinct role points (point indices), the column of each role among them, and
        their velocity, acceleration and jerk ``(F, U, 3)`` (computed once, then cached)."""
        return self.cached("kin", self._kinematics)

    def _kinematics(self) -> tuple[list[int], dict[str, int], np.ndarray, np.ndarray, np.ndarray]:
        unique: list[int] = []
        slot: dict[str, int] = {}
        for r in ROLES:
            i = self.roles[r]
            if i not in unique:
                unique.append(i)
            slot[r] = unique.index(i)
        vel, acc, jerk = _derivatives(self.positions[:, unique], self.fps)
        return unique, slot, vel, acc, jerk

    def slice(self, start: int, stop: int) -> Body:
        return Body(
            self.positions[start:stop], self.fps, self.roles, self.name, self.units, self.size
        )


def segment_length(positions: np.ndarray, roles: RoleMap, a: str, b: str) -> float:
    """Median distance between the points of roles ``a`` and ``b`` over the frames where it is
    finite (NaN if none is), in the positions' units."""
    d = np.linalg.norm(positions[:, roles[a]] - positions[:, roles[b]], axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if len(d) else float("nan")


def body_size(positions: np.ndarray, roles: RoleMap) -> float:
    """Leg + trunk + neck/head chain length (median bone lengths over the frames where they are
    finite), in the positions' units; NaN if no frame is finite."""
    leg = np.mean(
        [
            segment_length(positions, roles, f"hip_{s}", f"knee_{s}")
            + segment_length(positions, roles, f"knee_{s}", f"ankle_{s}")
            for s in ("l", "r")
        ]
    )
    trunk = sum(
        segment_length(positions, roles, a, b)
        for a, b in (("pelvis", "spine"), ("spine", "chest"), ("chest", "neck"))
    )
    head = segment_length(positions, roles, "neck", "head") + segment_length(
        positions, roles, "head", "head_top"
    )
    return float(leg + trunk + head)


def detect_units(positions: np.ndarray, roles: RoleMap) -> str:
    """The unit in :data:`UNIT_SCALES` that makes the body's size closest to an adult's."""
    size = body_size(positions, roles)
    if not np.isfinite(size) or size <= 0:
        raise ConfigError("cannot detect the length unit: the body has zero size")
    return min(UNIT_SCALES, key=lambda u: abs(np.log(size * UNIT_SCALES[u] / _TYPICAL_SIZE_M)))


def resample_positions(positions: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Positions at ``fps_out``: every k-th frame for an integer ratio, else linear interpolation"""
    if abs(fps_in - fps_out) < 1e-9:
        return positions
    ratio = fps_in / fps_out
    n = positions.shape[0]
    if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
        return positions[:: round(ratio)]
    n_out = int(np.floor((n - 1) / ratio + 1e-9)) + 1
    t = np.arange(n_out) * ratio
    i0 = np.minimum(np.floor(t).astype(np.int64), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = (t - i0)[:, None, None]
    return (1 - w) * positions[i0] + w * positions[i1]


def to_body(
    motion: Motion | PointMotion,
    fps: float = DEFAULT_FPS,
    units: str = "auto",
    name: str | None = None,
) -> Body:
    """Convert a Motion or PointMotion to a :class:`Body` in metres at ``fps``.

    Args:
        motion: a BVH ``Motion`` (end sites are included) or a ``PointMotion``.
        fps: target frame rate.
        units: ``"auto"`` (detect from the body size) or a key of :data:`UNIT_SCALES`.
    """
    if units != "auto" and units not in UNIT_SCALES:
        raise ConfigError(f"unknown length unit {units!r}; use auto, {', '.join(UNIT_SCALES)}")
    roles = roles_for(motion)
    if getattr(motion, "skeleton", None) is not None:
        raw = motion.positions(include_end_sites=True)
    else:
        raw = np.asarray(motion.positions, dtype=np.float64)
    if raw.shape[0] == 0:
        raise ConfigError(f"motion {getattr(motion, 'name', '')!r} has no frames")
    raw = resample_positions(raw, float(motion.fps), fps)
    unit = detect_units(raw, roles) if units == "auto" else units
    scale = UNIT_SCALES[unit]
    return Body(
        raw * scale,
        fps,
        roles,
        getattr(motion, "name", "") if name is None else name,
        unit,
    )


# -- per-frame signals ---------------------------------------------------------------------------
@lru_cache(maxsize=32)
def _savgol_weights(win: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay weights (per unit sample spacing) for the ``deriv``-th derivative: the
    centre weights ``(win,)`` and, for the first and last ``win // 2`` samples, the weights
    ``(win // 2, win)`` of the polynomial fitted to the first / last window (scipy's "interp")."""
    half = win // 2
    t = np.arange(win, dtype=np.float64) - half
    pinv = np.linalg.pinv(np.vander(t, order + 1, increasing=True))  # coefficients = pinv @ y
    k = np.arange(order + 1)
    fall = np.array(
        [np.prod(np.arange(kk - deriv + 1, kk + 1)) if kk >= deriv else 0.0 for kk in k]
    )

    def at(s: np.ndarray) -> np.ndarray:  # d^deriv/ds^deriv of the basis s^k, at positions s
        powers = np.clip(k - deriv, 0, None)
        return np.where(k >= deriv, fall * np.power.outer(s, powers), 0.0) @ pinv

    return at(np.zeros(1))[0], at(t[:half]), at(t[half + 1 :])


def _savgol(x: np.ndarray, win: int, order: int, deriv: int, dt: float) -> np.ndarray:
    """Savitzky-Golay derivative along axis 0 (same numbers as scipy's ``savgol_filter`` with
    ``mode="interp"``), vectorised over the other axes."""
    centre, first, last = _savgol_weights(win, order, deriv)
    scale = 1.0 / dt**deriv
    flat = x.reshape(x.shape[0], -1)
    out = np.empty_like(flat, dtype=np.float64)
    half = win // 2
    out[half : len(flat) - half] = sliding_window_view(flat, win, axis=0) @ centre
    out[:half] = first @ flat[:win]
    out[len(flat) - half :] = last @ flat[-win:]
    return (out * scale).reshape(x.shape)


def _derivatives(x: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk along axis 0 (Savitzky-Golay, ~0.23 s cubic window)."""
    n = x.shape[0]
    win = max(5, round(0.23 * fps) | 1)
    dt = 1.0 / fps
    if n >= win:
        return tuple(_savgol(x, win, 3, k, dt) for k in (1, 2, 3))
    out, cur = [], x
    for _ in range(3):
        cur = np.gradient(cur, dt, axis=0) if n >= 2 else np.zeros_like(cur)
        out.append(cur)
    return tuple(out)


def _moving_average(x: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or x.shape[0] < 2:
        return x
    k = min(k, x.shape[0])
    pad = np.concatenate([np.repeat(x[:1], k // 2, 0), x, np.repeat(x[-1:], k - 1 - k // 2, 0)])
    c = np.cumsum(np.concatenate([np.zeros_like(x[:1]), pad]), axis=0)
    return (c[k:] - c[:-k]) / k


def heading_frames(body: Body) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame horizontal unit vectors ``left`` and ``forward`` (``(F, 3)`` each).

    ``left`` is the smoothed (0.5 s) left-minus-right direction of hips and shoulders projected on
    the ground; ``forward = left x up``, reversed for the whole clip if the toes point the other
    way (a mirrored skeleton).
    """
    side = (body.role("hip_l") - body.role("hip_r")) + (
        body.role("shoulder_l") - body.role("shoulder_r")
    )
    side = _moving_average(side, round(0.5 * body.fps))
    side[:, 1] = 0.0
    norm = np.linalg.norm(side, axis=1, keepdims=True)
    left = np.where(norm > 1e-9, side / np.maximum(norm, 1e-12), np.array([1.0, 0.0, 0.0]))
    forward = np.stack([-left[:, 2], np.zeros(len(left)), left[:, 0]], axis=1)
    # The toes point forward whatever the skeleton's handedness: a mirrored recording (left and
    # right labels swapped, as in the MoDa position files) would otherwise face backwards.
    feet = [
        body.role(f"toe_{x}") - body.role(f"ankle_{x}")
        for x in ("l", "r")
        if body.roles[f"toe_{x}"] != body.roles[f"ankle_{x}"]
    ]
    if feet:
        toe_dir = np.mean(feet, axis=0)
        if np.mean(np.einsum("fk,fk->f", toe_dir, forward)) < 0:
            forward = -forward
    return left, forward


def body_coordinates(body: Body, roles: tuple[str, ...] = ROLES) -> np.ndarray:
    """``(F, R, 3)`` role positions relative to the pelvis in the body's heading frame
    (x = left, y = up, z = forward), metres."""
    left, forward = heading_frames(body)
    rel = body.positions[:, [body.roles[r] for r in roles]] - body.role("pelvis")[:, None]
    return np.stack(
        [
            np.einsum("frk,fk->fr", rel, left),
            rel[..., 1],
            np.einsum("frk,fk->fr", rel, forward),
        ],
        axis=-1,
    )
