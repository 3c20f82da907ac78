"""Taylor's conditional RBM with the context only in the dynamic biases (no gating): the
baseline the FCRBM is compared with, trained by the same Trainer and sampled by the plain
:class:`~affectmotion.model.gibbs.GibbsKernel`.

    a_hat = a + p A + z Ca,   b_hat = b + p B + z Cb
    E     = 1/2 |v - a_hat|^2 - b_hat . h - v W h
    P(h=1 | v, p, z) = sigmoid(b_hat + v W),   E[v | h, p, z] = a_hat + h W^T
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.model.backend import Array
from affectmotion.model.gibbs import DictConfig, GibbsModel
from affectmotion.model.protocol import CDResult


@dataclass(frozen=True)
class CRBMConfig(DictConfig):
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


@dataclass
class CRBMConditioning:
    """The dynamic biases of a batch of frames."""

    a_hat: Array  # a + p A + z Ca
    b_hat: Array  # b + p B + z Cb


class CRBM(GibbsModel[CRBMConditioning]):
    """Gaussian-binary CRBM: ``a_hat = a + p A + z Ca``, ``b_hat = b + p B + z Cb``,
    ``E = 1/2 |v - a_hat|^2 - b_hat . h - v W h``."""

    kind = "crbm"
    BIASES: tuple[str, ...] = ("a", "b")
    AUTOREGRESSIVE: tuple[str, ...] = ("A",)
    config: CRBMConfig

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
        """``-dE/dtheta`` summed over the batch at (v, h)."""
        d = v - self.condition(p, z).a_hat
        return self._statistics(v.T @ h, d, h, p, z)

    def _statistics(self, vh: Array, d: Array, h: Array, p: Array, z: Array) -> dict[str, Array]:
        """The statistics from ``vh`` (for W) and ``d`` (v - a_hat), ``h`` (or differences of
        both phases: every other term is linear in them)."""
        xp = self.xp
        return {
            "W": vh,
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
        """CD-k as the FCRBM's: positive phase with hidden probabilities, the chain from sampled
        hiddens with mean-field visibles, its last hidden step with probabilities."""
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
        stats = self._statistics(v.T @ h0 - vk.T @ hk, dv, dh, p, z)
        return CDResult(stats=stats, v_neg=vk, h_neg=hk, recon_error=recon)
