"""The FCRBM's equations: statistics are minus energy gradients, conditionals agree with the
energy (brute-force enumeration on a tiny model), free energy, CD-k, generation, and the fast
sampling kernel against the plain conditionals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from affectmotion.model.backend import NumpyBackend
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig, FCRBMKernel
from affectmotion.model.gibbs import GibbsKernel

F64 = NumpyBackend("float64")


def tiny(learn_R: bool = False, H: int = 4, seed: int = 0) -> tuple[FCRBM, dict]:
    """A float64 FCRBM with weights large enough that every term matters, and a batch."""
    rng = np.random.default_rng(seed)
    cfg = FCRBMConfig(
        n_visible=3,
        n_context=2,
        n_hidden=H,
        n_factors=5,
        order=2,
        learn_R=learn_R,
        n_features=3 if learn_R else None,
    )
    params = {k: 0.5 * rng.standard_normal(s) for k, s in cfg.param_shapes().items()}
    model = FCRBM(cfg, params, F64)
    B = 4
    batch = {
        "v": rng.standard_normal((B, 3)),
        "p": rng.standard_normal((B, 6)),
        "z": rng.uniform(1, 3, (B, 2)),
        "h": (rng.random((B, H)) > 0.5).astype(float),
    }
    return model, batch


def numeric_minus_gradient(model: FCRBM, f, eps: float = 1e-6) -> dict[str, np.ndarray]:
    """-d f / d theta by central differences, for every parameter element."""
    out = {}
    for name, W in model.params.items():
        g = np.zeros_like(W)
        flat, gflat = W.reshape(-1), g.reshape(-1)
        for i in range(flat.size):
            old = flat[i]
            flat[i] = old + eps
            up = f()
            flat[i] = old - eps
            down = f()
            flat[i] = old
            gflat[i] = -(up - down) / (2 * eps)
        out[name] = g
    return out


def test_parameter_shapes_follow_the_design() -> None:
    cfg = FCRBMConfig(n_visible=10, n_context=2, n_hidden=7, n_factors=5, order=3)
    assert cfg.param_shapes() == {
        "Wv": (10, 5),
        "Wh": (7, 5),
        "Wy": (2, 5),
        "Ap": (30, 5),
        "Av": (10, 5),
        "Bp": (30, 5),
        "Bh": (7, 5),
        "a": (10,),
        "b": (7,),
    }
    with_r = FCRBMConfig(10, 2, 7, 5, 3, learn_R=True, n_features=4).param_shapes()
    assert with_r["R"] == (2, 4) and with_r["Wy"] == (4, 5)
    with pytest.raises(ValueError):
        FCRBMConfig(10, 2, n_features=4)  # Fy != L needs learn_R


def test_init_is_small_gaussian_weights_and_zero_biases() -> None:
    cfg = FCRBMConfig(n_visible=20, n_context=2, n_hidden=50, n_factors=40, order=6)
    m = FCRBM.init(cfg, np.random.default_rng(1))
    for name, W in m.params.items():
        assert W.dtype == np.float32
        if name in ("a", "b"):
            assert not W.any()
        else:
            assert 0.007 < float(W.std()) < 0.013, name
            assert abs(float(W.mean())) < 0.003, name


@pytest.mark.parametrize("learn_R", [False, True])
def test_statistics_are_minus_the_energy_gradient(learn_R: bool) -> None:
    m, b = tiny(learn_R)
    stats = m.phase_statistics(b["v"], b["h"], b["p"], b["z"])
    num = numeric_minus_gradient(m, lambda: m.energy(b["v"], b["h"], b["p"], b["z"]).sum())
    assert set(stats) == set(m.params)
    for name in m.params:
        np.testing.assert_allclose(stats[name], num[name], atol=1e-6, err_msg=name)
        assert np.abs(num[name]).max() > 1e-3, f"{name}: the check would be vacuous"


@pytest.mark.parametrize("learn_R", [False, True])
def test_positive_statistics_are_minus_the_free_energy_gradient(learn_R: bool) -> None:
    m, b = tiny(learn_R)
    c = m.condition(b["p"], b["z"])
    h = m.hidden_probs(b["v"], c)
    stats = m.phase_statistics(b["v"], h, b["p"], b["z"])
    num = numeric_minus_gradient(m, lambda: m.free_energy(b["v"], b["p"], b["z"]).sum())
    for name in m.params:
        np.testing.assert_allclose(stats[name], num[name], atol=1e-6, err_msg=name)


def enumerate_hiddens(H: int) -> np.ndarray:
    return np.array(list(itertools.product([0.0, 1.0], repeat=H)))


def test_hidden_conditional_matches_enumerated_energies() -> None:
    m, b = tiny(H=4)
    hs = enumerate_hiddens(4)  # (16, 4)
    c = m.condition(b["p"], b["z"])
    probs = m.hidden_probs(b["v"], c)
    for i in range(len(b["v"])):
        rep = lambda x, i=i: np.repeat(x[i : i + 1], len(hs), 0)  # noqa: E731
        E = m.energy(rep(b["v"]), hs, rep(b["p"]), rep(b["z"]))
        w = np.exp(-(E - E.min()))
        joint = w / w.sum()  # exact P(h | v, p, y)
        marginal = joint @ hs
        np.testing.assert_allclose(probs[i], marginal, rtol=1e-10)
        # and the hiddens are conditionally independent: P(h|v) = prod_j P(h_j|v)
        prod = np.prod(np.where(hs == 1, probs[i], 1 - probs[i]), axis=1)
        np.testing.assert_allclose(joint, prod, rtol=1e-9)


def test_visible_mean_is_the_mean_of_the_gaussian_conditional() -> None:
    m, b = tiny()
    c = m.condition(b["p"], b["z"])
    mean = m.visible_mean(b["h"], c)
    E0 = m.energy(mean, b["h"], b["p"], b["z"])
    rng = np.random.default_rng(5)
    for _ in range(5):
        v = mean + rng.standard_normal(mean.shape)
        E = m.energy(v, b["h"], b["p"], b["z"])
        # unit-variance Gaussian in v: E(v) - E(mean) = |v - mean|^2 / 2
        np.testing.assert_allclose(E - E0, 0.5 * ((v - mean) ** 2).sum(1), rtol=1e-10)


def test_free_energy_marginalises_the_hiddens() -> None:
    m, b = tiny(H=4)
    hs = enumerate_hiddens(4)
    F = m.free_energy(b["v"], b["p"], b["z"])
    for i in range(len(b["v"])):
        rep = lambda x, i=i: np.repeat(x[i : i + 1], len(hs), 0)  # noqa: E731
        E = m.energy(rep(b["v"]), hs, rep(b["p"]), rep(b["z"]))
        exact = -np.log(np.exp(-E).sum())
        np.testing.assert_allclose(F[i], exact, rtol=1e-10)


def test_dynamic_biases_follow_the_equations() -> None:
    m, b = tiny()
    P = m.params
    a_hat, b_hat = m.dynamic_biases(b["p"], b["z"])
    yF = b["z"] @ P["Wy"]
    np.testing.assert_allclose(a_hat, P["a"] + ((b["p"] @ P["Ap"]) * yF) @ P["Av"].T)
    np.testing.assert_allclose(b_hat, P["b"] + ((b["p"] @ P["Bp"]) * yF) @ P["Bh"].T)


def test_zero_context_would_cancel_the_gated_weights() -> None:
    """Why the model codes the context as value + 2: with y = 0 the past has no effect."""
    m, b = tiny()
    zero = np.zeros_like(b["z"])
    a1, b1 = m.dynamic_biases(b["p"], zero)
    a2, b2 = m.dynamic_biases(b["p"] + 1.0, zero)
    np.testing.assert_allclose(a1, a2)
    np.testing.assert_allclose(b1, b2)
    a3, _ = m.dynamic_biases(b["p"] + 1.0, b["z"])
    assert np.abs(a3 - m.dynamic_biases(b["p"], b["z"])[0]).max() > 1e-3


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("learn_R", [False, True])
def test_cd_statistics_are_positive_minus_negative_phase(k: int, learn_R: bool) -> None:
    m, b = tiny(learn_R)
    res = m.cd_statistics(b["v"], b["p"], b["z"], np.random.default_rng(3), k=k)
    c = m.condition(b["p"], b["z"])
    pos = m.phase_statistics(b["v"], m.hidden_probs(b["v"], c), b["p"], b["z"])
    neg = m.phase_statistics(res.v_neg, res.h_neg, b["p"], b["z"])
    for name in m.params:
        np.testing.assert_allclose(res.stats[name], pos[name] - neg[name], atol=1e-12)
    # the chain's end: hidden probabilities given the mean-field visibles
    np.testing.assert_allclose(res.h_neg, m.hidden_probs(res.v_neg, c))


def test_cd_chain_starts_from_sampled_hiddens_and_uses_mean_field_visibles() -> None:
    m, b = tiny()
    rng = np.random.default_rng(11)
    u = np.random.default_rng(11).random((1, 4, 4), dtype=np.float32)
    res = m.cd_statistics(b["v"], b["p"], b["z"], rng, k=1)
    c = m.condition(b["p"], b["z"])
    h0 = (m.hidden_probs(b["v"], c) > u[0]).astype(float)
    np.testing.assert_allclose(res.v_neg, m.visible_mean(h0, c))
    assert res.recon_error == pytest.approx(float(((b["v"] - res.v_neg) ** 2).mean()))


def test_cd_is_repeatable_with_the_same_generator_state() -> None:
    cfg = FCRBMConfig(n_visible=6, n_context=2, n_hidden=20, n_factors=10, order=3)
    m = FCRBM.init(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    v = rng.standard_normal((50, 6), dtype=np.float32)
    p = rng.standard_normal((50, 18), dtype=np.float32)
    z = np.full((50, 2), 2.0, np.float32)
    r1 = m.cd_statistics(v, p, z, np.random.default_rng(7), k=2)
    r2 = m.cd_statistics(v, p, z, np.random.default_rng(7), k=2)
    r3 = m.cd_statistics(v, p, z, np.random.default_rng(8), k=2)
    for name in m.params:
        assert r1.stats[name].dtype == np.float32
        np.testing.assert_array_equal(r1.stats[name], r2.stats[name])
    assert any(not np.array_equal(r1.stats[n], r3.stats[n]) for n in m.params)


def test_features_with_learned_R() -> None:
    m, b = tiny(learn_R=True)
    np.testing.assert_allclose(m.features(b["z"]), b["z"] @ m.params["R"])
    c = m.condition(b["p"], b["z"])
    np.testing.assert_allclose(c.yF, b["z"] @ m.params["R"] @ m.params["Wy"])


def test_arrays_round_trip_and_shape_checks() -> None:
    cfg = FCRBMConfig(n_visible=4, n_context=2, n_hidden=6, n_factors=3, order=2)
    m = FCRBM.init(cfg, np.random.default_rng(0))
    arrays = m.to_arrays()
    m2 = FCRBM.from_arrays(cfg, arrays)
    for k in arrays:
        np.testing.assert_array_equal(m2.params[k], m.params[k])
    arrays["Wv"] = arrays["Wv"][:, :2]
    with pytest.raises(ValueError, match="Wv"):
        FCRBM.from_arrays(cfg, arrays)


def test_predict_next_and_generate() -> None:
    cfg = FCRBMConfig(n_visible=5, n_context=2, n_hidden=8, n_factors=4, order=3)
    m = FCRBM.init(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    past = rng.standard_normal((7, 3, 5), dtype=np.float32)
    z = np.full(2, 2.0, np.float32)
    a = m.predict_next(past, z, np.random.default_rng(2), n_gibbs=4)
    b = m.predict_next(past.reshape(7, 15), np.tile(z, (7, 1)), np.random.default_rng(2), 4)
    assert a.shape == (7, 5) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    # zero Gibbs steps: one mean-field step from the last frame plus noise
    c = m.condition(past.reshape(7, 15), np.tile(z, (7, 1)))
    noise = np.random.default_rng(3).standard_normal((7, 5), dtype=np.float32) * np.float32(0.05)
    want = m.visible_mean(m.hidden_probs(past[:, -1] + noise, c), c)
    got = m.predict_next(past, z, np.random.default_rng(3), n_gibbs=0)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    seed = past[0]
    ctx = np.full((10, 2), 2.0, np.float32)
    g = m.generate(seed, ctx, np.random.default_rng(4), n_gibbs=3)
    assert g.shape == (10, 5) and np.isfinite(g).all()
    gb = m.generate(past[:2], ctx, np.random.default_rng(4), n_gibbs=3)
    assert gb.shape == (2, 10, 5)
    with pytest.raises(ValueError):
        m.predict_next(past[:, :2], z, rng)


def plain_step(m: FCRBM, past, z, noise, u, init_noise: float) -> np.ndarray:
    """The generation step written out over the model's conditionals (u is (B, n_gibbs, H))."""
    c = m.condition(past, z)
    v = past[:, -m.n_visible :] + np.float32(init_noise) * noise
    for i in range(u.shape[1]):
        v = m.visible_mean((m.hidden_probs(v, c) > u[:, i]).astype(np.float32), c)
    return m.visible_mean(m.hidden_probs(v, c), c)


