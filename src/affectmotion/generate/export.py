"""Writing generated motion: BVH (the training skeleton, at the model's fps), glTF 2.0 (``.glb``
/ ``.gltf``: that skeleton skinned and animated, :mod:`affectmotion.mocap.gltf`), position CSV
(the MoDa layout) and NPY (the raw model rows).

A position CSV travels with its ``.skel`` (written once beside it, ``OUT.skel``) and a JSON
sidecar (``OUT.csv.json``: the frame rate, frames, that skeleton), so ``render``, ``data check``
and :func:`~affectmotion.mocap.files.read_motion` play it at its rate; a point model's points
are first put on the skeleton's bone lengths (:func:`reference_bone_lengths`, from the seed
windows, i.e. the recordings), so no bone stretches within a clip.

BVH is written in the standard layout by default (``layout="standard"``, see
:mod:`affectmotion.mocap.convention`: translation channels on the root only, so Blender,
three.js and game engines all play it at its size); ``layout="source"`` keeps the training
files' channels (Bandai: six on every joint) for a round trip into that pipeline.

The root trajectory is integrated from each stream's last seed frame, which sits at the stream's
start (the origin facing +Z, or where a seed clip ends), so the first generated frame already
carries its own displacement and Euler angles continue across the seam. Euler angles are
continuous (no 360-degree flips): :meth:`Representation.inverse_transform` picks, frame after
frame, the equivalent angles nearest the previous ones.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from affectmotion.atomic import atomic_write
from affectmotion.errors import ConfigError
from affectmotion.generate.feet import clean_motions, contacts_path, foot_reference, write_contacts
from affectmotion.generate.sampler import Generation
from affectmotion.mocap.bvh import write_bvh
from affectmotion.mocap.convention import LAYOUTS, apply_layout
from affectmotion.mocap.positions import (
    PointMotion,
    bone_lengths,
    sidecar_path,
    with_bone_lengths,
    write_point_skeleton,
    write_position_csv,
)
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.root import RootStart

FORMATS = {"bvh": ".bvh", "csv": ".csv", "npy": ".npy", "glb": ".glb", "gltf": ".gltf"}
ROTATION_FORMATS = ("bvh", "glb", "gltf")  # what only a rotation (BVH) model can write


def rows_to_motion(
    checkpoint: Checkpoint,
    rows: np.ndarray,
    anchor: np.ndarray | None = None,
    start: RootStart | None = None,
    name: str = "",
) -> Motion | PointMotion:
    """Model rows ``(T, D)`` -> a motion of T frames at the model's fps.

    ``anchor`` (D,) is the frame before the first row (a stream's last seed frame); it is
    placed at ``start`` (a RootStart; default the origin facing +Z) and dropped, so the rows'
    root deltas are all integrated. Without an anchor the first row is placed at ``start``."""
    rep = checkpoint.representation
    if rep is None:
        raise ConfigError("this checkpoint has no representation: only --format npy is possible")
    rows = np.asarray(rows, dtype=np.float32)
    if anchor is None:
        return rep.inverse_transform(rows, start=start, name=name)
    full = np.concatenate([np.asarray(anchor, np.float32)[None], rows], axis=0)
    m = rep.inverse_transform(full, start=start, name=name)
    return m.slice(1, m.n_frames)


def generation_motions(
    checkpoint: Checkpoint, gen: Generation, name: str = "generated", feet: bool = True
) -> list[Motion | PointMotion]:
    """One motion per stream of a :class:`~affectmotion.generate.sampler.Generation`: with
    ``feet`` (default) its feet planted (:func:`~affectmotion.generate.feet.clean_motions`, a
    point model's bones on the skeleton's lengths first), else the model's frames as they are."""
    out = []
    for i in range(gen.n_streams):
        nm = name if gen.n_streams == 1 else f"{name}_{i:03d}"
        start = gen.starts[i] if gen.starts else None
        out.append(rows_to_motion(checkpoint, gen.rows[i], gen.seed_rows[i, -1], start, nm))
    if feet:
        out, _ = clean_motions(out, foot_reference(checkpoint), reference_bone_lengths(checkpoint))
    return out


def point_motion(motion: Motion | PointMotion) -> PointMotion:
    """World positions of a motion as a point cloud (BVH: every joint and end site)."""
    if isinstance(motion, PointMotion):
        return motion
    sk = motion.skeleton
    return PointMotion(
        sk.point_names(True),
        sk.point_parents(True),
        motion.positions(include_end_sites=True),
        motion.fps,
        motion.name,
    )


def output_paths(out: str | Path, count: int, fmt: str) -> list[Path]:
    """Files for ``count`` clips: ``OUT`` itself for one, ``OUT_000``, ``OUT_001`` ... for
    more, with the format's suffix (a different known suffix on OUT is replaced)."""
    if fmt not in FORMATS:
        raise ConfigError(f"unknown format {fmt!r}: use one of {', '.join(FORMATS)}")
    out = Path(out)
    suffix = FORMATS[fmt]
    base = out.with_suffix("") if out.suffix.lower() in FORMATS.values() else out
    if count == 1:
        return [base.with_name(base.name + suffix)]
    width = max(3, len(str(count - 1)))
    return [base.with_name(f"{base.name}_{i:0{width}d}{suffix}") for i in range(count)]


def format_of(path: str | Path, fmt: str | None = None) -> str:
    """The explicit format, else the one named by the path's suffix, else BVH."""
    if fmt is not None:
        if fmt not in FORMATS:
            raise ConfigError(f"unknown format {fmt!r}: use one of {', '.join(FORMATS)}")
        return fmt
    suffix = Path(path).suffix.lower()
    for name, s in FORMATS.items():
        if s == suffix:
            return name
    return "bvh"


def write_rows(path: str | Path, rows: np.ndarray) -> Path:
    """The raw model rows ``(T, D)`` float32 as ``.npy``, atomically."""
    rows = np.asarray(rows, dtype=np.float32)
    with atomic_write(path, "wb") as f:
        np.save(f, rows, allow_pickle=False)
    return Path(path)


def write_motion(
    path: str | Path, motion: Motion | PointMotion, fmt: str, layout: str = "standard"
) -> Path:
    """Write one motion as ``bvh`` (BVH models only; channel ``layout`` ``'standard'`` or
    ``'source'``), ``glb`` / ``gltf`` (BVH models only: a skinned glTF 2.0 skeleton in that
    layout, :func:`~affectmotion.mocap.gltf.write_gltf`) or ``csv`` (world positions, MoDa
    layout)."""
    if layout not in LAYOUTS:
        raise ConfigError(f"unknown BVH layout {layout!r}: use one of {', '.join(LAYOUTS)}")
    if fmt in ROTATION_FORMATS and not isinstance(motion, Motion):
        raise ConfigError(
            f"{path}: this model generates joint positions, not rotations: "
            "use --format csv (or npy)"
        )
    if fmt == "bvh":
        return write_bvh(path, apply_layout(motion, layout))
    if fmt in ("glb", "gltf"):
        from affectmotion.mocap.gltf import write_gltf  # pygltflib only when writing glTF

        return write_gltf(path, motion, layout=layout)
    if fmt == "csv":
        return write_position_csv(path, point_motion(motion))
    raise ValueError(f"{path}: write_motion writes bvh, glb, gltf or csv, not {fmt!r}")


def reference_bone_lengths(checkpoint: Checkpoint) -> np.ndarray | None:
    """``(P,)`` bone lengths of a point model's skeleton: the median over every frame of its
    seed windows, which are recorded frames (each bone's length to ~1e-4 file units of the
    recordings'). None for a rotation model (its BVH skeleton fixes the lengths) or a
    checkpoint without seeds."""
    rep = checkpoint.representation
    windows = [s.windows.reshape(-1, s.windows.shape[-1]) for s in checkpoint.seeds.values()]
    windows = [w for w in windows if len(w)]
    if rep is None or rep.kind_ != "positions" or not windows:
        return None
    recorded = rep.inverse_transform(np.concatenate(windows, axis=0))
    assert isinstance(recorded, PointMotion)
    return np.median(bone_lengths(recorded.positions, recorded.parents), axis=0)


def write_point_files(
    paths: list[Path],
    motions: list[Motion | PointMotion],
    skeleton: Path,
    lengths: np.ndarray | None = None,
) -> list[Path]:
    """Position CSVs that play anywhere: the ``.skel`` bone graph once at ``skeleton``, then
    each motion's CSV with its sidecar (frame rate, frames, that skeleton). A point model's
    motions first get the skeleton's bone ``lengths`` (:func:`~affectmotion.mocap.positions.
    with_bone_lengths`; None: each clip's own median lengths), so bones do not stretch within a
    clip; a BVH model's points come from forward kinematics and keep their lengths already."""
    points = [point_motion(m) for m in motions]
    write_point_skeleton(skeleton, points[0].names, points[0].parents)
    out = []
    for path, m, pm in zip(paths, motions, points, strict=True):
        if isinstance(m, PointMotion) and m.n_frames:
            own = np.median(bone_lengths(pm.positions, pm.parents), axis=0)
            pm = with_bone_lengths(pm, own if lengths is None else lengths)
        out.append(write_position_csv(path, pm, skeleton=skeleton))
    return out


def export_generation(
    checkpoint: Checkpoint,
    gen: Generation,
    out: str | Path,
    fmt: str = "bvh",
    name: str | None = None,
    layout: str = "standard",
    feet: bool = True,
) -> list[Path]:
    """Write every stream of a generation to :func:`output_paths` ``(out, n, fmt)`` (BVH in the
    channel ``layout``, see :func:`write_motion`). ``feet`` (default) plants the feet first
    (:func:`~affectmotion.generate.feet.clean_motions`) and writes each clip's contact labels
    beside it (``x.contacts.csv``); npy rows are the model's, never cleaned."""
    paths = output_paths(out, gen.n_streams, fmt)
    if fmt == "npy":
        with all_or_nothing(paths):
            return [write_rows(p, gen.rows[i]) for i, p in enumerate(paths)]
    motions = generation_motions(checkpoint, gen, name or Path(out).stem, feet=False)
    lengths = reference_bone_lengths(checkpoint)
    labels = None
    if feet:
        motions, labels = clean_motions(motions, foot_reference(checkpoint), lengths)
    beside = [contacts_path(p) for p in paths] if labels is not None else []
    if fmt == "csv":
        skel = output_paths(out, 1, "csv")[0].with_suffix(".skel")
        with all_or_nothing([skel, *paths, *map(sidecar_path, paths), *beside]):
            written = write_point_files(paths, motions, skel, lengths)
            for p, c in zip(beside, labels or [], strict=True):
                write_contacts(p, c)
            return written
    with all_or_nothing([*paths, *beside]):
        written = [write_motion(p, m, fmt, layout) for p, m in zip(paths, motions, strict=True)]
        for p, c in zip(beside, labels or [], strict=True):
            write_contacts(p, c)
        return written


@contextlib.contextmanager
def all_or_nothing(files: list[Path]) -> Iterator[None]:
    """A block that writes ``files`` (each atomically): if it fails (a later clip on a full
    disk), the ones it created are removed, with the folders made for them, so a failed
    command leaves nothing of its own behind; files that were there before are never removed."""
    before = {p for p in files if os.path.lexists(p)}
    folders = []
    for folder in {p.parent for p in files}:
        for f in (folder, *folder.parents):
            if os.path.lexists(f):
                break
            folders.append(f)
    try:
        yield
    except BaseException:
        for p in files:
            if p not in before:
                with contextlib.suppress(OSError):
                    p.unlink()
        for f in sorted(set(folders), key=lambda f: len(f.parts), reverse=True):
            with contextlib.suppress(OSError):
                f.rmdir()  # only if empty
        raise
