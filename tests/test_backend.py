"""Compute backends: NumPy and PyTorch run the same FCRBM code and agree; torch is optional."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from affectmotion.errors import ConfigError
from affectmotion.model.backend import NumpyBackend, get_backend
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import TrainConfig, Trainer, TrainingSet


def test_importing_the_model_package_imports_neither_torch_nor_a_higher_layer() -> None:
    code = (
        "import sys, affectmotion.model, affectmotion.model.checkpoint;"
        "import affectmotion.model.baselines, affectmotion.model.crbm;"
        "above = {'training', 'generate', 'evaluate', 'apps', 'cli'};"
        "up = [m for m in sys.modules if m.split('.')[0] == 'affectmotion' and "
        "m.split('.')[1:2] and m.split('.')[1] in above];"
        "import affectmotion.training.trainer;"
        "sys.exit(3 if up else 1 if 'torch' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_backend_selection_and_errors() -> None:
    assert get_backend().name == "numpy"
    assert get_backend(None, "cpu").name == "numpy"
    with pytest.raises(ConfigError, match="unknown backend"):
        get_backend("jax")
    with pytest.raises(ConfigError, match="cpu only"):
        get_backend("numpy", "cuda")


def test_numpy_backend_functions() -> None:
    xp = NumpyBackend()
    x = xp.asarray([[-100.0, 0.0, 100.0]])
    assert x.dtype == np.float32
    np.testing.assert_allclose(xp.sigmoid(x), [[0.0, 0.5, 1.0]], atol=1e-7)
    np.testing.assert_allclose(xp.softplus(x), [[0.0, np.log(2.0), 100.0]], rtol=1e-6, atol=1e-30)
    assert xp.all_finite(x) and not xp.all_finite(xp.asarray([np.nan]))


torch = pytest.importorskip("torch")


def problem(seed: int = 0):
    cfg = FCRBMConfig(n_visible=12, n_context=2, n_hidden=40, n_factors=30, order=4)
    m = FCRBM.init(cfg, np.random.default_rng(seed))
    # larger weights than the initial 0.01 so that every term is exercised
    for k in m.params:
        m.params[k] *= 20
    rng = np.random.default_rng(seed + 1)
    v = rng.standard_normal((64, 12), dtype=np.float32)
    p = rng.standard_normal((64, 48), dtype=np.float32)
    z = rng.uniform(1, 3, (64, 2)).astype(np.float32)
    return m, v, p, z


def test_cuda_request_without_cuda_is_a_clear_error() -> None:
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(ConfigError, match="CUDA"):
        get_backend("torch", "cuda")
    with pytest.raises(ConfigError, match="CUDA"):
        get_backend(None, "cuda")  # cuda implies torch


def test_torch_backend_functions_match_numpy() -> None:
    xt, xn = get_backend("torch"), NumpyBackend()
    x = np.linspace(-30, 30, 101, dtype=np.float32)
    np.testing.assert_allclose(xt.to_numpy(xt.sigmoid(xt.asarray(x))), xn.sigmoid(x), atol=1e-7)
    np.testing.assert_allclose(
        xt.to_numpy(xt.softplus(xt.asarray(x))), xn.softplus(x), rtol=1e-6, atol=1e-7
    )


@pytest.mark.parametrize("k", [1, 5])
def test_numpy_and_torch_give_the_same_statistics(k: int) -> None:
    m, v, p, z = problem()
    mt = m.to(get_backend("torch", "cpu"))
    xt = mt.xp
    rn = m.cd_statistics(v, p, z, np.random.default_rng(9), k=k)
    rt = mt.cd_statistics(xt.asarray(v), xt.asarray(p), xt.asarray(z), np.random.default_rng(9), k)
    assert isinstance(rt.stats["Wv"], torch.Tensor)
    for name in m.params:
        a, b = rn.stats[name], xt.to_numpy(rt.stats[name])
        scale = max(1.0, float(np.abs(a).max()))
        np.testing.assert_allclose(b, a, atol=1e-5 * scale, rtol=1e-5, err_msg=name)
    np.testing.assert_allclose(xt.to_numpy(rt.v_neg), rn.v_neg, atol=1e-5, rtol=1e-5)
    assert rt.recon_error == pytest.approx(rn.recon_error, rel=1e-5)
    c_n, c_t = m.condition(p, z), mt.condition(xt.asarray(p), xt.asarray(z))
    np.testing.assert_allclose(
        xt.to_numpy(mt.hidden_probs(xt.asarray(v), c_t)), m.hidden_probs(v, c_n), atol=1e-6
    )
    np.testing.assert_allclose(
        xt.to_numpy(mt.free_energy(xt.asarray(v), xt.asarray(p), xt.asarray(z))),
        m.free_energy(v, p, z),
        rtol=1e-5,
    )


@pytest.mark.parametrize("learn_R", [False, True])
def test_positive_statistics_equal_minus_autograd_gradient(learn_R: bool) -> None:
    """Autograd of the free energy (float64 torch) against the hand-written statistics."""
    cfg = FCRBMConfig(
        n_visible=5, n_context=2, n_hidden=7, n_factors=4, order=3, learn_R=learn_R,
        n_features=3 if learn_R else None,
    )  # fmt: skip
    rng = np.random.default_rng(2)
    params = {k: 0.4 * rng.standard_normal(s) for k, s in cfg.param_shapes().items()}
    xt = get_backend("torch", "cpu", dtype="float64")
    m = FCRBM(cfg, params, xt)
    for W in m.params.values():
        W.requires_grad_(True)
    v = xt.asarray(rng.standard_normal((6, 5)))
    p = xt.asarray(rng.standard_normal((6, 15)))
    z = xt.asarray(rng.uniform(1, 3, (6, 2)))
    m.free_energy(v, p, z).sum().backward()
    with torch.no_grad():
        h = m.hidden_probs(v, m.condition(p, z))
        stats = m.phase_statistics(v, h, p, z)
    for name, W in m.params.items():
        np.testing.assert_allclose(stats[name].numpy(), -W.grad.numpy(), atol=1e-10, err_msg=name)
    # and for the energy at binary hiddens
    for W in m.params.values():
        W.grad = None
    hb = xt.asarray((rng.random((6, 7)) > 0.5).astype(float))
    m.energy(v, hb, p, z).sum().backward()
    with torch.no_grad():
        stats = m.phase_statistics(v, hb, p, z)
    for name, W in m.params.items():
        np.testing.assert_allclose(stats[name].numpy(), -W.grad.numpy(), atol=1e-10)


def test_trainer_on_torch_matches_numpy() -> None:
    t = np.arange(400) / 30
    clips = [
        (np.sin(2 * np.pi * (1 + i) * t[:, None] + np.arange(6)).astype(np.float32), [0.0, i])
        for i in (-1, 0, 1)
    ]
    data = TrainingSet.from_clips(clips, order=3)
    cfg = FCRBMConfig(n_visible=6, n_context=2, n_hidden=16, n_factors=8, order=3)
    cfgt = TrainConfig(epochs=2, momentum_epochs=1, eval_every=0, checkpoint_every=0)
    mn = FCRBM.init(cfg, np.random.default_rng(1))
    mt = mn.to(get_backend("torch"))
    Trainer(mn, data, cfgt, np.random.default_rng(2), progress=False).run()
    Trainer(mt, data, cfgt, np.random.default_rng(2), progress=False).run()
    start = FCRBM.init(cfg, np.random.default_rng(1)).params
    for name in mn.params:
        a, b = mn.params[name], mt.xp.to_numpy(mt.params[name])
        np.testing.assert_allclose(b, a, atol=2e-5, rtol=1e-4, err_msg=name)
    assert max(float(np.abs(mn.params[k] - start[k]).max()) for k in start) > 1e-3
