"""Error-state (multiplicative) representation of a state with a unit quaternion in it.

The state x (n,) holds a body-to-world unit quaternion ``q = x[qs:qs+4]``; the filter's
covariance lives on the n−1-dimensional error state ``δ`` in which the four quaternion entries
are replaced by a 3-dim rotation vector δθ in the body frame (right perturbation):

    x ⊕ δ:   q ← q ⊗ exp(δθ),  other entries added;        x₁ ⊖ x₀:  δθ = log(q₀* ⊗ q₁)

Linearised at δ = 0: ``∂(x ⊕ δ)/∂δ = E(x)`` with the quaternion block ``½ S̄(q)`` and identity
elsewhere, and its left inverse ``E⁺(x)`` with the block ``2 S̄(q)ᵀ`` (S̄ᵀS̄ = I for unit q).
So Jacobians in error coordinates are ``F_e = E⁺(x⁺) F E(x)``, ``H_e = H E(x)``,
``Q_e = E⁺(x⁺) Q E⁺(x⁺)ᵀ``. The covariance reset after an update (∂δ⁺/∂δ ≈ I to first
order) is neglected. ``qs = −1`` means "no quaternion or additive form": ⊕ is +, E = I.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fusecli.models.rotation import quat_exp, quat_log, quat_mul

Array = np.ndarray


@njit(cache=True)
def err_dim(n: int, qs: int) -> int:
    """Dimension of the error state (n − 1 with a multiplicative quaternion)."""
    return n - 1 if qs >= 0 else n


@njit(cache=True)
def boxplus(x: Array, d: Array, qs: int, out: Array) -> None:
    """``out = x ⊕ d`` (out may alias x)."""
    n = x.shape[0]
    if qs < 0:
        for i in range(n):
            out[i] = x[i] + d[i]
        return
    for i in range(qs):
        out[i] = x[i] + d[i]
    for i in range(qs + 4, n):
        out[i] = x[i] + d[i - 1]
    q = quat_mul(x[qs:qs + 4], quat_exp(d[qs:qs + 3]))
    s = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for k in range(4):
        out[qs + k] = q[k] * s


@njit(cache=True)
def boxminus(x1: Array, x0: Array, qs: int, out: Array) -> None:
    """``out = x1 ⊖ x0`` (error of x1 relative to x0)."""
    n = x1.shape[0]
    if qs < 0:
        for i in range(n):
            out[i] = x1[i] - x0[i]
        return
    for i in range(qs):
        out[i] = x1[i] - x0[i]
    for i in range(qs + 4, n):
        out[i - 1] = x1[i] - x0[i]
    q0 = x0[qs:qs + 4]
    qc = np.array([q0[0], -q0[1], -q0[2], -q0[3]])
    r = quat_log(quat_mul(qc, x1[qs:qs + 4]))
    for k in range(3):
        out[qs + k] = r[k]


@njit(cache=True)
def normalize_quat(x: Array, qs: int) -> None:
    """Project ``x[qs:qs+4]`` onto the unit sphere in place (no-op for qs < 0)."""
    if qs < 0:
        return
    s = 0.0
    for k in range(4):
        s += x[qs + k] * x[qs + k]
    s = 1.0 / math.sqrt(s)
    for k in range(4):
        x[qs + k] *= s


@njit(cache=True)
def _sbar(q: Array, Sb: Array) -> None:
    """S̄(q) (4×3) into Sb."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    Sb[0, 0], Sb[0, 1], Sb[0, 2] = -x, -y, -z
    Sb[1, 0], Sb[1, 1], Sb[1, 2] = w, -z, y
    Sb[2, 0], Sb[2, 1], Sb[2, 2] = z, w, -x
    Sb[3, 0], Sb[3, 1], Sb[3, 2] = -y, x, w


@njit(cache=True)
def right_E(M: Array, x: Array, qs: int, out: Array) -> None:
    """``out = M E(x)`` for M (r, n) → out (r, n_e)."""
    r, n = M.shape
    if qs < 0:
        for i in range(r):
            for j in range(n):
                out[i, j] = M[i, j]
        return
    Sb = np.empty((4, 3))
    _sbar(x[qs:qs + 4], Sb)
    for i in range(r):
        for j in range(qs):
            out[i, j] = M[i, j]
        for j in range(qs + 4, n):
            out[i, j - 1] = M[i, j]
        for c in range(3):
            s = 0.0
            for k in range(4):
                s += M[i, qs + k] * Sb[k, c]
            out[i, qs + c] = 0.5 * s


@njit(cache=True)
def left_Eplus(M: Array, x: Array, qs: int, out: Array) -> None:
    """``out = E⁺(x) M`` for M (n, c) → out (n_e, c)."""
    n, c = M.shape
    if qs < 0:
        for i in range(n):
            for j in range(c):
                out[i, j] = M[i, j]
        return
    Sb = np.empty((4, 3))
    _sbar(x[qs:qs + 4], Sb)
    for i in range(qs):
        for j in range(c):
            out[i, j] = M[i, j]
    for i in range(qs + 4, n):
        for j in range(c):
            out[i - 1, j] = M[i, j]
    for a in range(3):
        for j in range(c):
            s = 0.0
            for k in range(4):
                s += Sb[k, a] * M[qs + k, j]
            out[qs + a, j] = 2.0 * s


@njit(cache=True)
def jac_to_err(F: Array, x: Array, xn: Array, qs: int, work: Array, out: Array) -> None:
    """``out = E⁺(xn) F E(x)``; work is (n, n_e)."""
    right_E(F, x, qs, work)
    left_Eplus(work, xn, qs, out)


@njit(cache=True)
def cov_to_err(Q: Array, xn: Array, qs: int, work: Array, work2: Array, out: Array) -> None:
    """``out = E⁺(xn) Q E⁺(xn)ᵀ``; work (n_e, n) and work2 (n, n_e) are work arrays."""
    left_Eplus(Q, xn, qs, work)
    ne, n = work.shape
    for i in range(n):
        for j in range(ne):
            work2[i, j] = work[j, i]
    left_Eplus(work2, xn, qs, out)
