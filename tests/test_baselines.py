"""Baselines: repeat-last, least-squares linear AR, and the context-in-the-biases CRBM share the
FCRBM's predict_next / generate interface."""

from __future__ import annotations

import itertools
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from affectmotion.affect import ContextCoding
from affectmotion.model.backend import NumpyBackend
from affectmotion.model.baselines import LinearAR, RepeatLast
from affectmotion.model.crbm import CRBM, CRBMConfig
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import TrainConfig, Trainer, TrainingSet
from affectmotion.training.trainer import one_step_error, repeat_last_error


def linear_system(seed: int = 0, T: int = 300):
    """Clips from a known stable AR(2) system with a context input (no noise)."""
    rng = np.random.default_rng(seed)
    D, L = 3, 2
    A1 = 0.5 * np.eye(D) + 0.05 * rng.standard_normal((D, D))
    A2 = 0.3 * np.eye(D) + 0.05 * rng.standard_normal((D, D))
    C = rng.standard_normal((L, D)) * 0.1
    c0 = rng.standard_normal(D) * 0.1
    clips = []
    for ctx in ([-1.0, 0.0], [1.0, 1.0], [0.0, -1.0]):
        z = np.asarray(ctx) + 2.0
        x = np.zeros((T, D))
        x[:2] = rng.standard_normal((2, D))
        for t in range(2, T):
            x[t] = x[t - 2] @ A2 + x[t - 1] @ A1 + z @ C + c0
        clips.append((x.astype(np.float32), np.asarray(ctx, np.float32)))
    return clips, (A2, A1, C, c0)


def test_repeat_last() -> None:
    past = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    r = RepeatLast(order=3)
    np.testing.assert_array_equal(r.predict_next(past), past[:, -1])
    np.testing.assert_array_equal(RepeatLast(3, 4).predict_next(past.reshape(2, 12)), past[:, -1])
    g = r.generate(past[0], np.zeros((5, 2)))
    np.testing.assert_array_equal(g, np.tile(past[0, -1], (5, 1)))


def test_linear_ar_recovers_a_known_linear_system() -> None:
    clips, (A2, A1, C, c0) = linear_system()
    data = TrainingSet.from_clips(clips, order=2)
    lin = LinearAR.fit(data)
    v, p, z = data.batch(data.valid)
    np.testing.assert_allclose(lin.predict_next(p, z), v, atol=1e-4)
    # free run from a seed follows the true recursion
    seed = clips[1][0][:2]
    ctx = np.tile(clips[1][1] + 2.0, (50, 1))
    np.testing.assert_allclose(lin.generate(seed, ctx), clips[1][0][2:52], atol=1e-3)
    # the coefficients are the true ones: [A(t-2); A(t-1); C; c0]
    np.testing.assert_allclose(lin.coef, np.vstack([A2, A1, C, c0[None]]), atol=1e-4)


class Frames:
    """The least a LinearAR fit reads (model.protocol.FrameData), without training/: clips of
    rows with a constant public context each, end to end."""

    def __init__(self, clips: list, order: int) -> None:
        self.rows = np.concatenate([r for r, _ in clips])
        self.z = np.concatenate([np.tile(c + 2.0, (len(r), 1)) for r, c in clips])
        self.order = order
        self.coding = ContextCoding(names=("c0", "c1"))
        starts = np.cumsum([0] + [len(r) for r, _ in clips])
        self.valid = np.concatenate([np.arange(s + order, e) for s, e in pairwise(starts)])
        self.n_frames, self.n_visible = len(self.valid), self.rows.shape[1]

    def batch(self, idx: np.ndarray):
        p = np.stack([self.rows[i - self.order : i].reshape(-1) for i in idx])
        return self.rows[idx], p, self.z[idx]


def test_linear_ar_fits_any_frame_data_like_a_training_set() -> None:
    clips, _ = linear_system()
    frames = Frames(clips, order=2)
    ours = LinearAR.fit(frames)
    theirs = LinearAR.fit(TrainingSet.from_clips(clips, order=2))
    np.testing.assert_array_equal(ours.coef, theirs.coef)
    with pytest.raises(ValueError, match="order"):
        LinearAR.fit(frames, order=3)


def test_linear_ar_on_real_walks_beats_repeat_last(data_root: Path) -> None:
    from affectmotion.mocap.bvh import read_bvh
    from affectmotion.representation import Representation

    folder = data_root / "bandai/dataset-2-walk/data"
    motions = [read_bvh(folder / f"dataset-2_walk_normal_{k:03d}.bvh") for k in range(1, 10)]
    rep = Representation().fit(motions[:8])
    tr = TrainingSet.from_clips([(rep.transform(m), [0.0, 0.0]) for m in motions[:8]], order=6)
    ho = TrainingSet.from_clips([(rep.transform(motions[8]), [0.0, 0.0])], order=6)
    lin = LinearAR.fit(tr)  # ~2,000 frames for 403 inputs per output: enough for plain LS
    assert one_step_error(lin, ho, ho.valid, None) < 0.5 * repeat_last_error(ho, ho.valid)


