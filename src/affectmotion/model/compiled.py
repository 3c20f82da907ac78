"""Loops NumPy's call overhead or memory passes bound, compiled with numba when it is installed
(optional: ``pip install 'affectmotion[fast]'``): the FCRBM's Gibbs loop for one stream, and
the trainer's momentum update in one pass.

One stream's Gibbs step is two matrix-vector products of ``(D, H)`` (about 26,000
multiply-adds each at the paper's sizes) and a comparison: NumPy's call overhead, not the
arithmetic, bounds it (four calls per step, 120 per frame). :func:`shared_gibbs` runs the whole
loop of one frame, mean-field step included, in one compiled call: the same equations as
:class:`~affectmotion.model.fcrbm_kernel.FCRBMKernel`'s NumPy loop (``x = v M``, ``h = x > thr``,
``v = a_hat + h M^T``, then ``v = a_hat + sigmoid(v M + b_hat) M^T``), in float32, the sums in
another order (the same numbers up to float rounding). ``v M`` takes eight rows of ``M`` per
pass over ``x`` (one load and store of ``x`` per eight multiply-adds); the sampled ``h`` is
binary, so ``h M^T`` adds the rows of ``M^T`` (padded to a multiple of 16 floats) of the units
that are on, four at a time, and skips the others (a trained model has 10-55% of its units on);
the mean-field step's real-valued ``h`` takes the dense product. About 60-80 us a frame at the
paper's sizes (the first loop, row by row, took 130-170; NumPy 160-200).
:func:`momentum_update` does the trainer's update of one parameter in one pass instead of
NumPy's four to six over arrays that do not fit the cache. numba is imported on first use, so
importing the model costs nothing without it; ``AFFECTMOTION_NO_NUMBA=1`` turns it off.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from types import ModuleType

import numpy as np

#: The environment variable that turns the compiled loop off (any non-empty value but "0").
DISABLE_VAR = "AFFECTMOTION_NO_NUMBA"
#: ``M^T``'s rows are padded to a multiple of this many floats (one AVX-512 register).
PAD = 16


def _numba() -> ModuleType | None:
    """The numba module, or None when it is missing or turned off (:data:`DISABLE_VAR`)."""
    if os.environ.get(DISABLE_VAR, "0") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


@functools.cache
def _compiled() -> Callable | None:
    """The compiled loop, or None when numba is missing or turned off."""
    numba = _numba()
    if numba is None:
        return None
    fast = {"reassoc", "contract", "nsz"}  # not nnan/ninf: NaN and inf keep their meaning
    return numba.njit(cache=True, nogil=True, fastmath=fast)(_gibbs_loop)


def available() -> bool:
    """True when the compiled loop can run here."""
    return _compiled() is not None


def padded_transpose(M: np.ndarray) -> np.ndarray:
    """``M^T`` (H, Dp) of a ``(D, H)`` matrix, float32, its rows zero-padded to ``Dp``, the next
    multiple of :data:`PAD` (the layout :func:`shared_gibbs` adds rows of)."""
    D, H = M.shape
    MT = np.zeros((H, -(-D // PAD) * PAD), np.float32)
    MT[:, :D] = M.T
    return MT


def shared_gibbs(
    v: np.ndarray,
    M: np.ndarray,
    MT: np.ndarray,
    thr: np.ndarray,
    a_hat: np.ndarray,
    b_hat: np.ndarray,
) -> None:
    """One frame's Gibbs loop for B streams of one context, in place on ``v`` (B, D): ``M``
    (D, H) the context's gated matrix (C-contiguous float32) and ``MT`` its
    :func:`padded_transpose`, ``thr`` (K, B, H) the thresholds of the K sampled steps
    (``log(u / (1 - u)) - b_hat``), ``a_hat`` (B, D) and ``b_hat`` (B, H) the dynamic
    biases."""
    fn = _compiled()
    if fn is None:
        raise RuntimeError("the compiled Gibbs loop needs numba (pip install numba)")
    D, H = M.shape
    if MT.shape[0] != H or MT.shape[1] < D or MT.shape[1] % PAD:
        raise ValueError(f"MT must be M's padded transpose, got {MT.shape} for {M.shape}")
    fn(v, M, MT, thr, a_hat, b_hat)


def _gibbs_loop(v, M, MT, thr, a_hat, b_hat):  # pragma: no cover - compiled by numba
    """:func:`shared_gibbs`'s loop, written for numba (see the module doc): plain loops over
    contiguous rows, blocked by hand so that LLVM vectorises them."""
    B, D = v.shape
    H = M.shape[1]
    Dp = MT.shape[1]
    K = thr.shape[0]
    one, zero = np.float32(1.0), np.float32(0.0)
    x = np.empty(H, np.float32)
    h = np.empty(H, np.float32)
    on = np.empty(H, np.int64)  # the units that are on, in order
    vb = np.zeros(Dp, np.float32)  # the visible row, padded like MT's rows
    D8, D4 = D - D % 8, D - D % 4
    for b in range(B):
        ab, bb = a_hat[b], b_hat[b]
        for d in range(D):
            vb[d] = v[b, d]
        for i in range(K + 1):
            x[:] = zero  # x = v M, eight rows of M per pass
            for d in range(0, D8, 8):
                q0, q1, q2, q3 = vb[d], vb[d + 1], vb[d + 2], vb[d + 3]
                q4, q5, q6, q7 = vb[d + 4], vb[d + 5], vb[d + 6], vb[d + 7]
                M0, M1, M2, M3 = M[d], M[d + 1], M[d + 2], M[d + 3]
                M4, M5, M6, M7 = M[d + 4], M[d + 5], M[d + 6], M[d + 7]
                for j in range(H):
                    x[j] += (q0 * M0[j] + q1 * M1[j] + q2 * M2[j] + q3 * M3[j]) + (
                        q4 * M4[j] + q5 * M5[j] + q6 * M6[j] + q7 * M7[j]
                    )
            for d in range(D8, D):
                q0, M0 = vb[d], M[d]
                for j in range(H):
                    x[j] += q0 * M0[j]
            if i < K:  # h = x > thr (binary): v = a_hat + the rows of M^T of the units on
                t = thr[i, b]
                n = 0
                for j in range(H):  # branch-free compaction of the units on
                    on[n] = j
                    n += x[j] > t[j]
                for d in range(D):
                    vb[d] = ab[d]
                for d in range(D, Dp):
                    vb[d] = zero
                n4 = n - n % 4
                for k in range(0, n4, 4):
                    r0, r1, r2, r3 = MT[on[k]], MT[on[k + 1]], MT[on[k + 2]], MT[on[k + 3]]
                    for d in range(Dp):
                        vb[d] += (r0[d] + r1[d]) + (r2[d] + r3[d])
                for k in range(n4, n):
                    r0 = MT[on[k]]
                    for d in range(Dp):
                        vb[d] += r0[d]
            else:  # the mean-field step: v = a_hat + sigmoid(x + b_hat) M^T, dense
                for j in range(H):
                    h[j] = one / (one + np.exp(-(x[j] + bb[j])))
                for d in range(0, D4, 4):
                    M0, M1, M2, M3 = M[d], M[d + 1], M[d + 2], M[d + 3]
                    s0, s1, s2, s3 = zero, zero, zero, zero
                    for j in range(H):
                        q = h[j]
                        s0 += q * M0[j]
                        s1 += q * M1[j]
                        s2 += q * M2[j]
                        s3 += q * M3[j]
                    vb[d], vb[d + 1] = ab[d] + s0, ab[d + 1] + s1
                    vb[d + 2], vb[d + 3] = ab[d + 2] + s2, ab[d + 3] + s3
                for d in range(D4, D):
                    M0, s0 = M[d], zero
                    for j in range(H):
                        s0 += h[j] * M0[j]
                    vb[d] = ab[d] + s0
        for d in range(D):
            v[b, d] = vb[d]


@functools.cache
def _compiled_update() -> Callable | None:
    """The compiled momentum update, or None when numba is missing or turned off."""
    numba = _numba()
    return None if numba is None else numba.njit(cache=True, nogil=True)(_update_loop)


def update_available() -> bool:
    """True when :func:`momentum_update` can run here."""
    return _compiled_update() is not None


def momentum_update(
    W: np.ndarray, vel: np.ndarray, s: np.ndarray, momentum: float, a: float, c: float
) -> None:
    """``vel = momentum * vel + a * s + c * W; W += vel`` in one pass over 2-D float32 arrays
    (in place on ``vel`` and ``W``; ``momentum`` 0 does not read ``vel``, ``c`` 0 not ``W``):
    the trainer's update, the same float32 operations in the same order as NumPy's passes."""
    fn = _compiled_update()
    if fn is None:
        raise RuntimeError("the compiled update needs numba (pip install numba)")
    f = np.float32
    fn(W, vel, s, f(momentum), f(a), f(c))


def _update_loop(W, vel, s, momentum, a, c):  # pragma: no cover - compiled by numba
    """:func:`momentum_update`'s loop (numba)."""
    rows, cols = W.shape
    for i in range(rows):
        for j in range(cols):
            x = a * s[i, j]
            if momentum != 0:
                x = momentum * vel[i, j] + x
            if c != 0:
                x = x + c * W[i, j]
            vel[i, j] = x
            W[i, j] += x
