"""Output smoothing (generate/smoothing.py): what passes, what is removed, causal means causal,
and generate()'s rows are the model's frames filtered, never what the model is conditioned on."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.errors import ConfigError
from affectmotion.generate import constant, generate
from affectmotion.generate.smoothing import CausalFilter, Smoothing, smooth_rows
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import default_model_path

FPS = 30.0


def _signal(T: int = 300, seed: int = 0) -> np.ndarray:
    """A 1 Hz gait-like sine on every dimension plus white noise, (1, T, 3)."""
    t = np.arange(T) / FPS
    clean = np.sin(2 * np.pi * 1.0 * t)[:, None] * np.array([1.0, 0.5, 2.0])
    noise = 0.05 * np.random.default_rng(seed).standard_normal((T, 3))
    return clean[None].astype(np.float32), (clean + noise)[None].astype(np.float32)


@pytest.mark.parametrize("kind", ["zero-phase", "causal"])
def test_the_low_pass_keeps_the_gait_and_removes_the_noise(kind: str) -> None:
    clean, noisy = _signal()
    noise = noisy - clean
    keep = smooth_rows(clean[:, 6:], clean[:, :6], FPS, kind)[:, 30:]
    # a 1 Hz gait passes: its amplitude within 2 %
    np.testing.assert_allclose(np.ptp(keep, axis=1), np.ptp(clean[:, 36:], axis=1), rtol=0.02)
    # white noise loses its high frequencies: much less jerk, less spread
    gone = smooth_rows(noise[:, 6:], np.zeros_like(noise[:, :6]), FPS, kind)
    jerk = lambda r: np.abs(np.diff(r, 3, axis=1)).mean()  # noqa: E731
    assert jerk(gone) < 0.25 * jerk(noise[:, 6:])
    assert gone.std() < 0.8 * noise.std()


def test_zero_phase_has_no_delay_and_causal_about_one_frame() -> None:
    clean, _ = _signal(600)
    for kind, want in (("zero-phase", 0), ("causal", 1)):
        out = smooth_rows(clean[:, 6:], clean[:, :6], FPS, kind)[0, 60:-60, 0]
        ref = clean[0, 6:, 0]
        errs = [np.abs(out - ref[60 - k : len(ref) - 60 - k]).mean() for k in range(4)]
        assert int(np.argmin(errs)) == want
    assert Smoothing("causal").latency_frames(FPS) == pytest.approx(1.228, abs=0.01)
    assert Smoothing("zero-phase").latency_frames(FPS) == 0.0


def test_the_causal_filter_uses_no_future_frame_and_starts_at_rest() -> None:
    _, noisy = _signal(60)
    whole = smooth_rows(noisy[:, 6:], noisy[:, :6], FPS, "causal")
    f = CausalFilter(Smoothing("causal"), FPS, 1, 3)
    f.start([0], noisy[:, 5])
    one_by_one = np.stack([f.step(noisy[:, t])[0] for t in range(6, 30)])
    np.testing.assert_array_equal(one_by_one, whole[0, :24])  # frames after 30 never mattered
    rest = CausalFilter(Smoothing("causal"), FPS, 2, 3)
    rest.start([0, 1], np.ones((2, 3), np.float32))
    for _ in range(5):
        np.testing.assert_allclose(rest.step(np.ones((2, 3), np.float32)), 1.0, atol=1e-6)


def test_none_gives_the_rows_unchanged_and_bad_settings_are_refused() -> None:
    _, noisy = _signal(40)
    assert np.array_equal(smooth_rows(noisy[:, 6:], noisy[:, :6], FPS, "none"), noisy[:, 6:])
    with pytest.raises(ConfigError, match="unknown smoothing"):
        Smoothing("gaussian")
    with pytest.raises(ConfigError, match="> 0 Hz"):
        Smoothing("causal", -1.0)
    with pytest.raises(ConfigError, match="below half the frame rate"):
        smooth_rows(noisy[:, 6:], noisy[:, :6], FPS, Smoothing("zero-phase", 20.0))


def test_generate_filters_its_output_not_the_models_past() -> None:
    ck = load_checkpoint(default_model_path())  # the shipped model: a real gait to smooth
    raw = generate(ck, constant(0.0, 0.0), 60, count=2, rng=3, smoothing="none")
    smooth = generate(ck, constant(0.0, 0.0), 60, count=2, rng=3)
    # the same model frames (same draws, same conditioning) ...
    assert np.array_equal(smooth.raw_rows, raw.rows)
    assert smooth.smoothing.kind == "zero-phase"
    # ... shown filtered
    want = smooth_rows(raw.rows, raw.seed_rows, ck.fps, "zero-phase")
    np.testing.assert_allclose(smooth.rows, want, atol=1e-6)
    assert (
        np.abs(np.diff(smooth.rows, 3, axis=1)).mean() < np.abs(np.diff(raw.rows, 3, axis=1)).mean()
    )
