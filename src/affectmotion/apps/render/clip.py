"""What the renderer draws: :class:`RenderClip`, joint positions plus a bone graph, in any units.

Everything in :mod:`affectmotion.apps.render` works on positions arrays, so it does not care
whether a clip came from a BVH file, a position CSV or the generator. A clip is converted once to a
canonical world (metres, Y up, ground at ``y = 0``) and analysed into a :class:`Figure`: which
bones to draw, which side each bone is on, where the head is and how tall the figure is.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Protocol

import numpy as np

from affectmotion.errors import ConfigError

if TYPE_CHECKING:
    from affectmotion.corpus.clip import Clip
    from affectmotion.mocap.skeleton import Motion

#: Candidate file units, as units per metre: metres, inches, centimetres, millimetres.
KNOWN_UNITS = {"m": 1.0, "in": 1.0 / 0.0254, "cm": 100.0, "mm": 1000.0}
#: Vertical extent of a walking stick figure (feet to head joint), used to guess units.
TYPICAL_FIGURE_HEIGHT_M = 1.55

_LEFT = re.compile(r"left|(^|[^a-z])l([^a-z]|$)")
_RIGHT = re.compile(r"right|(^|[^a-z])r([^a-z]|$)")
_CAMEL_LEFT = re.compile(r"^l[A-Z]")
_CAMEL_RIGHT = re.compile(r"^r[A-Z]")


class Points(Protocol):
    """Joint positions with a bone graph, as a ``PointMotion`` has them (``names`` and
    ``name`` are read when present)."""

    positions: np.ndarray  # (F, P, 3)
    parents: np.ndarray  # (P,), -1 for roots
    fps: float


@dataclass
class RenderClip:
    """A clip to draw: ``positions (F, P, 3)`` in file units, ``parents (P,)`` with -1 for roots.

    ``up_axis`` is ``"y"`` or ``"z"`` (the vertical axis of ``positions``) and
    ``units_per_metre`` converts file units to metres (100 for centimetres, 39.37 for inches).
    ``names`` (optional) lets the renderer tell left from right limbs and find the head;
    ``labels`` (optional) holds per-frame values such as ``{"v": (F,), "a": (F,)}`` that frame
    strips write under each sampled skeleton.
    """

    positions: np.ndarray
    parents: np.ndarray
    fps: float
    title: str = ""
    up_axis: str = "y"
    units_per_metre: float = 100.0
    names: list[str] | None = None
    labels: dict[str, np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise ConfigError(
                f"clip {self.title!r}: positions must be (frames, points, 3), "
                f"got {self.positions.shape}"
            )
        n_frames, n_points = self.positions.shape[:2]
        if n_frames == 0 or n_points == 0:
            raise ConfigError(f"clip {self.title!r}: no frames or no points to draw")
        if self.parents.shape != (n_points,):
            raise ConfigError(
                f"clip {self.title!r}: parents must have one entry per point ({n_points}), "
                f"got {self.parents.shape}"
            )
        if ((self.parents < -1) | (self.parents >= n_points)).any():
            raise ConfigError(f"clip {self.title!r}: parent index out of range")
        if self.names is not None and len(self.names) != n_points:
            raise ConfigError(f"clip {self.title!r}: {len(self.names)} names for {n_points} points")
        if not np.isfinite(self.positions).all():
            bad = int(np.flatnonzero(~np.isfinite(self.positions).all(axis=(1, 2)))[0])
            raise ConfigError(f"clip {self.title!r}: non-finite position in frame {bad}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"clip {self.title!r}: fps must be positive, got {self.fps}")
        if self.up_axis not in ("y", "z"):
            raise ConfigError(
                f"clip {self.title!r}: up_axis must be 'y' or 'z', got {self.up_axis!r}"
            )
        if not (np.isfinite(self.units_per_metre) and self.units_per_metre > 0):
            raise ConfigError(
                f"clip {self.title!r}: units_per_metre must be positive, got {self.units_per_metre}"
            )
        if self.labels is not None:
            self.labels = {str(k): np.asarray(v, dtype=np.float64) for k, v in self.labels.items()}
            for k, v in self.labels.items():
                if v.shape != (n_frames,):
                    raise ConfigError(
                        f"clip {self.title!r}: label {k!r} must have one value per frame "
                        f"({n_frames}), got shape {v.shape}"
                    )

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.positions.shape[1])

    @classmethod
    def from_motion(
        cls, motion: Motion | Points | Clip, title: str = "", **kwargs: object
    ) -> RenderClip:
        """Build a clip from a BVH ``Motion`` or a ``PointMotion`` (any :class:`Points`).

        Units are guessed from the figure's height (see :func:`guess_units_per_metre`) and the
        up axis from the body's longest per-frame extent, unless given in ``kwargs``. A corpus
        ``Clip`` (an object with ``.motion``) is unwrapped: its name becomes the default title
        and its valence/arousal become per-frame labels, written under frame strips.
        """
        if hasattr(motion, "motion") and not hasattr(motion, "positions"):
            labels = getattr(motion, "labels", None) or {}
            title = title or str(getattr(motion, "name", "") or "")
            inner = motion.motion  # type: ignore[attr-defined]
            n = inner.values.shape[0] if hasattr(inner, "values") else len(inner.positions)
            per_frame = {
                k: np.full(n, float(labels[k]))
                for k in ("valence", "arousal")
                if isinstance(labels.get(k), (int, float))
            }
            if per_frame and "labels" not in kwargs:
                kwargs["labels"] = per_frame
            return cls.from_motion(inner, title=title, **kwargs)
        if hasattr(motion, "skeleton") and hasattr(motion, "values"):
            skel = motion.skeleton  # type: ignore[attr-defined]
            positions = motion.positions(include_end_sites=True)  # type: ignore[attr-defined]
            parents = skel.point_parents(True)
            names = skel.point_names(True)
        elif hasattr(motion, "positions") and hasattr(motion, "parents"):
            positions = np.asarray(motion.positions)  # type: ignore[attr-defined]
            parents = np.asarray(motion.parents)  # type: ignore[attr-defined]
            names = list(getattr(motion, "names", None) or []) or None
        else:
            raise ConfigError(f"cannot render a {type(motion).__name__}: expected a motion")
        fps = float(motion.fps)  # type: ignore[attr-defined]
        title = title or str(getattr(motion, "name", "") or "")
        up_axis = str(kwargs.pop("up_axis", None) or guess_up_axis(positions))
        upm = kwargs.pop("units_per_metre", None)
        if upm is None:
            upm = guess_units_per_metre(positions, up_axis)
        return cls(
            positions,
            parents,
            fps,
            title=title,
            up_axis=up_axis,
            units_per_metre=float(upm),
            names=names,
            **kwargs,  # type: ignore[arg-type]
        )

    def slice(self, start: int = 0, n_frames: int | None = None) -> RenderClip:
        """Frames ``start .. start + n_frames`` (all remaining if ``n_frames`` is None)."""
        if start < 0 or start >= self.n_frames:
            raise ConfigError(
                f"clip {self.title!r}: start frame {start} outside 0..{self.n_frames - 1}"
            )
        if n_frames is not None and n_frames <= 0:
            raise ConfigError(f"clip {self.title!r}: frame count must be positive, got {n_frames}")
        stop = self.n_frames if n_frames is None else min(self.n_frames, start + n_frames)
        labels = None if self.labels is None else {k: v[start:stop] for k, v in self.labels.items()}
        return RenderClip(
            self.positions[start:stop],
            self.parents,
            self.fps,
            self.title,
            self.up_axis,
            self.units_per_metre,
            self.names,
            labels,
        )

    def to_world(self, positions: np.ndarray) -> np.ndarray:
        """Positions in this clip's units and axes to metres, Y up (no ground shift)."""
        p = np.asarray(positions, dtype=np.float64) / self.units_per_metre
        if self.up_axis == "z":  # (x, y, z) Z-up -> (x, z, -y) Y-up, still right-handed
            p = np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)
        return p

    @cached_property
    def figure(self) -> Figure:
        """The drawable figure (bones, sides, head, world positions); computed once."""
        return analyse_figure(self)


