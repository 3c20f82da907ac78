"""Two-bone leg IK: hip-knee-ankle solved analytically, batched over frames (or figures).

:func:`solve_leg` takes the hip, knee and ankle positions ``(N, 3)`` of a leg and a target for
the ankle, and returns two rotations: ``flex`` about the knee (in the leg's current plane: the
knee bends or straightens about the normal of the hip-knee-ankle plane, so it stays a hinge) and
``swing`` about the hip (the whole leg turned so the ankle reaches the target, then twisted about
the hip-target line so the knee points where it pointed before: the pole is the current knee
direction). The knee's interior angle comes from the law of cosines and is clamped to an allowed
range (the recorded range), so the knee never hyperextends; a target out of reach is approached
as far as that range allows. Bone lengths never change: everything is a rotation.

A rotation motion applies them to world rotations (hip: ``swing @ R``, knee: ``swing @ flex @
R``); a point motion to positions (:func:`leg_points`). :func:`rotation_between` and
:func:`axis_angle` are the small rotation helpers used for the foot as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.mocap.roles import RoleMap

_EPS = 1e-9
#: below this sine of the knee angle the leg counts as straight: its plane is taken from the
#: fallback hinge axis
_STRAIGHT_SINE = 0.05


@dataclass(frozen=True)
class LegChain:
    """Point indices of one leg: ``hip``, ``knee``, ``ankle``, ``toe`` (the toe may be the
    ankle itself when the skeleton has none)."""

    hip: int
    knee: int
    ankle: int
    toe: int


def leg_chains(roles: RoleMap, parents: np.ndarray) -> tuple[LegChain, LegChain]:
    """The (left, right) legs of a skeleton's points; ValueError unless each knee hangs from its
    hip and each ankle from its knee (a two-bone chain)."""
    parents = np.asarray(parents)
    out = []
    for s in ("l", "r"):
        c = LegChain(roles[f"hip_{s}"], roles[f"knee_{s}"], roles[f"ankle_{s}"], roles[f"toe_{s}"])
        if parents[c.knee] != c.hip or parents[c.ankle] != c.knee:
            raise ValueError(
                f"the {'left' if s == 'l' else 'right'} leg ({roles.point_name(f'hip_{s}')}, "
                f"{roles.point_name(f'knee_{s}')}, {roles.point_name(f'ankle_{s}')}) is not a "
                "two-bone chain"
            )
        out.append(c)
    return out[0], out[1]


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS), n[..., 0]


def axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` rotations by ``angle`` (N,) radians about unit ``axis`` (N, 3)
    (Rodrigues' formula)."""
    x, y, z = np.moveaxis(axis, -1, 0)
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    return np.stack(
        [
            np.stack([c + x * x * t, x * y * t - z * s, x * z * t + y * s], -1),
            np.stack([y * x * t + z * s, c + y * y * t, y * z * t - x * s], -1),
            np.stack([z * x * t - y * s, z * y * t + x * s, c + z * z * t], -1),
        ],
        -2,
    )


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` the smallest rotations taking the directions ``a`` (N, 3) to ``b``."""
    ua, _ = _unit(a)
    ub, _ = _unit(b)
    axis, sine = _unit(np.cross(ua, ub))
    cosine = np.einsum("ni,ni->n", ua, ub).clip(-1.0, 1.0)
    # opposite directions: half a turn about any axis perpendicular to a
    opposite = (sine < 1e-9) & (cosine < 0)
    if opposite.any():
        helper = np.where(np.abs(ua[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        axis = np.where(opposite[:, None], _unit(np.cross(ua, helper))[0], axis)
    return axis_angle(axis, np.arctan2(sine, cosine))


def knee_angles(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """Interior knee angles (degrees, 180 = straight) of ``(..., 3)`` hip, knee, ankle points."""
    u, _ = _unit(hip - knee)
    s, _ = _unit(ankle - knee)
    return np.degrees(np.arccos(np.einsum("...i,...i->...", u, s).clip(-1.0, 1.0)))


def solve_leg(
    hip: np.ndarray,
    knee: np.ndarray,
    ankle: np.ndarray,
    target: np.ndarray,
    angle_range: tuple[float, float],
    hinge: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(flex, swing)`` ``(N, 3, 3)`` rotations that put the ankle on ``target`` (N, 3).

    ``angle_range`` (degrees) bounds the knee's interior angle; ``hinge`` (N, 3) is the knee's
    bending axis to use where the leg is straight (the direction of ``(hip - knee) x (ankle -
    knee)`` when the knee bends the usual way). New points: knee ``hip + swing (knee - hip)``,
    ankle ``hip + swing (knee - hip + flex (ankle - knee))``."""
    lo, hi = np.radians(angle_range[0]), np.radians(angle_range[1])
    thigh, shin = knee - hip, ankle - knee
    l1, l2 = np.linalg.norm(thigh, axis=-1), np.linalg.norm(shin, axis=-1)
    d = np.linalg.norm(target - hip, axis=-1)
    cos_beta = (l1**2 + l2**2 - d**2) / np.maximum(2.0 * l1 * l2, _EPS)
    beta = np.arccos(cos_beta.clip(-1.0, 1.0)).clip(lo, hi)
    u, _ = _unit(-thigh)
    s, _ = _unit(shin)
    beta0 = np.arccos(np.einsum("ni,ni->n", u, s).clip(-1.0, 1.0))
    normal, sine = _unit(np.cross(u, s))
    h = hinge - np.einsum("ni,ni->n", hinge, u)[:, None] * u  # perpendicular to the thigh
    h, _ = _unit(h)
    # a straight leg bends about the hinge axis (its own plane is noise), a bent one about its
    # plane's normal, a nearly straight one about a blend (no switch, so nothing jumps); then one
    # exact step about the plane it bent into sets the angle
    bent = _smooth((sine - _STRAIGHT_SINE) / (4.0 * _STRAIGHT_SINE))[:, None]
    axis, size = _unit(bent * normal + (1.0 - bent) * h)
    flex = axis_angle(np.where((size > 1e-6)[:, None], axis, h), beta - beta0)
    s1 = np.einsum("nij,nj->ni", flex, s)
    normal1, sine1 = _unit(np.cross(u, s1))
    beta1 = np.arccos(np.einsum("ni,ni->n", u, s1).clip(-1.0, 1.0))
    fix = np.where(sine1 > 1e-9, beta - beta1, 0.0)
    flex = axis_angle(normal1, fix) @ flex
    reached = thigh + np.einsum("nij,nj->ni", flex, shin)  # hip -> ankle after flexing
    swing = rotation_between(reached, target - hip)
    # twist about the hip-target line so the knee points where it pointed (the pole: the knee's
    # offset from the hip-ankle line); a straight leg's pole is noise, so its twist fades out
    w, _ = _unit(target - hip)
    line, _ = _unit(ankle - hip)
    pole = thigh - np.einsum("ni,ni->n", thigh, line)[:, None] * line
    sure = _smooth((np.linalg.norm(pole, axis=-1) / np.maximum(l1, _EPS) - 0.02) / 0.08)
    before = pole - np.einsum("ni,ni->n", pole, w)[:, None] * w
    turned = np.einsum("nij,nj->ni", swing, thigh)
    after = turned - np.einsum("ni,ni->n", turned, w)[:, None] * w
    (before, nb), (after, na) = _unit(before), _unit(after)
    twist = np.arctan2(
        np.einsum("ni,ni->n", np.cross(after, before), w), np.einsum("ni,ni->n", after, before)
    )
    twist = np.where((nb > 1e-6 * l1) & (na > 1e-6 * l1), twist * sure, 0.0)
    return flex, axis_angle(w, twist) @ swing


def _smooth(t: np.ndarray) -> np.ndarray:
    """Smoothstep of ``t`` clipped to [0, 1]."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def hinge_axes(
    hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, across: np.ndarray
) -> np.ndarray:
    """``(N, 3)`` fallback bending axes: the body's left-right axis ``across`` (N, 3) (left hip
    minus right hip), signed like the knee's own bending axis where the knee is bent (the
    majority of the frames decides)."""
    normal = np.cross(hip - knee, ankle - knee)
    sign = np.sign(np.sum(np.einsum("ni,ni->n", normal, across)))
    return _unit(across * (sign if sign != 0 else 1.0))[0]


def leg_points(
    positions: np.ndarray,
    parents: np.ndarray,
    chain: LegChain,
    flex: np.ndarray,
    swing: np.ndarray,
    foot: np.ndarray,
) -> np.ndarray:
    """``(N, P, 3)`` points with one leg moved: the thigh turned by ``swing`` about the hip, the
    shin also flexed by ``flex`` about the knee, and the foot (the ankle's descendants) moved
    with the ankle and turned by ``foot`` (N, 3, 3) about it (identity: the foot keeps its
    world orientation). Every bone keeps its length."""
    pos = np.array(positions, dtype=np.float64, copy=True)
    parents = np.asarray(parents)
    hip, knee, ankle = pos[:, chain.hip], pos[:, chain.knee], pos[:, chain.ankle]
    below = _subtrees(parents, chain)
    new_knee = hip + np.einsum("nij,nj->ni", swing, knee - hip)
    shin = swing @ flex
    new_ankle = new_knee + np.einsum("nij,nj->ni", shin, ankle - knee)
    for j in below["thigh"]:
        pos[:, j] = hip + np.einsum("nij,nj->ni", swing, positions[:, j] - hip)
    for j in below["shin"]:
        pos[:, j] = new_knee + np.einsum("nij,nj->ni", shin, positions[:, j] - knee)
    for j in below["foot"]:
        pos[:, j] = new_ankle + np.einsum("nij,nj->ni", foot, positions[:, j] - ankle)
    pos[:, chain.knee], pos[:, chain.ankle] = new_knee, new_ankle
    return pos


def _subtrees(parents: np.ndarray, chain: LegChain) -> dict[str, list[int]]:
    """Points below the hip but not the knee (``thigh``), below the knee but not the ankle
    (``shin``) and below the ankle (``foot``)."""

    def under(j: int) -> set[int]:
        out, frontier = set(), [j]
        while frontier:
            kids = [int(c) for f in frontier for c in np.flatnonzero(parents == f)]
            out.update(kids)
            frontier = kids
        return out

    foot = under(chain.ankle)
    shin = under(chain.knee) - foot - {chain.ankle}
    thigh = under(chain.hip) - shin - foot - {chain.knee, chain.ankle}
    return {"thigh": sorted(thigh), "shin": sorted(shin), "foot": sorted(foot)}


def max_reach(
    hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, straightest: float
) -> np.ndarray:
    """``(N,)`` farthest hip-to-ankle distance with the knee's interior angle at most
    ``straightest`` degrees (law of cosines on the leg's own bone lengths)."""
    l1, l2 = np.linalg.norm(knee - hip, axis=-1), np.linalg.norm(ankle - knee, axis=-1)
    return np.sqrt(l1**2 + l2**2 - 2.0 * l1 * l2 * np.cos(np.radians(straightest)))


def within_reach(
    hip: np.ndarray, reach: np.ndarray, want: np.ndarray, toe: np.ndarray, foot: np.ndarray
) -> np.ndarray:
    """Ankle targets ``(N, 3)`` the leg reaches with the toe held at ``toe``: ``want`` where the
    hip reaches it, else the point nearest it on the circle where the sphere of radius ``reach``
    about the hip meets the sphere of radius ``foot`` (N,) about the toe (the heel lifts about
    the planted toe), else the point at ``reach`` on the line from the hip to the toe (the toe
    is out of reach too: the circle has closed to that point)."""
    out = np.array(want, dtype=np.float64, copy=True)
    far = np.linalg.norm(want - hip, axis=-1) > reach
    if not far.any():
        return out
    h, r, w, t, f = hip[far], reach[far], want[far], toe[far], foot[far]
    u, dist = _unit(t - h)
    x = (dist**2 + r**2 - f**2) / np.maximum(2.0 * dist, _EPS)
    ring = np.sqrt(np.maximum(r**2 - x**2, 0.0))
    centre = h + u * x[:, None]
    side = (w - centre) - np.einsum("ni,ni->n", w - centre, u)[:, None] * u
    side, n = _unit(side)
    meets = (dist < r + f) & (dist > np.abs(r - f)) & (n > _EPS)
    toward = h + u * r[:, None]  # where the circle closes to a point: on the line to the toe
    out[far] = np.where(meets[:, None], centre + side * ring[:, None], toward)
    return out


def above_floor(ankle: np.ndarray, foot: np.ndarray, floor: np.ndarray | float) -> np.ndarray:
    """Foot vectors ``(N, 3)`` (ankle to toe) tilted up about the ankle, where needed, so the toe
    is no lower than ``floor`` ((N,) or one height); lengths and headings kept."""
    floor = np.broadcast_to(np.asarray(floor, dtype=np.float64), ankle.shape[:1])
    low = ankle[:, 1] + foot[:, 1] < floor
    if not low.any():
        return foot
    out = foot.copy()
    length = np.linalg.norm(foot[low], axis=-1)
    y = np.minimum(floor[low] - ankle[low, 1], length)
    flat = np.linalg.norm(foot[low][:, [0, 2]], axis=-1)
    scale = np.sqrt(np.maximum(length**2 - y**2, 0.0)) / np.maximum(flat, _EPS)
    out[low, 0] *= scale
    out[low, 2] *= scale
    out[low, 1] = y
    return out
