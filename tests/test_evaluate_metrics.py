"""Metrics against scipy references and analytic values, and near their ideal on recordings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from affectmotion.corpus import load_corpus
from affectmotion.evaluate import metrics as M
from affectmotion.evaluate.body import Body, to_body
from affectmotion.evaluate.table import featurise
from affectmotion.mocap.bvh import read_bvh


# -- affect statistics ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("nx", "ny", "ties"), [(5, 7, False), (8, 20, False), (3, 3, False), (30, 40, False),
                           (30, 40, True), (12, 9, True)]
)  # fmt: skip
def test_mann_whitney_matches_scipy(nx, ny, ties):
    rng = np.random.default_rng(nx * 100 + ny)
    x, y = rng.normal(0, 1, nx), rng.normal(0.6, 1, ny)
    if ties:
        x, y = np.round(x, 1), np.round(y, 1)
    ours = M.mann_whitney_u(x, y)
    ref = stats.mannwhitneyu(x, y, alternative="two-sided")
    assert ours.u == pytest.approx(ref.statistic)
    assert ours.p == pytest.approx(ref.pvalue, rel=1e-9)
    assert ours.method == ("exact" if min(nx, ny) <= 8 and not ties else "asymptotic")
    assert ours.effect == pytest.approx(2 * ref.statistic / (nx * ny) - 1)


def test_mann_whitney_detects_a_shift():
    rng = np.random.default_rng(0)
    same = M.mann_whitney_u(rng.normal(size=60), rng.normal(size=60))
    shifted = M.mann_whitney_u(rng.normal(1.5, 1, 60), rng.normal(size=60))
    assert shifted.p < 1e-6 < 0.01 < same.p and shifted.effect > 0.5
    with pytest.raises(ValueError):
        M.mann_whitney_u([], [1.0])


def test_spearman_matches_scipy_with_ties():
    rng = np.random.default_rng(3)
    a = rng.normal(size=40)
    b = np.round(a + rng.normal(size=40), 0)
    assert M.spearman(a, b) == pytest.approx(stats.spearmanr(a, b).statistic, abs=1e-12)
    assert np.isnan(M.spearman(a, np.ones(40)))


def test_accuracy_confusion_and_ci():
    true, pred = [-1, -1, 0, 1, 1, 1], [-1, 0, 0, 1, 1, -1]
    cm = M.confusion_matrix(true, pred, [-1, 0, 1])
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [1, 0, 2]]
    assert M.accuracy(true, pred) == pytest.approx(4 / 6)
    assert M.balanced_accuracy(true, pred) == pytest.approx((0.5 + 1 + 2 / 3) / 3)
    v = np.random.default_rng(4).normal(2, 1, 25)
    m, lo, hi = M.mean_ci(v)
    ref = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    assert (lo, hi) == pytest.approx(ref) and m == pytest.approx(v.mean())


# -- distribution distances ----------------------------------------------------------------------
def test_frechet_identical_zero_and_shifted_gaussians_analytic():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(500, 4))
    assert M.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-8)
    mu1, mu2 = np.zeros(3), np.array([1.0, -2.0, 0.5])
    s1, s2 = np.diag([1.0, 4.0, 0.25]), np.diag([4.0, 1.0, 0.25])
    analytic = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(np.diag(s1)) - np.sqrt(np.diag(s2))) ** 2)
    assert M.gaussian_frechet(mu1, s1, mu2, s2) == pytest.approx(analytic, rel=1e-9)
    # a non-diagonal case against the textbook formula with scipy's sqrtm
    a = rng.normal(size=(3, 3))
    c1, c2 = a @ a.T + np.eye(3), np.cov(rng.normal(size=(50, 3)), rowvar=False)
    from scipy.linalg import sqrtm

    ref = np.sum((mu1 - mu2) ** 2) + np.trace(c1 + c2 - 2 * np.real(sqrtm(c1 @ c2)))
    assert M.gaussian_frechet(mu1, c1, mu2, c2) == pytest.approx(ref, rel=1e-7)
    # sampled: large samples of shifted Gaussians approach the analytic value
    big1 = rng.multivariate_normal(mu1, s1, 20000)
    big2 = rng.multivariate_normal(mu2, s2, 20000)
    assert M.frechet_distance(big1, big2) == pytest.approx(analytic, rel=0.05)


def test_kernel_distance():
    rng = np.random.default_rng(6)
    x, y = rng.normal(size=(40, 5)), rng.normal(size=(50, 5))
    # brute force, same definition
    k = lambda a, b: (a @ b / 5 + 1) ** 3  # noqa: E731
    kxx = np.mean([k(x[i], x[j]) for i in range(40) for j in range(40) if i != j])
    kyy = np.mean([k(y[i], y[j]) for i in range(50) for j in range(50) if i != j])
    kxy = np.mean([k(x[i], y[j]) for i in range(40) for j in range(50)])
    assert M.kernel_distance(x, y) == pytest.approx(kxx + kyy - 2 * kxy)
    same = [
        M.kernel_distance(rng.normal(size=(30, 5)), rng.normal(size=(30, 5))) for _ in range(30)
    ]
    assert abs(np.mean(same)) < 3 * np.std(same) / np.sqrt(30)  # unbiased: mean ~ 0
    assert M.kernel_distance(x + 1.0, y) > 10 * np.std(same)


def test_diversity_and_multimodality():
    rng = np.random.default_rng(7)
    two = np.array([[0.0, 0.0], [3.0, 4.0]])
    assert M.diversity(two, 100, rng) == pytest.approx(5.0)
    x = np.concatenate([rng.normal(0, 0.1, (20, 3)), rng.normal(5, 0.1, (20, 3))])
    labels = ["a"] * 20 + ["b"] * 20
    assert M.multimodality(x, labels, 200, rng) < 0.5 < M.diversity(x, 200, rng)


def test_hellinger():
    p = np.array([0.2, 0.3, 0.5])
    assert M.hellinger(p, p) == pytest.approx(0.0, abs=1e-12)
    assert M.hellinger([1, 0, 0], [0, 0, 1]) == pytest.approx(1.0)
    edges = M.histogram_edges(np.arange(100.0), bins=10)
    h = M.histogram(np.arange(100.0), edges)
    assert h.sum() == pytest.approx(1.0) and len(h) == 11


def test_npss():
    t = np.arange(120) / 30.0
    a = np.stack([np.sin(2 * np.pi * 1.0 * t), np.cos(2 * np.pi * 2.0 * t)], axis=1)
    assert M.npss(a, a) == pytest.approx(0.0, abs=1e-12)
    shifted = np.roll(a, 17, axis=0)  # same power spectrum, different phase
    assert M.npss(a, shifted) == pytest.approx(0.0, abs=1e-9)
    near = np.stack([np.sin(2 * np.pi * 1.25 * t), np.cos(2 * np.pi * 2.25 * t)], axis=1)
    far = np.stack([np.sin(2 * np.pi * 4.0 * t), np.cos(2 * np.pi * 6.0 * t)], axis=1)
    assert 0 < M.npss(a, near) < M.npss(a, far)
    with pytest.raises(ValueError):
        M.npss(a, a[:-1])


# -- on recordings -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bandai(data_root):
    return load_corpus("bandai-walk", data_root, labelled_only=True)


def test_foot_skating_of_recordings_is_near_zero(bandai, data_root):
    ratios = [M.foot_skating(to_body(c.motion)).ratio for c in bandai[::3]]
    moda = [M.foot_skating(to_body(read_bvh(p))).ratio
            for p in sorted((data_root / "moda/bvh").glob("*.bvh"))]  # fmt: skip
    print(f"\nfoot skating ratio, recordings: bandai mean {np.mean(ratios):.3f} "
          f"(max {np.max(ratios):.3f}), moda-bvh mean {np.mean(moda):.3f}")  # fmt: skip
    assert np.mean(ratios) < 0.05 and np.max(ratios) < 0.2
    assert np.mean(moda) < 0.1
    # the same walk made to slide: the whole body drifts sideways at 1 m/s
    body = to_body(bandai[0].motion)
    t = np.arange(body.n_frames)[:, None, None] / body.fps
    drift = Body(body.positions + t * np.array([1.0, 0.0, 0.0]), body.fps, body.roles)
    skating = M.foot_skating(drift)
    assert skating.ratio > 0.8 > M.foot_skating(body).ratio
    assert skating.mean_speed > 0.8 and skating.weighted > 5 * M.foot_skating(body).weighted


def test_feature_distances_within_versus_between_zones(bandai):
    table = featurise(bandai)
    mean, std = table.x.mean(0), table.x.std(0)
    z = (table.x - mean) / std
    zones = np.asarray(table.window_zones)
    groups = np.asarray(table.window_groups)
    within = []
    for zone in ("NVHA", "NVNA", "NVLA"):
        g = np.unique(groups[zones == zone])
        half = set(np.random.default_rng(0).permutation(g)[: len(g) // 2])
        a = (zones == zone) & np.isin(groups, list(half))
        b = (zones == zone) & ~np.isin(groups, list(half))
        within.append(M.frechet_distance(z[a], z[b]))
    between = [M.frechet_distance(z[zones == p], z[zones == q])
               for p, q in (("NVHA", "NVNA"), ("NVNA", "NVLA"), ("NVHA", "NVLA"))]  # fmt: skip
    print(
        f"\nFID within zones (split by take) {np.round(within, 2)}, between {np.round(between, 2)}"
    )
    assert max(within) < 0.5 * min(between)
    kid_within = M.kernel_distance(z[zones == "NVNA"][::2], z[zones == "NVNA"][1::2])
    kid_between = M.kernel_distance(z[zones == "NVNA"], z[zones == "NVLA"])
    assert kid_within < 0.2 * kid_between


def test_jerk_histograms_of_recordings_agree(bandai):
    by_zone = {}
    for c in bandai:
        if c.labels.get("dataset") == "bandai-2":
            by_zone.setdefault(c.zone, []).append(to_body(c.motion))
    jerk = {
        z: np.concatenate([M.kinematic_magnitudes(b, 3) for b in bs]) for z, bs in by_zone.items()
    }
    edges = M.histogram_edges(np.concatenate(list(jerk.values())))
    half = {z: (np.concatenate([M.kinematic_magnitudes(b, 3) for b in bs[::2]]),
                np.concatenate([M.kinematic_magnitudes(b, 3) for b in bs[1::2]]))
            for z, bs in by_zone.items()}  # fmt: skip
    within = [M.hellinger(M.histogram(a, edges), M.histogram(b, edges)) for a, b in half.values()]
    between = M.hellinger(M.histogram(jerk["NVHA"], edges), M.histogram(jerk["NVLA"], edges))
    assert max(within) < 0.5 * between


# -- transitions ---------------------------------------------------------------------------------
def test_step_response_of_a_known_trajectory():
    t = np.arange(0, 20, 0.25)
    commanded = np.where(t < 8, -1.0, 1.0)
    # recognised: delayed by 1.5 s, second-order-like with a 20% overshoot decaying by t = 14
    s = np.clip(t - 9.5, 0, None)
    resp = np.where(t < 9.5, -0.5, 0.5 - 1.0 * (np.exp(-s) * np.cos(1.2 * s)) + 0.0)
    resp = np.where(t < 9.5, -0.5, resp)
    r = M.step_response(t, resp, commanded, step_time=8.0, band=0.1)
    assert r.initial == pytest.approx(-0.5, abs=1e-6)
    assert r.final == pytest.approx(0.5, abs=0.01)
    assert r.commanded == pytest.approx(2.0)
    assert 1.0 <= r.lag <= 2.5
    peak = resp.max() - 0.5
    assert r.overshoot == pytest.approx(peak / 1.0, abs=0.02) and r.overshoot > 0.05
    assert 2.0 < r.settling < 8.0
    flat = M.step_response(t, np.where(t < 8, -0.5, 0.5), commanded, 8.0)
    assert flat.overshoot == 0.0 and flat.settling == pytest.approx(0.0) and flat.lag == 0.0