def test_crbm_statistics_are_minus_the_energy_gradient() -> None:
    cfg = CRBMConfig(n_visible=3, n_context=2, n_hidden=4, order=2)
    rng = np.random.default_rng(0)
    params = {k: 0.5 * rng.standard_normal(s) for k, s in cfg.param_shapes().items()}
    m = CRBM(cfg, params, NumpyBackend("float64"))
    v, p = rng.standard_normal((5, 3)), rng.standard_normal((5, 6))
    z, h = rng.uniform(1, 3, (5, 2)), (rng.random((5, 4)) > 0.5).astype(float)
    stats = m.phase_statistics(v, h, p, z)
    eps = 1e-6
    for name, W in m.params.items():
        flat = W.reshape(-1)
        for i in range(flat.size):
            old = flat[i]
            flat[i] = old + eps
            up = m.energy(v, h, p, z).sum()
            flat[i] = old - eps
            down = m.energy(v, h, p, z).sum()
            flat[i] = old
            assert stats[name].reshape(-1)[i] == pytest.approx(-(up - down) / (2 * eps), abs=1e-6)
    # conditionals by enumeration, and the free energy
    hs = np.array(list(itertools.product([0.0, 1.0], repeat=4)))
    c = m.condition(p, z)
    for i in range(5):
        rep = lambda x, i=i: np.repeat(x[i : i + 1], 16, 0)  # noqa: E731
        E = m.energy(rep(v), hs, rep(p), rep(z))
        w = np.exp(-E)
        np.testing.assert_allclose(
            m.hidden_probs(v[i : i + 1], c.__class__(c.a_hat[i : i + 1], c.b_hat[i : i + 1]))[0],
            (w / w.sum()) @ hs,
            rtol=1e-9,
        )
        assert m.free_energy(v, p, z)[i] == pytest.approx(-np.log(w.sum()), rel=1e-10)
    # CD statistics are positive minus negative phase
    res = m.cd_statistics(v, p, z, np.random.default_rng(1), k=2)
    pos = m.phase_statistics(v, m.hidden_probs(v, c), p, z)
    neg = m.phase_statistics(res.v_neg, res.h_neg, p, z)
    for name in m.params:
        np.testing.assert_allclose(res.stats[name], pos[name] - neg[name], atol=1e-12)


def test_crbm_context_only_shifts_the_biases() -> None:
    cfg = CRBMConfig(n_visible=4, n_context=2, n_hidden=5, order=2)
    m = CRBM.init(cfg, np.random.default_rng(0))
    for k in m.params:
        m.params[k] += 0.3
    p = np.random.default_rng(1).standard_normal((3, 8)).astype(np.float32)
    z1, z2 = np.full((3, 2), 1.0, np.float32), np.full((3, 2), 3.0, np.float32)
    c1, c2 = m.condition(p, z1), m.condition(p, z2)
    np.testing.assert_allclose(c2.a_hat - c1.a_hat, (z2 - z1) @ m.params["Ca"], rtol=1e-5)
    np.testing.assert_allclose(c2.b_hat - c1.b_hat, (z2 - z1) @ m.params["Cb"], rtol=1e-5)
    # the past's effect does not depend on the context (no gating)
    c3 = m.condition(p + 1, z2)
    np.testing.assert_allclose(
        c3.a_hat - c2.a_hat, m.condition(p + 1, z1).a_hat - c1.a_hat, rtol=1e-4, atol=1e-6
    )


def test_crbm_trains_with_the_same_trainer() -> None:
    t = np.arange(300) / 30
    clips = [
        (np.sin(2 * np.pi * (1 + 0.5 * i) * t[:, None] + np.arange(5)).astype(np.float32), [i])
        for i in (-1.0, 0.0, 1.0)
    ]
    data = TrainingSet.from_clips(clips, order=3)
    m = CRBM.init(CRBMConfig(5, 1, 20, 3), np.random.default_rng(0))
    cfg = TrainConfig(epochs=30, eval_every=0, checkpoint_every=0, past_noise_std=0.0)
    hist = Trainer(m, data, cfg, np.random.default_rng(1), progress=False).run().history
    assert hist[-1]["recon_error"] < 0.5 * hist[0]["recon_error"]
    assert set(hist[-1]["weight_norms"]) == set(m.params)


def test_every_predictor_has_the_same_interface() -> None:
    clips, _ = linear_system(T=60)
    data = TrainingSet.from_clips(clips, order=2)
    rng = np.random.default_rng(0)
    models = [
        RepeatLast(2),
        LinearAR.fit(data),
        CRBM.init(CRBMConfig(3, 2, 6, 2), rng),
        FCRBM.init(FCRBMConfig(3, 2, 6, 4, 2), rng),
    ]
    past = clips[0][0][:8].reshape(4, 2, 3)
    z = np.full((4, 2), 2.0, np.float32)
    ctx = np.full((7, 2), 2.0, np.float32)
    for m in models:
        assert m.order == 2
        nxt = m.predict_next(past, z, np.random.default_rng(1))
        assert nxt.shape == (4, 3) and nxt.dtype == np.float32 and np.isfinite(nxt).all()
        run = m.generate(past[0], ctx, np.random.default_rng(2))
        assert run.shape == (7, 3) and np.isfinite(run).all()
        assert m.generate(past, ctx, np.random.default_rng(2)).shape == (4, 7, 3)
