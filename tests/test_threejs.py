"""The BVH files we write play in three.js as our forward kinematics says, frame by frame.

``tests/js/play_bvh.mjs`` loads each file with three.js's ``BVHLoader``, plays its clip with an
``AnimationMixer`` and prints every bone's world position at every frame. three.js 0.187.0 is
installed by ``.ci/run`` (``npm install --prefix tests/js``); without node or three these tests
fail, they do not skip, and they need no network.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from _node import JS, run_node
from affectmotion.cli.main import main
from affectmotion.generate import export_generation, generate, generation_motions, transition
from affectmotion.mocap.bvh import read_bvh, write_bvh
from affectmotion.mocap.convention import is_standard, standard_layout
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import resolve_model

THREE_VERSION = "0.187.0"
TOLERANCE = 1e-3  # file units (cm for Bandai), at every joint of every frame


def play(paths: list[Path]) -> list[dict]:
    """three.js's view of each file: names, frames, frame time, positions (frame, bone, xyz)."""
    return run_node("play_bvh.mjs", paths, {"three": THREE_VERSION}, "play BVH files in three.js")


def points(info: dict) -> np.ndarray:
    """three.js's positions in our point order: joints in file order, then the end sites."""
    p = np.asarray(info["positions"], dtype=np.float64)
    ends = [i for i, n in enumerate(info["names"]) if n == "ENDSITE"]
    joints = [i for i, n in enumerate(info["names"]) if n != "ENDSITE"]
    return np.concatenate([p[:, joints], p[:, ends]], axis=1)


