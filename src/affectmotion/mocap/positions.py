"""Point-cloud motions: global joint positions per frame with a bone graph (the MoDa CSV layout).

A MoDa position file has one frame per line, ``P x (x, y, z)`` comma-separated numbers, Y up; its
skeleton file (``ECU3.skel``) has one line of ``P`` names, then a ``P x P`` 0/1 matrix where
``A[i, j] = 1`` means point ``i`` is the parent of point ``j``.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affectmotion.atomic import atomic_write_text
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.skeleton import check_finite

DEFAULT_POSITION_FPS = 120.0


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


def read_position_csv(
    path: str | Path, skel_path: str | Path | None = None, fps: float = DEFAULT_POSITION_FPS
) -> PointMotion:
    """Read a position CSV. ``skel_path`` defaults to the one ``.skel`` file beside it."""
    path = Path(path)
    if skel_path is None:
        found = sorted(path.parent.glob("*.skel"))
        if len(found) != 1:
            raise MocapFormatError(
                path, "needs a skeleton (.skel) file: pass one, none or several lie beside it"
            )
        skel_path = found[0]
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
    return PointMotion(
        skel.names, skel.parents, values.reshape(len(lines), -1, 3), fps, path.stem, path
    )


def write_position_csv(path: str | Path, motion: PointMotion, precision: int = 5) -> Path:
    """Write positions in the MoDa CSV layout (one frame per line, no header), atomically."""
    if not np.all(np.isfinite(motion.positions)):
        raise MocapFormatError(path, "refusing to write non-finite positions")
    buf = io.StringIO()
    np.savetxt(
        buf, motion.positions.reshape(motion.n_frames, -1), fmt=f"%.{precision}f", delimiter=","
    )
    atomic_write_text(path, buf.getvalue())
    return Path(path)
