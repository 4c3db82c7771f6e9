"""Discrete process noise inside the compiled loops, matching ``MotionModel.Q(T, x, u)``.

With ``Q_c = B_w diag(q) B_wᵀ`` (q: the PSD of w):

* ``TQ`` (method 0):     ``Q̄ = T Q_c``
* ``TGQGT`` (method 1):  ``Q̄ = T (F B_w) diag(q) (F B_w)ᵀ``
* ``van_loan`` (2):      ``Q̄ = ∫₀ᵀ e^{Aτ} Q_c e^{Aᵀτ} dτ = Σ_{k≥0} T^{k+1}/(k+1)! 𝓛ᵏ(Q_c)``,
  ``𝓛(X) = A X + X Aᵀ``. The series (sparse A, O(nnz(A)·n) per term) is summed until the
  term is below 1e-17 of the sum; it converges for every T and is used while
  ``2‖A‖₁h ≤ ½``; a longer T is halved k times and doubled back exactly with
  ``Q̄(2h) = Q̄(h) + e^{Ah} Q̄(h) e^{Aᵀh}`` (explicit loops, no BLAS, small compiled code).
  For nilpotent A (integrators) the series is finite.
"""

from __future__ import annotations

import numpy as np
from numba import njit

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
    # scaling and doubling: Q(2h) = Q(h) + Φ(h) Q(h) Φ(h)ᵀ, Φ(2h) = Φ(h)²
    k = 0
    h = T
    while 2.0 * norm * h > 0.5 and k < 60:
        h *= 0.5
        k += 1
    _series(A, W1, h, norm, out, W2)
    if k > 0:
        Phi = np.empty((n, n))
        _expm_series(A, h, Phi, W2)
        M = np.empty((n, n))
        for _ in range(k):
            # M = Φ Q ; Q ← Q + M Φᵀ ; Φ ← Φ Φ
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for t in range(n):
                        s += Phi[i, t] * out[t, j]
                    M[i, j] = s
            for i in range(n):
                for j in range(i, n):
                    s = 0.0
                    for t in range(n):
                        s += M[i, t] * Phi[j, t]
                    out[i, j] += s
                    if j != i:
                        out[j, i] = out[i, j]
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for t in range(n):
                        s += Phi[i, t] * Phi[t, j]
                    M[i, j] = s
            for i in range(n):
                for j in range(n):
                    Phi[i, j] = M[i, j]


@njit(cache=True)
def _expm_series(A: Array, h: float, E: Array, W: Array) -> None:
    """``E = e^{Ah}`` by its Taylor series (for ‖A‖h ≤ 1/4)."""
    n = A.shape[0]
    term = np.eye(n)
    for i in range(n):
        for j in range(n):
            E[i, j] = term[i, j]
    for k in range(1, 30):
        for i in range(n):
            for j in range(n):
                s = 0.0
                for t in range(n):
                    a = A[i, t]
                    if a != 0.0:
                        s += a * term[t, j]
                W[i, j] = s * h / k
        tmax = 0.0
        for i in range(n):
            for j in range(n):
                term[i, j] = W[i, j]
                E[i, j] += W[i, j]
                tmax = max(tmax, abs(W[i, j]))
        if tmax < 1e-18:
            break


@njit(cache=True)
def _series(A: Array, W1: Array, T: float, norm: float, out: Array, W2: Array) -> None:
    """Van Loan series ``Σ T^{k+1}/(k+1)! 𝓛ᵏ(Q_c)`` for Q_c in W1 (overwritten)."""
    n = out.shape[0]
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
