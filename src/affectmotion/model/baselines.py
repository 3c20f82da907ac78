"""Baselines with the FCRBM's prediction interface, for evaluation.

Every predictor has ``order`` (N), ``n_visible`` (D) and

- ``predict_next(past, z, rng) -> (B, D)``: ``past`` (B, N, D) or (B, N*D) standardised rows,
  oldest first; ``z`` (B, L) or (L,) the model context (value + 2);
- ``generate(seed, context, rng) -> (T, D)``: free run from a seed (N, D) [or (B, N, D)] with
  one context row per new frame (T, L) [or (B, T, L)].

``RepeatLast`` copies the last frame. ``LinearAR`` is a linear autoregressive model of order N
with the context as extra inputs, fitted by least squares. ``CRBM`` is Taylor's conditional RBM
with the context only added to the dynamic biases (no gating), trained by the same Trainer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from affectmotion.model.backend import Array, Backend, get_backend
from affectmotion.model.fcrbm import WEIGHT_INIT_STD, CDResult, GibbsModel, _as_past, roll_out

if TYPE_CHECKING:
    from affectmotion.training.trainer import TrainingSet


class RepeatLast:
    """Predicts that the next frame equals the last one."""

    kind = "repeat-last"

    def __init__(self, order: int = 1, n_visible: int | None = None) -> None:
        self.order = int(order)
        self.n_visible = n_visible

    def predict_next(
        self, past: np.ndarray, z: np.ndarray | None = None, rng: Any = None
    ) -> np.ndarray:
        past = np.asarray(past, dtype=np.float32)
        if past.ndim == 3:
            return past[:, -1].copy()
        if self.n_visible is None:
            raise ValueError("RepeatLast with flat pasts needs n_visible")
        return past[:, -self.n_visible :].copy()

    def generate(self, seed: np.ndarray, context: np.ndarray, rng: Any = None) -> np.ndarray:
        return roll_out(lambda p, z: self.predict_next(p, z), self.order, seed, context)


class LinearAR:
    """``v_t = [v(t-N) ... v(t-1), z_t, 1] W``, ``W`` ((N*D + L + 1), D) by least squares."""

    kind = "linear-ar"

    def __init__(self, order: int, n_visible: int, n_context: int, coef: np.ndarray) -> None:
        self.order, self.n_visible, self.n_context = int(order), int(n_visible), int(n_context)
        self.coef = np.asarray(coef, dtype=np.float64)
        want = (self.order * self.n_visible + self.n_context + 1, self.n_visible)
        if self.coef.shape != want:
            raise ValueError(f"LinearAR coefficients {self.coef.shape}, expected {want}")

    @classmethod
    def fit(cls, data: TrainingSet, order: int | None = None, chunk: int = 4096) -> LinearAR:
        """Least squares on every frame with N predecessors in its clip (the FCRBM's rows).
        The normal equations are accumulated chunk by chunk in float64 and solved by SVD."""
        N = data.order if order is None else int(order)
        if data.order != N:
            raise ValueError(f"data has order {data.order}, asked for {N}")
        D, L = data.n_visible, data.coding.n_inputs
        k = N * D + L + 1
        xtx = np.zeros((k, k))
        xty = np.zeros((k, D))
        for s in range(0, data.n_frames, chunk):
            v, p, z = data.batch(data.valid[s : s + chunk])
            x = np.concatenate([p, z, np.ones((len(v), 1), np.float32)], 1).astype(np.float64)
            xtx += x.T @ x
            xty += x.T @ v.astype(np.float64)
        coef = np.linalg.lstsq(xtx, xty, rcond=None)[0]
        return cls(N, D, L, coef)

    def predict_next(self, past: np.ndarray, z: np.ndarray, rng: Any = None) -> np.ndarray:
        p = _as_past(past, self.order, self.n_visible).astype(np.float64)
        z = np.broadcast_to(np.asarray(z, dtype=np.float64), (len(p), self.n_context))
        W = self.coef
        nd = self.order * self.n_visible
        out = p @ W[:nd] + z @ W[nd : nd + self.n_context] + W[-1]
        return out.astype(np.float32)

    def generate(self, seed: np.ndarray, context: np.ndarray, rng: Any = None) -> np.ndarray:
        return roll_out(lambda p, z: self.predict_next(p, z), self.order, seed, context)


@dataclass(frozen=True)
class CRBMConfig:
    """Sizes of the context-in-the-biases CRBM."""

    n_visible: int
    n_context: int
    n_hidden: int = 400
    order: int = 6

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        D, H, N, L = self.n_visible, self.n_hidden, self.order, self.n_context
        return {
            "W": (D, H),
            "A": (N * D, D),
            "B": (N * D, H),
            "Ca": (L, D),
            "Cb": (L, H),
            "a": (D,),
            "b": (H,),
        }

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping) -> CRBMConfig:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass
class CRBMConditioning:
    a_hat: Array  # a + p A + z Ca
    b_hat: Array  # b + p B + z Cb


class CRBM(GibbsModel):
    """Gaussian-binary CRBM: ``a_hat = a + p A + z Ca``, ``b_hat = b + p B + z Cb``,
    ``E = 1/2 |v - a_hat|^2 - b_hat . h - v W h``."""

    kind = "crbm"
    BIASES = ("a", "b")
    AUTOREGRESSIVE = ("A",)

    def __init__(
        self, config: CRBMConfig, params: Mapping[str, Array], backend: Backend | None = None
    ) -> None:
        self.config = config
        self.xp = get_backend(backend)
        shapes = config.param_shapes()
        if set(params) != set(shapes):
            raise ValueError(f"parameters {sorted(params)} do not match {sorted(shapes)}")
        self.params = {k: self.xp.copy(params[k]) for k in shapes}  # updated in place
        for k, shape in shapes.items():
            if tuple(self.params[k].shape) != shape:
                raise ValueError(f"parameter {k} has shape {tuple(self.params[k].shape)}")
        self.order, self.n_visible, self.n_hidden = config.order, config.n_visible, config.n_hidden

    @classmethod
    def init(
        cls, config: CRBMConfig, rng: np.random.Generator, backend: Backend | None = None
    ) -> CRBM:
        params = {
            k: np.zeros(s, np.float32)
            if k in cls.BIASES
            else np.float32(WEIGHT_INIT_STD) * rng.standard_normal(s, dtype=np.float32)
            for k, s in config.param_shapes().items()
        }
        return cls(config, params, backend)

    def condition(self, p: Array, z: Array) -> CRBMConditioning:
        P = self.params
        return CRBMConditioning(
            a_hat=P["a"] + p @ P["A"] + z @ P["Ca"], b_hat=P["b"] + p @ P["B"] + z @ P["Cb"]
        )

    def hidden_probs(self, v: Array, c: CRBMConditioning) -> Array:
        return self.xp.sigmoid(c.b_hat + v @ self.params["W"])

    def visible_mean(self, h: Array, c: CRBMConditioning) -> Array:
        return c.a_hat + h @ self.params["W"].T

    def energy(self, v: Array, h: Array, p: Array, z: Array) -> Array:
        xp, c = self.xp, self.condition(p, z)
        d = v - c.a_hat
        return (
            0.5 * xp.sum(d * d, 1) - xp.sum(c.b_hat * h, 1) - xp.sum((v @ self.params["W"]) * h, 1)
        )

    def free_energy(self, v: Array, p: Array, z: Array) -> Array:
        xp, c = self.xp, self.condition(p, z)
        d = v - c.a_hat
        return 0.5 * xp.sum(d * d, 1) - xp.sum(xp.softplus(c.b_hat + v @ self.params["W"]), 1)

    def phase_statistics(self, v: Array, h: Array, p: Array, z: Array) -> dict[str, Array]:
        xp, c = self.xp, self.condition(p, z)
        d = v - c.a_hat
        return {
            "W": v.T @ h,
            "A": p.T @ d,
            "B": p.T @ h,
            "Ca": z.T @ d,
            "Cb": z.T @ h,
            "a": xp.sum(d, 0),
            "b": xp.sum(h, 0),
        }

    def cd_statistics(
        self, v: Array, p: Array, z: Array, rng: np.random.Generator, k: int = 1
    ) -> CDResult:
        if k < 1:
            raise ValueError(f"CD needs k >= 1 steps, got {k}")
        xp, W = self.xp, self.params["W"]
        c = self.condition(p, z)
        u = xp.asarray(rng.random((k, v.shape[0], self.n_hidden), dtype=np.float32))
        h0 = xp.sigmoid(c.b_hat + v @ W)
        h = h0
        for step in range(k):
            vk = c.a_hat + xp.greater(h, u[step]) @ W.T
            h = xp.sigmoid(c.b_hat + vk @ W)
            if step == 0:
                d1 = v - vk
                recon = xp.item(xp.sum(d1 * d1)) / float(d1.shape[0] * d1.shape[1])
        hk = h
        dv, dh = v - vk, h0 - hk
        stats = {
            "W": v.T @ h0 - vk.T @ hk,
            "A": p.T @ dv,
            "B": p.T @ dh,
            "Ca": z.T @ dv,
            "Cb": z.T @ dh,
            "a": xp.sum(dv, 0),
            "b": xp.sum(dh, 0),
        }
        return CDResult(stats=stats, v_neg=vk, h_neg=hk, recon_error=recon)
