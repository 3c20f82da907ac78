"""The editable affect annotation of named styles (``affectmotion/data/affect_annotation.csv``)."""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

from affectmotion.errors import ConfigError


def default_annotation_path() -> Path:
    return Path(str(resources.files("affectmotion") / "data" / "affect_annotation.csv"))


def read_annotation(path: str | Path | None = None) -> dict[str, tuple[float, float]]:
    """Style name -> (valence, arousal). Lines starting with ``#`` are comments."""
    path = Path(path) if path is not None else default_annotation_path()
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the affect annotation ({exc.strerror})") from None
    rows = csv.DictReader([ln for ln in lines if not ln.lstrip().startswith("#")])
    table: dict[str, tuple[float, float]] = {}
    for k, row in enumerate(rows, start=2):
        try:
            table[row["style"].strip()] = (float(row["valence"]), float(row["arousal"]))
        except (KeyError, TypeError, ValueError, AttributeError):
            raise ConfigError(
                f"{path}: row {k} needs style, valence and arousal (numbers)"
            ) from None
    return table