@dataclass
class Figure:
    """A clip analysed for drawing. ``world`` is ``(F, P, 3)`` metres, Y up, ground at ``y = 0``."""

    world: np.ndarray
    bones: np.ndarray  # (B, 2) parent point, child point
    bone_side: np.ndarray  # (B,) -1 left, 0 centre, +1 right
    head: int | None  # point at the centre of the head dot (a joint), or None
    head_centre: np.ndarray | None  # (F, 3) centre of the head dot
    head_radius: float  # metres
    pelvis: int  # the point the camera follows
    height: float  # typical vertical extent of the figure, metres
    ground: float  # file-world height subtracted so that the feet touch y = 0
    facing: np.ndarray  # (3,) mean horizontal facing direction (unit, y = 0)


def _body_points(positions: np.ndarray) -> np.ndarray:
    """The points that move, when some do: drops static helpers such as Bandai's joint_Root."""
    p = np.asarray(positions, dtype=np.float64)
    if p.shape[0] < 2:
        return p
    moving = np.ptp(p, axis=0).max(axis=-1) > 1e-9
    return p[:, moving] if moving.any() else p


def guess_up_axis(positions: np.ndarray) -> str:
    """``"y"`` unless the body is clearly longest along Z in most frames (a Z-up file)."""
    p = _body_points(positions)
    extent = np.median(p.max(axis=1) - p.min(axis=1), axis=0)  # per-axis body size
    return "z" if extent[2] > 1.3 * extent[1] and extent[2] > 1.3 * extent[0] else "y"


