"""BVH read and write for arbitrary skeletons and channel orders, vectorised over frames.

The hierarchy is parsed line by line (it is small); the motion section is parsed in one call
into a ``(frames, channels)`` array. Every malformation raises :class:`MocapFormatError` naming
the file and line. The declared frame count is only compared with the rows found, never used
to allocate, so a header that claims 10^12 frames costs nothing. Values beyond the physical
bounds of :mod:`affectmotion.mocap.skeleton` (frame time, angles, positions, offsets) and files
without frames are refused too. Reading and writing are iterative (no recursion), so a chain of
thousands of joints is handled like any other hierarchy.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from affectmotion.atomic import atomic_write_text
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.skeleton import (
    MAX_FRAME_TIME,
    MAX_POSITION,
    MIN_FRAME_TIME,
    POSITION_CHANNELS,
    VALID_CHANNELS,
    Motion,
    Skeleton,
    check_channel_range,
    check_finite,
)


def read_bvh(path: str | Path) -> Motion:
    """Read a BVH file into a :class:`Motion` (rotations in degrees, positions in file units)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MocapFormatError(path, f"cannot read file ({exc.strerror})") from None
    return parse_bvh(raw, path)


def parse_bvh(raw: bytes | str, path: str | Path | None = None) -> Motion:
    """Parse BVH text (or bytes); ``path`` is only used in error messages and ``Motion.source``."""
    if isinstance(raw, bytes):
        if b"\x00" in raw[:4096]:
            raise MocapFormatError(path, "not a text file (binary data)", 1)
        try:
            text = raw.decode("utf-8-sig")  # some exporters write a byte-order mark
        except UnicodeDecodeError:
            try:
                text = raw.decode("latin-1")
            except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes everything
                raise MocapFormatError(path, "not a text file", 1) from None
    else:
        text = raw
    if not text.strip():
        raise MocapFormatError(path, "empty file", 1)
    lines = text.splitlines()
    skeleton, motion_line = _parse_hierarchy(lines, path)
    values, fps = _parse_motion(lines, motion_line, skeleton, path)
    name = Path(path).stem if path is not None else ""
    return Motion(skeleton, values, fps, name=name, source=None if path is None else Path(path))


def _parse_hierarchy(lines: list[str], path: str | Path | None) -> tuple[Skeleton, int]:
    """Return the skeleton and the index of the MOTION line."""
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip() != "HIERARCHY":
        raise MocapFormatError(path, "expected 'HIERARCHY' on the first line", i + 1)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_parents: list[int] = []
    end_offsets: list[list[float]] = []
    # stack of (kind, index): kind "joint" or "end"; pending is the node opened but not yet "{"
    stack: list[tuple[str, int]] = []
    pending: tuple[str, int] | None = None
    seen_root = False
    i += 1
    while i < len(lines):
        line_no = i + 1
        parts = lines[i].split()
        i += 1
        if not parts:
            continue
        key = parts[0]
        if key in ("ROOT", "JOINT"):
            if pending is not None:
                raise MocapFormatError(path, f"expected '{{' before {key}", line_no)
            if key == "ROOT" and (seen_root or stack):
                raise MocapFormatError(path, "only one ROOT is supported", line_no)
            if key == "JOINT" and not stack:
                raise MocapFormatError(path, "JOINT outside of any ROOT", line_no)
            if key == "JOINT" and stack[-1][0] != "joint":
                raise MocapFormatError(path, "JOINT inside an End Site", line_no)
            name = " ".join(parts[1:])
            if not name:
                raise MocapFormatError(path, f"{key} without a name", line_no)
            if name in names:
                raise MocapFormatError(path, f"duplicate joint name {name!r}", line_no)
            seen_root = True
            parents.append(stack[-1][1] if stack else -1)
            names.append(name)
            offsets.append([])
            channels.append(())
            pending = ("joint", len(names) - 1)
        elif key == "End":
            if len(parts) < 2 or parts[1] != "Site" or not stack or stack[-1][0] != "joint":
                raise MocapFormatError(path, "malformed End Site", line_no)
            end_parents.append(stack[-1][1])
            end_offsets.append([])
            pending = ("end", len(end_parents) - 1)
        elif key == "{":
            if pending is None:
                raise MocapFormatError(path, "unexpected '{'", line_no)
            stack.append(pending)
            pending = None
        elif key == "}":
            if not stack:
                raise MocapFormatError(path, "unbalanced '}'", line_no)
            kind, idx = stack.pop()
            target = offsets[idx] if kind == "joint" else end_offsets[idx]
            if not target:
                raise MocapFormatError(path, "joint without OFFSET", line_no)
        elif key == "OFFSET":
            if not stack:
                raise MocapFormatError(path, "OFFSET outside of a joint", line_no)
            kind, idx = stack[-1]
            vec = _floats(parts[1:], 3, path, line_no, "OFFSET")
            (offsets if kind == "joint" else end_offsets)[idx] = vec
        elif key == "CHANNELS":
            if not stack or stack[-1][0] != "joint":
                raise MocapFormatError(path, "CHANNELS outside of a joint", line_no)
            try:
                n = int(parts[1])
            except (IndexError, ValueError):
                raise MocapFormatError(path, "CHANNELS needs a count", line_no) from None
            chans = tuple(parts[2:])
            if len(chans) != n:
                raise MocapFormatError(
                    path, f"CHANNELS says {n} but lists {len(chans)} names", line_no
                )
            bad = [c for c in chans if c not in VALID_CHANNELS]
            if bad or len(set(chans)) != n:
                raise MocapFormatError(path, f"bad channel names {' '.join(chans)}", line_no)
            if 0 < sum(c in POSITION_CHANNELS for c in chans) < 3:
                raise MocapFormatError(
                    path, "a joint needs all three position channels or none", line_no
                )
            channels[stack[-1][1]] = chans
        elif key == "MOTION":
            if stack or pending is not None:
                raise MocapFormatError(path, "MOTION before the hierarchy is closed", line_no)
            if not names:
                raise MocapFormatError(path, "no ROOT joint in the hierarchy", line_no)
            try:
                skeleton = Skeleton(names, parents, offsets, channels, end_parents, end_offsets)
            except ValueError as exc:
                raise MocapFormatError(path, str(exc), line_no) from None
            return skeleton, i - 1
        else:
            raise MocapFormatError(path, f"unexpected {key!r} in the hierarchy", line_no)
    raise MocapFormatError(path, "missing MOTION section", len(lines))


