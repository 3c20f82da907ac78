"""``affectmotion generate`` end to end, with a small FCRBM trained by ``affectmotion train``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import cache_dir, trained_checkpoint_path, walk_paths
from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import load_checkpoint
from test_threejs import check_plays_as_our_fk, play


@pytest.fixture(scope="session")
def model_path(data_root: Path, request, tmp_path_factory) -> Path:
    return trained_checkpoint_path(data_root, cache_dir(request, tmp_path_factory))


def run(*args: str) -> int:
    return main(["generate", *map(str, args), "--quiet"])


def test_generate_writes_a_bvh_walk_that_two_readers_accept(model_path, tmp_path) -> None:
    out = tmp_path / "walk.bvh"
    assert run("--model", model_path, "--valence", 0.5, "--arousal", 1, "--frames", 90,
               "--out", out, "--seed", 1) == 0  # fmt: skip
    m = read_bvh(out)
    ck = load_checkpoint(model_path)
    sk = ck.representation.skeleton_
    assert m.n_frames == 90 and abs(m.fps - 30.0) < 1e-6
    # the standard layout (translation on the root only) of the training skeleton's joints
    assert m.skeleton.names == sk.names and np.array_equal(m.skeleton.parents, sk.parents)
    assert np.all(np.isfinite(m.values))
    (info,) = play([out])
    check_plays_as_our_fk(out, info)  # three.js shows what our forward kinematics says
    assert len(info["names"]) == sk.n_joints + len(sk.end_parents)
    src = tmp_path / "src.bvh"  # --bvh-layout source: the training files' channels and offsets
    assert run("--model", model_path, "--valence", 0.5, "--arousal", 1, "--frames", 90,
               "--out", src, "--seed", 1, "--bvh-layout", "source") == 0  # fmt: skip
    s = read_bvh(src)
    assert s.skeleton.same_structure(sk) and np.allclose(s.skeleton.offsets, sk.offsets, atol=1e-6)
    assert np.linalg.norm(s.positions()[:, 1:] - m.positions()[:, 1:], axis=-1).max() < 1e-4
    # the figure walks: its root moves over the ground
    hips = m.positions()[:, ck.representation.mover_]
    assert np.hypot(*(hips[-1, [0, 2]] - hips[0, [0, 2]])) > 30.0  # cm in 3 s


def test_the_seed_makes_runs_repeatable(model_path, tmp_path) -> None:
    a, b, c = tmp_path / "a.bvh", tmp_path / "b.bvh", tmp_path / "c.bvh"
    common = ("--model", model_path, "--valence", -1, "--arousal", -1, "--frames", 40)
    assert run(*common, "--out", a, "--seed", 7) == 0
    assert run(*common, "--out", b, "--seed", 7) == 0
    assert run(*common, "--out", c, "--seed", 8) == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_count_writes_numbered_clips_in_every_format(model_path, tmp_path) -> None:
    common = ("--model", model_path, "--valence", 0, "--arousal", 0, "--frames", 30)
    assert run(*common, "--out", tmp_path / "w.bvh", "--count", 3, "--seed", 2) == 0
    names = sorted(p.name for p in tmp_path.glob("w_*.bvh"))
    assert names == ["w_000.bvh", "w_001.bvh", "w_002.bvh"]
    clips = [read_bvh(tmp_path / n).values for n in names]
    assert not np.allclose(clips[0], clips[1])
    assert run(*common, "--out", tmp_path / "w.bvh", "--format", "npy", "--seed", 2) == 0
    rows = np.load(tmp_path / "w.npy")
    assert rows.shape == (30, load_checkpoint(model_path).representation.n_dims_)
    assert run(*common, "--out", tmp_path / "p.csv", "--seed", 2) == 0
    pos = np.loadtxt(tmp_path / "p.csv", delimiter=",")
    assert pos.shape == (30, 27 * 3)
    # clip 0 of a count run is the single clip of the same seed, in every format
    single = read_bvh(tmp_path / "w_000.bvh")
    assert run(*common, "--out", tmp_path / "one.bvh", "--seed", 2) == 0
    np.testing.assert_allclose(read_bvh(tmp_path / "one.bvh").values, single.values, atol=1e-3)


def test_transition_options_ramp_the_state(model_path, tmp_path) -> None:
    out = tmp_path / "t.npy"
    assert run("--model", model_path, "--valence", 0, "--arousal", -1, "--to-arousal", 1,
               "--hold", "1s", "--transition", 15, "--frames", 60, "--out", out,
               "--seed", 3) == 0  # fmt: skip
    assert np.load(out).shape[0] == 60
    sched = tmp_path / "s.csv"
    sched.write_text("frame,valence,arousal\n0,-1,-1\n29,1,1\n")
    out2 = tmp_path / "k.bvh"
    assert run("--model", model_path, "--schedule", sched, "--out", out2, "--seed", 3) == 0
    assert read_bvh(out2).n_frames == 30  # up to the last keyframe


def test_seed_clip_continues_from_its_end(model_path, data_root: Path, tmp_path) -> None:
    clip_path = walk_paths(data_root)[0]
    out = tmp_path / "cont.bvh"
    assert run("--model", model_path, "--valence", 1, "--arousal", 1, "--frames", 20,
               "--seed-clip", clip_path, "--out", out, "--seed", 0) == 0  # fmt: skip
    clip, gen = read_bvh(clip_path), read_bvh(out)
    rep = load_checkpoint(model_path).representation
    end = clip.positions()[-1, rep.mover_]
    first = gen.positions()[0, rep.mover_]
    assert np.hypot(first[0] - end[0], first[2] - end[2]) < 20.0  # one frame of walking


def test_user_errors_are_one_line_messages(model_path, tmp_path, capsys) -> None:
    out = tmp_path / "x.bvh"
    cases = [
        (("--model", model_path, "--valence", 0, "--frames", 5, "--out", out), "--arousal"),
        (("--model", model_path, "--valence", 0, "--arousal", 0, "--out", out), "--frames"),
        (
            (
                "--model",
                tmp_path / "none.npz",
                "--valence",
                0,
                "--arousal",
                0,
                "--frames",
                5,
                "--out",
                out,
            ),
            "no such checkpoint",
        ),
        (
            ("--model", model_path, "--schedule", tmp_path / "none.csv", "--out", out),
            "cannot read the schedule",
        ),
        (
            (
                "--model",
                model_path,
                "--valence",
                0,
                "--arousal",
                0,
                "--frames",
                5,
                "--context",
                "dominance=1",
                "--out",
                out,
            ),
            "dominance",
        ),
    ]
    for args, message in cases:
        assert run(*args) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_without_model_the_packaged_one_is_used_or_the_error_says_what_to_do(
    tmp_path, capsys
) -> None:
    from affectmotion.errors import AffectMotionError
    from affectmotion.pretrained import default_model_path

    try:
        default_model_path()
    except AffectMotionError:
        assert run("--valence", 0, "--arousal", 0, "--frames", 5, "--out", tmp_path / "x") == 2
        assert "--model" in capsys.readouterr().err
    else:  # a pretrained model is installed: it generates
        assert run("--valence", 0, "--arousal", 0, "--frames", 5, "--out", tmp_path / "x") == 0
        assert read_bvh(tmp_path / "x.bvh").n_frames == 5


def test_a_shipped_model_is_chosen_by_name(tmp_path, monkeypatch) -> None:
    # the paper's own actor: the MoDa position model writes the MoDa CSV layout (34 points)
    common = ("--valence", 1, "--arousal", 1, "--frames", 12, "--seed", 1)
    assert run("--model", "moda-positions", *common, "--out", tmp_path / "m.csv") == 0
    pos = np.loadtxt(tmp_path / "m.csv", delimiter=",")
    assert pos.shape == (12, 34 * 3) and np.all(np.isfinite(pos))
    assert run("--model", "bandai-walk", *common, "--out", tmp_path / "b.bvh") == 0
    assert read_bvh(tmp_path / "b.bvh").n_frames == 12
    # a file of that name in the working directory is a path, not the shipped model
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bandai-walk").write_text("not a checkpoint")
    assert run("--model", "bandai-walk", *common, "--out", tmp_path / "c.bvh") == 2
