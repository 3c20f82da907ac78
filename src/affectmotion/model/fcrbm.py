"""The Factored Conditional RBM (Taylor & Hinton 2009, shared feature-factor variant): its
equations, CD-k statistics and the fast batched Gibbs kernel that generation runs.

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

Generation (:meth:`FCRBM.sampling_kernel`) runs the steps of
:mod:`affectmotion.model.gibbs` with :class:`FCRBMKernel` on NumPy float32. It uses that the
gated weights are linear in the context: with ``yF = z G`` (``G = Wy``, or ``R Wy``),
``((v Wv) * yF) Wh^T = v M(z)`` where ``M(z) = sum_l z_l M_l`` and ``M_l = (Wv * G_l) Wh^T``
(D x H) are precomputed once. When every stream has the same context (one agent, a crowd in
one state) a Gibbs half-step is one ``(B, D) x (D, H)`` product instead of two products
through the F factors; with per-stream contexts the scaling by ``z`` moves onto the D-sized
side (while ``L D H <= (D + H) F``; beyond, the products go through the factors).
``sigmoid(x) > u`` is evaluated as ``x > log(u / (1 - u))`` with the hidden bias folded into the
threshold, so a Gibbs step is two matrix products and one comparison. The same numbers up to
float rounding as the plain :class:`~affectmotion.model.gibbs.GibbsKernel` over
``condition``/``hidden_probs``/``visible_mean``, which other backends (PyTorch) use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affectmotion.model.backend import Array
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
        differences ``v - v_k`` and ``h0 - h_k``.
        """
        if k < 1:
            raise ValueError(f"CD needs k >= 1 steps, got {k}")
        P, xp = self.params, self.xp
        Wv, Wh = P["Wv"], P["Wh"]
        c = self.condition(p, z)
        yF = c.yF
        u = xp.asarray(rng.random((k, v.shape[0], self.n_hidden), dtype=np.float32))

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
                d1 = v - vk
                recon = xp.item(xp.sum(d1 * d1)) / float(d1.shape[0] * d1.shape[1])
        hk = h

        # Products that share a factor are stacked into one matrix product (along the batch
        # or the factor axis): BLAS runs one product of twice the size faster than two.
        B, nF = v.shape[0], yF.shape[1]
        hh = xp.concat([h0, hk], 0)  # (2B, H)
        hF = hh @ Wh  # [h0 Wh; hk Wh]
        hF0, hFk = hF[:B], hF[B:]
        yF_pm = xp.concat([yF, -yF], 0)  # positive phase +, negative phase -
        dv = v - vk  # (v - a_hat) - (vk - a_hat)
        dh = h0 - hk
        dvAv = dv @ P["Av"]
        dhBh = dh @ P["Bh"]
        gyF = vF0 * hF0 - vFk * hFk + dvAv * c.pA + dhBh * c.pB
        ApBp = p.T @ xp.concat([dvAv * yF, dhBh * yF], 1)  # (N*D, 2F): [Ap | Bp]
        stats = {
            "Wv": xp.concat([v, vk], 0).T @ (hF * yF_pm),
            "Wh": hh.T @ (xp.concat([vF0, vFk], 0) * yF_pm),
            "Wy": c.y.T @ gyF,
            "Av": dv.T @ (c.pA * yF),
            "Ap": ApBp[:, :nF],
            "Bh": dh.T @ (c.pB * yF),
            "Bp": ApBp[:, nF:],
            "a": xp.sum(dv, 0),
            "b": xp.sum(dh, 0),
        }
        if self.config.learn_R:
            stats["R"] = z.T @ (gyF @ P["Wy"].T)
        return CDResult(stats=stats, v_neg=vk, h_neg=hk, recon_error=recon)

    # -- generation -----------------------------------------------------------------------------
    def sampling_kernel(self, n_gibbs: int, init_noise: float, fast: bool = True) -> SamplingKernel:
        """:class:`FCRBMKernel` on NumPy float32 (unless ``fast=False``), else the plain
        :class:`~affectmotion.model.gibbs.GibbsKernel`."""
        xp = self.xp
        if fast and xp.name == "numpy" and np.dtype(xp.dtype) == np.float32:
            return FCRBMKernel(self, n_gibbs, init_noise)
        return super().sampling_kernel(n_gibbs, init_noise, fast)