def _floats(tokens: list[str], n: int, path: str | Path | None, line_no: int, what: str) -> list:
    if len(tokens) != n:
        raise MocapFormatError(path, f"{what} needs {n} numbers, got {len(tokens)}", line_no)
    try:
        vals = [float(t) for t in tokens]
    except ValueError:
        raise MocapFormatError(path, f"{what} has a non-numeric value", line_no) from None
    if not np.all(np.isfinite(vals)):
        raise MocapFormatError(path, f"{what} has a non-finite value", line_no)
    if max(abs(v) for v in vals) > MAX_POSITION:
        raise MocapFormatError(path, f"{what} is beyond +-{MAX_POSITION:g} file units", line_no)
    return vals


def _header_value(lines: list[str], i: int, prefix: str, path: str | Path | None) -> str:
    if i >= len(lines) or not lines[i].strip().startswith(prefix):
        raise MocapFormatError(path, f"expected '{prefix}' after MOTION", i + 1)
    return lines[i].split(":", 1)[1].strip()


def _parse_motion(
    lines: list[str], motion_line: int, skeleton: Skeleton, path: str | Path | None
) -> tuple[np.ndarray, float]:
    n_channels = skeleton.n_channels
    i = motion_line + 1
    frames_text = _header_value(lines, i, "Frames:", path)
    try:
        declared = int(frames_text)
    except ValueError:
        raise MocapFormatError(path, f"bad frame count {frames_text[:30]!r}", i + 1) from None
    if declared < 0:
        raise MocapFormatError(path, f"negative frame count {declared}", i + 1)
    if declared == 0:
        raise MocapFormatError(path, "no frames (Frames: 0): a motion needs at least one", i + 1)
    time_text = _header_value(lines, i + 1, "Frame Time:", path)
    try:
        frame_time = float(time_text)
    except ValueError:
        raise MocapFormatError(path, f"bad frame time {time_text[:30]!r}", i + 2) from None
    if not (MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME):  # NaN fails too
        raise MocapFormatError(
            path,
            f"frame time {frame_time:g} s is outside [{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] s",
            i + 2,
        )
    first = i + 2  # index of the first data line
    data_lines = lines[first:]
    while data_lines and not data_lines[-1].strip():
        data_lines.pop()
    rows = len(data_lines)
    if rows != declared:
        raise MocapFormatError(
            path, f"header says {declared} frames but the file has {rows} rows", i + 1
        )
    if n_channels == 0:
        return np.zeros((rows, 0)), fps_from_frame_time(frame_time)
    try:
        flat = np.array(" ".join(data_lines).split(), dtype=np.float64)
    except ValueError:
        flat = None
    if flat is None or flat.size != rows * n_channels:
        _locate_bad_row(data_lines, first, n_channels, path)
    values = flat.reshape(rows, n_channels)
    check_finite(values, path, first + 1)
    check_channel_range(values, skeleton, path, first + 1)
    return values, fps_from_frame_time(frame_time)


