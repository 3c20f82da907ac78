"""Point-cloud motions: global joint positions per frame with a bone graph (the MoDa CSV layout).

A MoDa position file has one frame per line, ``P x (x, y, z)`` comma-separated numbers, Y up; its
skeleton file (``ECU3.skel``) has one line of ``P`` names, then a ``P x P`` 0/1 matrix where
``A[i, j] = 1`` means point ``i`` is the parent of point ``j``.

The MoDa files state no frame rate. What this project writes stays in that layout (readable by
MoDa's own tools and ``np.loadtxt``) and carries its rate and skeleton in a small JSON *sidecar*
beside it, ``x.csv.json``: ``{"format": "affectmotion-position-csv", "version": 1, "fps": 30.0,
"frames": 300, "skeleton": "x.skel"}`` (``skeleton`` relative to the CSV's folder). A reader
takes the skeleton from, in order: the one it is given, the sidecar's, ``x.skel`` beside the
CSV, the only ``.skel`` beside it; the frame rate from the sidecar, else the one it is given,
else :data:`DEFAULT_POSITION_FPS` (as a BVH's own ``Frame Time`` wins over a default).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affectmotion.atomic import atomic_write_text
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.skeleton import MAX_POSITION, check_finite, check_frame_rate

DEFAULT_POSITION_FPS = 120.0
#: what a sidecar's ``format`` says, and the version this code writes
SIDECAR_FORMAT = "affectmotion-position-csv"
SIDECAR_VERSION = 1


@dataclass
class PointMotion:
    """Global point positions ``(F, P, 3)`` with a parent per point (``-1`` for the root)."""

    names: list[str]
    parents: np.ndarray
    positions: np.ndarray
    fps: float
    name: str = ""
    source: Path | None = None

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        p = len(self.names)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (p, 3):
            raise ValueError(f"positions must be (frames, {p}, 3), got {self.positions.shape}")
        if self.parents.shape != (p,):
            raise ValueError("one parent per point is needed")
        if len(set(self.names)) != p:
            raise ValueError("point names must be unique")

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    def slice(self, start: int, stop: int) -> PointMotion:
        return PointMotion(
            list(self.names),
            self.parents,
            self.positions[start:stop].copy(),
            self.fps,
            self.name,
            self.source,
        )


@dataclass
class PointSkeleton:
    """Names and parents of a point cloud, as read from a ``.skel`` file."""

    names: list[str]
    parents: np.ndarray
    raw_names: list[str]


def unique_point_names(raw: list[str], parents: np.ndarray) -> list[str]:
    """Strip names and make them unique.

    ``Site`` becomes ``<parent>_end``; later repeats of a name get ``_2``, ``_3``...
    """
    out: list[str] = []
    for i, name in enumerate(raw):
        name = name.strip() or f"point{i}"
        if name == "Site" and parents[i] >= 0:
            name = f"{out[parents[i]]}_end"
        base, k = name, 2
        while name in out:
            name = f"{base}_{k}"
            k += 1
        out.append(name)
    return out


def read_point_skeleton(path: str | Path) -> PointSkeleton:
    """Read a ``.skel`` file: a line of names, then the parent-child adjacency matrix."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8", errors="strict").splitlines()]
    except (OSError, UnicodeDecodeError) as exc:
        raise MocapFormatError(path, f"cannot read skeleton file ({exc})") from None
    lines = [ln for ln in lines if ln.strip()]
    if not lines:
        raise MocapFormatError(path, "empty skeleton file", 1)
    raw = lines[0].split(",")
    p = len(raw)
    if len(lines) - 1 != p:
        raise MocapFormatError(path, f"{p} names but {len(lines) - 1} adjacency rows", 2)
    adj = np.zeros((p, p), dtype=np.int64)
    for i, ln in enumerate(lines[1:]):
        cells = ln.split(",")
        if len(cells) != p:
            raise MocapFormatError(
                path, f"adjacency row has {len(cells)} cells, expected {p}", i + 2
            )
        try:
            adj[i] = [int(c) for c in cells]
        except ValueError:
            adj[i] = -1
        if not np.isin(adj[i], (0, 1)).all():
            raise MocapFormatError(path, "adjacency values must be 0 or 1", i + 2)
    parents = np.full(p, -1, dtype=np.int64)
    for j in range(p):
        ps = np.flatnonzero(adj[:, j])
        if len(ps) > 1:
            raise MocapFormatError(path, f"point {raw[j]!r} has several parents", j + 2)
        if len(ps) == 1:
            parents[j] = ps[0]
    if parents[0] != -1:
        raise MocapFormatError(path, f"the first point {raw[0]!r} must be the root", 2)
    for j in range(1, p):
        if not 0 <= parents[j] < j:
            why = "has no parent" if parents[j] < 0 else "comes before its parent"
            raise MocapFormatError(
                path, f"point {raw[j]!r} {why}: points must be listed parents first", j + 2
            )
    return PointSkeleton(unique_point_names(raw, parents), parents, raw)


