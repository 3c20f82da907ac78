"""Atomic file writes: write to a temporary name in the same folder, then rename over the target.

A write's temporary file is ``.NAME.XXXXXXXX.tmp`` next to the target ``NAME`` (with the
target's suffix after it, ``.tmp.mp4``, for a path handed to another program); a write that
fails removes its own. One killed outright (SIGKILL, power loss) leaves it behind: every later
write of that target removes those nobody has touched for :data:`STALE_AFTER_S` seconds, and
:func:`remove_stale_temps` removes them all (``--resume`` does, as the one writer of its
checkpoint).

An ``OSError`` of creating the folders, writing or renaming (read-only file system, disk full,
no permission, a parent that is a file) is raised as :class:`~affectmotion.errors.OutputError`
naming the path and the reason, and nothing partial is left behind. Commands make their output
folders with :func:`ensure_dir`, which reports the same way.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from affectmotion.errors import OutputError

#: A temporary file untouched this long (seconds) belongs to no running write.
STALE_AFTER_S = 600.0

_REASONS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large for the file system",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EISDIR: "it is a folder",
    errno.ENAMETOOLONG: "file name too long",
    errno.ENOENT: "no such folder",
    errno.EIO: "input/output error",
}


def _blocking_file(path: Path) -> Path | None:
    """The first of ``path`` and its parents that exists and is not a folder."""
    for p in (path, *path.parents):
        with contextlib.suppress(OSError):
            if p.exists() and not p.is_dir():
                return p
    return None


def output_error(path: str | Path, exc: OSError) -> OutputError:
    """``exc`` (raised writing ``path`` or making its folder) as a one-line OutputError."""
    path = Path(path)
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        blocker = _blocking_file(path)
        if blocker is not None:
            what = "it is a file" if blocker == path else f"{blocker} is a file"
            return OutputError(f"{path}: cannot write: {what}, not a folder")
    reason = _REASONS.get(exc.errno or 0) or exc.strerror or str(exc)
    return OutputError(f"{path}: cannot write: {reason}")


def ensure_dir(folder: str | Path) -> Path:
    """Make ``folder`` and its parents (if missing) and return it; OutputError if impossible."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(folder, exc) from None
    return folder


def _temp_pattern(path: Path) -> re.Pattern[str]:
    # mkstemp's random part: 8 characters of [a-z0-9_]
    return re.compile(rf"^\.{re.escape(path.name)}\.[a-z0-9_]{{8}}\.tmp(\.[^.]+)?$")


def stale_temps(path: str | Path, min_age_s: float = 0.0) -> list[Path]:
    """Temporary files of writes of ``path`` (see the module docstring) untouched for at least
    ``min_age_s`` seconds, oldest first."""
    path = Path(path)
    pattern = _temp_pattern(path)
    now = time.time()
    found: list[tuple[float, Path]] = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(path.parent):
            if not pattern.match(entry.name):
                continue
            with contextlib.suppress(OSError):
                mtime = entry.stat(follow_symlinks=False).st_mtime
                if entry.is_file(follow_symlinks=False) and now - mtime >= min_age_s:
                    found.append((mtime, Path(entry.path)))
    return [p for _, p in sorted(found)]


def remove_stale_temps(path: str | Path, min_age_s: float = 0.0) -> list[Path]:
    """Remove the temporary files that interrupted writes of ``path`` left (those untouched for
    ``min_age_s`` seconds; 0: all, for the one writer of ``path``); returns those removed."""
    removed = []
    for p in stale_temps(path, min_age_s):
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed


def _remove_folders(created: list[Path]) -> None:
    """Remove the folders a failed write made (deepest first), if still empty."""
    for folder in created:
        with contextlib.suppress(OSError):
            folder.rmdir()


def _new_temp(path: Path, suffix: str) -> tuple[int, str, list[Path]]:
    """A temporary file next to ``path``, and the folders made for it (deepest first)."""
    created = []
    for folder in (path.parent, *path.parent.parents):
        if os.path.lexists(folder):
            break
        created.append(folder)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path, STALE_AFTER_S)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
    except OSError as exc:
        _remove_folders(created)
        raise output_error(path, exc) from None
    return fd, tmp, created


def _is_write_error(exc: OSError, tmp: str) -> bool:
    """An error of writing the temporary file, not of something the caller read meanwhile."""
    return exc.filename is None or os.fspath(exc.filename) == tmp


@contextlib.contextmanager
def _replacing(path: Path, suffix: str) -> Iterator[tuple[int, str]]:
    """A temporary file next to ``path`` (its descriptor and name), renamed over ``path`` when
    the block succeeds, else deleted with any folder made for it; write errors raise
    OutputError naming ``path``."""
    fd, tmp, created = _new_temp(path, suffix)
    done = False
    try:
        yield fd, tmp
        os.replace(tmp, path)
        done = True
    except OSError as exc:
        if not _is_write_error(exc, tmp):
            raise
        raise output_error(path, exc) from None
    finally:
        if not done:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            _remove_folders(created)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it to ``path``, else delete it.
    Write errors (disk full, read-only, ...) are raised as OutputError naming ``path``."""
    binary = "b" in mode
    with (
        _replacing(Path(path), ".tmp") as (fd, _),
        os.fdopen(fd, mode, encoding=None if binary else encoding) as f,
    ):
        yield f
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` with its suffix (for a program that writes a file by
    name, e.g. ffmpeg), renamed over ``path`` when the block succeeds, else deleted."""
    path = Path(path)
    with _replacing(path, ".tmp" + path.suffix) as (fd, tmp):
        os.close(fd)
        yield Path(tmp)


def check_writable(path: str | Path) -> Path:
    """Make sure a file ``path`` can be created (a temporary file of one block written there and
    removed, with the folders made for it), before a long run that writes it later; OutputError
    naming it if not (a read-only or already full disk). A run that then fails leaves no empty
    output folder behind."""
    path = Path(path)
    fd, tmp, created = _new_temp(path, ".tmp")
    failed: OSError | None = None
    try:
        os.write(fd, b"\0" * 4096)
        os.fsync(fd)
    except OSError as exc:
        failed = exc
    finally:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_folders(created)
    if failed is not None:
        raise output_error(path, failed)
    return path


def append_text(path: str | Path, text: str) -> None:
    """Append ``text`` to ``path`` (a log: not atomic); errors as OutputError naming it."""
    path = Path(path)
    ensure_dir(path.parent)
    try:
        with path.open("a", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        raise output_error(path, exc) from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w") as f:
        f.write(text)
