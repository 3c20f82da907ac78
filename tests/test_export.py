"""Export of generated motion: BVH (read back by our reader and by three.js), CSV and NPY."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _generate_helpers import REPO, random_checkpoint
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
from affectmotion.mocap.positions import read_position_csv

THREE_VERSION = "0.187.0"
THREE_DIR = REPO / "node_modules" / ".cache" / "affectmotion-three"
NODE_SCRIPT = """
import { readFileSync } from "node:fs";
import { BVHLoader } from "three/examples/jsm/loaders/BVHLoader.js";
const out = [];
for (const path of process.argv.slice(2)) {
  const r = new BVHLoader().parse(readFileSync(path, "utf8"));
  let finite = true;
  for (const t of r.clip.tracks) for (const v of t.values) if (!Number.isFinite(v)) finite = false;
  out.push({
    bones: r.skeleton.bones.length,
    names: r.skeleton.bones.map((b) => b.name),
    offsets: r.skeleton.bones.map((b) => b.position.length()),
    frames: r.clip.tracks[0].times.length,
    frame_time: r.clip.tracks[0].times[1] - r.clip.tracks[0].times[0],
    finite,
  });
}
console.log(JSON.stringify(out));
"""


def three_js() -> Path:
    """A folder with three.js installed (npm, once) and the parsing script."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.fail("node and npm are needed to check BVH files with three.js", pytrace=False)
    pkg = THREE_DIR / "node_modules" / "three" / "package.json"
    installed = pkg.is_file() and json.loads(pkg.read_text())["version"] == THREE_VERSION
    if not installed:
        THREE_DIR.mkdir(parents=True, exist_ok=True)
        (THREE_DIR / "package.json").write_text('{"private": true}\n')
        subprocess.run(
            ["npm", "install", "--no-audit", "--no-fund", "--no-package-lock",
             "--loglevel=error", f"three@{THREE_VERSION}"],
            cwd=THREE_DIR, check=True, capture_output=True, timeout=300,
        )  # fmt: skip
    (THREE_DIR / "parse_bvh.mjs").write_text(NODE_SCRIPT)
    return THREE_DIR


def parse_with_three(paths: list[Path]) -> list[dict]:
    d = three_js()
    res = subprocess.run(
        ["node", str(d / "parse_bvh.mjs"), *map(str, paths)],
        cwd=d, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def ckpt(data_root: Path):
    return random_checkpoint(data_root)


@pytest.fixture(scope="module")
def generated(ckpt):
    sched = transition([1, 1], [-1, -1], hold=10, frames=20)
    return generate(ckpt, sched, 60, count=2, rng=3, n_gibbs=10)


def test_bvh_files_read_back_with_the_training_skeleton(ckpt, generated, tmp_path) -> None:
    paths = export_generation(ckpt, generated, tmp_path / "walk.bvh", "bvh")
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


def test_three_js_parses_the_generated_files(ckpt, generated, tmp_path) -> None:
    paths = export_generation(ckpt, generated, tmp_path / "walk.bvh", "bvh")
    sk = ckpt.representation.skeleton_
    for info in parse_with_three(paths):
        assert info["finite"]
        assert info["frames"] == 60
        assert abs(info["frame_time"] - 1 / ckpt.representation.fps_) < 1e-6
        joints = [n for n in info["names"] if n != "ENDSITE"]
        assert joints == sk.names and info["bones"] == sk.n_joints + len(sk.end_parents)
        # three.js's bone offsets are the skeleton's (joints in file order, end sites after
        # their joint)
        ours = []
        ends = {int(p): e for e, p in enumerate(sk.end_parents)}
        for j in range(sk.n_joints):
            ours.append(np.linalg.norm(sk.offsets[j]))
            if j in ends:
                ours.append(np.linalg.norm(sk.end_offsets[ends[j]]))
        np.testing.assert_allclose(info["offsets"], ours, atol=1e-5)


def test_three_js_rejects_a_truncated_file(ckpt, generated, tmp_path) -> None:
    """The independent reader is a real check: it fails on a broken file."""
    (path,) = export_generation(ckpt, generated, tmp_path / "one.bvh", "bvh")[:1]
    bad = tmp_path / "bad.bvh"
    bad.write_text(path.read_text()[:2000])
    d = three_js()
    res = subprocess.run(["node", str(d / "parse_bvh.mjs"), str(bad)], cwd=d,
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert res.returncode != 0


def test_euler_angles_are_continuous_through_full_turns(ckpt, tmp_path) -> None:
    rep = ckpt.representation
    rows = np.zeros((120, rep.n_dims_), np.float32)
    # a figure turning 9 degrees per frame: three full turns in 120 frames
    k = rep.dim_names_.index("root.heading_delta")
    rows[:, k] = (np.deg2rad(9.0) - rep.mean_[k]) / rep.std_[k]
    m = rows_to_motion(ckpt, rows, anchor=rows[0])
    path = write_motion(tmp_path / "turn.bvh", m, "bvh")
    back = read_bvh(path)
    sk = back.skeleton
    hips = sk.rotation_columns(rep.mover_)
    rot = back.values[:, hips]
    assert np.ptp(rot, axis=0).max() > 900.0  # the angles keep going beyond 360
    # the rotation turns 9 degrees a frame, and no channel ever jumps by a half turn or more
    # (a 360-degree flip, or the twin solution); near the middle angle's +-90 degrees the
    # other two may swing (gimbal lock) while the rotation itself moves smoothly
    R = sk.local_rotations(back.values)[:, rep.mover_]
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
    m = generation_motions(ck, gen)[0]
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
