"""The movement evaluation (issue 22): the movement-type recogniser on held-out recordings, the
per-type run of ``affectmotion evaluate --movements`` on the shipped locomotion model (a few
short clips), and the one-line error for a model without a movement context."""

from __future__ import annotations

import json

import numpy as np
import pytest

from affectmotion.cli.main import main
from affectmotion.corpus import load_corpus
from affectmotion.evaluate import movetypes
from affectmotion.evaluate.movement import (
    DIRECTION,
    facing_offset,
    root_motion,
    shoulder_heading,
)
from affectmotion.evaluate.movement_scoring import MovementSettings
from affectmotion.evaluate.protocols import EvaluationSettings
from affectmotion.mocap.kinematics import heading_of_rotations


@pytest.fixture(scope="module")
def locomotion(data_root):
    return load_corpus("bandai-locomotion", data_root, labelled_only=True)


def _spread_deg(psi: np.ndarray, fps: float) -> float:
    """The range of a heading's 1-s means (degrees)."""
    w = round(fps)
    means = [psi[i : i + w].mean() for i in range(0, max(1, len(psi) - w), w // 2)]
    return float(np.degrees(np.ptp(means)))


def test_the_facing_is_the_shoulder_line(locomotion):
    # the forward walks travel along the shoulders' normal: the calibration is a few degrees
    walks = [c.motion for c in locomotion if c.labels["movement"] == "walk"]
    offset = facing_offset(walks)
    assert abs(np.degrees(offset)) < 5  # measured 1.8
    # every recorded take moves its type's way in the shoulders' frame (the head's frame read
    # the sad walk-right as forward)
    for c in locomotion:
        r = root_motion(c.motion, offset)
        assert r.direction == DIRECTION[c.labels["movement"]], (c.name, r)
    # the sad side step's hanging head turns its heading round (1-s means over 90 degrees
    # apart), its shoulder line holds
    sad = next(c.motion for c in locomotion if c.name == "dataset-1_walk-left_sad_001")
    assert _spread_deg(shoulder_heading(sad), sad.fps) < 20  # measured 12
    rot, _ = sad.skeleton.world_transforms(sad.values)
    psi = np.unwrap(heading_of_rotations(rot[:, sad.skeleton.names.index("Head")]))
    assert _spread_deg(psi, sad.fps) > 90


def test_a_mirrored_point_cloud_is_calibrated_on_its_forward_walks(data_root):
    from affectmotion.mocap.files import read_motion

    walks = [read_motion(f) for f in sorted((data_root / "moda" / "positions").glob(
        "AV_StraightWalk_*.csv"))[:3]]  # fmt: skip
    offset = facing_offset(walks)
    assert abs(abs(np.degrees(offset)) - 180) < 5  # MoDa's left and right are mirrored
    for m in walks:
        assert root_motion(m, offset).direction == "forward"
        assert root_motion(m).direction == "back"  # uncalibrated


def test_recogniser_separates_recorded_types_on_held_out_styles(locomotion):
    cv = movetypes.cross_validate_movements(locomotion, by="style")
    assert cv["clips"] == len(locomotion) == 56  # no take is under the 0.6-s window
    assert cv["accuracy"] >= 0.85  # measured 0.91 (0.89 in the head's frame); chance 1/6
    assert cv["recall"]["walk-back"] == 1.0
    assert min(cv["recall"].values()) >= 0.6
    # the confusions are between neighbours: side steps and walks, runs and dashes, walks and runs
    near = {frozenset(p) for p in [("walk", "walk-left"), ("walk", "walk-right"),
            ("walk-left", "walk-right"), ("run", "dash"), ("walk", "run")]}  # fmt: skip
    for row in cv["wrong"]:
        name, got = row.split(" as ")
        own = next(c.labels["movement"] for c in locomotion if c.name == name)
        assert frozenset((own, got)) in near, row
    # trained on all the recordings, it names a recorded walk and a recorded run right, and
    # a recorded walk played backwards (time reversed) as a walk-back
    rec = movetypes.train_movement_recogniser(locomotion)
    walk = next(c for c in locomotion if c.name == "dataset-1_walk_normal_001")
    assert rec.rate(walk.motion)[0] == "walk"
    back = walk.motion.slice(0, walk.motion.n_frames)
    back.values = walk.motion.values[::-1].copy()
    assert rec.rate(back)[0] == "walk-back"


def test_movement_run_writes_the_per_type_table(tmp_path, data_root, capsys):
    out = tmp_path / "rep"
    argv = ["evaluate", "--model", "bandai-locomotion", "--movements", "walk", "walk-left",
            "--clips-per-zone", "1", "--seconds", "3", "--transitions", "0", "--data",
            str(data_root), "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "movement recogniser (leave-one-style-out)" in printed and "walk-left:" in printed
    r = json.loads((out / "report.json").read_text())
    assert r["meta"]["mode"] == "movement" and r["meta"]["clips_per_cell"] == 1
    assert "--movements walk walk-left" in r["meta"]["command"]
    assert set(r["types"]) == {"walk", "walk-left"}
    for t, d in r["types"].items():
        assert len(d["per_zone"]) == 8  # the recorded zones (HVLA never was)
        for entry in d["per_zone"].values():
            for key in ("movement_recognised", "zone_accuracy", "valence_level_accuracy",
                        "arousal_level_accuracy", "jerk_ratio", "skating_ratio",
                        "stalled_share"):  # fmt: skip
                assert key in entry, (t, key)
        s = d["summary"]
        assert s["n_clips"] == 8 and s["movement_recognised"] >= 0.5  # chance 1/6; 3-s clips
        assert 0.5 < s["jerk_ratio"] < 1.5
        assert "zone" in s["affect"] and t in r["affect_recogniser"]["by_type"]
    assert r["movement_recogniser"]["held_out"]["accuracy"] >= 0.8
    assert r["movement_recogniser"]["held_out_take"]["split"].startswith("leave-one-take-out")
    assert r["transitions"] == []
    ref = r["walking_reference"]  # the default walking model's walk, scored alike
    assert ref["model"].endswith("fcrbm-bandai-walk.npz") and ref["summary"]["n_clips"] == 8
    assert ref["summary"]["movement_recognised"] >= 0.5
    page = (out / "report.html").read_text()
    assert "<h3>walk-left</h3>" in page and "type recognised" in page
    assert (out / "recogniser.npz").is_file()


def test_transitions_and_repeatable_cells(tmp_path, data_root):
    from affectmotion.evaluate.movement_protocol import evaluate_movement

    ms = MovementSettings(clips_per_cell=1, seconds=3, transitions=1, segment_s=2.5,
                          types=("walk", "run"), zones=("HVHA",),
                          walking_reference=False)  # fmt: skip
    runs = []
    for k in range(2):
        settings = EvaluationSettings(out=tmp_path / f"r{k}", data=data_root, seed=3)
        evaluate_movement("bandai-locomotion", settings, ms)
        report = json.loads((tmp_path / f"r{k}" / "report.json").read_text())
        report["meta"].pop("seconds")
        runs.append(report)
    a, b = runs
    assert a == b  # the same seed, the same clips and figures
    assert a["walking_reference"] is None
    (tr,) = a["transitions"]  # walk -> run -> walk only: walk-left was not asked
    assert tr["transition"] == "walk -> run -> walk" and tr["zone"] == "HVHA"
    assert tr["measure"] == "speed" and 150 < tr["goal"] < 175  # the slowest recorded run
    assert tr["segments"][1] > tr["segments"][0]  # it runs faster than it walks
    assert tr["lowest_speed"] > 20  # no freeze
    assert np.isfinite(tr["reach_s"][0] if tr["reach_s"][0] is not None else 0.0)


def test_model_without_movement_context_is_a_one_line_error(tmp_path, data_root, capsys):
    argv = ["evaluate", "--movements", "--data", str(data_root), "--out", str(tmp_path / "o")]
    assert main(argv) == 2  # the default model walks only
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no movement context" in err[0] and "bandai-locomotion" in err[0]
    argv = ["evaluate", "--model", "bandai-locomotion", "--movements", "swim", "--out",
            str(tmp_path / "o"), "--data", str(data_root)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown movement 'swim'" in err[0] and "walk-back" in err[0]
    assert main(["evaluate", "--model", "bandai-locomotion", "--movements", "--baselines", "",
                 "--out", str(tmp_path / "o")]) == 2  # fmt: skip
    assert "does not go with --movements" in capsys.readouterr().err
