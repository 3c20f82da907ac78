"""The study manifest: which clips a study shows, under which neutral ids, with which affect labels.

A study directory holds ``manifest.json`` and ``media/`` (one video per clip, named ``clip_XXXX``).
The manifest records for each clip its id, its video file, whether it was recorded or generated,
its commanded (generated) or annotated (recorded) valence/arousal and its original path. Only
the clip id and the video are ever shown to participants.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from affectmotion.atomic import atomic_write_text
from affectmotion.errors import ConfigError, DataNotFoundError

FORMAT = "affectmotion-study"
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
MEDIA_DIR = "media"
SOURCE_KINDS = ("recorded", "generated")
VIDEO_SUFFIXES = (".mp4", ".gif")
CLIP_ID_RE = re.compile(r"^clip_[0-9]{4,8}$")


@dataclass(frozen=True)
class StudyClip:
    """One clip of a study. ``valence``/``arousal`` are None for a clip without affect label."""

    clip_id: str
    video: str
    source_kind: str
    valence: float | None
    arousal: float | None
    original_path: str
    labels: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.clip_id,
            "video": self.video,
            "source_kind": self.source_kind,
            "valence": self.valence,
            "arousal": self.arousal,
            "original_path": self.original_path,
            "labels": dict(self.labels),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "manifest") -> StudyClip:
        try:
            clip = cls(
                clip_id=str(d["id"]),
                video=str(d["video"]),
                source_kind=str(d["source_kind"]),
                valence=_opt_float(d.get("valence")),
                arousal=_opt_float(d.get("arousal")),
                original_path=str(d.get("original_path", "")),
                labels=dict(d.get("labels") or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: malformed clip entry {d!r}: {exc}") from exc
        if not CLIP_ID_RE.match(clip.clip_id):
            raise ConfigError(f"{where}: clip id {clip.clip_id!r} is not of the form clip_NNNN")
        if clip.source_kind not in SOURCE_KINDS:
            raise ConfigError(
                f"{where}: clip {clip.clip_id}: source_kind {clip.source_kind!r} is not one of "
                f"{', '.join(SOURCE_KINDS)}"
            )
        video = Path(clip.video)
        if video.name != clip.video or video.suffix.lower() not in VIDEO_SUFFIXES:
            raise ConfigError(
                f"{where}: clip {clip.clip_id}: video {clip.video!r} must be a bare .mp4/.gif "
                f"file name inside {MEDIA_DIR}/"
            )
        return clip


def _opt_float(value: Any) -> float | None:
    if value is None:
        return None
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"not a finite number: {value!r}")
    return out


@dataclass
class StudyManifest:
    """All clips of a study plus free-form metadata (creation time, seed, renderer settings)."""

    clips: list[StudyClip]
    meta: dict[str, Any] = field(default_factory=dict)

    def by_id(self) -> dict[str, StudyClip]:
        return {c.clip_id: c for c in self.clips}

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "meta": dict(self.meta),
            "clips": [c.to_dict() for c in self.clips],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "manifest") -> StudyManifest:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ConfigError(f"{where}: not an affectmotion study manifest")
        if d.get("version") != FORMAT_VERSION:
            raise ConfigError(
                f"{where}: manifest version {d.get('version')!r} is not supported "
                f"(expected {FORMAT_VERSION})"
            )
        clips = [StudyClip.from_dict(c, where) for c in d.get("clips", [])]
        ids = [c.clip_id for c in clips]
        if len(set(ids)) != len(ids):
            raise ConfigError(f"{where}: duplicate clip ids")
        videos = [c.video for c in clips]
        if len(set(videos)) != len(videos):
            raise ConfigError(f"{where}: two clips share one video file")
        return cls(clips=clips, meta=dict(d.get("meta") or {}))


def manifest_path(study_dir: str | Path) -> Path:
    return Path(study_dir) / MANIFEST_NAME


def save_manifest(study_dir: str | Path, manifest: StudyManifest) -> Path:
    """Write ``STUDY_DIR/manifest.json`` atomically and return its path."""
    path = manifest_path(study_dir)
    atomic_write_text(path, json.dumps(manifest.to_dict(), indent=2) + "\n")
    return path


def load_manifest(study_dir: str | Path) -> StudyManifest:
    """Read and validate a study directory's manifest; every video must exist in ``media/``."""
    study_dir = Path(study_dir)
    path = manifest_path(study_dir)
    if not path.is_file():
        raise DataNotFoundError(
            f"{study_dir}: no {MANIFEST_NAME} (run `affectmotion study prepare`)"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read manifest: {exc}") from exc
    manifest = StudyManifest.from_dict(data, str(path))
    for clip in manifest.clips:
        if not (study_dir / MEDIA_DIR / clip.video).is_file():
            raise DataNotFoundError(f"{path}: video {MEDIA_DIR}/{clip.video} is missing")
    return manifest
