"""The body-centric root: heading change, ground velocity in the heading frame, height, tilt.

Y is up. The root's world rotation is split as ``R = Ry(psi) @ T``, where ``psi`` (the heading) is
the twist of ``R`` about Y, read off its quaternion as ``2 atan2(q_y, q_w)``, and ``T`` is the
remaining tilt (kept as an exponential map). Per frame ``t`` the features are the heading change
``psi_t - psi_{t-1}`` (wrapped to (-pi, pi]), the ground displacement ``x_t - x_{t-1}`` rotated into
the heading frame of frame ``t`` (forward = +Z, side = +X), and the absolute height. Frame 0 has no
predecessor; it repeats frame 1's deltas (so rows stay in range) and the inverse ignores them,
placing frame 0 at the start state instead. The inverse integrates heading, then position, in
float64, so there is no drift beyond float32 rounding of the rows. :func:`integrate_step` is the
same integration one frame at a time (for many trajectories at once).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RootStart:
    """Where an integrated trajectory starts: heading (radians) and ground position (x, z)."""

    heading: float = 0.0
    x: float = 0.0
    z: float = 0.0


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def ground_deltas(psi: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """``(F, 3)`` per-frame ``[heading change, side velocity, forward velocity]``.

    ``ground`` is ``(F, 2)`` world (x, z); frame 0 repeats frame 1's deltas.
    """
    n = len(psi)
    out = np.zeros((n, 3))
    if n < 2:
        return out
    dpsi = wrap_angle(np.diff(psi))
    disp = np.diff(ground, axis=0)
    c, s = np.cos(psi[1:]), np.sin(psi[1:])
    # rotate world (x, z) by -psi about Y: side = c x - s z, forward = s x + c z
    side = c * disp[:, 0] - s * disp[:, 1]
    fwd = s * disp[:, 0] + c * disp[:, 1]
    out[1:] = np.stack([dpsi, side, fwd], axis=1)
    out[0] = out[1]
    return out


def integrate_ground(deltas: np.ndarray, start: RootStart) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`ground_deltas`: heading ``(F,)`` and ground (x, z) ``(F, 2)``."""
    deltas = np.asarray(deltas, dtype=np.float64)
    n = len(deltas)
    dpsi = deltas[:, 0].copy()
    dpsi[0] = 0.0
    psi = start.heading + np.cumsum(dpsi)
    c, s = np.cos(psi), np.sin(psi)
    dx = c * deltas[:, 1] + s * deltas[:, 2]
    dz = -s * deltas[:, 1] + c * deltas[:, 2]
    dx[0] = dz[0] = 0.0
    ground = np.empty((n, 2))
    ground[:, 0] = start.x + np.cumsum(dx)
    ground[:, 1] = start.z + np.cumsum(dz)
    return psi, ground


def integrate_step(
    deltas: np.ndarray, psi: np.ndarray, x: np.ndarray, z: np.ndarray, move: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame of :func:`integrate_ground` for B trajectories: ``deltas`` (B, 3) the new
    frame's heading change, side and forward velocity, ``psi``, ``x``, ``z`` (B,) where each
    trajectory stands; ``move`` (B,) False keeps a trajectory where it is (its first frame).
    Returns the new heading, x and z."""
    psi = psi + np.where(move, deltas[:, 0], 0.0)
    c, s = np.cos(psi), np.sin(psi)
    x = x + np.where(move, c * deltas[:, 1] + s * deltas[:, 2], 0.0)
    z = z + np.where(move, -s * deltas[:, 1] + c * deltas[:, 2], 0.0)
    return psi, x, z
