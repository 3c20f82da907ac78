"""Loops NumPy's call overhead or memory passes bound, compiled with numba when it is installed
(optional: ``pip install 'affectmotion[fast]'``): the FCRBM's Gibbs loop for one stream, and
the trainer's momentum update in one pass.

One stream's Gibbs step is two matrix-vector products of ``(D, H)`` (about 26,000
multiply-adds each at the paper's sizes) and a comparison: NumPy's call overhead, not the
arithmetic, bounds it (four calls per step, 120 per frame). :func:`shared_gibbs` runs the whole
loop of one frame, mean-field step included, in one compiled call: the same equations as
:class:`~affectmotion.model.fcrbm_kernel.FCRBMKernel`'s NumPy loop (``x = v M``, ``h = x > thr``,
``v = a_hat + h M^T``, then ``v = a_hat + sigmoid(v M + b_hat) M^T``), in float32, the sums in
another order (the same numbers up to float rounding): about 100 us a frame at the paper's
sizes against NumPy's 160. :func:`momentum_update` does the trainer's update of one parameter
in one pass instead of NumPy's four to six over arrays that do not fit the cache. numba is
imported on first use, so importing the model costs nothing without it;
``AFFECTMOTION_NO_NUMBA=1`` turns it off.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable

import numpy as np

#: The environment variable that turns the compiled loop off (any non-empty value but "0").
DISABLE_VAR = "AFFECTMOTION_NO_NUMBA"


@functools.cache
def _compiled() -> Callable | None:
    """The compiled loop, or None when numba is missing or turned off."""
    if os.environ.get(DISABLE_VAR, "0") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    fast = {"reassoc", "contract", "nsz"}  # not nnan/ninf: NaN and inf keep their meaning
    return numba.njit(cache=True, nogil=True, fastmath=fast)(_gibbs_loop)


def available() -> bool:
    """True when the compiled loop can run here."""
    return _compiled() is not None


def shared_gibbs(
    v: np.ndarray, M: np.ndarray, thr: np.ndarray, a_hat: np.ndarray, b_hat: np.ndarray
) -> None:
    """One frame's Gibbs loop for B streams of one context, in place on ``v`` (B, D): ``M``
    (D, H) the context's gated matrix (C-contiguous float32), ``thr`` (K, B, H) the thresholds
    of the K sampled steps (``log(u / (1 - u)) - b_hat``), ``a_hat`` (B, D) and ``b_hat``
    (B, H) the dynamic biases."""
    fn = _compiled()
    if fn is None:
        raise RuntimeError("the compiled Gibbs loop needs numba (pip install numba)")
    H = M.shape[1]
    fn(v, M, thr, a_hat, b_hat, np.empty(H, np.float32), np.empty(H, np.float32))


def _gibbs_loop(v, M, thr, a_hat, b_hat, x, h):  # pragma: no cover - compiled by numba
    """:func:`shared_gibbs`'s loop, written for numba: plain loops over the contiguous rows of
    ``M``, both products dense (a branch per hidden unit costs more than the multiply-adds it
    would skip), the sums reassociated so that they vectorise."""
    B, D = v.shape
    H = M.shape[1]
    K = thr.shape[0]
    one, zero = np.float32(1.0), np.float32(0.0)
    for b in range(B):
        vb = v[b]
        for i in range(K + 1):
            for j in range(H):
                x[j] = zero
            for d in range(D):  # x = v M
                vd, Md = vb[d], M[d]
                for j in range(H):
                    x[j] += vd * Md[j]
            if i < K:  # h = x > thr: the sampled hiddens
                for j in range(H):
                    h[j] = one if x[j] > thr[i, b, j] else zero
            else:  # the mean-field step: h = sigmoid(x + b_hat)
                for j in range(H):
                    h[j] = one / (one + np.exp(-(x[j] + b_hat[b, j])))
            for d in range(D):  # v = a_hat + h M^T
                Md, s = M[d], zero
                for j in range(H):
                    s += h[j] * Md[j]
                vb[d] = a_hat[b, d] + s


@functools.cache
def _compiled_update() -> Callable | None:
    """The compiled momentum update, or None when numba is missing or turned off."""
    if os.environ.get(DISABLE_VAR, "0") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba.njit(cache=True, nogil=True)(_update_loop)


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
