"""A user's own corpus: a CSV manifest with columns ``path,valence,arousal[,extra labels...]``.

Paths are relative to the manifest's folder. BVH files and position CSVs (with a ``.skel`` file
beside them, or named in an optional ``skeleton`` column) are accepted; an empty valence/arousal
cell means the clip has no affect label. Extra columns become labels (numbers where they parse).
"""

from __future__ import annotations

import csv
from pathlib import Path

from tqdm import tqdm

from affectmotion.corpus.clip import Clip
from affectmotion.errors import AffectMotionError, ConfigError
from affectmotion.mocap.files import read_motion
from affectmotion.mocap.resample import resample

REQUIRED = ("path", "valence", "arousal")


def _number(text: str | None, manifest: Path, line: int, column: str) -> float | None:
    if text is None or not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{manifest}:{line}: {column} must be a number, got {text!r}") from None
    if value != value or abs(value) == float("inf"):
        raise ConfigError(f"{manifest}:{line}: {column} must be finite, got {text!r}")
    return value


def load_manifest(path: str | Path, fps: float | None = 30.0, progress: bool = False) -> list[Clip]:
    """Read every clip a manifest lists, resampled to ``fps``."""
    manifest = Path(path)
    try:
        text = manifest.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{manifest}: cannot read the manifest ({exc})") from None
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ConfigError(f"{manifest}:1: header must include {', '.join(missing)}")
    reader.fieldnames = header
    rows = list(enumerate(reader, start=2))
    clips = []
    for line, row in tqdm(rows, "reading", disable=not progress):
        rel = (row.get("path") or "").strip()
        if not rel:
            raise ConfigError(f"{manifest}:{line}: empty path")
        file = (manifest.parent / rel).resolve()
        if not file.is_file():
            raise ConfigError(f"{manifest}:{line}: no such file {file}")
        labels: dict[str, float | str | None] = {
            "valence": _number(row.get("valence"), manifest, line, "valence"),
            "arousal": _number(row.get("arousal"), manifest, line, "arousal"),
        }
        if (labels["valence"] is None) != (labels["arousal"] is None):
            raise ConfigError(f"{manifest}:{line}: give both valence and arousal, or neither")
        for key, value in row.items():
            if key in (*REQUIRED, "skeleton") or key is None:
                continue
            value = (value or "").strip()
            try:
                labels[key] = float(value)
            except ValueError:
                labels[key] = value
        skel = (row.get("skeleton") or "").strip()
        try:
            motion = read_motion(file, manifest.parent / skel if skel else None)
        except AffectMotionError as exc:
            raise ConfigError(f"{manifest}:{line}: {exc}") from None
        group = str(labels.get("group") or file.stem)
        clips.append(Clip(resample(motion, fps), labels, file.stem, group))
    return clips
