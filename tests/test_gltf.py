"""The glTF 2.0 files we write are valid, and three.js plays them as our forward kinematics says.

``tests/js/play_gltf.mjs`` validates each file with the Khronos ``gltf-validator`` and loads it
with three.js's ``GLTFLoader``, plays its animation with an ``AnimationMixer`` and prints every
joint node's world position at every frame (and the skinned mesh's vertices at the first and
last). three 0.187.0 and gltf-validator 2.0.0-dev.3.10 are installed by ``.ci/run`` (``npm
install --prefix tests/js``); without node or them these tests fail, they do not skip, and they
need no network. Clips are kept to 60 frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib
import pytest

from _node import run_node
from affectmotion.cli.main import main
from affectmotion.errors import ConfigError, OutputError
from affectmotion.generate import export_generation, generate, generation_motions, transition
from affectmotion.generate.export import point_motion, write_motion
from affectmotion.mocap.bvh import read_bvh, write_bvh
from affectmotion.mocap.gltf import MAX_BONE_WIDTH_M, gltf_motion, metres_per_unit, write_gltf
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import resolve_model

VERSIONS = {"three": "0.187.0", "gltf-validator": "2.0.0-dev.3.10"}
TOLERANCE = 1e-3  # file units (cm for Bandai), at every joint of every frame
FRAMES = 60


def play(paths: list[Path]) -> list[dict]:
    """The validator's report and three.js's view of each file (see the module docstring)."""
    return run_node("play_gltf.mjs", paths, VERSIONS, "play glTF files in three.js")


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N,)`` distance of each point to the nearest of the segments ``a[s] -> b[s]``."""
    ab = b - a
    t = np.einsum("nsk,sk->ns", points[:, None] - a[None], ab) / np.maximum((ab**2).sum(-1), 1e-12)
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=-1).min(axis=1)


def check_plays_as_our_fk(path: Path, info: dict, motion: Motion, layout: str = "standard") -> str:
    """No validator error or warning; every joint and End Site at every frame within TOLERANCE
    (file units) of our FK of the motion as the file animates it, bones at their lengths, the
    skinned mesh on the bones; returns the length unit the file was scaled from."""
    report = info["validation"]
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    shown = gltf_motion(motion, layout)
    sk = shown.skeleton
    unit, scale = metres_per_unit(sk)
    assert info["finite"] and info["frames"] == shown.n_frames
    assert info["names"] == sk.point_names(include_end_sites=True)
    assert info["skinned"] == len(info["names"])  # every joint node is a bone of the skin
    got = np.asarray(info["positions"], dtype=np.float64) / scale
    want = shown.positions(include_end_sites=True)
    assert got.shape == want.shape
    err = float(np.linalg.norm(got - want, axis=-1).max())
    assert err <= TOLERANCE, f"{path.name}: three.js differs from our FK by {err:.3g} {unit}"
    parents = sk.point_parents(True)
    bones = np.linalg.norm(got[:, 1:] - got[:, parents[1:]], axis=-1)
    lengths = np.linalg.norm(want[:, 1:] - want[:, parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, lengths, atol=TOLERANCE)
    if shown.n_frames > 1:
        assert abs(info["frame_time"] - 1 / shown.fps) < 1e-6
    # the figure drawn: every vertex on a bone (within its width), every joint a bone's end
    for frame, vertices in zip((0, -1), info["vertices"], strict=False):  # one if one frame
        v = np.asarray(vertices) / scale
        joints = got[frame]
        gap = segment_distance(v, joints[parents[1:]], joints[1:])
        assert gap.max() <= MAX_BONE_WIDTH_M / scale + TOLERANCE
        nearest = np.linalg.norm(joints[1:, None] - v[None], axis=-1).min(axis=1)
        assert nearest.max() <= TOLERANCE
    return unit


@pytest.fixture(scope="module")
def shipped():
    return load_checkpoint(resolve_model("bandai-walk"))


def test_generated_gltf_validates_and_plays_as_our_fk(shipped, tmp_path) -> None:
    gen = generate(shipped, transition([1, 1], [-1, -1], hold=20, frames=20), FRAMES, rng=5,
                   n_gibbs=10)  # fmt: skip
    (glb,) = export_generation(shipped, gen, tmp_path / "walk.glb", "glb")
    (gltf,) = export_generation(shipped, gen, tmp_path / "walk.gltf", "gltf")
    (motion,) = generation_motions(shipped, gen, "walk")
    # through the CLI, beside the BVH of the same seed: the same figure
    args = ["generate", "--valence", "-1", "--arousal", "1", "--frames", "30", "--seed", "3",
            "--gibbs", "5", "--quiet"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "cli.glb")]) == 0
    assert main([*args, "--out", str(tmp_path / "cli.bvh")]) == 0
    cli = read_bvh(tmp_path / "cli.bvh")
    infos = play([glb, gltf, tmp_path / "cli.glb"])
    for path, info in zip((glb, gltf), infos[:2], strict=True):
        assert check_plays_as_our_fk(path, info, motion) == "cm"
        # the figure three.js shows is the one generated (the root joint re-placed under it)
        got = np.asarray(info["positions"])[:, 1:] / 0.01
        want = motion.positions(include_end_sites=True)[:, 1:]
        assert np.linalg.norm(got - want, axis=-1).max() <= TOLERANCE
        # it starts near the origin, on the ground, and walks to +Z, in metres
        root, hips = np.asarray(info["positions"])[:, 0], np.asarray(info["positions"])[:, 1]
        assert np.hypot(root[0, 0], root[0, 2]) < 0.2 and abs(root[0, 1]) < 0.1
        assert 0.8 < hips[0, 1] < 1.1 and hips[-1, 2] - hips[0, 2] > 0.5
    check_plays_as_our_fk(tmp_path / "cli.glb", infos[2], cli)
    asset = pygltflib.GLTF2().load(str(glb)).asset
    assert asset.extras["source_units"] == "cm" and asset.extras["metres_per_unit"] == 0.01
    # same motion, same bytes
    again = write_gltf(tmp_path / "again.glb", motion)
    assert again.read_bytes() == glb.read_bytes()