def fps_from_frame_time(frame_time: float) -> float:
    """Frame rate from a BVH frame time, snapped to a whole number when it is one to 1e-3
    (files write 0.008333 for 120 fps)."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) / nearest < 1e-3 else fps


def _locate_bad_row(
    data_lines: list[str], first: int, n_channels: int, path: str | Path | None
) -> None:
    """Slow path, only on error: find the first row that is too short, too long or not numeric."""
    for k, line in enumerate(data_lines):
        tokens = line.split()
        if len(tokens) != n_channels:
            raise MocapFormatError(
                path, f"frame {k} has {len(tokens)} values, expected {n_channels}", first + k + 1
            )
        for t in tokens:
            try:
                float(t)
            except ValueError:
                raise MocapFormatError(
                    path, f"frame {k} has a non-numeric value {t[:20]!r}", first + k + 1
                ) from None
    raise MocapFormatError(path, "malformed motion data", first + 1)  # pragma: no cover


#: tabs of indentation at most: deeper joints are indented like this level, so a chain of
#: thousands of joints does not write a file quadratic in its depth (indentation is cosmetic)
MAX_INDENT = 32


def format_bvh(motion: Motion, precision: int = 6) -> str:
    """BVH text of a motion (tabs for indentation, like most exporters)."""
    sk = motion.skeleton
    out: list[str] = ["HIERARCHY"]
    children: dict[int, list[int]] = {j: [] for j in range(sk.n_joints)}
    for j, p in enumerate(sk.parents):
        if p >= 0:
            children[int(p)].append(j)
    ends: dict[int, list[int]] = {j: [] for j in range(sk.n_joints)}
    for e, p in enumerate(sk.end_parents):
        ends[int(p)].append(e)

    def vec(v: np.ndarray) -> str:
        return " ".join(f"{x:.{precision}f}" for x in v)

    # depth-first with an explicit stack (a deep chain must not hit the recursion limit):
    # (joint, depth, opened) -- a joint is written when first popped, closed when popped again
    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    while stack:
        j, depth, opened = stack.pop()
        pad = "\t" * min(depth, MAX_INDENT)
        if opened:
            for e in ends[j]:
                out.append(f"{pad}\tEnd Site")
                out.append(f"{pad}\t{{")
                out.append(f"{pad}\t\tOFFSET {vec(sk.end_offsets[e])}")
                out.append(f"{pad}\t}}")
            out.append(f"{pad}}}")
            continue
        out.append(f"{pad}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {vec(sk.offsets[j])}")
        chans = sk.channels[j]
        out.append(f"{pad}\tCHANNELS {len(chans)}{''.join(' ' + c for c in chans)}")
        stack.append((j, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[j]))
    out += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    buf = io.StringIO()
    buf.write("\n".join(out) + "\n")
    if motion.n_frames:
        np.savetxt(buf, motion.values, fmt=f"%.{precision}f", delimiter=" ")
    return buf.getvalue()


def write_bvh(path: str | Path, motion: Motion, precision: int = 6) -> Path:
    """Write a motion as BVH, atomically. Returns the path. A motion :func:`read_bvh` would
    refuse (non-finite or out-of-range values, a frame rate outside the bounds) is refused
    before anything is written."""
    if not np.all(np.isfinite(motion.values)):
        raise MocapFormatError(path, "refusing to write non-finite channel values")
    frame_time = float(f"{1.0 / motion.fps:.8f}")  # as format_bvh writes it
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise MocapFormatError(
            path,
            f"refusing to write {motion.fps:g} fps: a BVH frame time must be in "
            f"[{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] s",
        )
    try:
        check_channel_range(motion.values, motion.skeleton, None, None)
    except MocapFormatError as exc:
        detail = str(exc).removeprefix("<input>: ")
        raise MocapFormatError(path, f"refusing to write: {detail}") from None
    atomic_write_text(path, format_bvh(motion, precision))
    return Path(path)
