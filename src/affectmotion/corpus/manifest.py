"""A user's own corpus: a CSV manifest with columns ``path,valence,arousal[,extra labels...]``.

Paths are relative to the manifest's folder. BVH files and position CSVs (with a ``.skel`` file
beside them, or named in an optional ``skeleton`` column) are accepted; an empty valence/arousal
cell means the clip has no affect label. Extra columns become labels (numbers where they parse).

Strict by default: valence and arousal lie in ``[-AFFECT_RANGE, AFFECT_RANGE]``; a file (or
skeleton) must lie inside the manifest's folder once resolved (no ``../``, no absolute path
elsewhere, no symlink out) unless ``allow_outside``; a file listed twice is refused unless
``allow_duplicates``.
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
#: Valence and arousal a manifest may give: the paper's [-1, 1] with room for exaggeration.
AFFECT_RANGE = 3.0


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


def _affect(text: str | None, manifest: Path, line: int, column: str) -> float | None:
    value = _number(text, manifest, line, column)
    if value is not None and not -AFFECT_RANGE <= value <= AFFECT_RANGE:
        raise ConfigError(
            f"{manifest}:{line}: {column} {text.strip()} is outside the allowed range "
            f"[-{AFFECT_RANGE:g}, {AFFECT_RANGE:g}]"
        )
    return value


def _inside(file: Path, folder: Path, manifest: Path, line: int, what: str) -> None:
    if not file.is_relative_to(folder):
        raise ConfigError(
            f"{manifest}:{line}: {what} {file} is outside the manifest's folder {folder}; "
            "list files inside it (or pass --allow-outside-paths to train, data corpus, vet-seeds)"
        )


def load_manifest(
    path: str | Path,
    fps: float | None = 30.0,
    progress: bool = False,
    *,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> list[Clip]:
    """Read every clip a manifest lists, resampled to ``fps``. Files outside the manifest's
    folder need ``allow_outside``, a file listed twice ``allow_duplicates``."""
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
    folder = manifest.parent.resolve()
    seen: dict[Path, int] = {}
    entries = []  # every row is checked before any file is read
    for line, row in enumerate(reader, start=2):
        entry = _entry(manifest, folder, line, row, allow_outside)
        file = entry[0]
        if file in seen and not allow_duplicates:
            raise ConfigError(
                f"{manifest}:{line}: {file} is listed twice (first on line {seen[file]}); "
                "list each file once (or pass --allow-duplicates to train, data corpus, vet-seeds)"
            )
        seen.setdefault(file, line)
        entries.append((line, *entry))
    clips = []
    for line, file, skel_file, labels in tqdm(entries, "reading", disable=not progress):
        try:
            motion = read_motion(file, skel_file)
        except AffectMotionError as exc:
            raise ConfigError(f"{manifest}:{line}: {exc}") from None
        group = str(labels.get("group") or file.stem)
        clips.append(Clip(resample(motion, fps), labels, file.stem, group))
    return clips


def _entry(
    manifest: Path, folder: Path, line: int, row: dict[str, str | None], allow_outside: bool
) -> tuple[Path, Path | None, dict[str, float | str | None]]:
    """One row checked: its file, its skeleton file (or None) and its labels."""
    rel = (row.get("path") or "").strip()
    if not rel:
        raise ConfigError(f"{manifest}:{line}: empty path")
    file = (manifest.parent / rel).resolve()
    if not allow_outside:
        _inside(file, folder, manifest, line, "file")
    if not file.is_file():
        raise ConfigError(f"{manifest}:{line}: no such file {file}")
    labels: dict[str, float | str | None] = {
        "valence": _affect(row.get("valence"), manifest, line, "valence"),
        "arousal": _affect(row.get("arousal"), manifest, line, "arousal"),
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
    skel_file = (manifest.parent / skel).resolve() if skel else None
    if skel_file is not None and not allow_outside:
        _inside(skel_file, folder, manifest, line, "skeleton")
    return file, skel_file, labels
