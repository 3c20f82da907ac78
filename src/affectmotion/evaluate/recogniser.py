"""An affect recogniser trained on recorded clips: window features -> valence and arousal.

For each affect dimension it fits, on standardised window features,

- a ridge regression for the value (in [-1, 1]), and
- a multinomial logistic regression (L2-penalised, fitted by L-BFGS) for the level
  (low / neutral / high = -1 / 0 / +1, the value's third of [-1, 1]).

Samples are weighted so that every affect zone (combination of levels) has the same total weight:
the Bandai walks have ~6,000 frames per neutral-valence zone and a few hundred in the others, and
an unweighted fit would learn the big zones only. The default penalties (ridge 10, logistic 0.1)
come from grouped cross-validation on the Bandai walks (``benchmarks/bench_evaluate.py
recogniser --sweep``, 5 seeds): the held-out figures barely move for ridge 1-100 or logistic
0.001-0.1, while a logistic penalty of 1 blurs the low and neutral arousal levels.
A clip's rating is the mean of its windows' values and of their level probabilities.

:func:`cross_validate` gives the held-out figures that every report quotes as the recogniser's
ceiling. A fitted recogniser is saved as one ``.npz`` of arrays with its JSON metadata stored as a
string inside it (no pickles).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from affectmotion.affect import levels_of, zone_code
from affectmotion.atomic import atomic_write
from affectmotion.errors import CheckpointError, ConfigError
from affectmotion.evaluate.body import DEFAULT_FPS
from affectmotion.evaluate.features import FEATURE_NAMES
from affectmotion.evaluate.table import ClipFeatures

FORMAT = "affectmotion-recogniser"
FORMAT_VERSION = 1
LEVELS = (-1, 0, 1)
LEVEL_NAMES = ("low", "neutral", "high")
DIMENSIONS = ("valence", "arousal")
FEATURE_CLIP = 6.0  # standardised features are clipped to +-6 sd (wild generated motion)


def zone_weights(levels: np.ndarray) -> np.ndarray:
    """Weights that give every distinct row of ``levels`` (N, L) the same total, mean 1."""
    levels = np.asarray(levels)
    _, inverse, counts = np.unique(levels, axis=0, return_inverse=True, return_counts=True)
    w = 1.0 / counts[inverse.reshape(-1)]
    return w * (len(w) / w.sum())


# -- the two estimators ------------------------------------------------------------------------
def _ridge(x: np.ndarray, y: np.ndarray, w: np.ndarray, alpha: float) -> tuple[np.ndarray, float]:
    """Weighted ridge (intercept unpenalised): returns ``(coef (K,), intercept)``."""
    sw = w / w.sum()
    xm = sw @ x
    ym = float(sw @ y)
    xc = x - xm
    a = (xc * w[:, None]).T @ xc + alpha * np.eye(x.shape[1])
    coef = np.linalg.solve(a, (xc * w[:, None]).T @ (y - ym))
    return coef, ym - float(xm @ coef)


def softmax(z: np.ndarray) -> np.ndarray:
    """Row-wise softmax of logits ``(n, C)``."""
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def fit_logistic(
    x: np.ndarray,
    labels: np.ndarray,
    w: np.ndarray,
    lam: float,
    n_classes: int = 3,
    maxiter: int = 500,
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted multinomial logistic regression, L2 penalty ``lam * |W|^2 / 2`` (per unit weight).

    ``labels`` are class indices 0..n_classes-1; classes absent from the data get a very low
    intercept (they are never predicted). Returns ``(coef (K, C), intercept (C,))``.
    """
    n, k = x.shape
    present = np.zeros(n_classes, dtype=bool)
    present[np.unique(labels)] = True
    cls = np.flatnonzero(present)
    c = len(cls)
    remap = np.full(n_classes, -1)
    remap[cls] = np.arange(c)
    y = np.zeros((n, c))
    y[np.arange(n), remap[labels]] = 1.0
    sw = w / w.sum()

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        wmat = theta[: k * c].reshape(k, c)
        b = theta[k * c :]
        z = x @ wmat + b
        z = z - z.max(axis=1, keepdims=True)
        logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
        f = -float(np.sum(sw[:, None] * y * logp)) + 0.5 * lam * float(np.sum(wmat**2))
        g = (np.exp(logp) - y) * sw[:, None]
        gw = x.T @ g + lam * wmat
        return f, np.concatenate([gw.ravel(), g.sum(axis=0)])

    res = minimize(
        loss, np.zeros(k * c + c), jac=True, method="L-BFGS-B", options={"maxiter": maxiter}
    )
    coef = np.zeros((k, n_classes))
    intercept = np.full(n_classes, -1e3)
    coef[:, cls] = res.x[: k * c].reshape(k, c)
    intercept[cls] = res.x[k * c :]
    return coef, intercept