@pytest.mark.parametrize("F", [16, 4])  # L D H <= (D + H) F (z-scaled products), or factors
@pytest.mark.parametrize("learn_R", [False, True])
@pytest.mark.parametrize("same_context", [False, True])
def test_the_fast_kernel_computes_the_plain_conditionals(
    F: int, learn_R: bool, same_context: bool
) -> None:
    cfg = FCRBMConfig(
        n_visible=6, n_context=3, n_hidden=10, n_factors=F, order=2, learn_R=learn_R,
        n_features=4 if learn_R else None,
    )  # fmt: skip
    m = FCRBM.init(cfg, np.random.default_rng(0))
    for k in m.params:
        m.params[k] *= np.float32(30.0)  # every term matters
    rng = np.random.default_rng(1)
    B, K = 4, 6
    past = rng.standard_normal((B, 12), dtype=np.float32)
    z = (1 + 2 * rng.random((1 if same_context else B, 3))).astype(np.float32)
    z = np.ascontiguousarray(np.broadcast_to(z, (B, 3)))
    noise = rng.standard_normal((B, 6), dtype=np.float32)
    u = rng.random((B, K, 10), dtype=np.float32)
    kernel = m.sampling_kernel(K, 0.3)
    assert isinstance(kernel, FCRBMKernel) and kernel.linear_ok == (F == 16)
    want = plain_step(m, past, z, noise, u, 0.3)
    assert np.abs(want).max() > 0.1
    np.testing.assert_allclose(kernel.step(past, z, noise, u), want, rtol=1e-4, atol=1e-4)
    plain = m.sampling_kernel(K, 0.3, fast=False)
    assert isinstance(plain, GibbsKernel)
    np.testing.assert_allclose(plain.step(past, z, noise, u), want, rtol=1e-6, atol=1e-6)
    # the kernel holds a copy of the parameters: training on does not change it
    before = kernel.step(past, z, noise, u)
    m.params["Wv"] *= 0
    np.testing.assert_array_equal(kernel.step(past, z, noise, u), before)


