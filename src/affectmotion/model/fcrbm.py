"""The Factored Conditional RBM (Taylor & Hinton 2009, shared feature-factor variant).

Symbols as in DESIGN.md. Per frame: ``v`` current frame (D, standardised), ``p`` the past
``[v(t-N) ... v(t-1)]`` oldest first (N*D), ``h`` binary hiddens (H), ``z`` context (L, the
model coding value + 2), features ``y = z`` or ``y = z R``. Every array here is a batch: one
row per frame.

Parameters: ``Wv`` (D, F), ``Wh`` (H, F), ``Wy`` (Fy, F) shared by the three factored
interactions, ``Ap`` (N*D, F), ``Av`` (D, F), ``Bp`` (N*D, F), ``Bh`` (H, F), biases ``a`` (D),
``b`` (H), optional ``R`` (L, Fy).

    yF    = y Wy
    a_hat = a + ((p Ap) * yF) Av^T
    b_hat = b + ((p Bp) * yF) Bh^T
    E     = 1/2 |v - a_hat|^2 - b_hat . h - sum_f (v Wv)_f (h Wh)_f yF_f
    P(h=1 | v, p, y) = sigmoid(b_hat + ((v Wv) * yF) Wh^T)
    E[v | h, p, y]   = a_hat + ((h Wh) * yF) Wv^T
    F(v)  = 1/2 |v - a_hat|^2 - sum_j softplus(b_hat + ((v Wv) * yF) Wh^T)_j

The statistics of CD-k are ``-dE/dtheta`` (summed over the batch) at the data with the hidden
probabilities, minus the same at the end of the chain.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from affectmotion.model.backend import Array, Backend, get_backend

WEIGHT_INIT_STD = 0.01


@dataclass(frozen=True)
class FCRBMConfig:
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

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping) -> FCRBMConfig:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass
class Conditioning:
    """What the past and the context fix for a batch of frames (computed once per frame)."""

    y: Array  # (B, Fy) features
    yF: Array  # (B, F)  y Wy
    pA: Array  # (B, F)  p Ap
    pB: Array  # (B, F)  p Bp
    a_hat: Array  # (B, D) dynamic visible bias
    b_hat: Array  # (B, H) dynamic hidden bias


@dataclass
class CDResult:
    """Output of one CD-k pass on a batch."""

    stats: dict[str, Array]  # positive minus negative statistics, summed over the batch
    v_neg: Array  # (B, D) the mean-field visibles at the end of the chain
    h_neg: Array  # (B, H) hidden probabilities at the end of the chain
    recon_error: float  # mean over batch and dims of (v - v_1)^2 after the first step


def _as_past(past: np.ndarray, order: int, n_visible: int) -> np.ndarray:
    past = np.asarray(past, dtype=np.float32)
    if past.ndim == 2 and past.shape[1] == order * n_visible:
        return past
    if past.ndim == 3 and past.shape[1:] == (order, n_visible):
        return past.reshape(past.shape[0], order * n_visible)
    raise ValueError(
        f"past must be (B, {order}, {n_visible}) or (B, {order * n_visible}), got {past.shape}"
    )


def roll_out(
    predict_next: Callable[[np.ndarray, np.ndarray], np.ndarray],
    order: int,
    seed: np.ndarray,
    context: np.ndarray,
) -> np.ndarray:
    """Generate frame after frame: seed ``(N, D)`` or ``(B, N, D)``, context ``(T, L)`` or
    ``(B, T, L)`` (model coding) -> ``(T, D)`` or ``(B, T, D)`` new frames (seed not included)."""
    seed = np.asarray(seed, dtype=np.float32)
    context = np.asarray(context, dtype=np.float32)
    single = seed.ndim == 2
    if single:
        seed = seed[None]
    if seed.ndim != 3 or seed.shape[1] < order:
        raise ValueError(f"seed must be (N, D) or (B, N, D) with N >= {order}, got {seed.shape}")
    B, _, D = seed.shape
    if context.ndim == 2:
        context = np.broadcast_to(context, (B, *context.shape))
    if context.ndim != 3 or context.shape[0] != B:
        raise ValueError(f"context must be (T, L) or ({B}, T, L), got {context.shape}")
    T = context.shape[1]
    frames = np.empty((B, order + T, D), dtype=np.float32)
    frames[:, :order] = seed[:, -order:]
    for t in range(T):
        frames[:, order + t] = predict_next(frames[:, t : t + order], context[:, t])
    out = frames[:, order:]
    return out[0] if single else out


class GibbsModel:
    """Shared generation for conditional RBMs with Gaussian visibles: subclasses define
    ``condition``, ``hidden_probs``, ``visible_mean``, ``order``, ``n_visible`` and ``xp``."""

    xp: Backend
    order: int
    n_visible: int
    n_hidden: int
    params: dict[str, Array]
    config: Any  # a config with ``param_shapes()``; the constructor is (config, params, backend)

    # -- conversion (shared by every parameterised model) ---------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Parameters as float32 NumPy arrays (copies)."""
        return {k: np.array(self.xp.to_numpy(v), dtype=np.float32) for k, v in self.params.items()}

    @classmethod
    def from_arrays(
        cls, config: Any, arrays: Mapping[str, np.ndarray], backend: Backend | None = None
    ) -> Any:
        return cls(config, {k: arrays[k] for k in config.param_shapes()}, backend)

    def to(self, backend: Backend) -> Any:
        """The same parameters on another backend (a copy)."""
        return type(self).from_arrays(self.config, self.to_arrays(), backend)

    def weight_norms(self) -> dict[str, float]:
        """Frobenius norm of every parameter (inf/nan once training has diverged)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return {k: float(np.linalg.norm(v)) for k, v in self.to_arrays().items()}

    def condition(self, p: Array, z: Array) -> Conditioning:
        raise NotImplementedError

    def hidden_probs(self, v: Array, c: Conditioning) -> Array:
        raise NotImplementedError

    def visible_mean(self, h: Array, c: Conditioning) -> Array:
        raise NotImplementedError

    def predict_next(
        self,
        past: np.ndarray,
        z: np.ndarray,
        rng: np.random.Generator,
        n_gibbs: int = 30,
        init_noise: float = 0.05,
    ) -> np.ndarray:
        """One new frame per row: start from the last past frame plus noise, ``n_gibbs``
        alternating Gibbs steps with the dynamic biases fixed, then a mean-field step.
        ``past`` is (B, N, D) or (B, N*D), ``z`` (B, L) or (L,) in the model coding."""
        xp = self.xp
        p_np = _as_past(past, self.order, self.n_visible)
        B = p_np.shape[0]
        z_np = np.broadcast_to(np.asarray(z, dtype=np.float32), (B, np.shape(z)[-1]))
        c = self.condition(xp.asarray(p_np), xp.asarray(z_np))
        start = p_np[:, -self.n_visible :]
        noise = rng.standard_normal(start.shape, dtype=np.float32) * np.float32(init_noise)
        v = xp.asarray(start + noise)
        if n_gibbs > 0:
            u = xp.asarray(rng.random((n_gibbs, B, self.n_hidden), dtype=np.float32))
        for i in range(n_gibbs):
            h = xp.greater(self.hidden_probs(v, c), u[i])
            v = self.visible_mean(h, c)
        v = self.visible_mean(self.hidden_probs(v, c), c)
        return xp.to_numpy(v).astype(np.float32, copy=False)

    def generate(
        self,
        seed: np.ndarray,
        context: np.ndarray,
        rng: np.random.Generator,
        n_gibbs: int = 30,
        init_noise: float = 0.05,
    ) -> np.ndarray:
        """Free run: seed ``(N, D)``/(B, N, D), context per new frame ``(T, L)``/(B, T, L)."""
        return roll_out(
            lambda past, z: self.predict_next(past, z, rng, n_gibbs, init_noise),
            self.order,
            seed,
            context,
        )


class FCRBM(GibbsModel):
    """An FCRBM: ``params`` maps the names in :meth:`FCRBMConfig.param_shapes` to arrays."""

    kind = "fcrbm"
    BIASES = ("a", "b")  # no weight decay
    AUTOREGRESSIVE = ("Ap", "Av", "R")  # the slower learning rate

    def __init__(
        self, config: FCRBMConfig, params: Mapping[str, Array], backend: Backend | None = None
    ) -> None:
        self.config = config
        self.xp = get_backend(backend)
        shapes = config.param_shapes()
        if set(params) != set(shapes):
            raise ValueError(f"parameters {sorted(params)} do not match {sorted(shapes)}")
        self.params: dict[str, Array] = {}
        for name, shape in shapes.items():
            x = self.xp.copy(params[name])  # training updates it in place
            if tuple(x.shape) != shape:
                raise ValueError(f"parameter {name} has shape {tuple(x.shape)}, expected {shape}")
            self.params[name] = x
        self.order = config.order
        self.n_visible = config.n_visible
        self.n_hidden = config.n_hidden

    @classmethod
    def init(
        cls, config: FCRBMConfig, rng: np.random.Generator, backend: Backend | None = None
    ) -> FCRBM:
        """Weights (R included) 0.01 * N(0, 1), biases 0, as in Taylor's code."""
        params = {}
        for name, shape in config.param_shapes().items():
            if name in cls.BIASES:
                params[name] = np.zeros(shape, dtype=np.float32)
            else:
                params[name] = np.float32(WEIGHT_INIT_STD) * rng.standard_normal(
                    shape, dtype=np.float32
                )
        return cls(config, params, backend)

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

    def config_dict(self) -> dict:
        return self.config.to_dict()
