"""Per-frame labels written under a strip's poses: the forms accepted, slicing them with their
clip, the caption of each sampled frame, and reading them from a ``.npy`` or ``.csv`` file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from affectmotion.apps.render.clip import RenderClip
from affectmotion.errors import ConfigError

#: Short names for common label keys, so "valence"/"arousal" print as "v="/"a=".
SHORT_LABELS = {"valence": "v", "arousal": "a", "dominance": "d"}

LabelsLike = Mapping[str, Sequence[float] | np.ndarray] | np.ndarray | Sequence[str] | None


def slice_labels(labels: LabelsLike, start: int, stop: int | None) -> LabelsLike:
    """The per-frame ``labels`` of frames ``start:stop`` (any accepted form)."""
    if labels is None:
        return None
    if isinstance(labels, Mapping):
        return {k: np.asarray(v)[start:stop] for k, v in labels.items()}
    if isinstance(labels, np.ndarray):
        return labels[start:stop]
    return list(labels)[start:stop]


def label_texts(clip: RenderClip, frames: np.ndarray, labels: LabelsLike = None) -> list[str]:
    """One caption per sampled frame, from ``labels`` or the clip's own labels.

    ``labels`` may be a mapping name -> per-frame values (``valence`` prints as ``v``), a
    ``(F,)`` or ``(F, K)`` array (two columns print as ``v``/``a``), or one string per frame.
    """
    if labels is None:
        labels = clip.labels
    if labels is None:
        return [""] * len(frames)
    n = clip.n_frames
    if isinstance(labels, Mapping):
        cols = {SHORT_LABELS.get(str(k), str(k)): np.asarray(v, float) for k, v in labels.items()}
    elif isinstance(labels, np.ndarray) or (
        isinstance(labels, Sequence) and labels and not isinstance(labels[0], str)
    ):
        arr = np.asarray(labels, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise ConfigError(f"labels must be (frames,) or (frames, K), got shape {arr.shape}")
        names = ["v", "a"] if arr.shape[1] == 2 else [f"l{i}" for i in range(arr.shape[1])]
        if arr.shape[1] == 1:
            names = ["l"]
        cols = {nm: arr[:, i] for i, nm in enumerate(names)}
    else:
        texts = [str(t) for t in labels]
        if len(texts) != n:
            raise ConfigError(f"{len(texts)} label strings for a {n}-frame clip")
        return [texts[f] for f in frames]
    for k, v in cols.items():
        if v.shape != (n,):
            raise ConfigError(
                f"label {k!r} has {v.shape[0] if v.ndim else 0} values for a {n}-frame clip"
            )
    return [" ".join(f"{k}={cols[k][f]:+.1f}" for k in cols) for f in frames]


def read_frame_labels(path: str | Path, n_frames: int) -> dict[str, np.ndarray] | np.ndarray:
    """Per-frame labels from a ``.npy`` array or a CSV (optional header row of names)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: labels file not found")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: not a readable .npy array ({exc})") from None
        arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[0] != n_frames:
            raise ConfigError(f"{path}: labels must have {n_frames} rows, got shape {arr.shape}")
        return arr
    lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    if not lines:
        raise ConfigError(f"{path}: empty labels file")
    header = [c.strip() for c in lines[0].split(",")]
    try:
        [float(c) for c in header]
        names = None
    except ValueError:
        names, lines = header, lines[1:]
    rows = []
    for k, ln in enumerate(lines):
        try:
            rows.append([float(c) for c in ln.split(",")])
        except ValueError:
            raise ConfigError(
                f"{path}:{k + 1 + (names is not None)}: not numbers: {ln!r}"
            ) from None
    width = len(names) if names else len(rows[0]) if rows else 0
    if any(len(r) != width for r in rows) or not rows:
        raise ConfigError(f"{path}: every row needs {width} values")
    if len(rows) != n_frames:
        raise ConfigError(f"{path}: {len(rows)} label rows for a {n_frames}-frame clip")
    arr = np.array(rows)
    if names:
        return {n: arr[:, i] for i, n in enumerate(names)}
    return arr
