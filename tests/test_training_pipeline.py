"""The training entry points and their typed configs: ``train`` on clips in memory, the same
weights as ``affectmotion train``, overrides and resume rules, the CRBM baseline, and the
user errors they refuse with one line."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import walk_clips, walks_manifest
from affectmotion.cli.main import main
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.training import (
    DataConfig,
    ModelConfig,
    RunConfig,
    TrainConfig,
    TrainingDivergedError,
    load_config,
    train,
    train_crbm_baseline,
    train_without_zone,
    vet_again,
)
from affectmotion.training.config import stored_config

TINY = {("model", "n_hidden"): 8, ("model", "n_factors"): 4, ("train", "epochs"): 1}
TINY |= {("data", "holdout"): ["none"]}
QUICK = TINY | {("data", "vet_seconds"): 1.0}


@pytest.fixture(scope="module")
def walks(data_root: Path):
    """Four dataset-1 walks of two zones (happy: HVHA, sad: LVLA)."""
    return [c for c in walk_clips(data_root) if c.labels["style"] in ("happy", "sad")]


def test_the_defaults_are_the_paper_config(tmp_path: Path, monkeypatch) -> None:
    paper = load_config("paper")
    # the paper's file sets what the code defaults to, and two bookkeeping choices of its own
    assert paper.model == ModelConfig()
    assert paper.train == TrainConfig(eval_every=10)
    assert paper.data == DataConfig(seed_balance="dataset")
    # a folder named like a built-in config is not a config file
    (tmp_path / "paper").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_config("paper") == paper
    with pytest.raises(ConfigError, match="no such config"):
        load_config(tmp_path / "paper.toml")


def test_overrides_are_typed_and_checked() -> None:
    run = RunConfig().with_overrides({("data", "holdout"): ["none"], ("data", "fps"): 25})
    assert run.data.holdout == ("none",) and run.data.fps == 25.0
    assert run.to_dict()["data"]["holdout"] == ["none"]
    assert RunConfig.from_dict(run.to_dict()) == run
    for bad, message in [
        ({("model", "n_hidden"): 0}, "n_hidden"),
        ({("model", "learn_R"): "yes"}, "learn_R"),
        ({("data", "vet_seconds"): -1}, "vet_seconds"),
        ({("train", "cd_steps"): 0}, "cd_steps"),
    ]:
        with pytest.raises(ConfigError, match=message):
            run.with_overrides(bad)
    # an older checkpoint's config: the retired setting at its old value is read; keys it
    # lacks take today's defaults
    old = {"train": {"epochs": 3, "checkpoint_every_batches": 0}, "data": {}, "seed": 4}
    assert stored_config(old, "old.npz").train.epochs == 3
    with pytest.raises(ConfigError, match="checkpoint_every_batches"):
        TrainConfig.from_dict({"checkpoint_every_batches": 5}, "x.toml")


def test_resume_may_change_only_the_epochs_and_bookkeeping() -> None:
    run = RunConfig()
    longer = run.resumed({("train", "epochs"): 9, ("data", "holdout"): ["auto"]})
    assert longer.train.epochs == 9 and longer.data == run.data
    with pytest.raises(ConfigError, match=r"--resume: n_hidden=8 differs .*n_hidden=400"):
        run.resumed({("model", "n_hidden"): 8})


def test_train_in_memory_equals_the_cli_run(walks, data_root: Path, tmp_path: Path) -> None:
    """The library and ``affectmotion train`` on the same manifest and seed: the same arrays."""
    manifest = walks_manifest(data_root, tmp_path)
    config = load_config("small").with_overrides(TINY)
    ck = train(str(manifest), config, seed=3, allow_outside=True)  # nothing written
    assert not list(tmp_path.glob("*.npz")) and ck.train_state.finished
    assert ck.config["seed"] == 3 and ck.meta.corpus == str(manifest)
    assert ck.meta.seed_vetting["seconds"] == 10.0
    out = tmp_path / "cli.npz"
    args = ["train", "--corpus", str(manifest), "--config", "small", "--out", str(out)]
    args += ["--allow-outside-paths"]
    args += ["--hidden", "8", "--factors", "4", "--epochs", "1", "--holdout", "none"]
    assert main([*args, "--seed", "3", "--quiet"]) == 0
    cli = load_checkpoint(out)
    for k, w in ck.model.to_arrays().items():
        np.testing.assert_array_equal(cli.model.params[k], w, err_msg=k)
    assert ck.seeds.keys() == cli.seeds.keys()
    for zone, s in ck.seeds.items():
        np.testing.assert_array_equal(cli.seeds[zone].windows, s.windows, err_msg=zone)
        assert cli.seeds[zone].sources == s.sources
    assert cli.config == ck.config


def test_train_reports_its_steps_and_refuses_unlabelled_corpora(walks) -> None:
    said: list[str] = []
    config = RunConfig().with_overrides(QUICK | {("data", "vet_seconds"): 0.0})
    ck = train(walks, config, seed=1, say=said.append)
    assert said[0].startswith("training on ") and "backend numpy/cpu" in said[0]
    assert said[1] == "seed windows not vetted: vetting switched off"
    assert set(ck.seeds) == {"HVHA", "LVLA"} and ck.meta.corpus is None
    unlabelled = [dataclasses.replace(c, labels={}) for c in walks]
    with pytest.raises(ConfigError, match="no clip has the context label"):
        train(unlabelled, config)


def test_divergence_is_a_runtime_error_not_a_user_error(walks) -> None:
    assert issubclass(TrainingDivergedError, RuntimeError)
    assert not issubclass(TrainingDivergedError, ConfigError)
    wild = {("train", "lr"): 50.0, ("train", "lr_autoregressive"): 50.0, ("train", "epochs"): 30}
    with pytest.raises(TrainingDivergedError, match="diverged in epoch"):
        train(walks, RunConfig().with_overrides(QUICK | wild))


def test_a_zone_held_out_and_the_crbm_baseline(walks, data_root: Path, tmp_path: Path) -> None:
    ck = train(walks, RunConfig().with_overrides(QUICK), seed=0)
    with pytest.raises(ConfigError, match="not a zone code"):
        train_without_zone(ck, walks, "XX", np.random.default_rng(0))
    with pytest.raises(ConfigError, match="no clip of that zone"):
        train_without_zone(ck, walks, "NVNA", np.random.default_rng(0))
    new = train_without_zone(ck, walks, "LVLA", np.random.default_rng(0), epochs=2)
    assert set(new.seeds) == {"HVHA"} and new.meta.heldout_zone == "LVLA"
    assert new.train_state.epoch == 2
    crbm = train_crbm_baseline(ck, walks, np.random.default_rng(0), epochs=1)
    assert crbm.model.kind == "crbm" and crbm.seeds is ck.seeds and crbm.train_state is None
    assert crbm.meta.baseline == "crbm" and crbm.config["train"]["epochs"] == 1
    # vetting again needs the checkpoint's corpus
    with pytest.raises(ConfigError, match="does not name its training corpus"):
        vet_again(ck, data_root=data_root, seconds=1.0, where="m.npz")