def guess_units_per_metre(positions: np.ndarray, up_axis: str = "y") -> float:
    """Guess file units from the figure's height: metres, inches, cm or mm, else scale to fit.

    The figure's typical vertical extent is compared with a 1.55 m stick figure (feet to head
    joint); the known unit that brings it nearest wins if it lands within a factor 1.5,
    otherwise the scale that makes the figure exactly that tall is returned.
    """
    p = _body_points(positions)
    axis = 1 if up_axis == "y" else 2
    height = float(np.median(p[..., axis].max(axis=1) - p[..., axis].min(axis=1)))
    if not np.isfinite(height) or height <= 0:
        return 1.0
    best = min(
        KNOWN_UNITS.values(), key=lambda u: abs(np.log(height / u / TYPICAL_FIGURE_HEIGHT_M))
    )
    if abs(np.log(height / best / TYPICAL_FIGURE_HEIGHT_M)) <= np.log(1.5):
        return float(best)
    return height / TYPICAL_FIGURE_HEIGHT_M


def point_side(name: str) -> int:
    """-1 for a left-side point name, +1 for right, 0 when the name says neither."""
    if _CAMEL_LEFT.match(name):
        return -1
    if _CAMEL_RIGHT.match(name):
        return 1
    low = name.lower()
    left, right = bool(_LEFT.search(low)), bool(_RIGHT.search(low))
    if left == right:
        return 0
    return -1 if left else 1


def _sides(names: list[str] | None, parents: np.ndarray) -> np.ndarray:
    n = len(parents)
    own = np.zeros(n, dtype=np.int64) if names is None else np.array([point_side(x) for x in names])
    side = own.copy()
    order = _topological(parents)
    for p in order:  # unnamed points (end sites called "Site") inherit their parent's side
        if side[p] == 0 and parents[p] >= 0 and own[p] == 0:
            side[p] = side[parents[p]]
    return side


def _topological(parents: np.ndarray) -> list[int]:
    """Point indices ordered parents first (works when parents do not precede children)."""
    n = len(parents)
    depth = np.full(n, -1)
    for p in range(n):
        chain, q = [], p
        while q >= 0 and depth[q] < 0 and len(chain) <= n:
            chain.append(q)
            q = parents[q]
        base = -1 if q < 0 else depth[q]
        for k, c in enumerate(reversed(chain)):
            depth[c] = base + 1 + k
    return [int(i) for i in np.argsort(depth, kind="stable")]


