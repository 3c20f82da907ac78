"""Hostile motions beyond single malformed files (issue 21 items 2-5): frame-time and frame-rate
bounds on reading and writing, physical value bounds, the representation's fit checks, clips too
short to train on, and a 5,001-joint chain through the parser, writer, forward kinematics,
resampling and ``data roundtrip`` without recursion."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from _hostile_corpus import N_FRAMES, chain_bvh, motion_text, point_positions, walk_values
from affectmotion.affect import ContextCoding
from affectmotion.cli.main import main
from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError, MocapFormatError
from affectmotion.mocap.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from affectmotion.mocap.positions import PointMotion, read_position_csv, write_position_csv
from affectmotion.mocap.resample import resample
from affectmotion.mocap.skeleton import MAX_ANGLE, MAX_POSITION, Motion
from affectmotion.representation import Representation
from affectmotion.training.dataset import prepare_data


@pytest.fixture(scope="module")
def chain_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("deep") / "chain.bvh"
    path.write_text(chain_bvh(5001, n_frames=4))
    return path


# -- frame time and frame rate -----------------------------------------------------------------


@pytest.mark.parametrize("frame_time", ["0.0001", "10", "0.00833333", "0.0333333"])
def test_frame_times_within_the_bounds_are_read(frame_time: str) -> None:
    m = parse_bvh(motion_text(walk_values(), frame_time=frame_time))
    assert m.fps == pytest.approx(1 / float(frame_time), rel=1e-3)


@pytest.mark.parametrize(
    "frame_time", ["0.00009999", "10.001", "1e300", "1e-300", "0", "-0.03", "nan", "inf"]
)
def test_frame_times_beyond_the_bounds_are_refused_naming_file_and_line(frame_time: str) -> None:
    text = motion_text(walk_values(), frame_time=frame_time)
    line = text.splitlines().index(f"Frame Time: {frame_time}") + 1
    with pytest.raises(MocapFormatError, match=rf"^x\.bvh:{line}: frame time .* \[0\.0001, 10\] s"):
        parse_bvh(text, "x.bvh")


def test_roundtrip_at_the_highest_rate_writes_a_file_that_reads_back(tmp_path, capsys) -> None:
    src = tmp_path / "fast.bvh"
    src.write_text(motion_text(walk_values(), frame_time="0.0001"))
    out = tmp_path / "out.bvh"
    assert main(["data", "roundtrip", str(src), "--out", str(out)]) == 0
    assert "Frame Time: 0.00010000" in out.read_text()
    assert read_bvh(out).fps == 10000.0
    assert main(["data", "roundtrip", str(src), "--out", str(out), "--fps", "0.1"]) == 0
    assert read_bvh(out).fps == pytest.approx(0.1)


@pytest.mark.parametrize("fps", [20000.0, 0.05])
def test_write_bvh_refuses_a_rate_it_could_not_read_back(tmp_path, fps: float) -> None:
    m = parse_bvh(motion_text(walk_values()))
    fast = Motion(m.skeleton, m.values, fps)
    with pytest.raises(MocapFormatError, match="refusing to write"):
        write_bvh(tmp_path / "x.bvh", fast)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fps", [0.01, 20000.0, float("nan")])
def test_position_csv_rate_beyond_the_bounds_is_refused(tmp_path, fps: float) -> None:
    from _hostile_corpus import csv_text, skel_text

    (tmp_path / "b.skel").write_text(skel_text())
    (tmp_path / "p.csv").write_text(csv_text(point_positions()))
    assert read_position_csv(tmp_path / "p.csv", fps=30.0).n_frames == N_FRAMES
    with pytest.raises(MocapFormatError, match=r"p\.csv.*fps is outside"):
        read_position_csv(tmp_path / "p.csv", fps=fps)


# -- physical bounds ---------------------------------------------------------------------------


def test_values_at_the_bounds_are_read_and_beyond_them_refused_naming_the_channel() -> None:
    ok = walk_values()
    ok[3, 7], ok[4, 0] = MAX_ANGLE, -MAX_POSITION
    assert parse_bvh(motion_text(ok)).values[3, 7] == MAX_ANGLE
    for col, value, channel in [
        (7, 1.01 * MAX_ANGLE, "LeftLeg.Xrotation"),
        (2, 1e200, "Hips.Zposition"),
        (12, -1e308, "Spine.Zrotation"),
    ]:
        bad = walk_values()
        bad[6, col] = value
        text = motion_text(bad)
        line = text.splitlines().index("Frame Time: 0.0333333") + 1 + 7
        with pytest.raises(MocapFormatError, match=rf"^x\.bvh:{line}: frame 6: {channel} = "):
            parse_bvh(text, "x.bvh")


def test_writers_refuse_values_their_readers_would_refuse(tmp_path) -> None:
    m = parse_bvh(motion_text(walk_values()))
    v = m.values.copy()
    v[2, 7] = 1e9
    with pytest.raises(MocapFormatError, match=r"x\.bvh: refusing to write: frame 2: LeftLeg"):
        write_bvh(tmp_path / "x.bvh", Motion(m.skeleton, v, m.fps))
    pos = point_positions()
    pos[1, 1, 1] = 1e12
    pm = PointMotion(["a", "b", "c", "d", "e"], [-1, 0, 1, 0, 3], pos, 30.0)
    with pytest.raises(MocapFormatError, match="refusing to write positions beyond"):
        write_position_csv(tmp_path / "p.csv", pm)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("value", [np.nan, np.inf, 1e308, 1e12])
def test_representation_fit_refuses_motions_beyond_the_bounds(value: float) -> None:
    """A motion built in Python skips the reader: fit checks it (no inf std, no warnings)."""
    m = parse_bvh(motion_text(walk_values()))
    v = m.values.copy()
    v[3, 7] = value
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MocapFormatError, match=r"^made: frame 3: LeftLeg\.Xrotation"):
            Representation().fit([Motion(m.skeleton, v, m.fps, name="made")])
    pos = point_positions()
    pos[2, 1, 0] = value
    pm = PointMotion(["Hips", "LeftUpLeg", "c", "RightUpLeg", "e"], [-1, 0, 1, 0, 3], pos, 30.0)
    with pytest.raises(MocapFormatError, match="frame 2"):
        Representation().fit([pm])


def test_a_fitted_representation_has_finite_bounded_statistics() -> None:
    v = walk_values()
    v[:, 2] += np.linspace(0, 0.9 * MAX_POSITION, N_FRAMES)  # fast, but within the bounds
    rep = Representation().fit([parse_bvh(motion_text(v))])
    assert np.isfinite(rep.std_).all() and np.isfinite(rep.mean_).all()


# -- short clips in training -------------------------------------------------------------------


def test_clips_too_short_to_train_on_are_refused_by_name() -> None:
    def clip(n: int, name: str) -> Clip:
        m = parse_bvh(motion_text(walk_values(n)), f"{name}.bvh")
        return Clip(m, {"valence": 0.5, "arousal": 0.5}, name)

    clips = [clip(40, "long"), clip(1, "one"), clip(2, "two"), clip(7, "seven")]
    coding = ContextCoding(names=("valence", "arousal"))
    with pytest.raises(ConfigError, match=r"2 clip\(s\) .* order 6 .*one.bvh \(1\), two.bvh \(2\)"):
        prepare_data(clips, coding, order=6, holdout=["none"])
    prep = prepare_data([clips[0], clips[3]], coding, order=6, holdout=["none"])
    assert prep.train.n_frames == (40 - 6) + (7 - 6)  # the 7-frame clip adds its one frame


# -- a 5,001-joint chain -----------------------------------------------------------------------


def test_a_deep_chain_reads_writes_and_moves_without_recursion(chain_path, tmp_path) -> None:
    m = read_bvh(chain_path)
    assert m.skeleton.n_joints == 5001 and m.n_frames == 4
    text = format_bvh(m)
    assert len(text) < 4_000_000  # indentation capped: the file is not quadratic in the depth
    back = parse_bvh(text)
    np.testing.assert_allclose(back.values, m.values, atol=1e-6)
    pos = m.positions(include_end_sites=True)
    assert pos.shape == (4, 5002, 3) and np.isfinite(pos).all()
    assert resample(m, 120.0).n_frames == 13
    write_bvh(tmp_path / "w.bvh", m)
    assert read_bvh(tmp_path / "w.bvh").skeleton.names == m.skeleton.names


def test_a_deep_chain_roundtrips_quickly(chain_path, tmp_path, capsys) -> None:
    out = tmp_path / "rt.bvh"
    t0 = time.perf_counter()
    assert main(["data", "roundtrip", str(chain_path), "--out", str(out)]) == 0
    seconds = time.perf_counter() - t0
    assert seconds < 20, seconds  # was a RecursionError after 26 s; ~2 s here
    assert "position error" in capsys.readouterr().out
    assert read_bvh(out).skeleton.n_joints == 5001


def test_a_skeleton_with_new_channels_recomputes_its_columns() -> None:
    m = parse_bvh(motion_text(walk_values()))
    sk = m.skeleton
    assert sk.rotation_columns(1) == [6, 7, 8]
    sk.channels = [sk.channels[0], ("Xrotation",), *sk.channels[2:]]
    assert sk.rotation_columns(1) == [6] and sk.rotation_order(1) == "X"


@pytest.mark.parametrize("fps", [0.01, 20000.0, float("nan"), 0.0])
def test_resampling_to_a_rate_beyond_the_bounds_is_refused(fps: float) -> None:
    m = parse_bvh(motion_text(walk_values()))
    with pytest.raises(ConfigError, match=r"target fps must be in \[0\.1, 10000\]"):
        resample(m, fps)


def test_resampling_that_would_exhaust_memory_is_refused_before_allocating() -> None:
    m = parse_bvh(motion_text(walk_values(), frame_time="10"))  # 40 frames at 0.1 fps
    with pytest.raises(ConfigError, match=r"would be 3899611 frames of 15 values, more than"):
        resample(m, 9999.0)  # 3.9 million frames: refused before anything is allocated
    assert resample(m, 3.0).n_frames == 39 * 30 + 1
