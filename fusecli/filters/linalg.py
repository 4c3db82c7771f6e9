"""Small dense linear algebra for the compiled filter loops (allocation-free, n ≤ ~30).

Every function writes into caller-provided work arrays and skips structural zeros at run
time (a row's non-zeros are found by a scan, O(n²), which is cheap next to the O(n³) product
it avoids), so the block-sparse Jacobians of the motion models cost what their non-zeros cost:

* ``sandwich(F, P, Q, out, W)``: ``out = F P Fᵀ + Q`` (symmetric; upper half computed);
* ``chol(A, L)``: ``A = L Lᵀ`` (lower), False if A is not positive definite;
* ``chol_solve(L, B, X)``: ``X = A⁻¹ B`` by forward and back substitution;
* ``symmetrize(P)``: ``P ← (P + Pᵀ)/2``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

Array = np.ndarray


@njit(cache=True)
def symmetrize(P: Array) -> None:
    """``P ← (P + Pᵀ)/2`` in place."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


@njit(cache=True)
def row_nonzeros(F: Array, nz: Array, cnt: Array) -> None:
    """Column indices of the non-zeros of each row of F: ``nz[i, :cnt[i]]``."""
    r, c = F.shape
    for i in range(r):
        k = 0
        for j in range(c):  # branch-free: the index is written, the count only moves on ≠ 0
            nz[i, k] = j
            k += F[i, j] != 0.0
        cnt[i] = k


@njit(cache=True)
def sandwich(F: Array, P: Array, Q: Array, out: Array, W: Array, nz: Array, cnt: Array) -> None:
    """``out = F P Fᵀ + Q`` for square F, P (n×n); W (n×n) and nz/cnt are work arrays."""
    n = P.shape[0]
    row_nonzeros(F, nz, cnt)
    # W = F P
    for i in range(n):
        for j in range(n):
            W[i, j] = 0.0
        for t in range(cnt[i]):
            k = nz[i, t]
            fik = F[i, k]
            for j in range(n):
                W[i, j] += fik * P[k, j]
    # out = W Fᵀ + Q (upper half, mirrored)
    for i in range(n):
        for j in range(i, n):
            s = Q[i, j]
            for t in range(cnt[j]):
                k = nz[j, t]
                s += W[i, k] * F[j, k]
            out[i, j] = s
            out[j, i] = s


@njit(cache=True)
def sandwich_inplace(F: Array, P: Array, Q: Array, W: Array, V: Array, nz: Array,
                     cnt: Array) -> None:
    """``P ← F P Fᵀ + Q`` (n×n; P, Q exactly symmetric) with work only where F is not I.

    A row i of F that is the unit row ``e_i`` (the constant states, biases, integrator ends
    of most motion models: 12 of the 21 rows of the rigid body's F_e) leaves row and column i
    of ``F P Fᵀ`` equal to those of P, so only the other rows N are formed: ``W_N = F_N P``
    (row AXPYs over F's non-zeros, found once, branch-free), ``P ← P + Q``, rows N
    ``← W_N + Q_N`` (right on the identity columns), the N×N block ``W_N F_Nᵀ + Q``, and rows
    N mirrored into columns N (exactly symmetric). W (≥ |N| rows, n columns), nz (n + 1 rows:
    the last lists N) and cnt are work arrays; V is unused (kept for the call signature).
    Rigid body: 1.15 vs 1.47 µs for the full product (``F P``, ``(F P) Fᵀ``, symmetrised).
    """
    n = P.shape[0]
    row_nonzeros(F, nz, cnt)
    rows = nz[n]
    nn = 0
    for i in range(n):
        if not (cnt[i] == 1 and nz[i, 0] == i and F[i, i] == 1.0):
            rows[nn] = i
            nn += 1
    for a in range(nn):  # W[a] = F[i] P for the non-identity rows i = rows[a]
        i = rows[a]
        Wa = W[a]
        for j in range(n):
            Wa[j] = 0.0
        for t in range(cnt[i]):
            k = nz[i, t]
            f = F[i, k]
            Pk = P[k]
            for j in range(n):
                Wa[j] += f * Pk[j]
    for i in range(n):  # P + Q: the result on the identity rows and columns
        Pi = P[i]
        Qi = Q[i]
        for j in range(n):
            Pi[j] += Qi[j]
    for a in range(nn):  # rows N: (F P Fᵀ)[i, j] = W[a, j] for identity rows j ...
        i = rows[a]
        Wa = W[a]
        Pi = P[i]
        Qi = Q[i]
        for j in range(n):
            Pi[j] = Qi[j] + Wa[j]
        for b in range(a, nn):  # ... and W[a] F[j]ᵀ for the others (upper part of N×N)
            j = rows[b]
            s = Qi[j]
            for t in range(cnt[j]):
                k = nz[j, t]
                s += F[j, k] * Wa[k]
            Pi[j] = s
    for a in range(nn):  # columns N from rows N (in order: the N×N lower part is final
        i = rows[a]      # by the time its row is mirrored)
        Pi = P[i]
        for j in range(n):
            P[j, i] = Pi[j]


