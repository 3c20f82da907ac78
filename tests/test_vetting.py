"""Seed vetting on the shipped tempo model and real Bandai takes: the window it freezes from is
dropped, a window it walks on from is kept, and ``training.train`` / ``vet-seeds`` record it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import train_tiny_from_manifest, walk_clips
from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.resample import resample
from affectmotion.model.checkpoint import SeedSet, load_checkpoint
from affectmotion.pretrained import model_path
from affectmotion.training.seeds import probe_states, recorded_reference, vet_seeds

CORNER = (1.5, -1.5)  # high valence, low arousal: no recorded take is near it


@pytest.fixture(scope="module")
def tempo():
    return load_checkpoint(model_path("bandai-walk-tempo"))


@pytest.fixture(scope="module")
def reference(data_root: Path, tempo):
    clips = walk_clips(data_root)
    return recorded_reference(clips, [c.name for c in clips])


def proud_window(ck, data_root: Path, take: str, start: int) -> np.ndarray:
    path = data_root / "bandai" / "dataset-1" / "data" / f"dataset-1_walk_proud_{take}.bvh"
    rows = ck.representation.transform(resample(read_bvh(path), ck.representation.fps_))
    return rows[start : start + ck.model.order]


def proud_seeds(ck, data_root: Path, picks: list[tuple[str, int]]) -> dict[str, SeedSet]:
    windows = np.stack([proud_window(ck, data_root, t, s) for t, s in picks])
    context = np.repeat(ck.seeds["HVNA"].context[:1], len(picks), axis=0)
    return {"HVNA": SeedSet(windows, context, [f"proud_{t}@{s}" for t, s in picks])}


def test_the_window_the_model_freezes_from_is_dropped(tempo, reference, data_root: Path) -> None:
    # measured over 10 minutes: every window of proud_002's first 4 s (hands at the hips) runs
    # down to a standstill at this corner; proud_001's middle walks on
    seeds = proud_seeds(tempo, data_root, [("002", 0), ("001", 150)])
    v = vet_seeds(tempo, reference, seeds, states=[CORNER, (1.0, 0.0)])
    assert v.seeds["HVNA"].sources == ["proud_001@150"]
    np.testing.assert_array_equal(v.seeds["HVNA"].windows[0], seeds["HVNA"].windows[1])
    assert v.dropped == {"HVNA": [("proud_002@0", CORNER)]}
    assert v.candidates == {"HVNA": 2} and not v.kept_all
    record = json.loads(json.dumps(v.summary()))
    assert record["dropped"] == {"HVNA": ["proud_002@0 at (+1.5, -1.5)"]}
    assert v.lines() == [
        "HVNA: 1 of 2 seed windows kept; dropped proud_002@0 (stopped at (+1.5, -1.5))",
        "seed vetting (10 s at 2 states): kept 1 of 2 windows in 1 zone; dropped 1 in HVNA",
    ]


def test_a_zone_none_of_whose_windows_pass_keeps_them_all(tempo, reference, data_root) -> None:
    seeds = proud_seeds(tempo, data_root, [("002", 0)])
    v = vet_seeds(tempo, reference, seeds, states=[CORNER])
    assert v.kept_all == ["HVNA"] and v.seeds["HVNA"] is seeds["HVNA"]
    # nothing to choose between: said plainly, not as a failure
    assert v.lines() == [
        "HVNA: 1 of 1 seed windows kept (as trained: none walks on at every state it seeds, "
        "none preferred)",
        "seed vetting (10 s at 1 state): kept 1 of 1 window in 1 zone; dropped none; "
        "1 zone kept as trained (none preferred)",
    ]
    assert not any("fail" in line or "so all are kept" in line for line in v.lines())
    off = vet_seeds(tempo, None, seeds, seconds=0)
    assert off.skipped and off.seeds == seeds and not off.dropped


def test_probe_states_cover_the_zones_and_the_extrapolated_grid() -> None:
    states = probe_states()
    assert len(states) == 17 and len(set(states)) == 17
    assert {(1.0, 1.0), (-1.0, 0.0), (0.0, 0.0), CORNER, (-1.5, 1.5), (0.0, -1.5)} <= set(states)


def test_train_vets_and_vet_seeds_writes_a_copy(data_root: Path, tmp_path: Path, capsys) -> None:
    lines = ["path,valence,arousal"]
    for c in walk_clips(data_root)[:6]:  # happy, proud, active: three zones
        lines.append(f"{c.motion.source},{c.labels['valence']},{c.labels['arousal']}")
    out = train_tiny_from_manifest(lines, data_root, tmp_path)
    ck = load_checkpoint(out)
    record = ck.meta.seed_vetting
    assert record["seconds"] == 10.0 and len(record["probe_states"]) == 17
    tried = {z: len(s) for z, s in ck.seeds.items()}
    dropped = {z: len({e.split(" at ")[0] for e in d}) for z, d in record["dropped"].items()}
    for zone, n in tried.items():  # a kept window was not dropped, unless the zone kept all
        assert n + (0 if zone in record["kept_all"] else dropped.get(zone, 0)) == 4
    capsys.readouterr()
    cmd = ["vet-seeds", "--model", str(out), "--data", str(data_root), "--allow-outside-paths"]
    cmd += ["--out"]
    assert main([*cmd, str(out)]) == 2
    assert "is the model itself" in capsys.readouterr().err
    copy = tmp_path / "vetted.npz"
    assert main([*cmd, str(copy), "--seconds", "2"]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    assert f"wrote {copy}" in printed and "seed windows kept" in printed
    # a plain summary, never a line that reads as a failure; progress bars while it runs
    summary = re.search(
        r"seed vetting \(2 s at 17 states\): kept (\d+) of (\d+) windows in (\d+) zones; "
        r"dropped (none|\d+ in [A-Z, ]+)",
        printed,
    )
    assert summary, printed
    assert int(summary[1]) == sum(len(s) for s in load_checkpoint(copy).seeds.values())
    assert int(summary[2]) == sum(tried.values()) and int(summary[3]) == len(tried)
    assert "so all are kept" not in printed and "none of the" not in printed
    assert "vetting" in captured.err and "checking seed probes" in captured.err
    vetted = load_checkpoint(copy)
    assert vetted.meta.seed_vetting["seconds"] == 2.0
    for k, w in ck.model.to_arrays().items():
        np.testing.assert_array_equal(vetted.model.params[k], w, err_msg=k)
