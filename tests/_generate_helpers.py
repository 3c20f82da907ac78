"""Shared by the generation tests: real Bandai walks, a random-weight checkpoint (for the
sampler's arithmetic) and a small FCRBM trained with the project's trainer (for behaviour).

The trained model is built once and cached under pytest's cache folder, keyed by the training
settings and the source of the code that produces it, so a repeated run does not retrain.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.clip import Clip
from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training.dataset import prepare_data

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
        seeds=prep.train.seed_windows(4),
        context=coding,
    )


def _cache_key(data_root: Path) -> str:
    h = hashlib.sha256(repr(sorted(SMALL.items())).encode())
    for rel in (
        "model/train.py",
        "model/fcrbm.py",
        "model/data.py",
        "model/checkpoint.py",
        "commands/train.py",
        "representation/pipeline.py",
        "representation/root.py",
        "representation/expmap.py",
    ):
        h.update((REPO / "src" / "affectmotion" / rel).read_bytes())
    for p in walk_paths(data_root):
        h.update(f"{p.name}:{p.stat().st_size}".encode())
    return h.hexdigest()[:16]


def trained_checkpoint_path(data_root: Path, cache_dir: Path) -> Path:
    """Train the small model with ``affectmotion train`` on a manifest of the walks (once per
    cache key; the trainer runs in a subprocess with single-threaded BLAS)."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    out = cache_dir / f"fcrbm-small-{_cache_key(data_root)}.npz"
    if out.is_file():
        return out
    table = read_annotation()
    manifest = cache_dir / "walks.csv"
    lines = ["path,valence,arousal"]
    for p in walk_paths(data_root):
        v, a = table[p.stem.split("_")[2]]
        lines.append(f"{p},{v},{a}")
    manifest.write_text("\n".join(lines) + "\n")
    tmp = out.with_suffix(".part.npz")
    cmd = [
        sys.executable,
        "-m",
        "affectmotion.cli",
        "train",
        "--corpus",
        str(manifest),
        "--out",
        str(tmp),
        "--config",
        "paper",
        "--hidden",
        str(SMALL["n_hidden"]),
        "--factors",
        str(SMALL["n_factors"]),
        "--epochs",
        str(SMALL["epochs"]),
        "--holdout",
        "none",
        "--eval-every",
        "0",
        "--checkpoint-every",
        "0",
        "--seed",
        str(SMALL["seed"]),
        "--force",
        "--quiet",
    ]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    if res.returncode != 0:
        raise RuntimeError(f"training the test model failed:\n{res.stdout}\n{res.stderr}")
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
        seeds=prep.train.seed_windows(2),
        context=coding,
    )


def cache_dir(request, tmp_path_factory) -> Path:
    """pytest's cache folder for the trained model (the session's temp folder without it)."""
    cache = getattr(request.config, "cache", None)
    if cache is not None:
        return Path(cache.mkdir("affectmotion-generate"))
    return tmp_path_factory.getbasetemp() / "affectmotion-generate"


def train_tiny_from_manifest(rows: list[str], data_root: Path, tmp_path: Path, *flags: str) -> Path:
    """``affectmotion train`` (small config, 8 hidden, 4 factors, 1 epoch, no held-out clips)
    on a manifest of ``rows`` (its header first) written to ``tmp_path``; the checkpoint's path."""
    from affectmotion.cli.main import main

    corpus = tmp_path / "walks.csv"
    corpus.write_text("\n".join(rows) + "\n")
    out = tmp_path / "m.npz"
    args = ["train", "--corpus", str(corpus), "--data", str(data_root), "--out", str(out)]
    small = ["--config", "small", "--hidden", "8", "--factors", "4", "--epochs", "1"]
    assert main([*args, *small, "--holdout", "none", "--quiet", *flags]) == 0
    return out