def group_folds(
    groups: Sequence, n_folds: int, rng: np.random.Generator, strata: Sequence | None = None
) -> np.ndarray:
    """Fold index per sample such that all samples of a group share a fold.

    With ``strata`` (e.g. the zone of each sample), groups with the same set of strata are dealt
    to the folds in turn, so that every stratum is spread over as many folds as it has groups.
    """
    groups = np.asarray([str(g) for g in groups])
    uniq = list(dict.fromkeys(groups.tolist()))
    if len(uniq) < 2:
        raise ConfigError("held-out evaluation needs at least two groups (takes or files)")
    n_folds = min(n_folds, len(uniq))
    if strata is None:
        stratum_of = dict.fromkeys(uniq, "")
    else:
        members_of: dict[str, set[str]] = {}
        for g, s in zip(groups, strata, strict=True):
            members_of.setdefault(g, set()).add(str(s))
        # a group holding several strata (a take of every style) is stratified by its set
        stratum_of = {g: "+".join(sorted(m)) for g, m in members_of.items()}
    fold_of: dict[str, int] = {}
    nxt = int(rng.integers(n_folds))
    for s in sorted(set(stratum_of.values())):
        members = [g for g in uniq if stratum_of[g] == s]
        for i in rng.permutation(len(members)):
            fold_of[members[i]] = nxt
            nxt = (nxt + 1) % n_folds
    return np.array([fold_of[g] for g in groups], dtype=np.int64)


