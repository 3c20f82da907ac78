"""Affect labels for study clips: a label CSV, or the affect annotation implied by file names.

Label CSV format (read by :func:`affectmotion.corpus.labels.read_label_rows`: header required,
one clip per row, paths relative to the CSV's folder, a ``zone`` column may stand for the
values)::

    path,valence,arousal[,source_kind][,extra columns...]

``source_kind`` (alias ``source`` or ``kind``) is ``recorded`` or ``generated``. Without a CSV
row, a clip's label comes from its file name: Bandai style names (``dataset-1_walk_happy_001``)
via the corpus's editable affect annotation table, or a zone code such as ``HVLA``
in the name (MoDa files). The ratings-as-labels file is written in the corpus loader's user
manifest format, ``path,valence,arousal``.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from affectmotion.affect import zone_centre
from affectmotion.apps.study.manifest import SOURCE_KINDS
from affectmotion.atomic import atomic_write_text
from affectmotion.corpus import read_annotation
from affectmotion.corpus.builtin import BANDAI_NAME
from affectmotion.corpus.labels import read_label_rows
from affectmotion.errors import ConfigError

_ZONE_RE = re.compile(r"(?:^|[_\-. ])([HNL]V[HNL]A)(?=$|[_\-. ])")
_KIND_COLUMNS = ("source_kind", "source", "kind")


@dataclass(frozen=True)
class ClipLabel:
    """The affect label of one clip, as given by a label CSV row or a file name."""

    valence: float | None
    arousal: float | None
    source_kind: str | None = None
    extra: dict[str, str] = field(default_factory=dict)


def affect_from_name(
    path: str | Path, annotation: dict[str, tuple[float, float]] | None = None
) -> tuple[float, float] | None:
    """(valence, arousal) implied by a clip's file name, or None if the name carries no label.

    Bandai names (``dataset-1_walk_happy_001``) use the corpus's affect annotation table
    (``annotation``, default :func:`affectmotion.corpus.read_annotation`); any other name with
    a zone code (``AV_StraightWalk_Mered_HVLA``) gets the centre of that zone.
    """
    stem = Path(path).stem
    m = BANDAI_NAME.match(stem)
    if m:
        table = annotation if annotation is not None else read_annotation()
        return table.get(m["style"])
    m = _ZONE_RE.search(stem)
    if m:
        return zone_centre(m.group(1))
    return None


def read_label_csv(path: str | Path) -> dict[Path, ClipLabel]:
    """Read a label CSV; keys are resolved clip paths (relative paths from the CSV's folder)."""
    path = Path(path)
    out: dict[Path, ClipLabel] = {}
    for row in read_label_rows(path):
        where = f"{path}:{row.line}"
        extra = dict(row.extra)
        kind_col = next((c for c in _KIND_COLUMNS if c in extra), None)
        kind = None
        if kind_col is not None:
            kind = extra.pop(kind_col).lower() or None
            if kind is not None and kind not in SOURCE_KINDS:
                raise ConfigError(
                    f"{where}: {kind_col} {kind!r} is not one of {', '.join(SOURCE_KINDS)}"
                )
        clip_path = Path(row.file)
        if not clip_path.is_absolute():
            clip_path = path.parent / clip_path
        key = clip_path.resolve()
        if key in out:
            raise ConfigError(f"{where}: {row.file} is listed twice")
        out[key] = ClipLabel(row.valence, row.arousal, kind, extra)
    return out


def write_label_csv(path: str | Path, rows: Iterable[tuple[str, float, float]]) -> Path:
    """Write ``path,valence,arousal`` rows (the corpus loader's user-manifest format) atomically."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["path", "valence", "arousal"])
    for clip, valence, arousal in rows:
        writer.writerow([clip, f"{valence:.6g}", f"{arousal:.6g}"])
    atomic_write_text(path, buf.getvalue())
    return Path(path)
