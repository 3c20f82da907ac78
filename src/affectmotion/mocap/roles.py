"""Semantic body roles (pelvis, head, shoulders, knees, ...) for the points of any skeleton.

Evaluation features (:mod:`affectmotion.evaluate`) and foot contacts
(:mod:`affectmotion.mocap.contacts`, the leg IK) work on a fixed set of roles, so that skeletons
with different joint counts (fingers, thumbs, extra spine joints, end sites) are treated alike.
Three skeletons are known exactly:

- the Bandai-Namco BVH skeleton (``Hips``, ``Chest``, ``UpperArm_L``, ``LowerLeg_R``, ...);
- the MoDa BVH skeleton (``Hips``, ``Spine``, ``LeftArm``, ``LeftForeArm``, ``RightUpLeg``, ...);
- the MoDa position skeleton ``ECU3.skel`` (34 points, mapped by index because its names repeat:
  ``Site`` six times, ``Right Hand`` and ``Right Hand `` ...).

Any other skeleton goes through a name- and tree-based fallback: the elbow and knee are found by
name (``ForeArm``, ``LowerArm``, ``elbow``, ``Leg`` without ``Up``, ``knee``, ``shin`` ...), the
shoulder and hip are their parents, the wrist and ankle their descendants named hand/wrist and
foot/ankle, the pelvis is the common ancestor of both hips and the chest that of both shoulders.

Conventions: a role "shoulder" is the glenohumeral joint (where the upper arm starts, e.g.
``UpperArm_L``/``LeftArm``), not the clavicle; "wrist" is the hand joint; "ankle" is the foot
joint; "toe" the ball of the foot; "neck" the base of the neck; "head_top" the topmost head point
(the head's end site where it has a length, else the head joint itself).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from affectmotion.errors import AffectMotionError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion

SIDES = ("l", "r")
#: Every role, in a fixed order.
ROLES: tuple[str, ...] = (
    "pelvis",
    "spine",
    "chest",
    "neck",
    "head",
    "head_top",
    "shoulder_l",
    "elbow_l",
    "wrist_l",
    "shoulder_r",
    "elbow_r",
    "wrist_r",
    "hip_l",
    "knee_l",
    "ankle_l",
    "toe_l",
    "hip_r",
    "knee_r",
    "ankle_r",
    "toe_r",
)
#: roles a skeleton may lack: the point of a neighbouring role stands in for them
SUBSTITUTABLE_ROLES: tuple[str, ...] = ("spine", "chest", "neck", "head_top", "toe_l", "toe_r")
#: roles every skeleton must have a point for, in :data:`ROLES` order
REQUIRED_ROLES: tuple[str, ...] = tuple(r for r in ROLES if r not in SUBSTITUTABLE_ROLES)


class RoleNotFoundError(AffectMotionError):
    """A skeleton lacks a body part that evaluation needs (the message names the role)."""


@dataclass
class RoleMap:
    """Which point plays each role.

    Attributes:
        indices: role -> point index, for every role in :data:`ROLES`.
        names: the skeleton's point names (as given).
        kind: ``"bandai"``, ``"moda-bvh"``, ``"ecu3"`` or ``"generic"``.
        substituted: roles that had no point of their own, mapped to the role whose point stands
            in for them (e.g. ``{"toe_l": "ankle_l"}``).
    """

    indices: dict[str, int]
    names: list[str]
    kind: str
    substituted: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, role: str) -> int:
        return self.indices[role]

    def point_name(self, role: str) -> str:
        return self.names[self.indices[role]]


# -- the three known skeletons ------------------------------------------------------------------
_BANDAI = {
    "pelvis": "Hips",
    "spine": "Spine",
    "chest": "Chest",
    "neck": "Neck",
    "head": "Head",
    "head_top": "Head_end",
    "shoulder_l": "UpperArm_L",
    "elbow_l": "LowerArm_L",
    "wrist_l": "Hand_L",
    "shoulder_r": "UpperArm_R",
    "elbow_r": "LowerArm_R",
    "wrist_r": "Hand_R",
    "hip_l": "UpperLeg_L",
    "knee_l": "LowerLeg_L",
    "ankle_l": "Foot_L",
    "toe_l": "Toes_L",
    "hip_r": "UpperLeg_R",
    "knee_r": "LowerLeg_R",
    "ankle_r": "Foot_R",
    "toe_r": "Toes_R",
}
# MoDa BVH: one spine joint; both clavicles (LeftShoulder, RightShoulder) start at the top of the
# spine, which is therefore the neck base; there is no Neck joint.
_MODA_BVH = {
    "pelvis": "Hips",
    "spine": "Spine",
    "chest": "Spine",
    "neck": "LeftShoulder",
    "head": "Head",
    "head_top": "Head_end",
    "shoulder_l": "LeftArm",
    "elbow_l": "LeftForeArm",
    "wrist_l": "LeftHand",
    "shoulder_r": "RightArm",
    "elbow_r": "RightForeArm",
    "wrist_r": "RightHand",
    "hip_l": "LeftUpLeg",
    "knee_l": "LeftLeg",
    "ankle_l": "LeftFoot",
    "toe_l": "LeftToeBase",
    "hip_r": "RightUpLeg",
    "knee_r": "RightLeg",
    "ankle_r": "RightFoot",
    "toe_r": "RightToeBase",
}
# ECU3.skel (MoDa positions), by index: its raw names are
# Hips,Spine,Spine1,Spine2,Spine3,Neck,Head,Site,RightShoulder,RightArm,RightForeArm,Right Hand,
# Right Hand ,Site,RightHandThumb1,Site,LeftShoulder,LeftArm,LeftForeArm,Left Hand,LeftHandEnd,Site,
# LeftHandThumb1,Site,RightUpLeg,RightLeg,Right Foot,RightToeBase,Site,LeftUpLeg,LeftLeg,Left Foot,
# LeftToeBase,Site
ECU3_PARENTS = (
    -1, 0, 1, 2, 3, 4, 5, 6, 4, 8, 9, 10, 11, 12, 11, 14, 4,
    16, 17, 18, 19, 20, 19, 22, 0, 24, 25, 26, 27, 0, 29, 30, 31, 32,
)  # fmt: skip
_ECU3 = {
    "pelvis": 0,
    "spine": 1,
    "chest": 4,
    "neck": 5,
    "head": 6,
    "head_top": 7,
    "shoulder_r": 9,
    "elbow_r": 10,
    "wrist_r": 11,
    "shoulder_l": 17,
    "elbow_l": 18,
    "wrist_l": 19,
    "hip_r": 24,
    "knee_r": 25,
    "ankle_r": 26,
    "toe_r": 27,
    "hip_l": 29,
    "knee_l": 30,
    "ankle_l": 31,
    "toe_l": 32,
}


def find_roles(
    names: Sequence[str],
    parents: Sequence[int] | np.ndarray | None = None,
    rest_positions: np.ndarray | None = None,
) -> RoleMap:
    """Map every role in :data:`ROLES` to a point of the skeleton.

    Args:
        names: point names, e.g. ``Skeleton.point_names(True)`` or ``PointMotion.names``.
        parents: parent index per point (``-1`` for roots); needed for unknown skeletons and
            for recognising ECU3 (whose names are not unique in the file).
        rest_positions: optional ``(P, 3)`` positions of one frame; used only to tell whether a
            head end site has a length (Bandai's has none).

    Raises:
        RoleNotFoundError: a required role (see :data:`REQUIRED_ROLES`) has no point.
    """
    names = list(names)
    par = None if parents is None else np.asarray(parents, dtype=np.int64)
    if par is not None and par.shape != (len(names),):
        raise ValueError(f"parents must have one entry per name ({len(names)}), got {par.shape}")
    if par is not None and tuple(int(p) for p in par) == ECU3_PARENTS:
        indices, kind = dict(_ECU3), "ecu3"
        substituted: dict[str, str] = {}
    elif all(n in names for n in _BANDAI.values()):
        indices = {r: names.index(n) for r, n in _BANDAI.items()}
        kind, substituted = "bandai", {}
    elif all(n in names for n in _MODA_BVH.values()):
        indices = {r: names.index(n) for r, n in _MODA_BVH.items()}
        kind, substituted = "moda-bvh", {}
    else:
        if par is None:
            raise RoleNotFoundError(
                "unknown skeleton (points: " + _short_list(names) + "); finding body parts by "
                "name needs the parent of every point"
            )
        indices, substituted = _generic_roles(names, par)
        kind = "generic"
    if rest_positions is not None:
        rest = np.asarray(rest_positions, dtype=np.float64)
        top, head = indices["head_top"], indices["head"]
        if top != head and np.linalg.norm(rest[top] - rest[head]) < 1e-6:
            indices["head_top"] = head
            substituted["head_top"] = "head"
    return RoleMap(indices, names, kind, substituted)


def _short_list(names: Sequence[str], n: int = 8) -> str:
    shown = ", ".join(repr(x) for x in names[:n])
    return shown + (f", ... ({len(names)} in all)" if len(names) > n else "")


# -- name-based fallback ------------------------------------------------------------------------
def _tokens(name: str) -> list[str]:
    """``'mixamorig:LeftForeArm'`` -> ``['mixamorig', 'left', 'fore', 'arm']``."""
    spaced = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    spaced = re.sub(r"([A-Z]+)([A-Z][a-z])", r"\1 \2", spaced)
    return [t for t in re.split(r"[^a-z0-9]+", spaced.lower()) if t]


_SIDE_WORDS = {"l": ("left", "l", "lt", "lft"), "r": ("right", "r", "rt", "rgt")}
# CMU/ASF style single-letter prefixes glued to a part name: lhumerus, rfemur, ltoes
_GLUED_PARTS = (
    "humerus", "radius", "wrist", "hand", "femur", "tibia", "foot", "toes", "toe", "clavicle",
    "shoulder", "elbow", "knee", "ankle", "hip", "arm", "forearm", "leg", "upleg", "thigh",
    "shin", "ulna", "heel", "ball",
)  # fmt: skip


def _side(tokens: list[str]) -> str | None:
    found = set()
    for side, words in _SIDE_WORDS.items():
        if any(t in words for t in tokens):
            found.add(side)
        for t in tokens:
            if t[:1] == side and t[1:] in _GLUED_PARTS:
                found.add(side)
    return found.pop() if len(found) == 1 else None


def _part_tokens(tokens: list[str]) -> list[str]:
    """Tokens with side markers removed and glued side prefixes split off."""
    out = []
    for t in tokens:
        if t in _SIDE_WORDS["l"] or t in _SIDE_WORDS["r"]:
            continue
        if t[:1] in SIDES and t[1:] in _GLUED_PARTS:
            t = t[1:]
        out.append(t)
    return out


def _is_end(tokens: list[str]) -> bool:
    return any(t in ("end", "site", "nub", "top", "tip", "effector") for t in tokens)


def _is_elbow(p: list[str]) -> bool:
    s = "".join(p)
    return (
        "elbow" in p
        or "forearm" in s
        or "lowerarm" in s
        or "radius" in p
        or "ulna" in p
        or ("arm" in p and ("fore" in p or "lower" in p))
    )


def _is_knee(p: list[str]) -> bool:
    s = "".join(p)
    if "knee" in p or "shin" in p or "calf" in p or "tibia" in p or "lowerleg" in s:
        return True
    return "leg" in p and not any(t in p for t in ("up", "upper", "top")) and "upleg" not in s


def _is_hand(p: list[str]) -> bool:
    return ("hand" in p or "wrist" in p or "hand" in "".join(p)) and not any(
        t in p for t in ("thumb", "index", "middle", "ring", "pinky", "finger")
    )


def _is_foot(p: list[str]) -> bool:
    return "foot" in p or "ankle" in p or ("foot" in "".join(p) and "toe" not in "".join(p))


def _is_toe(p: list[str]) -> bool:
    s = "".join(p)
    return "toe" in s or "ball" in p


def _children(parents: np.ndarray, j: int) -> list[int]:
    return [int(c) for c in np.flatnonzero(parents == j)]


def _depth(parents: np.ndarray, j: int) -> int:
    d = 0
    while parents[j] >= 0:
        j = int(parents[j])
        d += 1
    return d


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    """``j`` and its ancestors, nearest first."""
    out = [j]
    while parents[j] >= 0:
        j = int(parents[j])
        out.append(j)
    return out


def _lca(parents: np.ndarray, a: int, b: int) -> int:
    up = set(_ancestors(parents, a))
    for j in _ancestors(parents, b):
        if j in up:
            return j
    raise RoleNotFoundError("the two sides of the body are not connected in the skeleton")


def _named_below(
    parents: np.ndarray,
    joint: int,
    named: Callable[[list[str]], bool],
    parts: list[list[str]],
    ends: list[bool],
) -> int | None:
    """The first point below ``joint`` whose name ``named`` accepts (end sites left out), else
    the first point below it, else None."""
    below = _descendants(parents, joint)
    hits = [j for j in below if named(parts[j]) and not ends[j]]
    return hits[0] if hits else (below[0] if below else None)


def _descendants(parents: np.ndarray, j: int) -> list[int]:
    """Descendants of ``j`` in breadth-first order (nearest first)."""
    out, frontier = [], [j]
    while frontier:
        nxt = []
        for k in frontier:
            nxt += _children(parents, k)
        out += nxt
        frontier = nxt
    return out


def _generic_roles(names: list[str], parents: np.ndarray) -> tuple[dict[str, int], dict[str, str]]:
    toks = [_tokens(n) for n in names]
    parts = [_part_tokens(t) for t in toks]
    sides = [_side(t) for t in toks]
    ends = [_is_end(t) for t in toks]
    idx: dict[str, int] = {}
    subst: dict[str, str] = {}

    def shallowest(cands: list[int], what: str) -> int:
        if not cands:
            raise RoleNotFoundError(
                f"cannot find the {what} in the skeleton (points: {_short_list(names)})"
            )
        return min(cands, key=lambda j: (_depth(parents, j), j))

    for side, word in (("l", "left"), ("r", "right")):
        elbow = shallowest(
            [j for j in range(len(names)) if sides[j] == side and _is_elbow(parts[j])],
            f"{word} elbow (a point named like ForeArm, LowerArm or elbow)",
        )
        knee = shallowest(
            [j for j in range(len(names)) if sides[j] == side and _is_knee(parts[j])],
            f"{word} knee (a point named like Leg, LowerLeg, knee or shin)",
        )
        if parents[elbow] < 0 or parents[knee] < 0:
            raise RoleNotFoundError(f"the {word} elbow or knee has no parent in the skeleton")
        idx[f"elbow_{side}"] = elbow
        idx[f"shoulder_{side}"] = int(parents[elbow])
        idx[f"knee_{side}"] = knee
        idx[f"hip_{side}"] = int(parents[knee])
        wrist = _named_below(parents, elbow, _is_hand, parts, ends)
        if wrist is None:
            raise RoleNotFoundError(f"the {word} elbow {names[elbow]!r} has no hand below it")
        idx[f"wrist_{side}"] = wrist
        ankle = _named_below(parents, knee, _is_foot, parts, ends)
        if ankle is None:
            raise RoleNotFoundError(f"the {word} knee {names[knee]!r} has no foot below it")
        idx[f"ankle_{side}"] = ankle
        toe = _named_below(parents, ankle, _is_toe, parts, ends)
        if toe is None:
            idx[f"toe_{side}"] = ankle
            subst[f"toe_{side}"] = f"ankle_{side}"
        else:
            idx[f"toe_{side}"] = toe

    idx["pelvis"] = _lca(parents, idx["hip_l"], idx["hip_r"])
    idx["chest"] = _lca(parents, idx["shoulder_l"], idx["shoulder_r"])
    path = _ancestors(parents, idx["chest"])  # chest ... pelvis ... root
    if idx["pelvis"] not in path:
        raise RoleNotFoundError("the arms do not hang from the spine above the hips")
    between = path[1 : path.index(idx["pelvis"])]
    if between:
        idx["spine"] = between[-1]  # the spine joint just above the pelvis
    else:
        idx["spine"] = idx["pelvis"]
        subst["spine"] = "pelvis"
    above_chest = _descendants(parents, idx["chest"])
    arm_points = set()
    for side in SIDES:
        arm_points |= set(_ancestors(parents, idx[f"shoulder_{side}"]))
        arm_points |= set(_descendants(parents, idx[f"shoulder_{side}"]))
    necks = [j for j in above_chest if "neck" in "".join(parts[j]) and j not in arm_points]
    heads = [j for j in [idx["chest"], *above_chest] if "head" in "".join(parts[j]) and not ends[j]]
    heads = [j for j in heads if j not in arm_points]
    if not heads:
        raise RoleNotFoundError(
            f"cannot find the head in the skeleton (points: {_short_list(names)})"
        )
    idx["head"] = heads[0]
    if necks:
        idx["neck"] = necks[0]
    else:
        idx["neck"] = idx["chest"]
        subst["neck"] = "chest"
    head_children = _descendants(parents, idx["head"])
    if head_children:
        idx["head_top"] = head_children[0]
    else:
        idx["head_top"] = idx["head"]
        subst["head_top"] = "head"
    return {r: idx[r] for r in ROLES}, subst


def roles_for(motion: Motion | PointMotion) -> RoleMap:
    """Roles of a :class:`~affectmotion.mocap.skeleton.Motion` (end sites included) or a
    :class:`~affectmotion.mocap.positions.PointMotion`."""
    skeleton = getattr(motion, "skeleton", None)
    if skeleton is not None:
        names = skeleton.point_names(True)
        parents = skeleton.point_parents(True)
        rest = skeleton.forward_kinematics(motion.values[:1], include_end_sites=True)[0]
        return find_roles(names, parents, rest)
    positions = motion.positions
    return find_roles(motion.names, motion.parents, positions[0] if len(positions) else None)
