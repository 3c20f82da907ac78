"""The Factored Conditional RBM (Taylor & Hinton 2009, shared feature-factor variant): its
equations and CD-k statistics (the fast Gibbs kernel generation runs is
:mod:`affectmotion.model.fcrbm_kernel`).

Symbols as in the FCRBM equations in docs/architecture.md. Per frame: ``v`` current frame (D,
standardised), ``p`` the past ``[v(t-N) ... v(t-1)]`` oldest first (N*D), ``h`` binary hiddens
(H), ``z`` context (L, the model coding value + 2), features ``y = z`` or ``y = z R``. Every
array here is a batch: one row per frame.

Parameters: ``Wv`` (D, F), ``Wh`` (H, F), ``Wy`` (Fy, F) shared by the three factored
interactions, ``Ap`` (N*D, F), ``Av`` (D, F), ``Bp`` (N*D, F), ``Bh`` (H, F), biases ``a`` (D),
``b`` (H), optional ``R`` (L, Fy).

    yF    = y Wy                                              FCRBM.condition
    a_hat = a + ((p Ap) * yF) Av^T                            FCRBM.condition
    b_hat = b + ((p Bp) * yF) Bh^T                            FCRBM.condition
    E     = 1/2 |v - a_hat|^2 - b_hat . h - sum_f (v Wv)_f (h Wh)_f yF_f       FCRBM.energy
    P(h=1 | v, p, y) = sigmoid(b_hat + ((v Wv) * yF) Wh^T)    FCRBM.hidden_probs
    E[v | h, p, y]   = a_hat + ((h Wh) * yF) Wv^T             FCRBM.visible_mean
    F(v)  = 1/2 |v - a_hat|^2 - sum_j softplus(b_hat + ((v Wv) * yF) Wh^T)_j   FCRBM.free_energy

The statistics of CD-k are ``-dE/dtheta`` (summed over the batch) at the data with the hidden
probabilities, minus the same at the end of the chain (:meth:`FCRBM.phase_statistics`,
:meth:`FCRBM.cd_statistics`).

Generation (:meth:`FCRBM.sampling_kernel`) runs the steps of :mod:`affectmotion.model.gibbs`
with :class:`~affectmotion.model.fcrbm_kernel.FCRBMKernel` on NumPy float32 (the same numbers up
to float rounding as the plain kernel over ``condition``/``hidden_probs``/``visible_mean``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.model.backend import Array, Backend
from affectmotion.model.fcrbm_kernel import FCRBMKernel
from affectmotion.model.gibbs import DictConfig, GibbsModel
from affectmotion.model.protocol import CDResult, SamplingKernel

_F32 = np.float32


@dataclass(frozen=True)
class FCRBMConfig(DictConfig):
    """Sizes of an FCRBM. ``n_features`` (Fy) is ``n_context`` unless ``learn_R``."""

    n_visible: int  # D
    n_context: int  # L
    n_hidden: int = 400  # H
    n_factors: int = 300  # F
    order: int = 6  # N
    learn_R: bool = False
    n_features: int | None = None  # Fy (only with learn_R; default L)

    def __post_init__(self) -> None:
        for name in ("n_visible", "n_context", "n_hidden", "n_factors", "order"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"FCRBMConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not self.learn_R and self.n_features not in (None, self.n_context):
            raise ValueError("n_features differs from n_context only with learn_R=True")

    @property
    def Fy(self) -> int:
        if self.learn_R and self.n_features is not None:
            return int(self.n_features)
        return int(self.n_context)

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        D, H, F, N, L = self.n_visible, self.n_hidden, self.n_factors, self.order, self.n_context
        shapes = {
            "Wv": (D, F),
            "Wh": (H, F),
            "Wy": (self.Fy, F),
            "Ap": (N * D, F),
            "Av": (D, F),
            "Bp": (N * D, F),
            "Bh": (H, F),
            "a": (D,),
            "b": (H,),
        }
        if self.learn_R:
            shapes["R"] = (L, self.Fy)
        return shapes


@dataclass
class Conditioning:
    """What the past and the context fix for a batch of frames (computed once per frame)."""

    y: Array  # (B, Fy) features
    yF: Array  # (B, F)  y Wy
    pA: Array  # (B, F)  p Ap
    pB: Array  # (B, F)  p Bp
    a_hat: Array  # (B, D) dynamic visible bias
    b_hat: Array  # (B, H) dynamic hidden bias


class FCRBM(GibbsModel[Conditioning]):
    """An FCRBM: ``params`` maps the names in :meth:`FCRBMConfig.param_shapes` to arrays;
    ``FCRBM.init(config, rng)`` starts training (weights 0.01 * N(0, 1), R included)."""

    kind = "fcrbm"
    BIASES: tuple[str, ...] = ("a", "b")  # no weight decay
    AUTOREGRESSIVE: tuple[str, ...] = ("Ap", "Av", "R")  # the slower learning rate
    config: FCRBMConfig

    # -- the equations ------------------------------------------------------------------------
    def features(self, z: Array) -> Array:
        """``y = z`` or ``y = z R``."""
        return z @ self.params["R"] if self.config.learn_R else z

    def condition(self, p: Array, z: Array) -> Conditioning:
        """Dynamic biases and gated features for a batch of pasts ``p`` (B, N*D), contexts z."""
        P = self.params
        y = self.features(z)
        yF = y @ P["Wy"]
        pA = p @ P["Ap"]
        pB = p @ P["Bp"]
        a_hat = P["a"] + (pA * yF) @ P["Av"].T
        b_hat = P["b"] + (pB * yF) @ P["Bh"].T
        return Conditioning(y=y, yF=yF, pA=pA, pB=pB, a_hat=a_hat, b_hat=b_hat)

    def dynamic_biases(self, p: Array, z: Array) -> tuple[Array, Array]:
        c = self.condition(p, z)
        return c.a_hat, c.b_hat

    def hidden_probs(self, v: Array, c: Conditioning) -> Array:
        """``P(h=1 | v, p, y) = sigmoid(b_hat + ((v Wv) * yF) Wh^T)``."""
        P = self.params
        return self.xp.sigmoid(c.b_hat + ((v @ P["Wv"]) * c.yF) @ P["Wh"].T)

    def visible_mean(self, h: Array, c: Conditioning) -> Array:
        """``E[v | h, p, y] = a_hat + ((h Wh) * yF) Wv^T``."""
        P = self.params
        return c.a_hat + ((h @ P["Wh"]) * c.yF) @ P["Wv"].T

    def energy(self, v: Array, h: Array, p: Array, z: Array) -> Array:
        """``E(v, h | p, y)`` per row (B,)."""
        P, xp = self.params, self.xp
        c = self.condition(p, z)
        d = v - c.a_hat
        return (
            0.5 * xp.sum(d * d, 1)
            - xp.sum(c.b_hat * h, 1)
            - xp.sum((v @ P["Wv"]) * (h @ P["Wh"]) * c.yF, 1)
        )

    def free_energy(self, v: Array, p: Array, z: Array) -> Array:
        """``F(v | p, y) = -log sum_h exp(-E)`` per row (B,)."""
        P, xp = self.params, self.xp
        c = self.condition(p, z)
        d = v - c.a_hat
        x = c.b_hat + ((v @ P["Wv"]) * c.yF) @ P["Wh"].T
        return 0.5 * xp.sum(d * d, 1) - xp.sum(xp.softplus(x), 1)

    def phase_statistics(self, v: Array, h: Array, p: Array, z: Array) -> dict[str, Array]:
        """``-dE/dtheta`` summed over the batch at (v, h); h may be probabilities (E is linear
        in h, so this is then ``-dF/dtheta``, the positive-phase statistic)."""
        P, xp = self.params, self.xp
        c = self.condition(p, z)
        vF, hF, yF = v @ P["Wv"], h @ P["Wh"], c.yF
        d = v - c.a_hat  # -dE/da_hat
        dAv = d @ P["Av"]  # (B, F)
        hBh = h @ P["Bh"]
        gyF = vF * hF + dAv * c.pA + hBh * c.pB  # -dE/dyF
        stats = {
            "Wv": v.T @ (hF * yF),
            "Wh": h.T @ (vF * yF),
            "Wy": c.y.T @ gyF,
            "Av": d.T @ (c.pA * yF),
            "Ap": p.T @ (dAv * yF),
            "Bh": h.T @ (c.pB * yF),
            "Bp": p.T @ (hBh * yF),
            "a": xp.sum(d, 0),
            "b": xp.sum(h, 0),
        }
        if self.config.learn_R:
            stats["R"] = z.T @ (gyF @ P["Wy"].T)
        return stats

    def cd_statistics(
        self, v: Array, p: Array, z: Array, rng: np.random.Generator, k: int = 1
    ) -> CDResult:
        """CD-k: positive statistics with hidden probabilities; the chain starts from sampled
        hiddens, uses mean-field visibles, and its last hidden step uses probabilities.

        Fused form of ``phase_statistics(v, h0) - phase_statistics(v_k, h_k)``: the past
        projections and features are computed once, and terms linear in (v, h) use the
        differences ``v - v_k`` and ``h0 - h_k``. Without ``R``, where it costs fewer
        multiply-adds (the paper's two context units; not three at CD-1), the gated products go
        through this batch's ``M_l = (Wv * G_l) Wh^T`` (the generation kernel's precomputation,
        :mod:`affectmotion.model.fcrbm_kernel`) and the statistics of ``Wv``, ``Wh`` and
        the first term of ``Wy`` through ``C_l = sum_b z_bl (v_b h_b^T - v_kb h_kb^T)``:
        ``Wv = sum_l (C_l Wh) * G_l``, ``Wh = sum_l C_l^T (Wv * G_l)``,
        ``Wy_l = sum_d Wv * (C_l Wh)`` (the same sums in another order).
        """
        if k < 1:
            raise ValueError(f"CD needs k >= 1 steps, got {k}")
        xp, cfg = self.xp, self.config
        c = self.condition(p, z)
        u = xp.asarray(rng.random((k, v.shape[0], self.n_hidden), dtype=np.float32))
        if cfg.learn_R or not _linear_cd_is_cheaper(cfg, v.shape[0], k):
            return self._cd_factored(v, p, z, c, u, k)
        return self._cd_linear(v, p, z, c, u, k)

    def _cd_linear(
        self, v: Array, p: Array, z: Array, c: Conditioning, u: Array, k: int
    ) -> CDResult:
        """:meth:`cd_statistics` through the context-linear matrices (no ``R``)."""
        P, xp = self.params, self.xp
        Wv, Wh, G = P["Wv"], P["Wh"], P["Wy"]  # yF = z G
        B, D = v.shape[0], self.n_visible
        L = G.shape[0]
        yF, zc = c.yF, z[:, :, None]
        WvG = (Wv[None] * G[:, None, :]).reshape(L * D, -1)  # rows (l, d): Wv * G_l
        M_in = WvG @ Wh.T  # (L D, H): [M_1; ...; M_L]
        M_out = xp.contiguous(M_in.T) if k > 1 else M_in.T  # (H, L D), row-major if reused

        def gated(x: Array) -> Array:  # [z_1 x, ..., z_L x]: (B, L D)
            return (zc * x[:, None, :]).reshape(B, L * D)

        def visible(h: Array) -> Array:  # a_hat + sum_l z_l (h M_l^T)
            Y = h @ M_out
            out = c.a_hat + Y[:, :D] * z[:, :1]
            for l in range(1, L):
                out += Y[:, l * D : (l + 1) * D] * z[:, l : l + 1]
            return out

        Zv = gated(v)
        h0 = xp.sigmoid(c.b_hat + Zv @ M_in)
        h = h0
        for step in range(k):
            vk = visible(xp.greater(h, u[step]))
            Zk = gated(vk)
            h = xp.sigmoid(c.b_hat + Zk @ M_in)
            if step == 0 and k > 1:  # reconstruction error after one step (Taylor's code)
                recon = _mean_square(xp, v - vk)
        hk = h
        dv, dh = v - vk, h0 - hk
        if k == 1:
            recon = _mean_square(xp, dv)
        C = Zv.T @ h0  # (L D, H): sum_b z_bl (v_b h0_b^T - vk_b hk_b^T)
        C -= Zk.T @ hk
        T = (C @ Wh).reshape(L, D, -1)  # C_l Wh
        dvAv, dhBh = dv @ P["Av"], dh @ P["Bh"]
        stats = {
            "Wv": xp.sum(T * G[:, None, :], 0),
            "Wh": C.T @ WvG,
            "Wy": xp.sum(T * Wv[None], 1) + c.y.T @ (dvAv * c.pA + dhBh * c.pB),
            **_directed_statistics(xp, c, p, yF, dv, dh, dvAv, dhBh),
        }
        return CDResult(stats=stats, v_neg=vk, h_neg=hk, recon_error=recon)

    def _cd_factored(
        self, v: Array, p: Array, z: Array, c: Conditioning, u: Array, k: int
    ) -> CDResult:
        """:meth:`cd_statistics` through the F factors (with ``R``, or a large context)."""
        P, xp = self.params, self.xp
        Wv, Wh = P["Wv"], P["Wh"]
        yF = c.yF
        WhT, WvT = xp.contiguous(Wh.T), xp.contiguous(Wv.T)  # used k + 1 times: BLAS is
        # faster on row-major operands than on transposed views
        vF0 = v @ Wv
        h0 = xp.sigmoid(c.b_hat + (vF0 * yF) @ WhT)
        h = h0
        for step in range(k):
            hs = xp.greater(h, u[step])
            vk = c.a_hat + ((hs @ Wh) * yF) @ WvT
            vFk = vk @ Wv
            h = xp.sigmoid(c.b_hat + (vFk * yF) @ WhT)
            if step == 0:  # reconstruction error after one step, as in Taylor's code
                recon = _mean_square(xp, v - vk)
        hk = h

        # Products that share a factor are stacked into one matrix product (along the batch
        # or the factor axis): BLAS runs one product of twice the size faster than two.
        B = v.shape[0]
        hh = xp.concat([h0, hk], 0)  # (2B, H)
        hF = hh @ Wh  # [h0 Wh; hk Wh]
        hF0, hFk = hF[:B], hF[B:]
        yF_pm = xp.concat([yF, -yF], 0)  # positive phase +, negative phase -
        dv = v - vk  # (v - a_hat) - (vk - a_hat)
        dh = h0 - hk
        dvAv = dv @ P["Av"]
        dhBh = dh @ P["Bh"]
        gyF = vF0 * hF0 - vFk * hFk + dvAv * c.pA + dhBh * c.pB
        stats = {
            "Wv": xp.concat([v, vk], 0).T @ (hF * yF_pm),
            "Wh": hh.T @ (xp.concat([vF0, vFk], 0) * yF_pm),
            "Wy": c.y.T @ gyF,
            **_directed_statistics(xp, c, p, yF, dv, dh, dvAv, dhBh),
        }
        if self.config.learn_R:
            stats["R"] = z.T @ (gyF @ P["Wy"].T)
        return CDResult(stats=stats, v_neg=vk, h_neg=hk, recon_error=recon)

    # -- generation -----------------------------------------------------------------------------
    def sampling_kernel(self, n_gibbs: int, init_noise: float, fast: bool = True) -> SamplingKernel:
        """:class:`~affectmotion.model.fcrbm_kernel.FCRBMKernel` on NumPy float32 (unless
        ``fast=False``), else the plain :class:`~affectmotion.model.gibbs.GibbsKernel`."""
        xp = self.xp
        if fast and xp.name == "numpy" and np.dtype(xp.dtype) == np.float32:
            return FCRBMKernel(self.to_arrays(), n_gibbs, init_noise)
        return super().sampling_kernel(n_gibbs, init_noise, fast)


def _linear_cd_is_cheaper(cfg: FCRBMConfig, B: int, k: int) -> bool:
    """Whether CD-k on a batch of B costs fewer multiply-adds through the context-linear
    matrices (building ``M``, 2k+1 gated products, ``C``, ``C Wh`` and ``C^T (Wv G)``) than
    through the factors (2k+1 gated products, ``[h0; hk] Wh`` and the Wv, Wh statistics)."""
    D, H, F, L = cfg.n_visible, cfg.n_hidden, cfg.n_factors, cfg.n_context
    linear = 3 * L * D * H * F + (2 * k + 3) * B * L * D * H
    factored = (2 * k + 1) * B * (D + H) * F + 2 * B * F * (2 * H + D)
    return linear < factored


def _mean_square(xp: Backend, d: Array) -> float:
    """Mean of ``d * d`` over a (B, D) array, as a Python float."""
    return xp.item(xp.sum(d * d)) / float(d.shape[0] * d.shape[1])


def _directed_statistics(
    xp: Backend,
    c: Conditioning,
    p: Array,
    yF: Array,
    dv: Array,
    dh: Array,
    dvAv: Array,
    dhBh: Array,
) -> dict[str, Array]:
    """The CD statistics of the gated autoregressive weights and the biases (both CD routes
    share them): ``dv``, ``dh`` the positive minus negative visibles and hiddens, ``dvAv``,
    ``dhBh`` their products with ``Av`` and ``Bh``."""
    nF = yF.shape[1]
    ApBp = p.T @ xp.concat([dvAv * yF, dhBh * yF], 1)  # (N*D, 2F): [Ap | Bp]
    return {
        "Av": dv.T @ (c.pA * yF),
        "Ap": ApBp[:, :nF],
        "Bh": dh.T @ (c.pB * yF),
        "Bp": ApBp[:, nF:],
        "a": xp.sum(dv, 0),
        "b": xp.sum(dh, 0),
    }
