"""Affect schedules: constant, hold-then-ramp, keyframes and their CSV form."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.errors import ConfigError
from affectmotion.generate.schedule import (
    Schedule,
    constant,
    keyframes,
    read_schedule,
    transition,
)


def test_constant_gives_the_state_at_every_frame() -> None:
    v = constant(0.5, -1.0).values(7)
    assert v.shape == (7, 2) and v.dtype == np.float32
    assert np.all(v == np.float32([0.5, -1.0]))


def test_values_outside_the_unit_range_are_kept() -> None:
    v = constant(-1.5, 1.5).values(3)
    assert np.all(v[:, 0] == -1.5) and np.all(v[:, 1] == 1.5)
    t = transition([0, -2.0], [0, 2.0], hold=2, frames=4).values(10)
    assert t[:, 1].min() == -2.0 and t[:, 1].max() == 2.0


@pytest.mark.parametrize("hold,frames", [(0, 1), (0, 5), (1, 5), (10, 30), (7, 1)])
def test_transition_holds_then_ramps_linearly(hold: int, frames: int) -> None:
    a, b = np.array([-1.0, -1.0]), np.array([1.0, 0.5])
    n = hold + frames + 12
    v = transition(a, b, hold, frames).values(n).astype(np.float64)
    assert np.allclose(v[:hold], a)
    # the ramp: every step moves (b - a) / frames, the last ramp frame is at b, then b is held
    steps = np.diff(np.concatenate([a[None], v]), axis=0)
    assert np.allclose(steps[hold : hold + frames], (b - a) / frames, atol=1e-6)
    assert np.allclose(v[hold + frames - 1 :], b)
    assert np.allclose(steps[:hold], 0) and np.allclose(steps[hold + frames :], 0)


def test_transition_of_zero_frames_is_a_cut() -> None:
    v = transition([0, -1], [0, 1], hold=5, frames=0).values(10)
    assert np.all(v[:5, 1] == -1) and np.all(v[5:, 1] == 1)


def test_keyframes_interpolate_and_hold_outside() -> None:
    s = keyframes([2, 6], [[0, 0], [1, -1]])
    v = s.values(9)
    assert np.allclose(v[:3], [0, 0])
    assert np.allclose(v[4], [0.5, -0.5])
    assert np.allclose(v[6:], [1, -1])
    assert s.length == 7


def test_bad_keyframes_are_refused() -> None:
    with pytest.raises(ConfigError, match="increasing"):
        keyframes([3, 3], [[0, 0], [1, 1]])
    with pytest.raises(ConfigError, match="shape"):
        Schedule(np.array([0, 1]), np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="2 values"):
        constant(0.0, 1.0, 2.0)


def test_select_reorders_and_fills_extra_dimensions() -> None:
    s = keyframes([0, 10], [[0, 1], [1, 0]])
    t = s.select(["arousal", "valence", "dominance"], {"dominance": 0.25})
    v = t.values(11)
    assert np.allclose(v[0], [1, 0, 0.25]) and np.allclose(v[10], [0, 1, 0.25])
    with pytest.raises(ConfigError, match="dominance"):
        s.select(["valence", "arousal", "dominance"])


def test_csv_round_trip(tmp_path) -> None:
    s = Schedule(np.array([0, 30, 90]), np.array([[0, -1, 0.5], [1, 1, 0], [-1.5, 0, 1]]),
                 ("valence", "arousal", "dominance"))  # fmt: skip
    path = s.write(tmp_path / "s.csv")
    back = read_schedule(path)
    assert back.names == s.names
    assert np.array_equal(back.frames, s.frames)
    assert np.allclose(back.points, s.points)
    assert np.allclose(back.values(120), s.values(120))


def test_csv_skips_comments_and_blank_lines(tmp_path) -> None:
    p = tmp_path / "s.csv"
    p.write_text("# my schedule\nframe,valence,arousal\n\n0,0,0\n# later\n60, 1 ,-1\n")
    s = read_schedule(p)
    assert s.frames.tolist() == [0, 60] and np.allclose(s.points[1], [1, -1])


@pytest.mark.parametrize(
    "text,line,message",
    [
        ("frame,valence\n0,0\n", 1, "header must start"),
        ("frame,valence,arousal\n0,0\n", 2, "2 values, expected 3"),
        ("frame,valence,arousal\n0,0,0\nten,1,1\n", 3, "frame 'ten' is not a number"),
        ("frame,valence,arousal\n0,0,0\n1.5,1,1\n", 3, "whole number"),
        ("frame,valence,arousal\n5,0,0\n5,1,1\n", 3, "does not come after frame 5"),
        ("frame,valence,arousal\n0,0,high\n", 2, "arousal 'high' is not a number"),
        ("frame,valence,arousal\n0,nan,0\n", 2, "not a finite number"),
    ],
)
def test_csv_errors_name_the_file_and_line(tmp_path, text: str, line: int, message: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_schedule(p)
    assert f"{p}:{line}:" in str(err.value)
    assert message in str(err.value)


def test_csv_without_keyframes_or_file(tmp_path) -> None:
    p = tmp_path / "empty.csv"
    p.write_text("frame,valence,arousal\n")
    with pytest.raises(ConfigError, match="no keyframes"):
        read_schedule(p)
    with pytest.raises(ConfigError, match="cannot read"):
        read_schedule(tmp_path / "missing.csv")
