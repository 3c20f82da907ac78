"""Baselines with the FCRBM's prediction interface (:class:`~affectmotion.model.protocol.
Predictor`), for evaluation: ``predict_next(past, z, rng)`` and ``generate(seed, context, rng)``
as documented in :mod:`affectmotion.model.protocol` (``rng`` is not used: both are
deterministic).

``RepeatLast`` copies the last frame. ``LinearAR`` is a linear autoregressive model of order N
with the context as extra inputs, fitted by least squares. The CRBM baseline, a Gibbs-sampled
model like the FCRBM, is in :mod:`affectmotion.model.crbm`.
"""

from __future__ import annotations

import numpy as np

from affectmotion.model.gibbs import flat_past, roll_out
from affectmotion.model.protocol import FrameData


class RepeatLast:
    """Predicts that the next frame equals the last one."""

    kind = "repeat-last"

    def __init__(self, order: int = 1, n_visible: int | None = None) -> None:
        self.order = int(order)
        self.n_visible = n_visible

    def predict_next(
        self,
        past: np.ndarray,
        z: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        past = np.asarray(past, dtype=np.float32)
        if past.ndim == 3:
            return past[:, -1].copy()
        if self.n_visible is None:
            raise ValueError("RepeatLast with flat pasts needs n_visible")
        return past[:, -self.n_visible :].copy()

    def generate(
        self, seed: np.ndarray, context: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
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
    def fit(cls, data: FrameData, order: int | None = None, chunk: int = 4096) -> LinearAR:
        """Least squares on every frame with N predecessors in its clip (the FCRBM's rows; a
        training ``TrainingSet``). The normal equations are accumulated chunk by chunk in
        float64 and solved by SVD."""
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

    def predict_next(
        self, past: np.ndarray, z: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        p = flat_past(past, self.order, self.n_visible).astype(np.float64)
        z = np.broadcast_to(np.asarray(z, dtype=np.float64), (len(p), self.n_context))
        W = self.coef
        nd = self.order * self.n_visible
        out = p @ W[:nd] + z @ W[nd : nd + self.n_context] + W[-1]
        return out.astype(np.float32)

    def generate(
        self, seed: np.ndarray, context: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        return roll_out(lambda p, z: self.predict_next(p, z), self.order, seed, context)