def check_plays_as_our_fk(path: Path, info: dict) -> float:
    """Every point at every frame within TOLERANCE of our forward kinematics of the file, and
    every bone at the skeleton's length; returns the largest error."""
    m = read_bvh(path)
    sk = m.skeleton
    assert info["finite"] and info["frames"] == m.n_frames
    assert [n for n in info["names"] if n != "ENDSITE"] == sk.names
    got, want = points(info), m.positions(include_end_sites=True)
    assert got.shape == want.shape
    err = float(np.linalg.norm(got - want, axis=-1).max())
    assert err <= TOLERANCE, f"{path.name}: three.js differs from our FK by {err:.3g}"
    parents = sk.point_parents(True)
    lengths = np.concatenate([sk.bone_lengths(), np.linalg.norm(sk.end_offsets, axis=1)])
    bones = np.linalg.norm(got[:, 1:] - got[:, parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(lengths[1:], bones.shape), atol=TOLERANCE)
    return err


@pytest.fixture(scope="module")
def shipped():
    return load_checkpoint(resolve_model("bandai-walk"))


def test_generated_bvh_plays_in_three_js_as_our_fk(shipped, tmp_path) -> None:
    gen = generate(shipped, transition([1, 1], [-1, -1], hold=10, frames=20), 60, count=2,
                   rng=5, n_gibbs=10)  # fmt: skip
    paths = export_generation(shipped, gen, tmp_path / "walk.bvh")  # the default layout
    infos = play(paths)
    for path, info, motion in zip(paths, infos, generation_motions(shipped, gen), strict=True):
        assert is_standard(read_bvh(path).skeleton)
        check_plays_as_our_fk(path, info)
        assert abs(info["frame_time"] - 1 / shipped.representation.fps_) < 1e-6
        # the figure three.js shows is the one generated (the root joint re-placed under it)
        got = points(info)[:, 1:]
        want = motion.positions(include_end_sites=True)[:, 1:]
        assert np.linalg.norm(got - want, axis=-1).max() <= TOLERANCE
        # it starts near the origin, on the ground (the root under the hips), and walks to +Z
        root, hips = points(info)[:, 0], points(info)[:, 1]
        assert np.hypot(root[0, 0], root[0, 2]) < 20.0 and abs(root[0, 1]) < 10.0
        assert 80.0 < hips[0, 1] < 110.0 and hips[-1, 2] - hips[0, 2] > 50.0


def test_recorded_bvh_reexported_plays_in_three_js(data_root: Path, tmp_path, capsys) -> None:
    bandai = data_root / "bandai"
    sources = [
        bandai / "dataset-1/data/dataset-1_walk_happy_001.bvh",
        bandai / "dataset-1/data/dataset-1_walk_normal_002.bvh",  # its joint_Root moves too
        sorted((bandai / "dataset-2-walk/data").glob("*.bvh"))[0],
        *sorted((data_root / "moda" / "bvh").glob("*.bvh"))[:2],
    ]
    outs = []
    for src in sources[1:]:
        outs.append(write_bvh(tmp_path / src.name, standard_layout(read_bvh(src))))
    # and through the CLI, as a user rewrites a recording
    cli_out = tmp_path / "roundtrip.bvh"
    assert main(["data", "roundtrip", str(sources[0]), "--out", str(cli_out),
                 "--convention", "standard"]) == 0  # fmt: skip
    assert "max " in capsys.readouterr().out
    outs.insert(0, cli_out)
    for src, out, info in zip(sources, outs, play(outs), strict=True):
        assert is_standard(read_bvh(out).skeleton)
        check_plays_as_our_fk(out, info)
        # ... and shows the recording: every point where the source file puts it, but the root
        # joint, which the standard layout re-places under the hips (Bandai's joint_Root)
        original = read_bvh(src)
        want = original.positions(include_end_sites=True)
        keep = slice(1, None) if original.skeleton.names[0] == "joint_Root" else slice(None)
        tol = 1e-2 if out is cli_out else TOLERANCE  # the round trip itself moves joints a bit
        assert np.linalg.norm(points(info)[:, keep] - want[:, keep], axis=-1).max() <= tol


def test_the_source_layout_is_what_three_js_plays_wrong(shipped, tmp_path) -> None:
    """Why the standard layout is the default: three.js adds Bandai's per-joint position
    channels to the OFFSETs, so the same walk in the source layout plays at double size."""
    gen = generate(shipped, transition([0, 0], [0, 0], hold=5, frames=5), 20, rng=0, n_gibbs=5)
    (src,) = export_generation(shipped, gen, tmp_path / "src.bvh", layout="source")
    (std,) = export_generation(shipped, gen, tmp_path / "std.bvh")
    assert not is_standard(read_bvh(src).skeleton)
    info_src, info_std = play([src, std])
    sk = read_bvh(src).skeleton
    hips, head = sk.index("Hips"), sk.index("Head")
    ours = read_bvh(src).positions()
    span = np.linalg.norm(ours[:, head] - ours[:, hips], axis=-1)
    for info, factor in ((info_std, 1.0), (info_src, 2.0)):
        p = points(info)
        shown = np.linalg.norm(p[:, head] - p[:, hips], axis=-1)
        np.testing.assert_allclose(shown, factor * span, rtol=0.02)


def test_three_js_reads_names_offsets_and_frame_time(shipped, tmp_path) -> None:
    gen = generate(shipped, transition([1, -1], [1, -1], hold=5, frames=5), 30, rng=1, n_gibbs=5)
    (path,) = export_generation(shipped, gen, tmp_path / "one.bvh")
    (info,) = play([path])
    sk = read_bvh(path).skeleton
    assert info["frames"] == 30 and abs(info["frame_time"] - 1 / 30) < 1e-6
    assert [n for n in info["names"] if n != "ENDSITE"] == sk.names
    assert len(info["names"]) == sk.n_joints + len(sk.end_parents)


def test_three_js_rejects_a_truncated_file(shipped, tmp_path) -> None:
    """The independent reader is a real check: it fails on a broken file."""
    gen = generate(shipped, transition([0, 0], [0, 0], hold=5, frames=5), 20, rng=0, n_gibbs=5)
    (path,) = export_generation(shipped, gen, tmp_path / "one.bvh")
    bad = tmp_path / "bad.bvh"
    bad.write_text(path.read_text()[:2000])
    res = subprocess.run(["node", str(JS / "play_bvh.mjs"), str(bad)], cwd=JS,
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert res.returncode != 0