@dataclass(frozen=True)
class PositionSidecar:
    """What a position CSV's JSON sidecar states: the frame rate, the skeleton file (resolved
    against the CSV's folder; None if not named) and the number of frames (None if not given)."""

    path: Path
    fps: float
    skeleton: Path | None = None
    frames: int | None = None


def sidecar_path(csv_path: str | Path) -> Path:
    """The sidecar of a position CSV: ``x.csv`` -> ``x.csv.json``."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.name + ".json")


def read_sidecar(csv_path: str | Path) -> PositionSidecar | None:
    """The sidecar beside ``csv_path`` (None when there is none); MocapFormatError naming the
    sidecar when it is not a valid one."""
    path = sidecar_path(csv_path)
    if not path.is_file():
        return None
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MocapFormatError(path, f"not a readable JSON sidecar ({exc})") from None
    if not isinstance(obj, dict) or obj.get("format") != SIDECAR_FORMAT:
        want = f'"format": "{SIDECAR_FORMAT}"'
        raise MocapFormatError(path, f"not a position CSV sidecar (needs {want})")
    fps = obj.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float):
        raise MocapFormatError(path, f'"fps" must be a number, got {fps!r}')
    check_frame_rate(float(fps), path, what='"fps"')
    skel = obj.get("skeleton")
    if skel is not None and (not isinstance(skel, str) or not skel.strip()):
        raise MocapFormatError(path, f'"skeleton" must be a file name, got {skel!r}')
    frames = obj.get("frames")
    if frames is not None and (isinstance(frames, bool) or not isinstance(frames, int)):
        raise MocapFormatError(path, f'"frames" must be a whole number, got {frames!r}')
    skel_path = None if skel is None else path.parent / skel
    return PositionSidecar(path, float(fps), skel_path, frames)


def _skeleton_of(path: Path, sidecar: PositionSidecar | None) -> Path:
    """The ``.skel`` of a CSV given none: the sidecar's, ``<stem>.skel``, or the only one."""
    if sidecar is not None and sidecar.skeleton is not None:
        if not sidecar.skeleton.is_file():
            raise MocapFormatError(
                sidecar.path, f"names the skeleton {sidecar.skeleton}, which does not exist"
            )
        return sidecar.skeleton
    own = path.with_suffix(".skel")
    if own.is_file():
        return own
    found = sorted(path.parent.glob("*.skel"))
    if len(found) != 1:
        raise MocapFormatError(
            path, "needs a skeleton (.skel) file: pass one, none or several lie beside it"
        )
    return found[0]


def write_point_skeleton(path: str | Path, names: list[str], parents: np.ndarray) -> Path:
    """Write a ``.skel`` file (names, then the parent -> child 0/1 matrix), atomically.

    Points must be listed parents first with the root first, as :func:`read_point_skeleton`
    requires."""
    parents = np.asarray(parents, dtype=np.int64)
    p = len(names)
    bad = [n for n in names if "," in n or "\n" in n or not n.strip()]
    if bad:
        raise MocapFormatError(path, f"point name {bad[0]!r} cannot be written in a .skel file")
    if parents.shape != (p,) or p == 0 or parents[0] != -1:
        raise ValueError("a .skel needs one parent per point and the root first")
    if not all(0 <= parents[j] < j for j in range(1, p)):
        raise ValueError("a .skel lists points parents first")
    adj = np.zeros((p, p), dtype=np.int64)
    adj[parents[1:], np.arange(1, p)] = 1
    lines = [",".join(names)] + [",".join(map(str, row)) for row in adj]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)


