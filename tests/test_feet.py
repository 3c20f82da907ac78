"""Foot contacts and two-bone leg IK: detection on a recording, offline cleaning of generated
clips (rotations and points), the live agent's causal cleaning, and the export and its flag."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from affectmotion.cli.main import main
from affectmotion.evaluate.body import to_body
from affectmotion.evaluate.metrics import foot_skating
from affectmotion.generate.agent import Crowd
from affectmotion.generate.export import (
    export_generation,
    generation_motions,
    reference_bone_lengths,
    write_motion,
    write_point_files,
)
from affectmotion.generate.feet import clean_feet, clean_motions, figure_points, foot_reference
from affectmotion.generate.livefeet import LiveFeet
from affectmotion.generate.sampler import generate
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.contacts import detect_contacts, runs
from affectmotion.mocap.legik import knee_angles
from affectmotion.mocap.positions import PointMotion, bone_lengths
from affectmotion.mocap.roles import roles_for
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import resolve_model

FRAMES = 150
TAKE = "bandai/dataset-1/data/dataset-1_walk_active_001.bvh"


@pytest.fixture(scope="module")
def bandai():
    return load_checkpoint(resolve_model("bandai-walk"))


@pytest.fixture(scope="module")
def moda():
    return load_checkpoint(resolve_model("moda-positions"))


def _generation(ck, seed: int = 0, frames: int = FRAMES):
    values = np.tile(np.array([[0.0, 0.0]], np.float32), (frames, 1))
    return generate(ck, values, frames, rng=seed)


def _parents(m) -> np.ndarray:
    return m.parents if isinstance(m, PointMotion) else m.skeleton.point_parents(True)


def _held_moves(points: np.ndarray, index: int, contact: np.ndarray) -> np.ndarray:
    """Frame-to-frame moves of one point between two frames that are both in contact."""
    both = contact[1:] & contact[:-1]
    return np.linalg.norm(np.diff(points[:, index], axis=0), axis=-1)[both]


def test_a_recorded_walk_has_alternating_stance_phases(data_root: Path) -> None:
    motion = read_bvh(data_root / TAKE)  # 146 frames at 30 fps, centimetres
    contacts = detect_contacts(motion.positions(True), roles_for(motion), motion.fps)
    left, right = runs(contacts.left), runs(contacts.right)
    assert len(left) >= 3 and len(right) >= 3
    # about 60% stance per foot; the feet take turns: a right contact starts between two left
    assert 0.45 < contacts.left.mean() < 0.7 and 0.45 < contacts.right.mean() < 0.7
    for (a, _), (b, _) in itertools.pairwise(left):
        assert any(a < s < b for s, _ in right)
    assert (~contacts.left & ~contacts.right).mean() < 0.1  # a walk has no flight phase


def test_cleaned_generated_bvh_plants_its_feet(bandai) -> None:
    gen = _generation(bandai)
    raw = generation_motions(bandai, gen, feet=False)[0]
    ref = foot_reference(bandai)
    out = clean_feet(raw, ref)
    roles = roles_for(raw)
    before, after = figure_points(raw), figure_points(out.motion)
    c = out.contacts.points
    assert 0.15 < c[:, 1].mean() < 0.8 and 0.15 < c[:, 3].mean() < 0.8
    for k, side in ((1, "l"), (3, "r")):  # a planted toe does not move (< 1 mm, file units cm)
        moves = _held_moves(after, roles[f"toe_{side}"], c[:, k])
        assert len(moves) > 20 and moves.max() < 0.1
    # bone lengths are the skeleton's, knees stay in the recorded range, no foot under the floor
    np.testing.assert_allclose(
        bone_lengths(after, _parents(raw)), bone_lengths(before, _parents(raw)), atol=1e-6
    )
    for side in "lr":
        hip, knee, ankle = (after[:, roles[f"{p}_{side}"]] for p in ("hip", "knee", "ankle"))
        angle = knee_angles(hip, knee, ankle)
        # the swing's smoothing (feet.smooth_leg_channels) blends back to the exact solution
        # where it would leave the range (a frame either side: within 0.2 degrees)
        assert ref.knee_range[0] - 0.2 <= angle.min() and angle.max() <= ref.knee_range[1] + 0.2
    feet = after[:, [roles[r] for r in ("ankle_l", "toe_l", "ankle_r", "toe_r")], 1]
    assert np.all(feet >= ref.floor - 1e-6)
    # only the legs' rotations change: hips, spine, arms and the root are the model's
    sk = raw.skeleton
    legs = {roles[f"{p}_{s}"] for p in ("hip", "knee", "ankle") for s in "lr"}
    kept = [c for j in range(sk.n_joints) if j not in legs for c in sk.rotation_columns(j)]
    np.testing.assert_array_equal(out.motion.values[:, kept], raw.values[:, kept])
    assert foot_skating(to_body(out.motion)).ratio < foot_skating(to_body(raw)).ratio


def test_cleaned_point_motion_keeps_bones_and_plants_toes(moda) -> None:
    gen = _generation(moda, seed=1)
    motions, labels = clean_motions(
        generation_motions(moda, gen, feet=False),
        foot_reference(moda),
        reference_bone_lengths(moda),
    )
    out, c = motions[0], labels[0].points
    assert isinstance(out, PointMotion)
    lengths = bone_lengths(out.positions, out.parents)[:, out.parents >= 0]
    want = reference_bone_lengths(moda)[out.parents >= 0]
    np.testing.assert_allclose(lengths, np.broadcast_to(want, lengths.shape), atol=1e-6)
    roles = roles_for(out)
    for k, side in ((1, "l"), (3, "r")):
        assert np.all(_held_moves(out.positions, roles[f"toe_{side}"], c[:, k]) < 0.04)  # 1 mm


def test_the_live_cleaning_is_causal_and_plants_feet(bandai) -> None:
    crowd = Crowd(bandai, 2, rng=3, feet=False)
    frames = [crowd.step(0.0, 0.0) for _ in range(90)]
    feet = LiveFeet.for_checkpoint(bandai, crowd.steps)
    keys = [object(), object()]
    first, planted = [], []
    for t, f in enumerate(frames):
        first.append(feet.apply(f, np.array([t == 0] * 2), keys))
        planted.append(feet.held & (feet.phase == 1.0))  # held, fully blended in
    # the same frames up to t, then other frames: what was produced up to t is the same
    again = LiveFeet.for_checkpoint(bandai, crowd.steps)
    other = frames[:60] + frames[::-1][:30]
    second = [again.apply(f, np.array([t == 0] * 2), keys) for t, f in enumerate(other)]
    for a, b in zip(first[:60], second[:60], strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.channels, b.channels)
    assert not np.array_equal(first[70].positions, second[70].positions)
    # the crowd with feet on shows exactly these frames; its planted feet hold still
    live = Crowd(bandai, 2, rng=3)
    shown = np.stack([live.step(0.0, 0.0).positions for _ in range(90)], 1)
    np.testing.assert_allclose(shown, np.stack([f.positions for f in first], 1), atol=1e-9)
    planted = np.stack(planted, 1)  # (agents, frames, 4)
    names, parents = list(crowd.steps.point_names), crowd.steps.point_parents
    for agent in range(2):
        for k, role in enumerate(("ankle_l", "toe_l", "ankle_r", "toe_r")):
            if role.startswith("toe"):
                moves = _held_moves(shown[agent], feet.roles[role], planted[agent, :, k])
                assert len(moves) > 3 and moves.max() < 0.1  # < 1 mm
        raw = PointMotion(names, parents, np.stack([f.positions[agent] for f in frames]), 30.0)
        cleaned = PointMotion(names, parents, shown[agent], 30.0)
        # feet in the floor band move slower (over 3 s the skating ratio counts a frame or two)
        assert foot_skating(to_body(cleaned)).mean_speed < foot_skating(to_body(raw)).mean_speed


def test_export_writes_contacts_and_no_foot_ik_keeps_the_old_bytes(bandai, moda, tmp_path) -> None:
    gen = _generation(bandai, frames=60)
    raw = export_generation(bandai, gen, tmp_path / "raw.bvh", "bvh", feet=False)[0]
    old = write_motion(
        tmp_path / "old.bvh", generation_motions(bandai, gen, "raw", feet=False)[0], "bvh"
    )
    assert raw.read_bytes() == old.read_bytes()
    planted = export_generation(bandai, gen, tmp_path / "ik.bvh", "bvh")[0]
    assert planted.read_bytes() != raw.read_bytes()
    table = np.loadtxt(tmp_path / "ik.contacts.csv", delimiter=",", skiprows=1, dtype=int)
    header = (tmp_path / "ik.contacts.csv").read_text().splitlines()[0]
    assert header == "frame,left,right,left_ankle,left_toe,right_ankle,right_toe"
    assert table.shape == (60, 7) and np.array_equal(table[:, 0], np.arange(60))
    assert set(np.unique(table[:, 1:])) <= {0, 1} and table[:, 1:].any()
    assert np.array_equal(table[:, 1], table[:, 3] | table[:, 4])
    assert not (tmp_path / "raw.contacts.csv").exists()
    # position CSV: the same with --no-foot-ik as the writer before foot cleaning
    pgen = _generation(moda, frames=60)
    paths = export_generation(moda, pgen, tmp_path / "p.csv", "csv", feet=False)
    before = write_point_files(
        [tmp_path / "q.csv"],
        generation_motions(moda, pgen, "p", feet=False),
        tmp_path / "q.skel",
        reference_bone_lengths(moda),
    )
    assert paths[0].read_bytes() == before[0].read_bytes()


def test_the_cli_plants_feet_by_default_and_no_foot_ik_turns_it_off(tmp_path, capsys) -> None:
    args = ["generate", "--model", "bandai-walk", "--valence", "0.5", "--arousal", "0.5"]
    args += ["--frames", "60", "--seed", "2", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a.bvh")]) == 0
    assert main([*args, "--out", str(tmp_path / "b.bvh"), "--no-foot-ik"]) == 0
    assert main([*args, "--out", str(tmp_path / "c.bvh"), "--no-foot-ik"]) == 0
    assert (tmp_path / "a.contacts.csv").exists() and not (tmp_path / "b.contacts.csv").exists()
    assert (tmp_path / "b.bvh").read_bytes() == (tmp_path / "c.bvh").read_bytes()
    a, b = read_bvh(tmp_path / "a.bvh"), read_bvh(tmp_path / "b.bvh")
    assert a.values.shape == b.values.shape and not np.array_equal(a.values, b.values)
    # the root (the only translation) is the model's
    np.testing.assert_array_equal(a.values[:, :3], b.values[:, :3])