@njit(cache=True)
def chol(A: Array, L: Array) -> bool:
    """Lower Cholesky factor ``A = L Lᵀ`` into L; False when A is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def chol_solve(L: Array, B: Array, X: Array) -> None:
    """Solve ``L Lᵀ X = B`` for X (B, X of shape (m, k); X may alias B)."""
    m, k = B.shape
    for c in range(k):
        for i in range(m):
            s = B[i, c]
            for j in range(i):
                s -= L[i, j] * X[j, c]
            X[i, c] = s / L[i, i]
        for i in range(m - 1, -1, -1):
            s = X[i, c]
            for j in range(i + 1, m):
                s -= L[j, i] * X[j, c]
            X[i, c] = s / L[i, i]


@njit(cache=True)
def chol_solve1(L: Array, b: Array) -> None:
    """Solve ``L Lᵀ z = b`` for a vector in place (b ← z)."""
    m = b.shape[0]
    for i in range(m):
        s = b[i]
        for j in range(i):
            s -= L[i, j] * b[j]
        b[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, m):
            s -= L[j, i] * b[j]
        b[i] = s / L[i, i]


@njit(cache=True)
def chol_quad(L: Array, v: Array, tmp: Array) -> float:
    """``vᵀ A⁻¹ v`` with ``A = L Lᵀ`` (tmp: work vector of len(v))."""
    m = v.shape[0]
    s2 = 0.0
    for i in range(m):
        s = v[i]
        for j in range(i):
            s -= L[i, j] * tmp[j]
        tmp[i] = s / L[i, i]
        s2 += tmp[i] * tmp[i]
    return s2


@njit(cache=True)
def all_finite(x: Array) -> bool:
    """True when every element of a 1-D array is finite."""
    for i in range(x.shape[0]):  # noqa: SIM110 - a plain loop compiles best
        if not math.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def diag_ok(P: Array) -> bool:
    """True when the diagonal of P is finite and non-negative."""
    for i in range(P.shape[0]):
        v = P[i, i]
        if not (math.isfinite(v) and v >= 0.0):
            return False
    return True


@njit(cache=True)
def scale(P: Array, c: float) -> None:
    """``P ← c P`` in place."""
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            P[i, j] *= c


@njit(cache=True)
def eye_into(P: Array) -> None:
    """``P ← I``."""
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.0
        P[i, i] = 1.0


@njit(cache=True)
def matmul_into(A: Array, B: Array, out: Array) -> None:
    """``out = A B`` (out must not alias A or B); zero entries of A are skipped."""
    r, k = A.shape
    c = B.shape[1]
    for i in range(r):
        for j in range(c):
            out[i, j] = 0.0
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for j in range(c):
                    out[i, j] += a * B[t, j]


def zeros_work(n: int) -> tuple[Array, Array, Array]:
    """Work arrays for ``sandwich`` and ``sandwich_inplace`` of an n×n product (W, nz, cnt)."""
    return (np.zeros((n, n)), np.zeros((n + 1, n), dtype=np.int64),
            np.zeros(n, dtype=np.int64))


@njit(cache=True)
def copy1(dst: Array, src: Array) -> None:
    """``dst[i] = src[i]`` for i < len(src) (explicit loop: no shape-error strings compiled)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True)
def copy2(dst: Array, src: Array) -> None:
    """``dst[i, j] = src[i, j]`` over src's shape."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]
