"""Discrete process noise inside the compiled loops, matching ``MotionModel.Q(T, x, u)``.

With ``Q_c = B_w diag(q) B_wᵀ`` (q: the PSD of w):

* ``TQ`` (method 0):     ``Q̄ = T Q_c``
* ``TGQGT`` (method 1):  ``Q̄ = T (F B_w) diag(q) (F B_w)ᵀ``
* ``van_loan`` (2):      ``Q̄ = ∫₀ᵀ e^{Aτ} Q_c e^{Aᵀτ} dτ = Σ_{k≥0} T^{k+1}/(k+1)! 𝓛ᵏ(Q_c)``,
  ``𝓛(X) = A X + X Aᵀ``. The series (sparse A, O(nnz(A)·n) per term) is summed until the
  term is below 1e-17 of the sum; it converges for every T and is used while
  ``2‖A‖₁T ≤ 1`` (≤ ~20 terms); beyond that the exact matrix exponential
  (``sampling.van_loan_nb``) is used. For nilpotent A (integrators) the series is finite.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fusecli.models.sampling import van_loan_nb

Array = np.ndarray

METHODS = {"TQ": 0, "TGQGT": 1, "van_loan": 2}


@njit(cache=True)
def _qc(Bw: Array, qw: Array, out: Array) -> None:
    """``out = B_w diag(qw) B_wᵀ``."""
    n, m = Bw.shape
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(m):
                s += Bw[i, k] * qw[k] * Bw[j, k]
            out[i, j] = s
            out[j, i] = s


@njit(cache=True)
def discrete_q(method: int, A: Array, Bw: Array, F: Array, qw: Array, T: float,
               out: Array, W1: Array, W2: Array) -> None:
    """Discrete process-noise covariance into ``out`` (n×n); W1, W2 are n×n work arrays."""
    n = out.shape[0]
    if method == 1:
        m = Bw.shape[1]
        Gb = np.zeros((n, m))
        for i in range(n):
            for k in range(n):
                f = F[i, k]
                if f != 0.0:
                    for j in range(m):
                        Gb[i, j] += f * Bw[k, j]
        _qc(Gb, qw, out)
        for i in range(n):
            for j in range(n):
                out[i, j] *= T
        return
    _qc(Bw, qw, W1)
    if method == 0:
        for i in range(n):
            for j in range(n):
                out[i, j] = T * W1[i, j]
        return
    norm = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(A[i, j])
        norm = max(norm, s)
    if 2.0 * norm * T > 1.0:
        out[:, :] = van_loan_nb(A, W1, T)
        return
    # term_0 = T Qc; term_k = T/(k+1) 𝓛(term_{k−1})
    qmax = 0.0
    for i in range(n):
        for j in range(n):
            W1[i, j] *= T
            out[i, j] = W1[i, j]
            qmax = max(qmax, abs(W1[i, j]))
    if qmax == 0.0 or norm == 0.0:
        return
    for k in range(1, 40):
        # W2 = A W1 (skip zeros of A)
        for i in range(n):
            for j in range(n):
                W2[i, j] = 0.0
            for t in range(n):
                a = A[i, t]
                if a != 0.0:
                    for j in range(n):
                        W2[i, j] += a * W1[t, j]
        c = T / (k + 1)
        tmax = 0.0
        for i in range(n):
            for j in range(i, n):
                v = c * (W2[i, j] + W2[j, i])
                W1[i, j] = v
                W1[j, i] = v
                out[i, j] += v
                if j != i:
                    out[j, i] += v
                tmax = max(tmax, abs(v))
        if tmax <= 1e-17 * qmax:
            break
