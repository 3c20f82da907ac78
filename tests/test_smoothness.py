"""Jitter and liveness measures (evaluate/smoothness.py) on real recordings: noise raises the
jerk, a frozen pose is stalled, a real walk is not, and the spectrum shows where the noise is."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.corpus.builtin import load_corpus
from affectmotion.evaluate import smoothness as S
from affectmotion.evaluate.body import Body, to_body


@pytest.fixture(scope="module")
def walk(data_root) -> Body:
    clips = load_corpus("bandai-walk", data_root, labelled_only=True)
    return to_body(clips[0].motion.slice(0, 240))


def _with(body: Body, positions: np.ndarray) -> Body:
    return Body(positions, body.fps, body.roles, body.name, body.units, body.size)


def test_frame_noise_raises_the_jerk_and_its_ratio(walk: Body) -> None:
    noisy = _with(
        walk, walk.positions + np.random.default_rng(0).normal(0, 0.003, walk.positions.shape)
    )
    assert S.jerk(walk) > 0
    assert S.ratio(S.jerk(noisy), S.jerk(walk)) > 1.5  # 3 mm of noise per frame shows
    assert S.ratio(S.mean_jerk([walk, walk]), S.jerk(walk)) == pytest.approx(1.0)
    assert np.isnan(S.ratio(1.0, 0.0)) and np.isnan(S.jerk(_with(walk, walk.positions[:3])))


def test_a_frozen_pose_is_stalled_and_the_walk_is_not(walk: Body) -> None:
    speed = S.mean_joint_speed([walk])
    assert 0.2 < speed < 3.0  # m/s of the limbs about the pelvis
    frozen = walk.positions.copy()
    frozen[:] = walk.positions[0]  # one pose ...
    frozen += np.linspace(0, 3, len(frozen))[:, None, None] * np.array([0, 0, 1.0])  # ... gliding
    glide = _with(walk, frozen)
    assert S.stalled_share([glide], speed) == 1.0
    assert S.stalled_share([walk], speed) == 0.0
    assert len(S.joint_speed_windows(walk)) == (walk.n_frames - 1) // 30


def test_the_spectrum_puts_the_noise_above_the_gait(walk: Body) -> None:
    noisy = _with(
        walk, walk.positions + np.random.default_rng(1).normal(0, 0.003, walk.positions.shape)
    )
    f, clean = S.velocity_spectrum([walk])
    _, dirty = S.velocity_spectrum([noisy])
    high, low = f > 8, (f > 0.5) & (f < 3)
    assert dirty[high].mean() > 3 * clean[high].mean()
    assert dirty[low].mean() == pytest.approx(clean[low].mean(), rel=0.2)
    assert S.velocity_spectrum([_with(walk, walk.positions[:20])]) is None