class FCRBMKernel:
    """The FCRBM's generation step on NumPy float32 with the context-linear precomputation (see
    the module doc); the parameters are copied when the kernel is made."""

    def __init__(self, model: FCRBM, n_gibbs: int, init_noise: float) -> None:
        P = model.to_arrays()
        cfg = model.config
        self.D, self.H, self.F, self.N = cfg.n_visible, cfg.n_hidden, cfg.n_factors, cfg.order
        self.L = cfg.n_context
        self.n_gibbs, self.init_noise = int(n_gibbs), _F32(init_noise)
        G = P["R"] @ P["Wy"] if cfg.learn_R else P["Wy"]  # (L, F): yF = z G
        self.G = np.ascontiguousarray(G, _F32)
        self.Wv, self.Wh = P["Wv"], P["Wh"]
        self.ApBp = np.ascontiguousarray(np.concatenate([P["Ap"], P["Bp"]], axis=1))
        self.Av, self.Bh, self.a, self.b = P["Av"], P["Bh"], P["a"], P["b"]
        D, H, F, L = self.D, self.H, self.F, self.L
        # M_l = (Wv * G_l) Wh^T, stacked (L, D, H)
        self.Ms = np.ascontiguousarray(
            np.einsum("df,lf,hf->ldh", self.Wv, self.G, self.Wh, optimize=True), _F32
        )
        self.M_in = self.Ms.reshape(L * D, H)  # rows: [z_1 v, z_2 v, ...] side
        self.M_out = np.ascontiguousarray(self.Ms.transpose(2, 0, 1).reshape(H, L * D))
        self.linear_ok = L * D * H <= (D + H) * F
        self._M_cache: dict[bytes, np.ndarray] = {}

    def _shared_M(self, z: np.ndarray) -> np.ndarray:
        key = z.tobytes()
        M = self._M_cache.get(key)
        if M is None:
            if len(self._M_cache) >= 64:
                self._M_cache.clear()
            M = (z @ self.Ms.reshape(self.L, -1)).reshape(self.D, self.H)
            self._M_cache[key] = M
        return M

    def step(self, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :class:`~affectmotion.model.protocol.SamplingKernel`."""
        D, H, F, B, K = self.D, self.H, self.F, len(past), self.n_gibbs
        # dynamic biases, once per frame
        yF = z @ self.G
        pAB = past @ self.ApBp
        a_hat = self.a + (pAB[:, :F] * yF) @ self.Av.T
        pB = pAB[:, F:]
        pB *= yF
        b_hat = self.b + pB @ self.Bh.T
        # thresholds: h = 1 where x > log(u / (1 - u)) - b_hat, x = the hidden input without b
        with np.errstate(divide="ignore"):
            thr = np.subtract(1.0, u)
            np.divide(u, thr, out=thr)
            np.log(thr, out=thr)
        thr -= b_hat[:, None, :]
        v = past[:, -D:] + self.init_noise * noise
        x = np.empty((B, H), _F32)
        h = np.empty((B, H), _F32)

        if B == 1 or bool(np.all(z == z[:1])):  # one context for all: v M(z)
            M = self._shared_M(np.ascontiguousarray(z[0]))
            MT = M.T
            for i in range(K):
                np.matmul(v, M, out=x)
                np.greater(x, thr[:, i], out=h, casting="unsafe")
                np.matmul(h, MT, out=v)
                v += a_hat
            np.matmul(v, M, out=x)
            x += b_hat
            _sigmoid(x)
            np.matmul(x, MT, out=v)
            v += a_hat
            return v
        if self.linear_ok:  # per-stream contexts: [z_1 v, ..., z_L v] M_in
            L = self.L
            zc = z[:, :, None]
            V = np.empty((B, L, D), _F32)
            Vf = V.reshape(B, L * D)
            Y = np.empty((B, L * D), _F32)
            Y3 = Y.reshape(B, L, D)

            def visible(hh: np.ndarray) -> None:
                np.matmul(hh, self.M_out, out=Y)
                np.multiply(Y3, zc, out=Y3)
                np.sum(Y3, axis=1, out=v)
                np.add(v, a_hat, out=v)

            for i in range(K):
                np.multiply(v[:, None, :], zc, out=V)
                np.matmul(Vf, self.M_in, out=x)
                np.greater(x, thr[:, i], out=h, casting="unsafe")
                visible(h)
            np.multiply(v[:, None, :], zc, out=V)
            np.matmul(Vf, self.M_in, out=x)
            x += b_hat
            _sigmoid(x)
            visible(x)
            return v
        # through the F factors, gated per stream
        Wv, Wh = self.Wv, self.Wh
        for i in range(K):
            np.matmul((v @ Wv) * yF, Wh.T, out=x)
            np.greater(x, thr[:, i], out=h, casting="unsafe")
            np.matmul((h @ Wh) * yF, Wv.T, out=v)
            v += a_hat
        np.matmul((v @ Wv) * yF, Wh.T, out=x)
        x += b_hat
        _sigmoid(x)
        np.matmul((x @ Wh) * yF, Wv.T, out=v)
        v += a_hat
        return v


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """In-place logistic function (float32): ``1 / (1 + exp(-x))``."""
    np.negative(x, out=x)
    with np.errstate(over="ignore"):  # exp(-x) = inf for very negative x: sigmoid 0
        np.exp(x, out=x)
    x += 1.0
    np.reciprocal(x, out=x)
    return x