def test_only_numpy_float32_models_get_the_fast_kernel() -> None:
    cfg = FCRBMConfig(n_visible=3, n_context=2, n_hidden=4, n_factors=5, order=2)
    m = FCRBM.init(cfg, np.random.default_rng(0))
    assert isinstance(m.sampling_kernel(3, 0.05), FCRBMKernel)
    assert isinstance(m.to(F64).sampling_kernel(3, 0.05), GibbsKernel)


@pytest.mark.parametrize("k", [1, 3])
def test_cd_update_at_float32_equals_the_plain_equations_in_float64(k: int) -> None:
    """The trainer's fused CD statistics (float32, through the context-linear matrices) against
    the equations written out plainly in float64: positive phase at the data's hidden
    probabilities, a chain of sampled hiddens and mean-field visibles, negative phase at its
    end (``phase_statistics`` twice), to 1e-5 of each statistic's scale."""
    cfg = FCRBMConfig(n_visible=20, n_context=2, n_hidden=60, n_factors=40, order=3)
    assert cfg.n_context * 20 * 60 <= (20 + 60) * 40  # the context-linear path
    m = FCRBM.init(cfg, np.random.default_rng(0))
    for name in m.params:
        m.params[name] *= np.float32(10.0)  # every term matters
    rng = np.random.default_rng(1)
    B = 100
    v = rng.standard_normal((B, 20), dtype=np.float32)
    p = rng.standard_normal((B, 60), dtype=np.float32)
    z = (1 + 2 * rng.random((B, 2))).astype(np.float32)
    res = m.cd_statistics(v, p, z, np.random.default_rng(5), k=k)
    m64 = m.to(F64)
    v64, p64, z64 = (x.astype(np.float64) for x in (v, p, z))
    u = np.random.default_rng(5).random((k, B, 60), dtype=np.float32)
    c = m64.condition(p64, z64)
    h0 = m64.hidden_probs(v64, c)
    h = h0
    for step in range(k):
        vk = m64.visible_mean((h > u[step]).astype(np.float64), c)
        h = m64.hidden_probs(vk, c)
    pos = m64.phase_statistics(v64, h0, p64, z64)
    neg = m64.phase_statistics(vk, h, p64, z64)
    for name in m.params:
        want = pos[name] - neg[name]
        assert res.stats[name].dtype == np.float32
        np.testing.assert_allclose(res.stats[name], want, atol=1e-5 * np.abs(want).max(), rtol=0)
    np.testing.assert_allclose(res.v_neg, vk, atol=1e-5 * np.abs(vk).max(), rtol=0)


