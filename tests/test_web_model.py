"""The small real model the live-viewer tests serve, and the property they rely on.

``build_web_model`` trains an FCRBM with ``affectmotion.training.train`` on four real Bandai
walks, two tired (neutral valence, low arousal: NVLA) and two active (NVHA), at a small size,
and caches the checkpoint for the whole test session. Training runs with one BLAS thread (small
matrices on a shared 2-core machine train several times faster so), restored afterwards.
The browser test steers this model from low to high arousal and expects faster joints; this
module checks that the model's own agent does that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affectmotion.apps.web.threads import blas_threads, limit_blas_threads
from affectmotion.generate.agent import Crowd
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.training import load_config, train

#: style -> (valence, arousal) of the training clips (takes 001 and 002 of each)
WEB_MODEL_STYLES = {"tired": (0.0, -1.0), "active": (0.0, 1.0)}
#: the small config at 48 hidden units and 32 factors, 150 epochs, every clip trained on
WEB_MODEL_SETTINGS = {
    ("model", "n_hidden"): 48,
    ("model", "n_factors"): 32,
    ("model", "order"): 6,
    ("train", "epochs"): 150,
    ("data", "holdout"): ["none"],
    ("train", "eval_every"): 0,
    ("train", "checkpoint_every"): 0,
}
WEB_MODEL_SEED = 20150921


def build_web_model(out: Path, data_root: Path) -> Path:
    """Train (once; reused if ``out`` exists) the small test model and return its path."""
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    folder = data_root / "bandai" / "dataset-1" / "data"
    lines = ["path,valence,arousal"]
    for style, (v, a) in WEB_MODEL_STYLES.items():
        for take in ("001", "002"):
            lines.append(f"{folder / f'dataset-1_walk_{style}_{take}.bvh'},{v},{a}")
    manifest = out.with_suffix(".csv")
    manifest.write_text("\n".join(lines) + "\n", encoding="utf-8")
    config = load_config("small").with_overrides(WEB_MODEL_SETTINGS)
    before = blas_threads()
    limit_blas_threads(1)
    try:
        train(str(manifest), config, seed=WEB_MODEL_SEED, out=out, allow_outside=True)
    finally:
        for library, n in before.items():
            limit_blas_threads(n, [library])
    return out


def web_model_path(tmp_path_factory, data_root: Path) -> Path:
    """The session's cached test model (one training per test session)."""
    return build_web_model(tmp_path_factory.getbasetemp() / "web-model" / "small.npz", data_root)


def mean_joint_speed(checkpoint, valence: float, arousal: float, seed: int) -> float:
    """Mean joint speed (cm/s) of an agent after 2 s in a state, over the next 4 s."""
    crowd = Crowd(checkpoint, 1, rng=seed)
    pos = np.stack([crowd.step(valence, arousal).positions[0] for _ in range(180)])[60:]
    return float(np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean() * 30.0)


def test_the_web_test_model_walks_faster_at_high_arousal(tmp_path_factory, data_root) -> None:
    ckpt = load_checkpoint(web_model_path(tmp_path_factory, data_root))
    assert sorted(ckpt.seeds) == ["NVHA", "NVLA"]
    for seed in (1, 2):
        low, high = (mean_joint_speed(ckpt, 0.0, a, seed) for a in (-1.0, 1.0))
        assert high > 1.15 * low, (seed, low, high)
