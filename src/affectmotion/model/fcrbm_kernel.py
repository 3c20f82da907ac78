"""The FCRBM's fast generation step: the batched Gibbs kernel on NumPy float32 that
:meth:`affectmotion.model.fcrbm.FCRBM.sampling_kernel` returns.

The kernel runs the steps of :mod:`affectmotion.model.gibbs` on NumPy float32. It uses that the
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

For one stream (one agent), whose step NumPy's call overhead bounds, the Gibbs loop runs
compiled by numba where it is installed (:mod:`affectmotion.model.compiled`), and a context that
stays the same from frame to frame gets its dynamic biases from one product with a cached
``P(z)`` (``p P(z) = [a_hat - a | b_hat - b]``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping

import numpy as np

from affectmotion.model.compiled import available as compiled_available
from affectmotion.model.compiled import padded_transpose, shared_gibbs

_F32 = np.float32
#: Up to this many streams in one context run numba's compiled loop (beyond, BLAS's
#: matrix-matrix products are faster than one matrix-vector loop per stream).
FEW_STREAMS = 1


class FCRBMKernel:
    """The FCRBM's generation step on NumPy float32 with the context-linear precomputation (see
    the module doc), from an FCRBM's parameters (``FCRBM.to_arrays()``: the kernel keeps them,
    so pass copies)."""

    def __init__(self, params: Mapping[str, np.ndarray], n_gibbs: int, init_noise: float) -> None:
        P = {k: np.asarray(x, _F32) for k, x in params.items()}
        self.D, self.F = P["Wv"].shape
        self.H = P["Wh"].shape[0]
        self.N = P["Ap"].shape[0] // self.D
        self.L = P["R"].shape[0] if "R" in P else P["Wy"].shape[0]
        self.n_gibbs, self.init_noise = int(n_gibbs), _F32(init_noise)
        G = P["R"] @ P["Wy"] if "R" in P else P["Wy"]  # (L, F): yF = z G
        self.G = np.ascontiguousarray(G, _F32)
        self.Wv, self.Wh = P["Wv"], P["Wh"]
        self.ApBp = np.ascontiguousarray(np.concatenate([P["Ap"], P["Bp"]], axis=1))
        self.Ap, self.Bp = P["Ap"], P["Bp"]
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
        self._MT_cache: dict[bytes, np.ndarray] = {}  # their padded transposes (compiled loop)
        # the past's products of one context (see _shared_past)
        self._past_l: np.ndarray | None = None
        self._past_cache: dict[bytes, np.ndarray] = {}
        self._last_context: bytes | None = None
        self._local = threading.local()  # per-thread scratch arrays (see _buffer)
        # one stream: numba's compiled loop where it is installed (None: not looked yet, so
        # that numba is imported only by a kernel that has one stream to run)
        self.compiled: bool | None = None

    def _shared_M(self, z: np.ndarray) -> np.ndarray:
        """``M(z)`` (D, H) of one context, C-contiguous (cached)."""
        return _cached(
            self._M_cache,
            z.tobytes(),
            lambda: (z @ self.Ms.reshape(self.L, -1)).reshape(self.D, self.H),
        )

    def _shared_MT(self, z: np.ndarray) -> np.ndarray:
        """``M(z)``'s padded transpose (H, Dp) for the compiled loop (cached)."""
        return _cached(self._MT_cache, z.tobytes(), lambda: padded_transpose(self._shared_M(z)))

    def _shared_past(self, z: np.ndarray) -> np.ndarray | None:
        """``P(z)`` (N*D, D+H) with ``p P(z) = [a_hat - a | b_hat - b]`` for one context, built
        from ``P_l = [Ap diag(G_l) Av^T | Bp diag(G_l) Bh^T]`` once the same context comes
        twice in a row (cached; a context that changes every frame keeps the direct products,
        which cost less than building its matrix)."""
        key = z.tobytes()
        P = self._past_cache.get(key)
        if P is None:
            if key != self._last_context:
                self._last_context = key
                return None
            if self._past_l is None:
                self._past_l = np.stack(
                    [
                        np.concatenate(
                            [(self.Ap * g) @ self.Av.T, (self.Bp * g) @ self.Bh.T], axis=1
                        )
                        for g in self.G
                    ]
                ).astype(_F32)
            if len(self._past_cache) >= 8:
                self._past_cache.clear()
            P = (z @ self._past_l.reshape(self.L, -1)).reshape(self._past_l.shape[1:])
            self._past_cache[key] = P
        return P

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A float32 scratch array of ``shape`` kept by this thread between frames."""
        buf = getattr(self._local, name, None)
        if buf is None or buf.shape != shape:
            buf = np.empty(shape, _F32)
            setattr(self._local, name, buf)
        return buf

    def step(self, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :class:`~affectmotion.model.protocol.SamplingKernel`."""
        D, H, F, B, K = self.D, self.H, self.F, len(past), self.n_gibbs
        shared = B == 1 or bool(np.all(z == z[:1]))
        # dynamic biases, once per frame
        yF = z @ self.G
        P = self._shared_past(np.ascontiguousarray(z[0])) if shared else None
        if P is not None:  # [a_hat - a | b_hat - b] = p P(z)
            ab = past @ P
            a_hat = ab[:, :D] + self.a
            b_hat = ab[:, D:] + self.b
        else:
            pAB = past @ self.ApBp
            a_hat = self.a + (pAB[:, :F] * yF) @ self.Av.T
            pB = pAB[:, F:]
            pB *= yF
            b_hat = self.b + pB @ self.Bh.T
        # thresholds: h = 1 where x > log(u / (1 - u)) - b_hat, x = the hidden input without b;
        # (K, B, H), step-major, in a buffer this thread keeps (no fresh pages every frame)
        thr = self._buffer("thr", (K, B, H))
        ut = u.transpose(1, 0, 2)
        with np.errstate(divide="ignore"):
            np.subtract(1.0, ut, out=thr)
            np.divide(ut, thr, out=thr)
            np.log(thr, out=thr)
        thr -= b_hat
        v = past[:, -D:] + self.init_noise * noise
        if shared and B <= FEW_STREAMS and self.compiled is None:
            self.compiled = compiled_available()
        if shared and B <= FEW_STREAMS and self.compiled:  # the whole loop in one call
            z0 = np.ascontiguousarray(z[0])
            shared_gibbs(v, self._shared_M(z0), self._shared_MT(z0), thr, a_hat, b_hat)
            return v
        x = np.empty((B, H), _F32)
        h = np.empty((B, H), _F32)

        if shared:  # one context for all: v M(z)
            M = self._shared_M(np.ascontiguousarray(z[0]))
            MT = M.T
            for i in range(K):
                np.matmul(v, M, out=x)
                np.greater(x, thr[i], out=h, casting="unsafe")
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
            tmp = np.empty((B, D), _F32)
            zl = [z[:, l : l + 1] for l in range(L)]

            def visible(hh: np.ndarray) -> None:  # v = a_hat + sum_l z_l (h M_l^T)
                np.matmul(hh, self.M_out, out=Y)
                np.multiply(Y[:, :D], zl[0], out=v)
                for l in range(1, L):
                    np.multiply(Y[:, l * D : (l + 1) * D], zl[l], out=tmp)
                    np.add(v, tmp, out=v)
                np.add(v, a_hat, out=v)

            for i in range(K):
                np.multiply(v[:, None, :], zc, out=V)
                np.matmul(Vf, self.M_in, out=x)
                np.greater(x, thr[i], out=h, casting="unsafe")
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
            np.greater(x, thr[i], out=h, casting="unsafe")
            np.matmul((h @ Wh) * yF, Wv.T, out=v)
            v += a_hat
        np.matmul((v @ Wv) * yF, Wh.T, out=x)
        x += b_hat
        _sigmoid(x)
        np.matmul((x @ Wh) * yF, Wv.T, out=v)
        v += a_hat
        return v


def _cached(
    cache: dict[bytes, np.ndarray], key: bytes, make: Callable[[], np.ndarray], limit: int = 64
) -> np.ndarray:
    """``cache[key]``, made by ``make()`` when absent (the cache emptied once it holds
    ``limit``)."""
    value = cache.get(key)
    if value is None:
        if len(cache) >= limit:
            cache.clear()
        value = cache[key] = make()
    return value


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """In-place logistic function (float32): ``1 / (1 + exp(-x))``."""
    np.negative(x, out=x)
    with np.errstate(over="ignore"):  # exp(-x) = inf for very negative x: sigmoid 0
        np.exp(x, out=x)
    x += 1.0
    np.reciprocal(x, out=x)
    return x