def test_recorded_clips_reexported_play_as_recorded(data_root: Path, tmp_path, capsys) -> None:
    bandai = data_root / "bandai"
    happy = bandai / "dataset-1/data/dataset-1_walk_happy_001.bvh"
    sources = [
        (happy, "standard"),
        (bandai / "dataset-1/data/dataset-1_walk_normal_002.bvh", "standard"),  # joint_Root moves
        (sorted((bandai / "dataset-2-walk/data").glob("*.bvh"))[0], "standard"),
        (sorted((data_root / "moda" / "bvh").glob("*.bvh"))[0], "standard"),  # inches, 120 fps
        (happy, "source"),  # six channels a joint: glTF translations replace the rest offsets
    ]
    clips, outs = [], []
    for i, (src, layout) in enumerate(sources):
        clips.append(read_bvh(src).slice(0, FRAMES))
        suffix = ".gltf" if i % 2 else ".glb"
        outs.append(write_gltf(tmp_path / f"{i}_{src.stem}{suffix}", clips[-1], layout=layout))
    # and through the CLI, as a user rewrites a recording (here a 60-frame piece of one)
    piece = write_bvh(tmp_path / "piece.bvh", clips[0])
    cli_out = tmp_path / "roundtrip.glb"
    assert main(["data", "roundtrip", str(piece), "--out", str(cli_out),
                 "--convention", "standard"]) == 0  # fmt: skip
    assert "max " in capsys.readouterr().out
    infos = play([*outs, cli_out])
    units = []
    for (src, layout), clip, out, info in zip(sources, clips, outs, infos, strict=False):
        units.append(check_plays_as_our_fk(out, info, clip, layout))
        # ... and shows the recording: every point where the source file puts it, but the root
        # joint, which the standard layout re-places under the hips (Bandai's joint_Root)
        want = clip.positions(include_end_sites=True)
        keep = slice(1, None) if layout == "standard" and src.parent.name == "data" else slice(None)
        got = np.asarray(info["positions"]) / metres_per_unit(clip.skeleton)[1]
        assert np.linalg.norm(got[:, keep] - want[:, keep], axis=-1).max() <= TOLERANCE
    assert units == ["cm", "cm", "cm", "in", "cm"]
    # the round trip itself moves joints a bit (as its BVH does)
    got = np.asarray(infos[-1]["positions"])[:, 1:] / 0.01
    want = clips[0].positions(include_end_sites=True)[:, 1:]
    assert infos[-1]["validation"]["numErrors"] == 0
    assert np.linalg.norm(got - want, axis=-1).max() <= 1e-2


def test_short_clips_are_valid(data_root: Path, tmp_path) -> None:
    """One frame: an animation of one keyframe; no frames: the skeleton and mesh alone."""
    clip = read_bvh(data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh")
    one = write_gltf(tmp_path / "one.glb", clip.slice(0, 1))
    none = write_gltf(tmp_path / "none.gltf", clip.slice(0, 0))
    info_one, info_none = play([one, none])
    check_plays_as_our_fk(one, info_one, clip.slice(0, 1))
    assert info_none["validation"]["numErrors"] == 0 and info_none["tracks"] == 0
    assert pygltflib.GLTF2().load(str(none)).animations == []


def test_a_point_motion_cannot_be_written_as_gltf(data_root: Path, tmp_path, capsys) -> None:
    """Position models and point motions: a one-line error naming what can be written, and
    nothing written."""
    args = ["generate", "--model", "moda-positions", "--valence", "0.5", "--arousal", "0.5",
            "--frames", "10", "--quiet"]  # fmt: skip
    for out in (["--out", str(tmp_path / "y.glb")], ["--out", str(tmp_path / "y"), "--format",
                                                     "gltf"]):  # fmt: skip
        assert main([*args, *out]) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and "glTF" in err and "csv" in err and "npy" in err
        assert str(tmp_path / "y") in err
    assert not list(tmp_path.iterdir())
    clip = read_bvh(data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh").slice(0, 5)
    points = point_motion(clip)
    for fmt in ("glb", "gltf"):
        with pytest.raises(ConfigError, match="csv"):
            write_motion(tmp_path / f"p.{fmt}", points, fmt)
    with pytest.raises(ConfigError, match="position CSV"):
        write_gltf(tmp_path / "p.glb", points)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="auto, m, cm, mm, in"):
        write_gltf(tmp_path / "p.glb", clip, units="furlong")
    with pytest.raises(ConfigError, match=r"\.glb \(binary\) or \.gltf"):
        write_gltf(tmp_path / "p.fbx", clip)
    assert not list(tmp_path.iterdir())
    # an unwritable output is one line naming it, and leaves nothing behind
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="file"):
        write_gltf(tmp_path / "file" / "x.glb", clip)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    # data roundtrip says which outputs a BVH input can have
    src = data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh"
    assert main(["data", "roundtrip", str(src), "--out", str(tmp_path / "x.fbx")]) == 2
    assert ".glb" in capsys.readouterr().err
