"""Export of generated motion: BVH (standard or source channel layout, read back by our reader;
three.js plays them in test_threejs.py), CSV and NPY."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _generate_helpers import random_checkpoint
from affectmotion.errors import ConfigError
from affectmotion.generate.export import (
    export_generation,
    format_of,
    generation_motions,
    output_paths,
    rows_to_motion,
    write_motion,
)
from affectmotion.generate.sampler import generate
from affectmotion.generate.schedule import transition
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.convention import is_standard
from affectmotion.mocap.positions import read_position_csv


@pytest.fixture(scope="module")
def ckpt(data_root: Path):
    return random_checkpoint(data_root)


@pytest.fixture(scope="module")
def generated(ckpt):
    sched = transition([1, 1], [-1, -1], hold=10, frames=20)
    return generate(ckpt, sched, 60, count=2, rng=3, n_gibbs=10)


def test_bvh_files_read_back_with_the_training_skeleton(ckpt, generated, tmp_path) -> None:
    paths = export_generation(ckpt, generated, tmp_path / "walk.bvh", "bvh", layout="source")
    assert [p.name for p in paths] == ["walk_000.bvh", "walk_001.bvh"]
    sk = ckpt.representation.skeleton_
    motions = generation_motions(ckpt, generated)
    for p, m in zip(paths, motions, strict=True):
        back = read_bvh(p)
        assert back.n_frames == 60 and abs(back.fps - ckpt.representation.fps_) < 1e-6
        assert back.skeleton.same_structure(sk)
        np.testing.assert_allclose(back.skeleton.offsets, sk.offsets, atol=1e-6)
        np.testing.assert_allclose(back.values, m.values, atol=2e-6)
        assert np.all(np.isfinite(back.values))
        # bone lengths of every frame are the skeleton's
        pos = back.positions(include_end_sites=True)
        parents = sk.point_parents(True)
        want = np.concatenate([sk.bone_lengths(), np.linalg.norm(sk.end_offsets, axis=1)])
        fixed = [
            k for k in range(1, len(parents)) if k >= sk.n_joints or not sk.position_columns(k)
        ]
        got = np.linalg.norm(pos[:, fixed] - pos[:, parents[fixed]], axis=2)
        np.testing.assert_allclose(got, np.broadcast_to(want[fixed], got.shape), atol=1e-4)
    # the two clips are different walks
    assert not np.allclose(read_bvh(paths[0]).values, read_bvh(paths[1]).values)


def test_bvh_is_written_in_the_standard_layout_by_default(ckpt, generated, tmp_path) -> None:
    paths = export_generation(ckpt, generated, tmp_path / "walk.bvh")
    sk = ckpt.representation.skeleton_
    for p, m in zip(paths, generation_motions(ckpt, generated), strict=True):
        back = read_bvh(p)
        bsk = back.skeleton
        assert is_standard(bsk) and bsk.names == sk.names
        assert np.array_equal(bsk.parents, sk.parents)
        assert bsk.channels[0][:3] == ("Xposition", "Yposition", "Zposition")
        assert all(len(c) == 3 for c in bsk.channels[1:])
        # the same figure, joint for joint (the root joint is re-placed under the hips)
        got, want = back.positions(True), m.positions(True)
        assert np.linalg.norm(got[:, 1:] - want[:, 1:], axis=-1).max() < 1e-4
        hips = sk.index("Hips")
        np.testing.assert_allclose(got[:, 0] + [0.0, bsk.offsets[hips][1], 0.0], got[:, hips])
        assert 80.0 < bsk.offsets[hips][1] < 110.0 and abs(got[0, 0, 1]) < 15.0
    # the source layout is the same walk in the training files' channels
    (src,) = export_generation(ckpt, generated, tmp_path / "src.bvh", layout="source")[:1]
    assert read_bvh(src).skeleton.same_structure(sk)
    with pytest.raises(ConfigError, match="standard, source"):
        export_generation(ckpt, generated, tmp_path / "x.bvh", layout="blender")


def test_euler_angles_are_continuous_through_full_turns(ckpt, tmp_path) -> None:
    rep = ckpt.representation
    rows = np.zeros((120, rep.n_dims_), np.float32)
    # a figure turning 9 degrees per frame: three full turns in 120 frames
    k = rep.dim_names_.index("root.heading_delta")
    rows[:, k] = (np.deg2rad(9.0) - rep.mean_[k]) / rep.std_[k]
    m = rows_to_motion(ckpt, rows, anchor=rows[0])
    # the turn is in the moving joint (source layout: Hips) or the root (standard layout: the
    # root joint turns with the heading)
    for layout, turning in (("source", rep.mover_), ("standard", 0)):
        path = write_motion(tmp_path / f"turn_{layout}.bvh", m, "bvh", layout)
        back = read_bvh(path)
        sk = back.skeleton
        rot = back.values[:, sk.rotation_columns(turning)]
        assert np.ptp(rot, axis=0).max() > 900.0  # the angles keep going beyond 360
        # the rotation turns 9 degrees a frame, and no channel ever jumps by a half turn or
        # more (a 360-degree flip, or the twin solution); near the middle angle's +-90 degrees
        # the other two may swing (gimbal lock) while the rotation itself moves smoothly
        R = sk.local_rotations(back.values)[:, turning]
        step = Rotation.from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]).magnitude()
        assert np.rad2deg(step).max() < 10.0
        for j in range(sk.n_joints):
            cols = sk.rotation_columns(j)
            if cols:
                assert np.abs(np.diff(back.values[:, cols], axis=0)).max() < 180.0


def test_csv_export_is_the_moda_layout(ckpt, generated, tmp_path) -> None:
    (path,) = export_generation(ckpt, generated, tmp_path / "walk.csv", "csv")[:1]
    data = np.loadtxt(path, delimiter=",")
    m = generation_motions(ckpt, generated)[0]
    pos = m.positions(include_end_sites=True)
    assert data.shape == (60, pos.shape[1] * 3)
    np.testing.assert_allclose(data.reshape(60, -1, 3), pos, atol=1e-4)


def test_npy_export_is_the_raw_rows(ckpt, generated, tmp_path) -> None:
    paths = export_generation(ckpt, generated, tmp_path / "walk", "npy")
    assert [p.name for p in paths] == ["walk_000.npy", "walk_001.npy"]
    for i, p in enumerate(paths):
        back = np.load(p, allow_pickle=False)
        assert back.dtype == np.float32 and np.array_equal(back, generated.rows[i])


def test_position_models_write_csv_and_refuse_bvh(data_root: Path, tmp_path) -> None:
    from affectmotion.affect import ContextCoding
    from affectmotion.corpus import load_corpus
    from affectmotion.model.checkpoint import Checkpoint
    from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
    from affectmotion.training import prepare_data, seed_windows

    clips = load_corpus("moda-positions", data_root)[:3]
    prep = prepare_data(clips, ContextCoding(), 6, holdout=["none"])
    cfg = FCRBMConfig(n_visible=prep.train.n_visible, n_context=2, n_hidden=16, n_factors=8)
    ck = Checkpoint(
        model=FCRBM.init(cfg, np.random.default_rng(0)),
        representation=prep.representation,
        seeds=seed_windows(prep.train, 2),
    )
    gen = generate(ck, np.zeros((20, 2), np.float32), 20, rng=0, n_gibbs=3)
    (path,) = export_generation(ck, gen, tmp_path / "pts.csv", "csv")
    skel = data_root / "moda" / "positions" / "ECU3.skel"
    back = read_position_csv(path, skel)
    from affectmotion.generate.export import reference_bone_lengths
    from affectmotion.mocap.positions import with_bone_lengths

    # the export puts the points on the skeleton's bone lengths (tests/test_positions.py)
    m = with_bone_lengths(generation_motions(ck, gen)[0], reference_bone_lengths(ck))
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-4)
    with pytest.raises(ConfigError, match="format csv"):
        export_generation(ck, gen, tmp_path / "pts.bvh", "bvh")


def test_output_names_and_formats() -> None:
    assert output_paths("a/walk.bvh", 1, "bvh") == [Path("a/walk.bvh")]
    assert output_paths("walk.bvh", 2, "npy") == [Path("walk_000.npy"), Path("walk_001.npy")]
    assert output_paths("walk", 1, "csv") == [Path("walk.csv")]
    assert len(output_paths("w", 1500, "bvh")) == 1500
    assert output_paths("w", 1500, "bvh")[-1] == Path("w_1499.bvh")
    assert format_of("x.npy") == "npy" and format_of("x.CSV") == "csv"
    assert format_of("x.bvh", "npy") == "npy" and format_of("x") == "bvh"
    with pytest.raises(ConfigError):
        format_of("x", "fbx")


def test_a_standard_layout_file_seeds_like_the_source_layout(ckpt, generated, tmp_path) -> None:
    """A generated file continues a walk (--seed-clip) the same in either layout."""
    (std,) = export_generation(ckpt, generated, tmp_path / "std.bvh")[:1]
    (src,) = export_generation(ckpt, generated, tmp_path / "src.bvh", layout="source")[:1]
    sched = transition([0, 0], [0, 0], hold=5, frames=5)
    a = generate(ckpt, sched, 10, rng=1, n_gibbs=5, seed_motion=read_bvh(std))
    b = generate(ckpt, sched, 10, rng=1, n_gibbs=5, seed_motion=read_bvh(src))
    np.testing.assert_allclose(a.seed_rows, b.seed_rows, atol=1e-4)
    np.testing.assert_allclose(a.rows, b.rows, atol=1e-3)