@pytest.mark.parametrize("compiled", [False, True])
def test_one_stream_kernel_compiled_or_not_computes_the_plain_conditionals(compiled: bool) -> None:
    """One stream runs numba's compiled loop where it is installed, and a context that comes
    twice in a row takes its dynamic biases from the cached P(z): the same numbers as the plain
    conditionals either way."""
    from affectmotion.model import compiled as C

    if compiled and not C.available():
        pytest.skip("numba is not installed")
    cfg = FCRBMConfig(n_visible=6, n_context=3, n_hidden=10, n_factors=16, order=2)
    m = FCRBM.init(cfg, np.random.default_rng(0))
    for name in m.params:
        m.params[name] *= np.float32(30.0)
    rng = np.random.default_rng(1)
    kernel = m.sampling_kernel(6, 0.3)
    kernel.compiled = compiled
    z = (1 + 2 * rng.random((1, 3))).astype(np.float32)
    for _ in range(3):  # a new past each frame, the same context: P(z) from the second on
        past = rng.standard_normal((1, 12), dtype=np.float32)
        noise = rng.standard_normal((1, 6), dtype=np.float32)
        u = rng.random((1, 6, 10), dtype=np.float32)
        want = plain_step(m, past, z, noise, u, 0.3)
        assert np.abs(want).max() > 0.1
        np.testing.assert_allclose(kernel.step(past, z, noise, u), want, rtol=1e-4, atol=1e-4)
    assert kernel.compiled is compiled and len(kernel._past_cache) == 1


