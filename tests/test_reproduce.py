"""``affectmotion reproduce paper``: Section V end to end, real data, the shipped model."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from affectmotion.apps.reproduce import pick_recorded
from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh


def test_reproduce_paper_writes_every_section(data_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "repro"
    args = ["reproduce", "paper", "--data", str(data_root), "--out", str(out), "--quiet"]
    assert main([*args, "--clips-per-zone", "2", "--seconds", "4"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["model"].endswith("fcrbm-bandai-walk.npz")
    assert report["transition_model"].endswith("fcrbm-bandai-walk-2000.npz")  # the paper's V.B
    zones = {z["zone"] for z in report["V.A"]}
    assert {"HVHA", "NVNA", "LVLA", "HVLA"} <= zones
    # the baselines beside the model, zone by zone
    base = report["V.A_baselines"]
    assert list(base) == ["repeat-last", "linear-ar", "mlp"]
    order = [z["zone"] for z in report["V.A"]]
    assert all([r["zone"] for r in rows] == order for rows in base.values())
    mlp = {r["zone"]: r["recognised"] for r in base["mlp"]}
    assert mlp["NVHA"][1] > mlp["NVLA"][1]  # the MLP follows arousal too
    assert len(report["V.B"]) == 4
    for t in report["V.B"]:
        assert read_bvh(out / f"V.B_{t['transition']}.bvh").n_frames == 300
        assert (out / f"V.B_{t['transition']}.png").stat().st_size > 1000
        assert t["stillest_after"] >= 0.0
    assert [p["commanded_arousal"] for p in report["V.C"]["points"]] == [
        -1.5,
        -1.0,
        -0.5,
        0.0,
        0.5,
        1.0,
        1.5,
    ]
    for dim in ("valence", "arousal"):
        mw = report["V.D"][dim]["mann_whitney"]
        assert (mw["n1"], mw["n2"]) == (12, 10) and 0.0 <= mw["p"] <= 1.0
        alpha = report["V.D"][dim]["cronbach_alpha"]
        assert alpha is None or alpha <= 1.0
    study = json.loads((out / "study" / "manifest.json").read_text())
    assert len(study["clips"]) == 22
    kinds = [c["source_kind"] for c in study["clips"]]
    assert kinds.count("generated") == 10 and kinds.count("recorded") == 12
    md = (out / "report.md").read_text()
    for heading in ("V.A Expressivity", "V.B Transitions", "V.C Extrapolation", "V.D Validation"):
        assert heading in md
    assert "| zone | generated | repeat-last | linear-ar | mlp |" in md
    assert "Cronbach's alpha 0.89" in md  # the paper's figure stands next to ours
    vb = md.split("## V.B Transitions")[1].split("## V.C")[0]
    assert "fcrbm-bandai-walk-2000.npz" in vb  # the report says which model made V.B


def test_reproduce_refuses_bad_arguments(tmp_path: Path, capsys) -> None:
    assert main(["reproduce", "paper", "--out", str(tmp_path), "--clips-per-zone", "1"]) == 2
    assert "--clips-per-zone" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "paper", "--out", str(tmp_path), "--seconds", "0"])
    assert "--seconds: must be a positive number" in capsys.readouterr().err


def test_reproduce_refuses_a_corpus_too_small_for_the_validation(
    data_root: Path, tmp_path: Path, capsys
) -> None:
    # three labelled Bandai walks: V.D needs 12 recorded clips (this once looped for ever)
    root = tmp_path / "data"
    d1 = root / "bandai" / "dataset-1" / "data"
    d1.mkdir(parents=True)
    (root / "bandai" / "dataset-2-walk" / "data").mkdir(parents=True)
    for style in ("happy", "sad", "angry"):
        name = f"dataset-1_walk_{style}_001.bvh"
        (d1 / name).symlink_to(data_root / "bandai" / "dataset-1" / "data" / name)
    args = ["reproduce", "paper", "--data", str(root), "--out", str(tmp_path / "out"), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "bandai-walk" in err and str(root) in err
    assert "3 labelled clips" in err and "12 recorded clips" in err
    assert not (tmp_path / "out" / "report.json").exists()


def test_recorded_clips_are_picked_round_robin_over_their_zones() -> None:
    clips = [SimpleNamespace(zone=z) for z in "AAAAABBBBC"]
    picks = pick_recorded(clips, 6, np.random.default_rng(0))
    assert len(set(picks)) == 6
    assert Counter(clips[i].zone for i in picks) == {"A": 3, "B": 2, "C": 1}
    assert pick_recorded(clips, 10, np.random.default_rng(1)) != []  # every clip: it stops
    with pytest.raises(ValueError):
        pick_recorded(clips, 11, np.random.default_rng(0))
