"""The MLP baseline (issue 24): it learns from real walks, its checkpoint round-trips, it
generates through the project's sampler and ``affectmotion evaluate`` lists it beside the model.
Tiny sizes: a few dataset-1 clips, a 64-unit MLP, tens of steps."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from affectmotion.cli.main import main
from affectmotion.corpus import load_corpus
from affectmotion.generate.sampler import Sampler, generate
from affectmotion.generate.schedule import constant
from affectmotion.model.checkpoint import load_checkpoint, save_checkpoint
from affectmotion.model.mlp import MLP, MLPConfig
from affectmotion.pretrained import default_model_path
from affectmotion.training.dataset import checkpoint_training_set
from affectmotion.training.mlp import (
    MLPTrainConfig,
    one_step_mse,
    train_mlp,
    train_mlp_baseline,
    zone_balanced_sampler,
)

TINY = MLPTrainConfig(steps=60, batch_size=64, width=64, log_every=20)


@pytest.fixture(scope="module")
def subset(data_root):
    """The shipped model with a few of its dataset-1 training clips (every zone of them)."""
    ckpt = load_checkpoint(default_model_path())
    names = [n for n in ckpt.meta.train_clips if n.startswith("dataset-1_walk_")][:12]
    names += ckpt.meta.heldout_clips[:1]
    clips = [c for c in load_corpus("bandai-walk", data_root) if c.name in names]
    small = dataclasses.replace(
        ckpt, meta=dataclasses.replace(ckpt.meta, train_clips=names[:-1], heldout_clips=names[-1:])
    )
    return small, clips


@pytest.fixture(scope="module")
def trained(subset, tmp_path_factory):
    ckpt, clips = subset
    mlp = train_mlp_baseline(ckpt, clips, np.random.default_rng(0), steps=60, config=TINY)
    path = save_checkpoint(tmp_path_factory.mktemp("mlp") / "mlp.npz", mlp)
    return mlp, path


def test_a_few_steps_on_real_walks_lower_the_loss_repeatably(subset):
    ckpt, clips = subset
    data = checkpoint_training_set(ckpt, clips)
    cfg = MLPConfig(data.n_visible, data.coding.n_inputs, width=64, order=data.order)
    before = one_step_mse(MLP.init(cfg, np.random.default_rng(0)).mean, data)
    model, log = train_mlp(data, np.random.default_rng(0), TINY)
    assert [e["step"] for e in log] == [20, 40, 60]
    assert log[-1]["loss"] < 0.8 * log[0]["loss"]
    assert one_step_mse(model.mean, data) < 0.5 * before
    again, _ = train_mlp(data, np.random.default_rng(0), TINY)
    for k, v in model.to_arrays().items():
        np.testing.assert_array_equal(again.params[k], v)  # same seed, same weights


def test_zones_are_sampled_equally(subset):
    ckpt, clips = subset
    data = checkpoint_training_set(ckpt, clips)
    idx = zone_balanced_sampler(data)(np.random.default_rng(1), 20000)
    pos = np.searchsorted(data.valid, idx)
    assert np.array_equal(data.valid[pos], idx)  # only valid target frames
    share = np.bincount(data.frame_zone[pos]) / len(idx)
    present = share[share > 0]
    assert len(present) >= 3 and np.allclose(present, 1 / len(present), atol=0.02)


def test_checkpoint_round_trip_gives_identical_predictions(trained, subset):
    mlp, path = trained
    loaded = load_checkpoint(path)
    assert loaded.model.kind == "mlp" and loaded.meta.baseline == "mlp"
    assert set(loaded.seeds) == set(subset[0].seeds)
    record = loaded.meta.extra["mlp_training"]
    assert record["settings"]["steps"] == 60 and np.isfinite(record["heldout_mse"])
    windows = loaded.seeds["NVNA"].windows
    z = loaded.encode_context(np.zeros((len(windows), 2)))
    np.testing.assert_array_equal(loaded.model.predict_next(windows, z), mlp.model.mean(windows, z))
    with np.load(path, allow_pickle=False) as f:  # arrays and JSON only
        assert all(f[k].dtype != object for k in f.files)


def test_generates_through_the_sampler_like_its_own_roll_out(trained):
    mlp, _ = trained
    gen = generate(mlp, constant(0.5, 0.5), n_frames=40, count=3, rng=7, guard=None, smoothing=None)
    assert gen.rows.shape == (3, 40, mlp.model.n_visible) and np.all(np.isfinite(gen.rows))
    own = mlp.model.generate(gen.seed_rows, mlp.encode_context(gen.context))
    np.testing.assert_allclose(gen.rows, own, atol=1e-5)
    again = generate(
        mlp, constant(0.5, 0.5), n_frames=40, count=3, rng=7, guard=None, smoothing=None
    )
    np.testing.assert_array_equal(gen.rows, again.rows)  # deterministic from its seed windows
    guarded = Sampler.for_checkpoint(mlp)  # the default range guard applies as for the FCRBM
    assert guarded.bounds is not None and guarded.n_hidden == 0


def test_evaluate_lists_it_with_every_measure(trained, tmp_path, data_root, capsys):
    _, path = trained
    out = tmp_path / "ev"
    argv = ["evaluate", "--model", "bandai-walk", "--data", str(data_root), "--quiet"]
    argv += ["--clips-per-zone", "2", "--seconds", "3", "--transitions", "0", "--gibbs", "2"]
    argv += ["--no-paper-frames"]
    assert main([*argv, "--baselines", "", "--mlp", str(path), "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    sets = {s["name"]: s for s in report["sets"]}
    assert list(sets) == ["recorded (held-out)", "generated", "mlp"]
    for name in ("generated", "mlp"):
        for key in ("affect", "foot_skating", "diversity", "multimodality", "overall",
                    "motion_quality"):  # fmt: skip
            assert sets[name].get(key) is not None, (name, key)
    assert "--mlp" in report["meta"]["command"]
    assert "mlp" in (out / "report.html").read_text(encoding="utf-8")
    capsys.readouterr()
    bad = [*argv, "--mlp", str(path), "--mlp-steps", "5", "--out", str(tmp_path / "x")]
    assert main(bad) == 2
    assert "not both" in capsys.readouterr().err
    fcrbm = [*argv, "--baselines", "", "--mlp", str(default_model_path()), "--out", str(out)]
    assert main(fcrbm) == 2
    assert "not an MLP checkpoint" in capsys.readouterr().err


def test_inference_needs_no_torch():
    code = "import affectmotion.model.mlp, sys; sys.exit(1 if 'torch' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_the_shipped_mlp_is_the_default_models_baseline():
    path = default_model_path().parent / "mlp-bandai-walk.npz"
    assert path.stat().st_size <= 3_000_000
    mlp, fcrbm = load_checkpoint(path), load_checkpoint(default_model_path())
    assert mlp.model.kind == "mlp" and mlp.model.config.width == 512
    assert mlp.meta.train_clips == fcrbm.meta.train_clips and mlp.context == fcrbm.context
    record = mlp.meta.extra["mlp_training"]
    assert record["settings"]["steps"] == 16000 and record["heldout_mse"] < 0.045
