"""Seed windows shared among recording sets, on real Bandai takes: dataset-1 recorded two tired
takes, dataset-2 many exhausted ones (NVLA); balanced by ``dataset`` each set seeds the zone
as often, without it the larger set takes nearly every window."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import train_tiny_from_manifest
from affectmotion.affect import ContextCoding
from affectmotion.cli.main import main
from affectmotion.corpus.clip import Clip
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.resample import resample
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import model_path
from affectmotion.training import DataConfig, prepare_data, seed_candidates


@pytest.fixture(scope="module")
def nvla_clips(data_root: Path) -> list[Clip]:
    bandai = data_root / "bandai"
    paths = [bandai / "dataset-1" / "data" / f"dataset-1_walk_tired_00{t}.bvh" for t in (1, 2)]
    d2 = bandai / "dataset-2-walk" / "data"
    paths += [d2 / f"dataset-2_walk_exhausted_00{t}.bvh" for t in range(1, 7)]
    labels = {"valence": 0.0, "arousal": -1.0}
    return [
        Clip(resample(read_bvh(p), 30.0), {**labels, "dataset": p.stem[:9]}, p.stem) for p in paths
    ]


def dataset_of(source: str) -> str:
    return source.split("_")[0]


def tried_sources(ck, zone: str) -> list[str]:
    """The zone's candidate windows before vetting: those kept and those it dropped."""
    record = ck.meta.seed_vetting
    gone = set() if zone in record["kept_all"] else record["dropped"].get(zone, [])
    return list(ck.seeds[zone].sources) + sorted({e.split(" at ")[0] for e in gone})


def test_each_recording_set_seeds_a_zone_equally(nvla_clips) -> None:
    prep = prepare_data(nvla_clips, ContextCoding(("valence", "arousal")), 6, holdout=["none"])
    plain = seed_candidates(prep.train, nvla_clips, DataConfig(seeds_per_zone=8))["NVLA"]
    balanced = seed_candidates(
        prep.train, nvla_clips, DataConfig(seeds_per_zone=8, seed_balance="dataset")
    )["NVLA"]
    assert Counter(map(dataset_of, plain.sources)) == {"dataset-1": 2, "dataset-2": 6}
    assert Counter(map(dataset_of, balanced.sources)) == {"dataset-1": 4, "dataset-2": 4}
    assert len(set(balanced.sources)) == 8  # two windows from each tired take, not repeats
    # every window is the rows of the take it names, at the frame it names
    for window, source in zip(balanced.windows, balanced.sources, strict=True):
        name, start = source.split("@")
        clip = next(c for c in nvla_clips if c.name == name)
        rows = prep.representation.transform(clip.motion)[int(start) : int(start) + 6]
        np.testing.assert_allclose(window, rows, atol=1e-6)
    # a label no clip carries is one set: the plain choice
    one = seed_candidates(
        prep.train, nvla_clips, DataConfig(seeds_per_zone=8, seed_balance="actor")
    )
    assert one["NVLA"].sources == plain.sources


def test_vet_seeds_rebalances_a_trained_model(data_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "balanced.npz"
    args = ["vet-seeds", "--model", "bandai-walk-tempo", "--data", str(data_root)]
    assert main([*args, "--out", str(out), "--seed-balance", "dataset", "--seconds", "1"]) == 0
    shipped, balanced = load_checkpoint(model_path("bandai-walk-tempo")), load_checkpoint(out)
    assert balanced.config["data"]["seed_balance"] == "dataset"
    for k, w in shipped.model.to_arrays().items():
        np.testing.assert_array_equal(balanced.model.params[k], w, err_msg=k)
    # dataset-1 alone recorded the valenced zones: their windows are the same choice as before
    # (up to what the 1-s vetting drops)
    assert set(balanced.seeds["LVLA"].sources) <= set(shipped.seeds["LVLA"].sources)
    for zone in ("NVHA", "NVLA", "NVNA"):
        tried = Counter(map(dataset_of, tried_sources(balanced, zone)))
        assert tried == {"dataset-1": 8, "dataset-2": 8}, zone


def test_train_seed_balance_shares_windows_among_a_manifest_column(
    nvla_clips, data_root: Path, tmp_path: Path
) -> None:
    lines = ["path,valence,arousal,actor"]
    for c in nvla_clips:
        lines.append(f"{c.motion.source},0,-1,{'ann' if c.name.startswith('dataset-1') else 'bo'}")
    ck = load_checkpoint(train_tiny_from_manifest(lines, data_root, tmp_path, seed_balance="actor"))
    assert ck.config["data"]["seed_balance"] == "actor"
    # small.toml: 4 windows per zone, 2 from ann's 2 takes and 2 from bo's 6
    assert Counter(map(dataset_of, tried_sources(ck, "NVLA"))) == {"dataset-1": 2, "dataset-2": 2}
