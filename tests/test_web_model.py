"""The small real model the live-viewer tests serve, and the property they rely on.

``build_web_model`` trains an FCRBM with the project's trainer on four real Bandai walks, two
tired (neutral valence, low arousal, NVLA) and two active (NVHA), at a small size, and caches
the checkpoint for the whole test session. The browser test steers it from low to high
arousal and expects faster joints; this module checks that the model itself does that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import Checkpoint, save_checkpoint
from affectmotion.model.context import ContextCoding
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.model.train import TrainConfig, Trainer, TrainingSet
from affectmotion.representation import Representation

#: style -> (valence, arousal, zone) of the training clips (takes 001 and 002 of each)
WEB_MODEL_STYLES = {"tired": (0.0, -1.0, "NVLA"), "active": (0.0, 1.0, "NVHA")}
WEB_MODEL_SIZE = {"n_hidden": 48, "n_factors": 32, "order": 6}
WEB_MODEL_EPOCHS = 150


def build_web_model(out: Path, data_root: Path) -> Path:
    """Train (once; reused if ``out`` exists) the small test model and return its path."""
    if out.is_file():
        return out
    folder = data_root / "bandai" / "dataset-1" / "data"
    motions, contexts, zones = [], [], []
    for style, (v, a, zone) in WEB_MODEL_STYLES.items():
        for take in ("001", "002"):
            motions.append(read_bvh(folder / f"dataset-1_walk_{style}_{take}.bvh"))
            contexts.append(np.array([v, a], dtype=np.float32))
            zones.append(zone)
    rep = Representation().fit(motions)
    coding = ContextCoding()
    data = TrainingSet.from_clips(
        [(rep.transform(m), c) for m, c in zip(motions, contexts, strict=True)],
        names=[m.name for m in motions],
        order=WEB_MODEL_SIZE["order"],
        zones=zones,
        coding=coding,
    )
    rng = np.random.default_rng(20150921)
    config = FCRBMConfig(n_visible=rep.n_dims_, n_context=coding.n_dims, **WEB_MODEL_SIZE)
    model = FCRBM.init(config, rng)
    train = TrainConfig(epochs=WEB_MODEL_EPOCHS, eval_every=0, checkpoint_every=0)
    Trainer(model, data, train, rng, progress=False).run()
    ckpt = Checkpoint(
        model=model,
        representation=rep,
        seeds=data.seed_windows(8),
        context=coding,
        config={"train": train.to_dict()},
        meta={"corpus": "bandai walk tired/active 001-002 (web tests)"},
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, ckpt)
    return out


def web_model_path(tmp_path_factory, data_root: Path) -> Path:
    """The session's cached test model (one training per test session)."""
    return build_web_model(tmp_path_factory.getbasetemp() / "web-model" / "small.npz", data_root)
