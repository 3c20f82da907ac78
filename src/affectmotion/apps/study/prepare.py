"""Build a study directory: render every clip to a video under a neutral id, write the manifest.

Video names (``clip_XXXX.mp4``) are drawn at random, so neither the name nor the order of the
files tells a participant (or anyone looking at the served URLs) which clips are generated.
Videos are rendered without a title: the original file name never reaches the video.

The study compares recorded with generated motion, so every clip's source kind must be known;
it is never guessed from a name or a mark inside the file (marks do not survive copying,
converting or re-exporting a file). In this order: the label CSV's ``source_kind`` column;
the group the clip was given in (``study prepare --recorded DIR`` / ``--generated DIR``:
:func:`with_kinds`); ``default_kind`` (``--kind``) for the rest; a clip inside the shared data
root (:func:`affectmotion.paths.find_data_root`) is a recording. A clip still unknown is
refused before anything is rendered.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from affectmotion.apps.study.labels import ClipLabel, affect_from_name, read_label_csv
from affectmotion.apps.study.manifest import (
    MANIFEST_NAME,
    MEDIA_DIR,
    SOURCE_KINDS,
    StudyClip,
    StudyManifest,
    manifest_path,
    save_manifest,
)
from affectmotion.atomic import ensure_dir
from affectmotion.errors import ConfigError, DataNotFoundError
from affectmotion.paths import find_data_root

CLIP_SUFFIXES = (".bvh", ".csv")
LIST_SUFFIXES = (".txt", ".lst", ".list")

RenderFn = Callable[..., Path]


def collect_clip_paths(
    specs: Sequence[str | Path], exclude: Sequence[str | Path] = ()
) -> list[Path]:
    """Expand clip specifications into resolved clip files.

    Each spec is a clip file (``.bvh``/``.csv``), a folder (its ``.bvh``/``.csv`` files, not
    recursive) or a list file (``.txt``/``.lst``: one path per line, relative to the list's
    folder, ``#`` comments). Files in ``exclude`` (e.g. the label CSV itself) are skipped.
    """
    skip = {Path(p).resolve() for p in exclude}
    out: list[Path] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted(
                q for q in p.iterdir() if q.is_file() and q.suffix.lower() in CLIP_SUFFIXES
            )
            if not found:
                raise DataNotFoundError(f"{p}: folder holds no .bvh or .csv clips")
            out += found
        elif p.is_file() and p.suffix.lower() in LIST_SUFFIXES:
            for lineno, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                q = Path(line)
                if not q.is_absolute():
                    q = p.parent / q
                if not q.is_file():
                    raise DataNotFoundError(f"{p}:{lineno}: clip {line} not found")
                out.append(q)
        elif p.is_file():
            if p.suffix.lower() not in CLIP_SUFFIXES:
                raise ConfigError(f"{p}: not a .bvh/.csv clip or a .txt list of clips")
            out.append(p)
        else:
            raise DataNotFoundError(f"{p}: no such clip, folder or list")
    resolved: list[Path] = []
    seen: set[Path] = set()
    for q in out:
        r = q.resolve()
        if r in skip or r in seen:
            continue
        seen.add(r)
        resolved.append(r)
    if not resolved:
        raise DataNotFoundError("no clips to prepare")
    return resolved


def study_clip_paths(
    specs: Sequence[str | Path],
    labels: dict[Path, ClipLabel] | None = None,
    label_csv: str | Path | None = None,
) -> list[Path]:
    """The clips a study is prepared from: those ``specs`` name (:func:`collect_clip_paths`;
    the label CSV ``label_csv`` itself is skipped), or without specs every clip ``labels``
    (read from that CSV) lists."""
    if not specs:
        if not labels:
            raise ConfigError(
                "give --recorded / --generated / --clips DIR_OR_LIST (or a --labels CSV "
                "listing the clips)"
            )
        return sorted(labels)
    return collect_clip_paths(specs, exclude=[label_csv] if label_csv else [])


def neutral_ids(n: int, rng: np.random.Generator) -> list[str]:
    """``n`` distinct random ids ``clip_XXXX`` (more digits when there are many clips)."""
    width = 4
    while 10**width < 5 * max(n, 1):
        width += 1
    numbers = rng.choice(10**width, size=n, replace=False)
    return [f"clip_{int(k):0{width}d}" for k in numbers]


def render_neutral(
    path: Path,
    out: Path,
    *,
    fps: float | None = None,
    max_seconds: float | None = None,
    progress: bool = False,
) -> Path:
    """Render one clip with the project renderer, untitled, optionally cut to ``max_seconds``.

    The renderer titles a clip with its file name by default; a study video must not show it,
    so the clip is loaded, its title blanked, and rendered with ``render_clips``.
    """
    from affectmotion.apps.render import load_render_clip, render_clips

    clip = load_render_clip(path)
    clip = dataclasses.replace(clip, title="")
    if max_seconds is not None:
        clip = clip.slice(0, max(1, round(max_seconds * clip.fps)))
    try:
        return render_clips([clip], out, fps=fps, progress=progress)
    except ConfigError as exc:  # a clip it cannot draw: say which file
        raise ConfigError(f"{path}: {exc}") from None


HOW_TO_GIVE_KIND = (
    "say whether it is recorded or generated: list it under --recorded or --generated, give "
    "--kind for all --clips, or a source_kind column in the --labels CSV"
)


def with_kinds(
    labels: dict[Path, ClipLabel] | None, paths: Sequence[Path], kind: str, where: str
) -> dict[Path, ClipLabel]:
    """``labels`` with the source kind of each of ``paths`` set to ``kind`` (a clip given in
    the ``where`` group, e.g. ``--generated``); a label CSV row that says otherwise is an
    error."""
    out = dict(labels or {})
    for path in paths:
        key = path.resolve()
        row = out.get(key) or ClipLabel(None, None)
        if row.source_kind not in (None, kind):
            raise ConfigError(
                f"{path}: given under {where}, but its source kind is already "
                f"{row.source_kind} (label CSV or the other group)"
            )
        out[key] = dataclasses.replace(row, source_kind=kind)
    return out


def recordings_root() -> Path | None:
    """The shared data root, whose clips are all recordings; None when there is none."""
    try:
        return find_data_root()
    except DataNotFoundError:
        return None


def kind_of(
    path: Path,
    labels: dict[Path, ClipLabel] | None,
    default_kind: str | None,
    recordings: Path | None,
) -> str | None:
    """The source kind of one clip (module docstring), or None when nothing says it."""
    row = (labels or {}).get(path.resolve())
    if row is not None and row.source_kind:
        return row.source_kind
    if default_kind is not None:
        return default_kind
    if recordings is not None and path.resolve().is_relative_to(recordings):
        return "recorded"
    return None


def label_for(
    path: Path, labels: dict[Path, ClipLabel] | None, default_kind: str | None
) -> tuple[float | None, float | None, str | None, dict[str, str]]:
    """(valence, arousal, source kind, extra labels) for one clip: CSV row first, then name;
    the kind is None when neither the row nor ``default_kind`` gives it."""
    row = (labels or {}).get(path.resolve())
    valence = arousal = None
    kind = default_kind
    extra: dict[str, str] = {}
    if row is not None:
        valence, arousal = row.valence, row.arousal
        kind = row.source_kind or default_kind
        extra = dict(row.extra)
    if valence is None or arousal is None:
        named = affect_from_name(path)
        if named is not None:
            valence = named[0] if valence is None else valence
            arousal = named[1] if arousal is None else arousal
    return valence, arousal, kind, extra


def prepare_study(
    clips: Sequence[str | Path],
    out_dir: str | Path,
    *,
    rng: np.random.Generator,
    labels: dict[Path, ClipLabel] | str | Path | None = None,
    default_kind: str | None = None,
    video_format: str = "mp4",
    fps: float | None = None,
    max_seconds: float | None = None,
    force: bool = False,
    render: RenderFn | None = None,
    progress: bool = True,
) -> StudyManifest:
    """Render ``clips`` into ``out_dir/media`` under neutral ids; write ``out_dir/manifest.json``.

    ``labels`` is a label CSV path or an already read mapping; clips it does not list take
    their label from their file name. Every clip's source kind must be known (module
    docstring): ``labels``' ``source_kind``, else ``default_kind``, else recorded for a clip
    inside the data root; any other clip is refused, before anything is rendered.
    ``max_seconds`` cuts every clip to the same length (a length difference between recorded
    and generated clips would be a cue). ``render`` replaces :func:`render_neutral` (same
    keyword arguments). Refuses an existing study unless ``force``.
    """
    out_dir = Path(out_dir)
    if default_kind is not None and default_kind not in SOURCE_KINDS:
        raise ConfigError(f"source kind {default_kind!r} is not one of {', '.join(SOURCE_KINDS)}")
    video_format = video_format.lower().lstrip(".")
    if video_format not in ("mp4", "gif"):
        raise ConfigError(f"video format {video_format!r} is not mp4 or gif")
    if manifest_path(out_dir).exists() and not force:
        raise ConfigError(
            f"{out_dir}: already holds a study ({MANIFEST_NAME}); use --force to replace it"
        )
    if isinstance(labels, (str, Path)):
        labels = read_label_csv(labels)
    paths = [Path(p).resolve() for p in clips]
    if not paths:
        raise DataNotFoundError("no clips to prepare")
    if max_seconds is not None and not (math.isfinite(max_seconds) and max_seconds > 0):
        raise ConfigError(f"--max-seconds must be positive, got {max_seconds}")
    recordings = recordings_root()
    kinds = [kind_of(p, labels, default_kind, recordings) for p in paths]
    unknown = [str(p) for p, k in zip(paths, kinds, strict=True) if k is None]
    if unknown:
        raise ConfigError(
            f"{len(unknown)} clip(s) of unknown source kind ({', '.join(unknown[:3])}"
            + (" ..." if len(unknown) > 3 else "")
            + f"); {HOW_TO_GIVE_KIND}"
        )
    render = render or render_neutral
    ids = neutral_ids(len(paths), rng)
    media = out_dir / MEDIA_DIR
    ensure_dir(media)
    entries: list[StudyClip] = []
    unlabelled: list[str] = []
    bar = tqdm(
        list(zip(ids, paths, strict=True)), desc="rendering", unit="clip", disable=not progress
    )
    for (clip_id, path), kind in zip(bar, kinds, strict=True):
        assert kind is not None
        valence, arousal, _, extra = label_for(path, labels, default_kind)
        if valence is None or arousal is None:
            unlabelled.append(str(path))
        video = f"{clip_id}.{video_format}"
        render(path, media / video, fps=fps, max_seconds=max_seconds)
        if not (media / video).is_file():
            raise RuntimeError(f"{path}: the renderer wrote no {media / video}")
        entries.append(
            StudyClip(
                clip_id=clip_id,
                video=video,
                source_kind=kind,
                valence=valence,
                arousal=arousal,
                original_path=str(path),
                labels=extra,
            )
        )
    if unlabelled:
        print(
            f"affectmotion: warning: {len(unlabelled)} clip(s) have no valence/arousal label "
            f"and are left out of per-level statistics: {', '.join(unlabelled[:5])}"
            + (" ..." if len(unlabelled) > 5 else ""),
            file=sys.stderr,
        )
    entries.sort(key=lambda c: c.clip_id)
    manifest = StudyManifest(
        clips=entries,
        meta={
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "video_format": video_format,
            "fps": fps,
            "max_seconds": max_seconds,
        },
    )
    save_manifest(out_dir, manifest)
    return manifest
