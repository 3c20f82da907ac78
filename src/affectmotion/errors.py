"""The project's exception family: errors a user can cause, with messages that name the culprit."""

from __future__ import annotations

from pathlib import Path


class AffectMotionError(Exception):
    """Base class for every error a user can cause (bad file, bad argument, foreign checkpoint)."""


class MocapFormatError(AffectMotionError):
    """A motion file is malformed; the message names the file and, where known, the line."""

    def __init__(self, path: str | Path | None, message: str, line: int | None = None) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        where = self.path or "<input>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")


class CheckpointError(AffectMotionError):
    """A file is not a checkpoint of this project, or of an unsupported format version."""


class ConfigError(AffectMotionError):
    """A bad option, config file value or argument."""


class DataNotFoundError(AffectMotionError):
    """A corpus or data root could not be found."""


class OutputError(AffectMotionError):
    """An output file or folder cannot be written (read-only, disk full, a parent that is a
    file, no permission); the message names the path and the reason."""
