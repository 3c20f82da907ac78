"""Built-in corpora found under a data root: ``bandai-walk``, ``bandai-all``,
``bandai-locomotion``, ``moda-bvh``, ``moda-positions``; and :func:`load_corpus`, which also
takes a user's CSV manifest."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from affectmotion.affect import zone_centre
from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.clip import Clip
from affectmotion.corpus.manifest import load_manifest
from affectmotion.corpus.movement import LOCOMOTION, MOVEMENT
from affectmotion.errors import DataNotFoundError
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import PointMotion, read_position_csv
from affectmotion.mocap.resample import resample
from affectmotion.paths import find_data_root

BANDAI_NAME = re.compile(
    r"dataset-(?P<ds>\d)_(?P<content>[a-z-]+)_(?P<style>[a-z-]+)_(?P<take>\d+)$"
)
MODA_POS_NAME = re.compile(r"AV_StraightWalk_(?P<actor>[A-Za-z]+)_(?P<zone>[HNL]V[HNL]A)$")
MODA_BVH_NAME = re.compile(
    r"AV_8Walk_(?:(?P<actor>[A-Za-z]+)_)?(?P<zone>[HNL]V[HNL]A)_Rep(?P<rep>\d+)$"
)


def _require(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise DataNotFoundError(f"{what} not found: expected the folder {path}")
    return path


def _bandai_files(root: Path, walk_only: bool) -> list[Path]:
    d1 = _require(root / "bandai" / "dataset-1" / "data", "Bandai dataset-1")
    files = sorted(d1.glob("dataset-1_walk_*.bvh" if walk_only else "dataset-1_*.bvh"))
    if walk_only:
        d2 = _require(root / "bandai" / "dataset-2-walk" / "data", "Bandai dataset-2-walk")
        files += sorted(d2.glob("dataset-2_walk_*.bvh"))
    return files


def _bandai_clip(path: Path, fps: float | None, table: dict[str, tuple[float, float]]) -> Clip:
    m = BANDAI_NAME.match(path.stem)
    if not m:
        raise DataNotFoundError(f"{path}: not a Bandai file name (dataset-N_content_style_take)")
    motion = resample(read_bvh(path), fps)
    style = m["style"]
    valence, arousal = table.get(style, (None, None))
    labels: dict[str, float | str | None] = {
        "valence": valence,
        "arousal": arousal,
        "style": style,
        "content": m["content"],
        "dataset": f"bandai-{m['ds']}",
        "take": m["take"],
    }
    if m["content"] in LOCOMOTION:
        labels[MOVEMENT] = m["content"]
    # dataset-2's takes are separate recordings; dataset-1's two takes are grouped by take id
    return Clip(motion, labels, path.stem, group=f"bandai-{m['ds']}-take{m['take']}")


def _load_bandai(root: Path, fps: float | None, walk_only: bool, progress: bool) -> list[Clip]:
    table = read_annotation()
    files = _bandai_files(root, walk_only)
    return [_bandai_clip(p, fps, table) for p in tqdm(files, "reading", disable=not progress)]


def _load_moda_bvh(root: Path, fps: float | None, progress: bool) -> list[Clip]:
    folder = _require(root / "moda" / "bvh", "MoDa BVH clips")
    clips = []
    for p in tqdm(sorted(folder.glob("*.bvh")), "reading", disable=not progress):
        m = MODA_BVH_NAME.match(p.stem)
        zone = m["zone"] if m else "HVHA"
        actor = (m["actor"] if m and m["actor"] else "actor2") if m else "unknown"
        v, a = zone_centre(zone)
        labels = {"valence": v, "arousal": a, "actor": actor, "content": "walk"}
        clips.append(Clip(resample(read_bvh(p), fps), labels, p.stem, group=actor))
    return clips


def _faces_backwards(motion: PointMotion) -> bool:
    """True when the toes point against the direction of travel (the MoDa position CSVs do: they
    appear to be stored time-reversed, so the figure would walk backwards)."""
    names = motion.names
    pairs = [("LeftToeBase", "Left Foot"), ("RightToeBase", "Right Foot")]
    if not all(a in names and b in names for a, b in pairs):
        return False
    pos = motion.positions
    toes = sum(pos[:, names.index(a)] - pos[:, names.index(b)] for a, b in pairs)[:, [0, 2]]
    travel = (pos[-1, 0] - pos[0, 0])[[0, 2]]
    return float(np.mean(toes @ travel)) < 0.0


def _load_moda_positions(root: Path, fps: float | None, progress: bool) -> list[Clip]:
    folder = _require(root / "moda" / "positions", "MoDa position clips")
    skel = folder / "ECU3.skel"
    clips = []
    for p in tqdm(sorted(folder.glob("AV_*.csv")), "reading", disable=not progress):
        m = MODA_POS_NAME.match(p.stem)
        if not m:
            continue
        v, a = zone_centre(m["zone"])
        motion = read_position_csv(p, skel)
        reversed_ = _faces_backwards(motion)
        if reversed_:
            motion.positions = motion.positions[::-1].copy()
        labels = {
            "valence": v,
            "arousal": a,
            "actor": m["actor"],
            "content": "walk",
            "time_reversed": "yes" if reversed_ else "no",
        }
        clips.append(Clip(resample(motion, fps), labels, p.stem, p.stem))
    return clips


def _load_locomotion(root: Path, fps: float | None, progress: bool) -> list[Clip]:
    """Bandai dataset-1's locomotion takes (walk, walk-back, walk-left, walk-right, run, dash)
    of the affect-annotated styles, each labelled with its ``movement`` type."""
    table = read_annotation()
    d1 = _require(root / "bandai" / "dataset-1" / "data", "Bandai dataset-1")
    files = []
    for p in sorted(d1.glob("dataset-1_*.bvh")):
        m = BANDAI_NAME.match(p.stem)
        if m and m["content"] in LOCOMOTION and m["style"] in table:
            files.append(p)
    return [_bandai_clip(p, fps, table) for p in tqdm(files, "reading", disable=not progress)]


CORPORA: dict[str, Callable[[Path, float | None, bool], list[Clip]]] = {
    "bandai-walk": lambda root, fps, pr: _load_bandai(root, fps, True, pr),
    "bandai-all": lambda root, fps, pr: _load_bandai(root, fps, False, pr),
    "bandai-locomotion": _load_locomotion,
    "moda-bvh": _load_moda_bvh,
    "moda-positions": _load_moda_positions,
}


def load_corpus(
    name: str,
    data_root: str | Path | None = None,
    fps: float | None = 30.0,
    labelled_only: bool = False,
    progress: bool = False,
    *,
    allow_outside: bool = False,
    allow_duplicates: bool = False,
) -> list[Clip]:
    """Load a built-in corpus by name, or a user corpus from a CSV manifest path.

    Clips are resampled to ``fps`` (None: each at its recorded rate). ``labelled_only`` drops
    clips without valence and arousal. ``allow_outside`` and ``allow_duplicates`` are a
    manifest's (:func:`~affectmotion.corpus.manifest.load_manifest`).
    """
    if name in CORPORA:
        clips = CORPORA[name](find_data_root(data_root), fps, progress)
    elif name.endswith(".csv") or Path(name).is_file():
        clips = load_manifest(
            name,
            fps=fps,
            progress=progress,
            allow_outside=allow_outside,
            allow_duplicates=allow_duplicates,
        )
    else:
        raise DataNotFoundError(
            f"unknown corpus {name!r}: use one of {', '.join(CORPORA)} or a manifest .csv path"
        )
    if labelled_only:
        clips = [c for c in clips if c.labelled]
    if not clips:
        raise DataNotFoundError(f"corpus {name!r} has no clips under the data root")
    return clips
