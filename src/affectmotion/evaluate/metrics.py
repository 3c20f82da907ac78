"""Metrics for affect control and motion quality, as the field computes them.

Affect: level and zone accuracy, confusion matrices, Spearman correlation and MAE between
commanded and recognised valence/arousal, the paper's Mann-Whitney U test between the ratings of
recorded and generated clips, mean with a 95% confidence interval.

Distribution distances in feature space: Fréchet distance (FID-style, Gaussian fit) and the
kernel variant (KID: unbiased MMD^2 with the cubic polynomial kernel, usable for small sets);
ACTOR-style diversity and multimodality.

Motion quality: foot-skating ratio (a foot point near its planted height that slides faster than
a threshold, as in GMD), jerk and acceleration histograms compared with the Hellinger distance
(GENEA), NPSS (Gopalakrishnan et al. 2019: power-spectrum EMD, power-weighted).

Transitions: lag (cross-correlation), settling time and overshoot of a recognised valence/arousal
trajectory against the commanded schedule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

from affectmotion.evaluate.body import Body


# -- affect ------------------------------------------------------------------------------------
def accuracy(true: Sequence, pred: Sequence) -> float:
    """Fraction of equal entries (NaN for empty input)."""
    t, p = np.asarray(true), np.asarray(pred)
    if t.shape != p.shape:
        raise ValueError(f"true and predicted differ in shape: {t.shape} vs {p.shape}")
    return float(np.mean(t == p)) if t.size else float("nan")


def balanced_accuracy(true: Sequence, pred: Sequence) -> float:
    """Mean over the classes present in ``true`` of the fraction predicted right."""
    t, p = np.asarray(true), np.asarray(pred)
    classes = np.unique(t)
    if not len(classes):
        return float("nan")
    return float(np.mean([np.mean(p[t == c] == c) for c in classes]))


def confusion_matrix(true: Sequence, pred: Sequence, labels: Sequence) -> np.ndarray:
    """``(n, n)`` counts, rows = true label, columns = predicted label, in ``labels`` order."""
    labels = list(labels)
    index = {lab: i for i, lab in enumerate(labels)}
    out = np.zeros((len(labels), len(labels)), dtype=np.int64)
    for t, p in zip(true, pred, strict=True):
        if t in index and p in index:
            out[index[t], index[p]] += 1
    return out


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks from 1, ties get the mean of their ranks."""
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    ranks = np.empty(len(x))
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and xs[j + 1] == xs[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    return ranks


def spearman(a: Sequence, b: Sequence) -> float:
    """Spearman rank correlation (Pearson on mid-ranks); NaN if either side is constant."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError("spearman needs two 1-D arrays of the same length")
    if len(a) < 2:
        return float("nan")
    ra, rb = _ranks(a) - (len(a) + 1) / 2.0, _ranks(b) - (len(b) + 1) / 2.0
    den = np.sqrt(np.dot(ra, ra) * np.dot(rb, rb))
    return float(np.dot(ra, rb) / den) if den > 0 else float("nan")


def mae(a: Sequence, b: Sequence) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.mean(np.abs(a - b))) if a.size else float("nan")


@dataclass
class MannWhitney:
    """Mann-Whitney U test of sample x against sample y.

    ``u`` is the statistic of x (number of pairs with x > y, ties counting 1/2), ``p`` the
    two-sided p-value, ``effect`` the rank-biserial correlation ``2u/(n_x n_y) - 1`` (> 0: x
    tends to be larger), ``method`` ``"exact"`` or ``"asymptotic"``.
    """

    u: float
    p: float
    effect: float
    n_x: int
    n_y: int
    method: str

    def to_dict(self) -> dict:
        return asdict(self)


def _u_null_counts(m: int, n: int) -> np.ndarray:
    """Number of arrangements giving each U = 0..m*n under H0 (no ties)."""
    # c[i][j] = polynomial counts for i x-values and j y-values; built with the recurrence
    # c(i, j, u) = c(i-1, j, u-j) + c(i, j-1, u).
    prev = [np.ones(1, dtype=np.float64) for _ in range(n + 1)]  # i = 0: only U = 0
    for i in range(1, m + 1):
        cur = [np.ones(1, dtype=np.float64)]  # j = 0: U = 0
        for j in range(1, n + 1):
            a = np.zeros(i * j + 1)
            a[j : j + len(prev[j])] += prev[j]  # x_i is the largest: beats all j y-values
            a[: len(cur[j - 1])] += cur[j - 1]
            cur.append(a)
        prev = cur
    return prev[n]


def mann_whitney_u(x: Sequence, y: Sequence, method: str = "auto") -> MannWhitney:
    """Two-sided Mann-Whitney U test (scipy's conventions: exact without ties when either sample
    has at most 8 values, else the normal approximation with tie and continuity corrections)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    nx, ny = len(x), len(y)
    if nx == 0 or ny == 0:
        raise ValueError("the Mann-Whitney test needs at least one value in each sample")
    allv = np.concatenate([x, y])
    r = _ranks(allv)
    u = float(r[:nx].sum() - nx * (nx + 1) / 2.0)
    ties = len(np.unique(allv)) < len(allv)
    if method == "auto":
        method = "exact" if (min(nx, ny) <= 8 and not ties) else "asymptotic"
    if method not in ("exact", "asymptotic"):
        raise ValueError(f"unknown Mann-Whitney method {method!r} (auto, exact, asymptotic)")
    big = max(u, nx * ny - u)
    if method == "exact":
        counts = _u_null_counts(nx, ny)
        p = 2.0 * counts[round(big) :].sum() / counts.sum()
    else:
        mu = nx * ny / 2.0
        _, t = np.unique(allv, return_counts=True)
        n = nx + ny
        var = nx * ny / 12.0 * ((n + 1) - np.sum(t**3 - t) / (n * (n - 1)))
        if var <= 0:
            p = 1.0
        else:
            z = (big - mu - 0.5) / np.sqrt(var)
            p = 2.0 * stats.norm.sf(z)
    return MannWhitney(u, float(min(1.0, p)), 2.0 * u / (nx * ny) - 1.0, nx, ny, method)


def mean_ci(values: Sequence, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and the ``level`` confidence interval of the mean (Student t); NaNs if empty."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if len(v) == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(v.mean())
    if len(v) < 2:
        return m, m, m
    half = float(stats.t.ppf(0.5 + level / 2.0, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return m, m - half, m + half


# -- distribution distances --------------------------------------------------------------------
def _sqrt_psd(a: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh((a + a.T) / 2.0)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def gaussian_frechet(mu1: np.ndarray, cov1: np.ndarray, mu2: np.ndarray, cov2: np.ndarray) -> float:
    """Fréchet (2-Wasserstein^2) distance between two Gaussians:
    ``|mu1 - mu2|^2 + tr(S1 + S2 - 2 (S1^1/2 S2 S1^1/2)^1/2)``."""
    s1h = _sqrt_psd(np.atleast_2d(cov1))
    inner = s1h @ np.atleast_2d(cov2) @ s1h
    w = np.clip(np.linalg.eigvalsh((inner + inner.T) / 2.0), 0.0, None)
    d = np.asarray(mu1, dtype=np.float64) - np.asarray(mu2, dtype=np.float64)
    return float(max(0.0, d @ d + np.trace(cov1) + np.trace(cov2) - 2.0 * np.sqrt(w).sum()))


def frechet_distance(x: np.ndarray, y: np.ndarray) -> float:
    """FID-style distance between feature sets ``x`` (N, K) and ``y`` (M, K)."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    if len(x) < 2 or len(y) < 2:
        raise ValueError("the Fréchet distance needs at least two samples in each set")
    return gaussian_frechet(x.mean(0), np.cov(x, rowvar=False), y.mean(0), np.cov(y, rowvar=False))


def kernel_distance(
    x: np.ndarray, y: np.ndarray, degree: int = 3, gamma: float | None = None, coef0: float = 1.0
) -> float:
    """KID: unbiased MMD^2 with the kernel ``(gamma x.y + coef0)^degree`` (gamma = 1/K)."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    m, n = len(x), len(y)
    if m < 2 or n < 2:
        raise ValueError("the kernel distance needs at least two samples in each set")
    g = 1.0 / x.shape[1] if gamma is None else gamma
    kxx = (g * x @ x.T + coef0) ** degree
    kyy = (g * y @ y.T + coef0) ** degree
    kxy = (g * x @ y.T + coef0) ** degree
    sxx = (kxx.sum() - np.trace(kxx)) / (m * (m - 1))
    syy = (kyy.sum() - np.trace(kyy)) / (n * (n - 1))
    return float(sxx + syy - 2.0 * kxy.mean())


def diversity(x: np.ndarray, n_pairs: int, rng: np.random.Generator) -> float:
    """ACTOR diversity: mean distance between ``n_pairs`` random pairs of samples of ``x``."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return float("nan")
    i = rng.integers(len(x), size=n_pairs)
    j = rng.integers(len(x) - 1, size=n_pairs)
    j = j + (j >= i)  # never a sample with itself
    return float(np.mean(np.linalg.norm(x[i] - x[j], axis=1)))


def multimodality(x: np.ndarray, labels: Sequence, n_pairs: int, rng: np.random.Generator) -> float:
    """ACTOR multimodality: mean over labels of the diversity within each label."""
    labels = np.asarray([str(v) for v in labels])
    vals = [diversity(x[labels == lab], n_pairs, rng) for lab in np.unique(labels)]
    vals = [v for v in vals if np.isfinite(v)]
    return float(np.mean(vals)) if vals else float("nan")


# -- foot skating ------------------------------------------------------------------------------
@dataclass
class FootSkate:
    """Foot skating of one clip.

    ``ratio``: fraction of foot-contact frames (summed over the feet) in which the foot slides
    faster than the speed threshold; ``contact``: fraction of frames in contact (per foot, mean);
    ``mean_speed``: mean horizontal speed in contact [m/s]; ``weighted``: mean of the
    height-weighted slide speed ``v (2 - 2^(h/H))`` over all frames (MANN-style) [m/s].
    """

    ratio: float
    contact: float
    mean_speed: float
    weighted: float


def foot_skating(
    body: Body, contact_height: float = 0.01, speed: float = 0.5, points: str = "toe"
) -> FootSkate:
    """Foot-skating figures of a body.

    A foot point (``points``: ``"toe"``, the ball of the foot, or ``"ankle"``) is in contact when
    it is less than ``contact_height`` metres above its planted height (its 5th height percentile
    in the clip); it skates when its horizontal speed then exceeds ``speed`` m/s (0.5 m/s is
    GMD's 2.5 cm per frame at 20 fps). The swing foot passes within 2-3 cm of the floor in the
    Bandai walks, so a 1 cm band is used: recorded walks then score about 0.02 (at 2.5 cm they
    score about 0.1, mostly swing frames miscounted as contact).
    """
    if points not in ("toe", "ankle"):
        raise ValueError(f"foot points must be 'toe' or 'ankle', not {points!r}")
    n_contact = n_skate = 0
    contact_frac, speeds, weighted = [], [], []
    for side in ("l", "r"):
        p = body.role(f"{points}_{side}")
        if len(p) < 3:
            raise ValueError("foot skating needs at least 3 frames")
        _, slot, velocities, _, _ = body.kinematics()
        vel = velocities[:, slot[f"{points}_{side}"]]
        hs = np.hypot(vel[:, 0], vel[:, 2])
        h = p[:, 1] - np.percentile(p[:, 1], 5)
        c = h < contact_height
        n_contact += int(c.sum())
        n_skate += int((c & (hs > speed)).sum())
        contact_frac.append(float(c.mean()))
        speeds.append(hs[c])
        weighted.append(np.where(c, hs * (2.0 - 2.0 ** np.clip(h / contact_height, 0, 1)), 0.0))
    allspeed = np.concatenate(speeds)
    return FootSkate(
        ratio=n_skate / n_contact if n_contact else 0.0,
        contact=float(np.mean(contact_frac)),
        mean_speed=float(allspeed.mean()) if len(allspeed) else 0.0,
        weighted=float(np.mean(np.concatenate(weighted))),
    )


# -- kinematic histograms (GENEA) --------------------------------------------------------------
def kinematic_magnitudes(body: Body, order: int) -> np.ndarray:
    """Magnitudes of the ``order``-th derivative (2: acceleration, 3: jerk) of every role point,
    all frames and points flattened (m/s^order)."""
    if order not in (1, 2, 3):
        raise ValueError(f"derivative order must be 1, 2 or 3, not {order}")
    d = body.kinematics()[1 + order]
    return np.linalg.norm(d, axis=-1).ravel()


def histogram_edges(
    reference: np.ndarray, bins: int = 50, upper_quantile: float = 0.995
) -> np.ndarray:
    """Bin edges from 0 to the reference's ``upper_quantile`` (a last bin catches the rest)."""
    top = float(np.quantile(np.asarray(reference, float), upper_quantile))
    top = top if top > 0 else 1.0
    return np.concatenate([np.linspace(0.0, top, bins + 1), [np.inf]])


def histogram(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Normalised histogram (sums to 1) of ``values`` on ``edges``."""
    counts, _ = np.histogram(np.asarray(values, float), bins=edges)
    total = counts.sum()
    return counts / total if total else counts.astype(float)


def hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance between two discrete distributions: ``sqrt(1 - sum sqrt(p q))``."""
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    if p.shape != q.shape:
        raise ValueError("histograms must have the same bins")
    p, q = p / p.sum(), q / q.sum()
    return float(np.sqrt(max(0.0, 1.0 - np.sum(np.sqrt(p * q)))))


# -- NPSS ----------------------------------------------------------------------------------------
def npss(reference: np.ndarray, predicted: np.ndarray) -> float:
    """Normalized Power Spectrum Similarity (Gopalakrishnan et al. 2019); 0 for identical motion.

    ``reference`` and ``predicted`` are ``(T, D)`` or ``(N, T, D)`` sequences of equal shape. Per
    sequence and dimension the power spectrum (over time) is normalised to sum 1; the EMD between
    two 1-D spectra is the L1 distance of their cumulative sums; the result is the average EMD
    weighted by the reference's total power per sequence and dimension.
    """
    ref = np.asarray(reference, dtype=np.float64)
    pred = np.asarray(predicted, dtype=np.float64)
    if ref.shape != pred.shape:
        raise ValueError(f"NPSS needs sequences of equal shape, got {ref.shape} and {pred.shape}")
    if ref.ndim == 2:
        ref, pred = ref[None], pred[None]
    if ref.ndim != 3 or ref.shape[1] < 2:
        raise ValueError("NPSS needs (T, D) or (N, T, D) arrays with T >= 2")
    pr = np.abs(np.fft.rfft(ref, axis=1)) ** 2
    pp = np.abs(np.fft.rfft(pred, axis=1)) ** 2
    tr, tp = pr.sum(axis=1), pp.sum(axis=1)  # (N, D)
    nr = pr / np.where(tr > 0, tr, 1.0)[:, None]
    npd = pp / np.where(tp > 0, tp, 1.0)[:, None]
    emd = np.abs(np.cumsum(nr, axis=1) - np.cumsum(npd, axis=1)).sum(axis=1)  # (N, D)
    if tr.sum() <= 0:
        return float(emd.mean())
    return float(np.sum(emd * tr) / tr.sum())


# -- transitions -------------------------------------------------------------------------------
@dataclass
class StepResponse:
    """How a recognised affect trajectory follows a commanded step.

    ``lag``: delay (s) maximising the cross-correlation of the recognised and commanded
    trajectories' changes; ``settling``: time (s) after the step until the recognised value stays
    within ``band`` of its final level (NaN if never); ``overshoot``: largest excursion beyond
    the final level in the direction of the step, as a fraction of the recognised step (0 if
    none); ``initial``/``final``: the recognised levels before and after; ``commanded``: the
    commanded step size (last minus first commanded value).
    """

    lag: float
    settling: float
    overshoot: float
    initial: float
    final: float
    commanded: float

    def to_dict(self) -> dict:
        return asdict(self)


def trajectory_lag(
    times: np.ndarray, recognised: np.ndarray, commanded: np.ndarray, max_lag: float
) -> float:
    """Delay (s, >= 0 means the recognised trajectory follows later) that maximises the
    correlation between the mean-removed trajectories, searched within +-``max_lag``."""
    t = np.asarray(times, float)
    r = np.asarray(recognised, float) - np.mean(recognised)
    c = np.asarray(commanded, float) - np.mean(commanded)
    if len(t) < 3:
        return float("nan")
    dt = float(np.median(np.diff(t)))
    kmax = max(1, round(max_lag / dt))
    best, best_k = -np.inf, 0
    for k in range(-kmax, kmax + 1):
        if k >= 0:
            a, b = r[k:], c[: len(c) - k]
        else:
            a, b = r[: len(r) + k], c[-k:]
        if len(a) < 2:
            continue
        den = np.sqrt(np.dot(a, a) * np.dot(b, b))
        score = np.dot(a, b) / den if den > 0 else -np.inf
        if score > best:
            best, best_k = score, k
    return best_k * dt


def step_response(
    times: np.ndarray,
    recognised: np.ndarray,
    commanded: np.ndarray,
    step_time: float,
    band: float = 0.2,
    final_fraction: float = 0.3,
) -> StepResponse:
    """Step response of a recognised trajectory to a commanded step at ``step_time``.

    The initial level is the mean recognised value before the step, the final level the mean
    over the last ``final_fraction`` of the time after it; ``band`` is a fraction of the
    recognised step size (initial to final).
    """
    t = np.asarray(times, float)
    r = np.asarray(recognised, float)
    c = np.asarray(commanded, float)
    before, after = t < step_time, t >= step_time
    if before.sum() < 1 or after.sum() < 2:
        raise ValueError("a step response needs recognised values before and after the step")
    initial = float(r[before].mean())
    t_after = t[after]
    tail = t_after >= t_after[0] + (1.0 - final_fraction) * (t_after[-1] - t_after[0])
    final = float(r[after][tail].mean())
    step = final - initial
    cmd = float(c[-1] - c[0])
    span = max(float(t[-1] - t[0]), 1e-9)
    lag = trajectory_lag(t, r, c, max_lag=span / 2)
    tol = band * abs(step) if abs(step) > 1e-9 else band
    ra = r[after]
    outside = np.flatnonzero(np.abs(ra - final) > tol)
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(ra) - 1:
        settling = float("nan")
    else:
        settling = float(t_after[outside[-1] + 1] - step_time)
    if abs(step) > 1e-9:
        beyond = (ra - final) * np.sign(step)
        overshoot = float(max(0.0, beyond.max()) / abs(step))
    else:
        overshoot = 0.0
    return StepResponse(lag, settling, overshoot, initial, final, cmd)
