"""Reading a motion file by its suffix: ``.bvh``, or a position ``.csv`` with its skeleton.

The one place that maps a file name to a reader. A position CSV holds joint positions only: its
bone graph comes from a ``.skel`` file (named, its sidecar's, or the one beside the CSV) and its
frame rate from its JSON sidecar (``x.csv.json``, what this project writes), else the one given,
else :data:`~affectmotion.mocap.positions.DEFAULT_POSITION_FPS` (the MoDa files state none).
"""

from __future__ import annotations

from pathlib import Path

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import PointMotion, read_position_csv
from affectmotion.mocap.skeleton import Motion

#: the suffixes :func:`read_motion` reads
MOTION_SUFFIXES = (".bvh", ".csv")


def read_motion(
    path: str | Path, skeleton: str | Path | None = None, fps: float | None = None
) -> Motion | PointMotion:
    """Read a BVH file as a :class:`Motion` or a position CSV as a :class:`PointMotion`.

    Args:
        path: a ``.bvh`` or ``.csv`` file (the suffix, in any case, picks the reader).
        skeleton: the ``.skel`` bone graph of a position CSV (default: the one beside it).
        fps: the frame rate of a position CSV that states none (no sidecar; default 120);
            ignored for BVH and for a CSV with a sidecar, which state it.

    Raises:
        MocapFormatError: naming the file, for another suffix, a missing file or bad content.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOTION_SUFFIXES:
        raise MocapFormatError(
            path, f"not a motion file ({suffix or 'no suffix'}): expected .bvh or a position .csv"
        )
    if path.is_dir():
        raise MocapFormatError(path, "is a folder, not a motion file")
    if not path.is_file():
        raise MocapFormatError(path, "no such file")
    if suffix == ".bvh":
        return read_bvh(path)
    return read_position_csv(path, skeleton, fps=fps)
