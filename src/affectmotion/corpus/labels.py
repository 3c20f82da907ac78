"""Label CSVs: the affect (valence, arousal) of motion files, one file per row.

The one reader of such files (``affectmotion evaluate --labels``, the study's label CSV)::

    file,valence,arousal[,zone][,extra columns...]

The file column may be called ``file``, ``path`` or ``name``; header names are matched in any
case. A row gives valence and arousal as numbers, or a ``zone`` code such as ``HVLA`` (meaning
the zone's centre) with those cells empty; with neither, the file has no affect label. Other
columns are kept as text. Blank lines and lines starting with ``#`` are skipped; every error
names the file and line.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from affectmotion.affect import zone_centre
from affectmotion.errors import ConfigError, DataNotFoundError

#: names the file column may have, in order of preference
FILE_COLUMNS = ("file", "path", "name")
T = TypeVar("T")


@dataclass(frozen=True)
class LabelRow:
    """One row of a label CSV: the file as written, its affect (None where not given) and the
    other columns (header name as written -> stripped text)."""

    line: int
    file: str
    valence: float | None
    arousal: float | None
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def affect(self) -> tuple[float, float] | None:
        """``(valence, arousal)`` when the row gives both, else None."""
        if self.valence is None or self.arousal is None:
            return None
        return self.valence, self.arousal


@dataclass(frozen=True)
class _Columns:
    file: int
    valence: int | None
    arousal: int | None
    zone: int | None
    extra: dict[int, str]


def _columns(path: Path, line: int, header: list[str]) -> _Columns:
    lower = [h.lower() for h in header]

    def find(name: str) -> int | None:
        return lower.index(name) if name in lower else None

    file = next((lower.index(c) for c in FILE_COLUMNS if c in lower), None)
    if file is None:
        raise ConfigError(
            f"{path}:{line}: the header needs a file column ({', '.join(FILE_COLUMNS)}), "
            f"got {header!r}"
        )
    valence, arousal, zone = find("valence"), find("arousal"), find("zone")
    if (valence is None or arousal is None) and zone is None:
        raise ConfigError(
            f"{path}:{line}: the header needs valence and arousal columns, or a zone column, "
            f"got {header!r}"
        )
    known = {file, valence, arousal, zone}
    extra = {i: h for i, h in enumerate(header) if i not in known and h}
    return _Columns(file, valence, arousal, zone, extra)


def finite_number(text: str, what: str) -> float:
    """``text`` as a finite float; else a ConfigError ``"<what> '<text>' is not a (finite)
    number"`` (``what`` names the place, e.g. ``"labels.csv:3: valence"``)."""
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{what} {text!r} is not a finite number")
    return value


def _number(text: str, where: str, column: str) -> float | None:
    text = text.strip()
    return finite_number(text, f"{where}: {column}") if text else None


def _row(path: Path, line: int, header: list[str], cols: _Columns, cells: list[str]) -> LabelRow:
    where = f"{path}:{line}"
    if any(c.strip() for c in cells[len(header) :]):
        raise ConfigError(f"{where}: more fields than the header has")
    cells = [*cells, *[""] * (len(header) - len(cells))]
    file = cells[cols.file].strip()
    if not file:
        raise ConfigError(f"{where}: empty {header[cols.file].lower()}")
    v = None if cols.valence is None else _number(cells[cols.valence], where, "valence")
    a = None if cols.arousal is None else _number(cells[cols.arousal], where, "arousal")
    zone = "" if cols.zone is None else cells[cols.zone].strip()
    if v is None and a is None and zone:
        try:
            v, a = zone_centre(zone.upper())
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    extra = {name: cells[i].strip() for i, name in cols.extra.items()}
    return LabelRow(line, file, v, a, extra)


def read_label_rows(path: str | Path) -> list[LabelRow]:
    """Every row of a label CSV, in file order (a file listed twice is an error)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DataNotFoundError(f"{path}: label file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the label file ({exc})") from None
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    cols: _Columns | None = None
    rows: list[LabelRow] = []
    seen: set[str] = set()
    for cells in reader:
        if not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = [c.strip() for c in cells]
            cols = _columns(path, reader.line_num, header)
            continue
        assert cols is not None
        row = _row(path, reader.line_num, header, cols, cells)
        if row.file in seen:
            raise ConfigError(f"{path}:{row.line}: {row.file} is listed twice")
        seen.add(row.file)
        rows.append(row)
    if header is None:
        raise ConfigError(f"{path}:1: no header (expected e.g. file,valence,arousal)")
    return rows


def read_labels(path: str | Path) -> dict[str, tuple[float, float]]:
    """``file as written -> (valence, arousal)`` from a label CSV in which every row has an
    affect label (values or a zone)."""
    out: dict[str, tuple[float, float]] = {}
    for row in read_label_rows(path):
        if row.affect is None:
            raise ConfigError(
                f"{path}:{row.line}: {row.file} has no affect label (give valence and arousal, "
                "or a zone)"
            )
        out[row.file] = row.affect
    return out


def label_for(file: Path, labels: Mapping[str, T], base: Path | None = None) -> T | None:
    """The entry of ``labels`` (keyed by file as written) for ``file``: by its path as given,
    its path relative to ``base`` (the label file's folder), its name, or its stem."""
    candidates = [str(file), file.name, file.stem]
    if base is not None:
        with contextlib.suppress(ValueError):
            candidates.insert(1, str(file.resolve().relative_to(base.resolve())))
    for c in candidates:
        if c in labels:
            return labels[c]
    return None
