"""Shared by the generation and training tests: real Bandai walks, a random-weight checkpoint
(for the sampler's arithmetic) and small FCRBMs trained by :func:`affectmotion.training.train`
(for behaviour).

The small model is built once and cached under pytest's cache folder, keyed by the training
settings and the source of the code that produces it, so a repeated run does not retrain.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.clip import Clip
from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import load_config, prepare_data, seed_windows, train

REPO = Path(__file__).resolve().parents[1]
#: the dataset-1 walks with an affect label, one zone each (HVLA is not recorded);
#: walk_normal_002 is left out: its joint_Root moves and its LowerLeg_R offset differs.
STYLES = ["happy", "proud", "active", "normal", "tired", "angry", "not-confident", "sad"]
SKIP = {("normal", "002")}

#: the small model: sizes and training settings (the trainer's reference settings otherwise)
SMALL = {"n_hidden": 64, "n_factors": 48, "epochs": 300, "seed": 0}


def walk_paths(data_root: Path) -> list[Path]:
    d = data_root / "bandai" / "dataset-1" / "data"
    return [
        d / f"dataset-1_walk_{s}_{t}.bvh"
        for s in STYLES
        for t in ("001", "002")
        if (s, t) not in SKIP
    ]


def walk_clips(data_root: Path) -> list[Clip]:
    table = read_annotation()
    clips = []
    for p in walk_paths(data_root):
        style = p.stem.split("_")[2]
        v, a = table[style]
        labels = {"valence": v, "arousal": a, "style": style}
        clips.append(Clip(read_bvh(p), labels, p.stem, group=p.stem.split("_")[-1]))
    return clips


def random_checkpoint(
    data_root: Path, hidden: int = 48, factors: int = 32, scale: float = 3.0, seed: int = 0
) -> Checkpoint:
    """A checkpoint with the real representation and seed windows of four walks and random
    weights (``scale`` times the trainer's initial ones): enough for exact-arithmetic tests."""
    clips = [c for c in walk_clips(data_root) if c.labels["style"] in ("happy", "sad", "normal")]
    coding = ContextCoding()
    prep = prepare_data(clips, coding, 6, holdout=["none"])
    cfg = FCRBMConfig(
        n_visible=prep.train.n_visible, n_context=2, n_hidden=hidden, n_factors=factors
    )
    model = FCRBM.init(cfg, np.random.default_rng(seed))
    for k in model.params:
        model.params[k] *= np.float32(scale)
    return Checkpoint(
        model=model,
        representation=prep.representation,
        seeds=seed_windows(prep.train, 4),
        context=coding,
    )


#: the code a trained model depends on (all of it but evaluation, the apps and the CLI)
CODE = REPO / "src" / "affectmotion"
NOT_CODE = ("apps", "evaluate", "cli")


def _cache_key(data_root: Path) -> str:
    h = hashlib.sha256(repr(sorted(SMALL.items())).encode())
    for path in sorted(CODE.rglob("*")):
        rel = path.relative_to(CODE)
        if path.suffix in (".py", ".toml") and rel.parts[0] not in NOT_CODE:
            h.update(str(rel).encode() + path.read_bytes())
    for p in walk_paths(data_root):
        h.update(f"{p.name}:{p.stat().st_size}".encode())
    return h.hexdigest()[:16]


#: What a manifest of absolute paths into the shared data needs (files outside its folder).
OUTSIDE = {"allow_outside": True}


def walks_manifest(data_root: Path, folder: Path) -> Path:
    """A manifest (``walks.csv`` in ``folder``) of the labelled walks, as a user would write,
    with absolute paths into the (read-only) data: it needs ``allow_outside=True``."""
    table = read_annotation()
    lines = ["path,valence,arousal"]
    for p in walk_paths(data_root):
        v, a = table[p.stem.split("_")[2]]
        lines.append(f"{p},{v},{a}")
    manifest = folder / "walks.csv"
    manifest.write_text("\n".join(lines) + "\n")
    return manifest


def trained_checkpoint_path(data_root: Path, cache_dir: Path) -> Path:
    """Train the small model (the paper's settings at 64 hidden units and 48 factors) on a
    manifest of the walks, once per cache key."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    out = cache_dir / f"fcrbm-small-{_cache_key(data_root)}.npz"
    if out.is_file():
        return out
    config = load_config("paper").with_overrides(
        {
            ("model", "n_hidden"): SMALL["n_hidden"],
            ("model", "n_factors"): SMALL["n_factors"],
            ("train", "epochs"): SMALL["epochs"],
            ("data", "holdout"): ["none"],
            ("train", "eval_every"): 0,
            ("train", "checkpoint_every"): 0,
        }
    )
    tmp = out.with_suffix(".part.npz")
    manifest = str(walks_manifest(data_root, cache_dir))
    train(manifest, config, seed=SMALL["seed"], out=tmp, allow_outside=True)
    tmp.replace(out)
    return out


def trained_checkpoint(data_root: Path, cache_dir: Path) -> Checkpoint:
    return load_checkpoint(trained_checkpoint_path(data_root, cache_dir))


def random_positions_checkpoint(data_root: Path, n_clips: int = 3) -> Checkpoint:
    """A random-weight checkpoint over MoDa's point clouds (a position model)."""
    from affectmotion.corpus import load_corpus

    clips = load_corpus("moda-positions", data_root)[:n_clips]
    coding = ContextCoding()
    prep = prepare_data(clips, coding, 6, holdout=["none"])
    cfg = FCRBMConfig(n_visible=prep.train.n_visible, n_context=2, n_hidden=16, n_factors=8)
    return Checkpoint(
        model=FCRBM.init(cfg, np.random.default_rng(0)),
        representation=prep.representation,
        seeds=seed_windows(prep.train, 2),
        context=coding,
    )


def cache_dir(request, tmp_path_factory) -> Path:
    """pytest's cache folder for the trained model (the session's temp folder without it)."""
    cache = getattr(request.config, "cache", None)
    if cache is not None:
        return Path(cache.mkdir("affectmotion-generate"))
    return tmp_path_factory.getbasetemp() / "affectmotion-generate"


def train_tiny_from_manifest(
    rows: list[str], data_root: Path, tmp_path: Path, **data: object
) -> Path:
    """A tiny model (small config, 8 hidden, 4 factors, 1 epoch, no held-out clips, ``[data]``
    settings ``data``) trained on a manifest of ``rows`` (its header first) written to
    ``tmp_path``; the checkpoint's path."""
    corpus = tmp_path / "walks.csv"
    corpus.write_text("\n".join(rows) + "\n")
    out = tmp_path / "m.npz"
    overrides = {("model", "n_hidden"): 8, ("model", "n_factors"): 4, ("train", "epochs"): 1}
    overrides |= {("data", "holdout"): ["none"]} | {("data", k): v for k, v in data.items()}
    config = load_config("small").with_overrides(overrides)
    train(str(corpus), config, out=out, data_root=data_root, allow_outside=True)
    return out