@pytest.mark.parametrize("on", ["none", "all", "some"])
def test_compiled_gibbs_loop_equals_the_numpy_loop(on: str) -> None:
    """The compiled loop's blocked products (eight rows at a time, remainders) and its sum over
    the units that are on give NumPy's ``x = v M``, ``h = x > thr``, ``v = a_hat + h M^T`` and
    the mean-field step, whether no unit, every unit or some are on."""
    from affectmotion.model import compiled as C

    if not C.available():
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(3)
    B, D, H, K = 2, 19, 37, 5  # D and H not multiples of the block sizes
    M = rng.standard_normal((D, H), dtype=np.float32) * np.float32(0.3)
    v0 = rng.standard_normal((B, D), dtype=np.float32)
    a_hat = rng.standard_normal((B, D), dtype=np.float32)
    b_hat = rng.standard_normal((B, H), dtype=np.float32)
    thr = {
        "none": np.full((K, B, H), np.inf, np.float32),
        "all": np.full((K, B, H), -np.inf, np.float32),
        "some": rng.logistic(size=(K, B, H)).astype(np.float32),
    }[on]
    want = v0.copy()
    for i in range(K):
        want = a_hat + (want @ M > thr[i]).astype(np.float32) @ M.T
    want = a_hat + (1 / (1 + np.exp(-(want @ M + b_hat)))) @ M.T
    got = v0.copy()
    C.shared_gibbs(got, M, C.padded_transpose(M), thr, a_hat, b_hat)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    if on == "none":  # the sampled steps leave a_hat
        np.testing.assert_allclose(
            got, a_hat + (1 / (1 + np.exp(-(a_hat @ M + b_hat)))) @ M.T, rtol=1e-4, atol=1e-4
        )