def bone_lengths(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """``(F, P)`` distance of every point from its parent per frame (0 for roots)."""
    pos = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    out = np.zeros(pos.shape[:2])
    child = np.flatnonzero(parents >= 0)
    out[:, child] = np.linalg.norm(pos[:, child] - pos[:, parents[child]], axis=-1)
    return out


def with_bone_lengths(motion: PointMotion, lengths: np.ndarray) -> PointMotion:
    """The motion with every bone set to ``lengths`` (P,) (roots' entries ignored): points are
    placed from the root outwards, each along its bone's direction in the input frame, so the
    roots do not move and every bone keeps its direction. A bone of zero length in the input
    keeps its (zero) offset."""
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.shape != (len(motion.names),) or not np.isfinite(lengths).all():
        raise ValueError(f"one finite length per point is needed, got {lengths.shape}")
    src = motion.positions
    out = src.copy()
    depth = np.zeros(len(motion.names), dtype=np.int64)
    for j in range(len(motion.names)):
        k = int(motion.parents[j])
        while k >= 0 and depth[j] <= len(motion.names):
            depth[j] += 1
            k = int(motion.parents[k])
    for j in np.argsort(depth, kind="stable"):  # parents before their children
        p = int(motion.parents[j])
        if p < 0:
            continue
        bone = src[:, j] - src[:, p]
        norm = np.linalg.norm(bone, axis=-1, keepdims=True)
        safe = np.where(norm > 0, norm, 1.0)
        out[:, j] = out[:, p] + np.where(norm > 0, bone * (lengths[j] / safe), bone)
    names = list(motion.names)
    return PointMotion(names, motion.parents, out, motion.fps, motion.name, motion.source)


def check_position_range(
    values: np.ndarray, path: str | Path | None, first_line: int | None
) -> None:
    """Raise :class:`MocapFormatError` naming the first row (``first_line`` is row 0's line)
    with a coordinate beyond ``MAX_POSITION`` file units
    (:mod:`affectmotion.mocap.skeleton`'s physical bounds)."""
    bad = ~(np.abs(values) <= MAX_POSITION)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        col = int(np.flatnonzero(bad[row])[0])
        raise MocapFormatError(
            path,
            f"frame {row}, column {col + 1}: {values[row, col]:g} is beyond "
            f"+-{MAX_POSITION:g} file units",
            None if first_line is None else first_line + row,
        )


def read_position_csv(
    path: str | Path, skel_path: str | Path | None = None, fps: float | None = None
) -> PointMotion:
    """Read a position CSV.

    ``skel_path`` defaults to the sidecar's skeleton, else ``<stem>.skel`` beside the CSV, else
    the one ``.skel`` file beside it; the frame rate is the sidecar's, else ``fps``, else
    :data:`DEFAULT_POSITION_FPS` (see the module docstring)."""
    path = Path(path)
    sidecar = read_sidecar(path)
    if skel_path is None:
        skel_path = _skeleton_of(path, sidecar)
    if sidecar is not None:
        fps = sidecar.fps
    elif fps is None:
        fps = DEFAULT_POSITION_FPS
    skel = read_point_skeleton(skel_path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MocapFormatError(path, f"cannot read file ({exc.strerror})") from None
    if b"\x00" in raw[:4096]:
        raise MocapFormatError(path, "not a text file (binary data)", 1)
    text = raw.decode("utf-8", errors="replace")
    lines = [ln for ln in text.splitlines()]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MocapFormatError(path, "empty file", 1)
    width = 3 * len(skel.names)
    try:
        flat = np.array(",".join(lines).split(","), dtype=np.float64)
    except ValueError:
        flat = None
    if flat is None or flat.size != len(lines) * width:
        for k, ln in enumerate(lines):
            cells = ln.split(",")
            if len(cells) != width:
                raise MocapFormatError(
                    path, f"row has {len(cells)} values, expected {width}", k + 1
                )
            try:
                [float(c) for c in cells]
            except ValueError:
                raise MocapFormatError(path, "non-numeric value", k + 1) from None
    values = flat.reshape(len(lines), width)
    check_finite(values, path, 1)
    check_position_range(values, path, 1)
    check_frame_rate(float(fps), path)
    if sidecar is not None and sidecar.frames is not None and sidecar.frames != len(lines):
        raise MocapFormatError(
            path, f"has {len(lines)} frames, its sidecar {sidecar.path.name} {sidecar.frames}"
        )
    return PointMotion(
        skel.names, skel.parents, values.reshape(len(lines), -1, 3), fps, path.stem, path
    )


def write_position_csv(
    path: str | Path,
    motion: PointMotion,
    precision: int = 5,
    skeleton: str | Path | None = None,
    sidecar: bool = True,
) -> Path:
    """Write positions in the MoDa CSV layout (one frame per line, no header), atomically, and
    (unless ``sidecar`` is False) its JSON sidecar with the frame rate, the frame count and the
    ``skeleton`` file, when given (an existing ``.skel``, e.g. from
    :func:`write_point_skeleton`), recorded relative to the CSV's folder."""
    path = Path(path)
    if not np.all(np.isfinite(motion.positions)):
        raise MocapFormatError(path, "refusing to write non-finite positions")
    if not np.all(np.abs(motion.positions) <= MAX_POSITION):
        raise MocapFormatError(path, f"refusing to write positions beyond +-{MAX_POSITION:g}")
    check_frame_rate(float(motion.fps), path)
    buf = io.StringIO()
    np.savetxt(
        buf, motion.positions.reshape(motion.n_frames, -1), fmt=f"%.{precision}f", delimiter=","
    )
    atomic_write_text(path, buf.getvalue())
    if sidecar:
        meta: dict[str, object] = {
            "format": SIDECAR_FORMAT,
            "version": SIDECAR_VERSION,
            "fps": float(motion.fps),
            "frames": motion.n_frames,
        }
        if skeleton is not None:
            rel = os.path.relpath(Path(skeleton).resolve(), path.resolve().parent)
            meta["skeleton"] = Path(rel).as_posix()
        atomic_write_text(sidecar_path(path), json.dumps(meta, indent=1) + "\n")
    return path