@dataclass
class AffectRecogniser:
    """Standardised features -> ridge values and logistic levels, per affect dimension.

    Args:
        alpha: ridge penalty (on standardised features, zone-balanced weights of mean 1).
        lam: logistic L2 penalty per unit of total sample weight.
        dimensions: names of the affect dimensions (columns of ``y``).
        feature_names: names of the feature columns (kept for the report and for checks).
        settings: free-form JSON-able settings saved with the model (window length, fps ...).
    """

    alpha: float = 10.0
    lam: float = 0.1
    dimensions: tuple[str, ...] = DIMENSIONS
    feature_names: list[str] = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    # fitted state
    mean_: np.ndarray | None = None
    scale_: np.ndarray | None = None
    coef_: np.ndarray | None = None  # (K, L)
    intercept_: np.ndarray | None = None  # (L,)
    level_coef_: np.ndarray | None = None  # (L, K, 3)
    level_intercept_: np.ndarray | None = None  # (L, 3)
    alpha_: np.ndarray | None = None  # (L,)
    lam_: np.ndarray | None = None  # (L,)
    n_train_: int = 0
    classes_seen_: np.ndarray | None = None  # (L, 3) bool

    def _standardise(self, x: np.ndarray) -> np.ndarray:
        if self.mean_ is None:
            raise RuntimeError("the recogniser is not fitted")
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.mean_):
            raise ValueError(
                f"expected ({len(self.mean_)} features) per row, got an array of shape {x.shape}"
            )
        return np.clip((x - self.mean_) / self.scale_, -FEATURE_CLIP, FEATURE_CLIP)

    def fit(
        self,
        x: np.ndarray,
        y: np.ndarray,
        sample_weight: np.ndarray | None = None,
    ) -> AffectRecogniser:
        """Fit on windows ``x`` (N, K) with affect values ``y`` (N, L) in [-1, 1].

        ``sample_weight`` defaults to equal weight per zone (:func:`zone_weights`).
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64).reshape(len(x), -1)
        if y.shape[1] != len(self.dimensions):
            raise ValueError(f"y has {y.shape[1]} columns but dimensions are {self.dimensions}")
        if len(x) < 4:
            raise ConfigError(f"too few windows to train a recogniser ({len(x)})")
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(y)):
            raise ConfigError("recogniser training data contain NaN or infinite values")
        levels = levels_of(y)
        for d, name in enumerate(self.dimensions):
            if len(np.unique(levels[:, d])) < 2:
                raise ConfigError(
                    f"every training window has the same {name} level "
                    f"({LEVEL_NAMES[levels[0, d] + 1]}): the recogniser cannot learn {name}"
                )
        w = zone_weights(levels) if sample_weight is None else np.asarray(sample_weight, float)
        self.mean_ = x.mean(axis=0)
        self.scale_ = np.maximum(x.std(axis=0), 1e-8 * (1 + np.abs(self.mean_)))
        xs = self._standardise(x)
        k, n_dim = x.shape[1], y.shape[1]
        self.coef_ = np.zeros((k, n_dim))
        self.intercept_ = np.zeros(n_dim)
        self.level_coef_ = np.zeros((n_dim, k, 3))
        self.level_intercept_ = np.zeros((n_dim, 3))
        self.alpha_ = np.zeros(n_dim)
        self.lam_ = np.zeros(n_dim)
        self.classes_seen_ = np.zeros((n_dim, 3), dtype=bool)
        for d in range(n_dim):
            alpha, lam = float(self.alpha), float(self.lam)
            self.coef_[:, d], self.intercept_[d] = _ridge(xs, y[:, d], w, alpha)
            coef, intercept = fit_logistic(xs, levels[:, d] + 1, w, lam)
            self.level_coef_[d], self.level_intercept_[d] = coef, intercept
            self.alpha_[d], self.lam_[d] = alpha, lam
            self.classes_seen_[d, np.unique(levels[:, d]) + 1] = True
        self.n_train_ = len(x)
        return self

    # -- prediction -------------------------------------------------------------------------
    def predict_values(self, x: np.ndarray) -> np.ndarray:
        """``(N, L)`` predicted affect values per window."""
        return self._standardise(x) @ self.coef_ + self.intercept_

    def predict_level_proba(self, x: np.ndarray) -> np.ndarray:
        """``(N, L, 3)`` probabilities of low / neutral / high per window and dimension."""
        xs = self._standardise(x)
        return np.stack(
            [
                softmax(xs @ self.level_coef_[d] + self.level_intercept_[d])
                for d in range(len(self.dimensions))
            ],
            axis=1,
        )

    def predict_levels(self, x: np.ndarray) -> np.ndarray:
        """``(N, L)`` predicted levels (-1, 0, +1) per window."""
        return self.predict_level_proba(x).argmax(axis=2) - 1

    def rate_clip(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A clip's rating from its windows: mean values ``(L,)``, mean level probs ``(L, 3)``."""
        x = np.asarray(x, dtype=np.float64)
        if len(x) == 0:
            raise ValueError("a clip with no windows cannot be rated (shorter than a window?)")
        return self.predict_values(x).mean(axis=0), self.predict_level_proba(x).mean(axis=0)

    # -- persistence --------------------------------------------------------------------------
    def meta(self) -> dict:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "dimensions": list(self.dimensions),
            "feature_names": list(self.feature_names),
            "alpha": self.alpha,
            "lam": self.lam,
            "n_train": int(self.n_train_),
            "settings": self.settings,
        }

    def save(self, path: str | Path) -> Path:
        """Write the fitted recogniser to ``path`` (``.npz``, no pickles), atomically."""
        if self.mean_ is None:
            raise RuntimeError("cannot save a recogniser that is not fitted")
        arrays = {
            name: getattr(self, name)
            for name in (
                "mean_", "scale_", "coef_", "intercept_", "level_coef_", "level_intercept_",
                "alpha_", "lam_", "classes_seen_",
            )
        }  # fmt: skip
        arrays["meta_json"] = np.array(json.dumps(self.meta()))
        path = Path(path)
        with atomic_write(path, "wb") as f:
            np.savez(f, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> AffectRecogniser:
        """Read a recogniser written by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"{path}: not a recogniser file ({exc})") from None
        try:
            meta = json.loads(str(data.pop("meta_json")))
        except (KeyError, json.JSONDecodeError):
            raise CheckpointError(f"{path}: not a recogniser file (no metadata)") from None
        if meta.get("format") != FORMAT:
            raise CheckpointError(f"{path}: not a recogniser file (format {meta.get('format')!r})")
        if meta.get("version") != FORMAT_VERSION:
            raise CheckpointError(
                f"{path}: recogniser format version {meta.get('version')} is not supported "
                f"(this version reads {FORMAT_VERSION})"
            )
        rec = cls(
            alpha=meta["alpha"],
            lam=meta["lam"],
            dimensions=tuple(meta["dimensions"]),
            feature_names=list(meta["feature_names"]),
            settings=dict(meta.get("settings", {})),
        )
        for name, value in data.items():
            setattr(rec, name, value)
        rec.n_train_ = int(meta.get("n_train", 0))
        return rec


# -- held-out evaluation -----------------------------------------------------------------------
@dataclass
class HeldOut:
    """Out-of-fold predictions of a grouped cross-validation, per window and per clip."""

    window_values: np.ndarray  # (N, L)
    window_proba: np.ndarray  # (N, L, 3)
    clip_ids: np.ndarray  # (C,) the clip id of each clip row
    clip_true: np.ndarray  # (C, L) true values
    clip_values: np.ndarray  # (C, L) mean predicted values
    clip_proba: np.ndarray  # (C, L, 3)
    folds: np.ndarray  # (N,) fold of each window

    @property
    def clip_levels(self) -> np.ndarray:
        return self.clip_proba.argmax(axis=2) - 1


def clip_means(clip_ids: Sequence, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` rows per clip id, in order of first appearance."""
    ids = np.asarray([str(c) for c in clip_ids])
    uniq = np.array(list(dict.fromkeys(ids.tolist())))
    out = np.stack([values[ids == u].mean(axis=0) for u in uniq]) if len(uniq) else values[:0]
    return uniq, out


def cross_validate(
    x: np.ndarray,
    y: np.ndarray,
    groups: Sequence,
    clip_ids: Sequence,
    rng: np.random.Generator,
    n_folds: int = 5,
    **recogniser_kwargs: float,
) -> HeldOut:
    """Grouped k-fold: every window is predicted by a recogniser that never saw its group.

    Folds are stratified by zone, so every zone is tested where it has at least two groups.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64).reshape(len(x), -1)
    levels = levels_of(y)
    strata = [zone_code(*lv) for lv in levels[:, :2]] if y.shape[1] >= 2 else None
    folds = group_folds(groups, n_folds, rng, strata)
    vals = np.zeros_like(y)
    proba = np.zeros((len(x), y.shape[1], 3))
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        rec = AffectRecogniser(**recogniser_kwargs).fit(x[tr], y[tr])
        vals[te] = rec.predict_values(x[te])
        proba[te] = rec.predict_level_proba(x[te])
    ids, clip_vals = clip_means(clip_ids, vals)
    _, clip_true = clip_means(clip_ids, y)
    _, clip_proba = clip_means(clip_ids, proba)
    return HeldOut(vals, proba, ids, clip_true, clip_vals, clip_proba, folds)


# -- on a features table -------------------------------------------------------------------------
def train_recogniser(table: ClipFeatures, **kwargs: float) -> AffectRecogniser:
    """Fit the recogniser on the labelled windows of ``table`` (``kwargs``: its penalties)."""
    lab = table.labelled()
    if len(lab.x) == 0:
        raise ConfigError("no labelled windows to train the affect recogniser on")
    rec = AffectRecogniser(
        feature_names=list(FEATURE_NAMES),
        settings={"window_s": table.window_s, "hop_s": table.hop_s, "fps": DEFAULT_FPS},
        **kwargs,
    )
    return rec.fit(lab.x, lab.window_y)


def held_out(table: ClipFeatures, rng: np.random.Generator, n_folds: int = 5) -> HeldOut:
    """Grouped cross-validation of the recogniser on the labelled clips of ``table``."""
    lab = table.labelled()
    return cross_validate(
        lab.x, lab.window_y, lab.window_groups, [lab.names[c] for c in lab.clip], rng, n_folds
    )