def analyse_figure(clip: RenderClip) -> Figure:
    """Pick the bones to draw, their sides, the head and the figure's scale for ``clip``."""
    world = clip.to_world(clip.positions)
    parents = clip.parents
    n_points = clip.n_points

    # Candidate bones; a bone from a root that is far from its child (a static "joint_Root" at
    # the origin under a travelling hip) or whose length varies wildly is not a real bone.
    bones, lengths = [], []
    for child in range(n_points):
        par = int(parents[child])
        if par < 0:
            continue
        length = np.linalg.norm(world[:, child] - world[:, par], axis=-1)
        med = float(np.median(length))
        if med < 1e-3:
            continue
        if float(length.max() - length.min()) > max(0.3 * med, 0.1):
            continue
        helper = np.ptp(world[:, par], axis=0).max() < 1e-9 or np.sum(parents == par) == 1
        if parents[par] < 0 and med > 0.4 and helper:
            continue  # a helper root far from its only child (Bandai's joint_Root: static in
            # the recordings, on the ground under the hips in the standard BVH layout)
        bones.append((par, child))
        lengths.append(med)
    if not bones:
        raise ConfigError(f"clip {clip.title!r}: no bones to draw (check the parents array)")
    bone_arr = np.array(bones, dtype=np.int64)
    drawn = np.unique(bone_arr)

    # Ground: the file's y = 0 when the feet are near it, else a low percentile of each frame's
    # lowest point (so a clip recorded with another floor height still stands on the ground).
    lowest = world[:, drawn, 1].min(axis=1)
    ground = float(np.percentile(lowest, 5))
    if -0.1 <= ground <= 0.15:
        ground = 0.0
    world = world.copy()
    world[..., 1] -= ground
    height = float(np.median(world[:, drawn, 1].max(axis=1) - world[:, drawn, 1].min(axis=1)))
    height = max(height, 0.3)

    side = _sides(clip.names, parents)
    bone_side = side[bone_arr[:, 1]]

    # Pelvis: the first drawn point in the hierarchy (Bandai: Hips under the static joint_Root).
    order = _topological(parents)
    pelvis = next(p for p in order if p in set(drawn.tolist()))

    head, head_centre, head_radius = _find_head(clip.names, parents, world, drawn, height)
    facing = _facing(world, side, drawn, pelvis)
    return Figure(
        world=world,
        bones=bone_arr,
        bone_side=bone_side,
        head=head,
        head_centre=head_centre,
        head_radius=head_radius,
        pelvis=pelvis,
        height=height,
        ground=ground,
        facing=facing,
    )


def _find_head(
    names: list[str] | None,
    parents: np.ndarray,
    world: np.ndarray,
    drawn: np.ndarray,
    height: float,
) -> tuple[int | None, np.ndarray | None, float]:
    radius = 0.058 * height  # about 0.09 m for a 1.55 m figure
    head = None
    if names is not None:
        for p, name in enumerate(names):
            low = name.lower()
            par = parents[p]
            if (
                "head" in low
                and "end" not in low
                and not (par >= 0 and "head" in names[par].lower())
            ):
                head = p
                break
    if head is None:  # fall back to the highest centre point on average
        mean_y = world[:, drawn, 1].mean(axis=0)
        head = int(drawn[int(np.argmax(mean_y))])
    if parents[head] < 0:
        return head, world[:, head].copy(), radius
    # A child end site well away from the head joint marks the top of the skull.
    kids = [int(c) for c in np.flatnonzero(parents == head)]
    top = None
    for c in kids:
        d = float(np.median(np.linalg.norm(world[:, c] - world[:, head], axis=-1)))
        if d > 0.5 * radius:
            top = c
            break
    if top is not None:
        centre = 0.5 * (world[:, head] + world[:, top])
        return head, centre, radius
    up = world[:, head] - world[:, parents[head]]
    up /= np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    return head, world[:, head] + 0.8 * radius * up, radius


def _facing(world: np.ndarray, side: np.ndarray, drawn: np.ndarray, pelvis: int) -> np.ndarray:
    """Mean horizontal facing ``cross(left - right, up)``, else the travel direction, else +Z."""
    up = np.array([0.0, 1.0, 0.0])
    left = [p for p in drawn if side[p] < 0]
    right = [p for p in drawn if side[p] > 0]
    vec = np.zeros(3)
    if left and right:
        lateral = world[:, left].mean(axis=1) - world[:, right].mean(axis=1)
        vec = np.cross(lateral, up).mean(axis=0)
    vec[1] = 0.0
    if np.linalg.norm(vec) < 1e-6:
        vec = world[-1, pelvis] - world[0, pelvis]
        vec[1] = 0.0
    if np.linalg.norm(vec) < 1e-6:
        vec = np.array([0.0, 0.0, 1.0])
    return vec / np.linalg.norm(vec)
