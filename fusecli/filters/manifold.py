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

from fusecli.filters.linalg import copy2
from fusecli.models.rotation import _sinc_half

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
    r0, r1, r2 = d[qs], d[qs + 1], d[qs + 2]
    a = 0.5 * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    sig = 0.5 * _sinc_half(a)
    ew, ex, ey, ez = math.cos(a), sig * r0, sig * r1, sig * r2
    qw, qx, qy, qz = x[qs], x[qs + 1], x[qs + 2], x[qs + 3]
    o0 = qw * ew - qx * ex - qy * ey - qz * ez
    o1 = qw * ex + qx * ew + qy * ez - qz * ey
    o2 = qw * ey - qx * ez + qy * ew + qz * ex
    o3 = qw * ez + qx * ey - qy * ex + qz * ew
    s = 1.0 / math.sqrt(o0 * o0 + o1 * o1 + o2 * o2 + o3 * o3)
    out[qs] = o0 * s
    out[qs + 1] = o1 * s
    out[qs + 2] = o2 * s
    out[qs + 3] = o3 * s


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
    # δq = q₀* ⊗ q₁ and its rotation vector (as quat_log), in scalars: no allocation
    aw, ax, ay, az = x0[qs], -x0[qs + 1], -x0[qs + 2], -x0[qs + 3]
    bw, bx, by, bz = x1[qs], x1[qs + 1], x1[qs + 2], x1[qs + 3]
    w = aw * bw - ax * bx - ay * by - az * bz
    vx = aw * bx + ax * bw + ay * bz - az * by
    vy = aw * by - ax * bz + ay * bw + az * bx
    vz = aw * bz + ax * by - ay * bx + az * bw
    if w < 0:
        w, vx, vy, vz = -w, -vx, -vy, -vz
    nv = math.sqrt(vx * vx + vy * vy + vz * vz)
    k = 2.0 / w if nv < 1e-12 else 2.0 * math.atan2(nv, w) / nv
    out[qs] = k * vx
    out[qs + 1] = k * vy
    out[qs + 2] = k * vz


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
def _row_times_E(M: Array, r: int, x: Array, qs: int, out: Array, i: int) -> None:
    """``out[i] = M[r] E(x)``: one row, the quaternion columns through ½ S̄(q)."""
    n = M.shape[1]
    for j in range(qs):
        out[i, j] = M[r, j]
    for j in range(qs + 4, n):
        out[i, j - 1] = M[r, j]
    w, qx, qy, qz = x[qs], x[qs + 1], x[qs + 2], x[qs + 3]
    m0, m1, m2, m3 = M[r, qs], M[r, qs + 1], M[r, qs + 2], M[r, qs + 3]
    # S̄(q) = [[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]]
    out[i, qs] = 0.5 * (-m0 * qx + m1 * w + m2 * qz - m3 * qy)
    out[i, qs + 1] = 0.5 * (-m0 * qy - m1 * qz + m2 * w + m3 * qx)
    out[i, qs + 2] = 0.5 * (-m0 * qz + m1 * qy - m2 * qx + m3 * w)


@njit(cache=True)
def right_E(M: Array, x: Array, qs: int, out: Array) -> None:
    """``out = M E(x)`` for M (r, n) → out (r, n_e)."""
    r, n = M.shape
    if qs < 0:
        for i in range(r):
            for j in range(n):
                out[i, j] = M[i, j]
        return
    for i in range(r):
        _row_times_E(M, i, x, qs, out, i)


@njit(cache=True)
def _eplus_rows(M: Array, x: Array, qs: int, G: Array) -> None:
    """The quaternion rows of ``E⁺(x) M``: ``G[a, j] = 2 Σ_b S̄(q)[b, a] M[qs + b, j]``."""
    w, qx, qy, qz = x[qs], x[qs + 1], x[qs + 2], x[qs + 3]
    for j in range(M.shape[1]):
        m0, m1, m2, m3 = M[qs, j], M[qs + 1, j], M[qs + 2, j], M[qs + 3, j]
        G[0, j] = 2.0 * (-qx * m0 + w * m1 + qz * m2 - qy * m3)
        G[1, j] = 2.0 * (-qy * m0 - qz * m1 + w * m2 + qx * m3)
        G[2, j] = 2.0 * (-qz * m0 + qy * m1 - qx * m2 + w * m3)


@njit(cache=True)
def left_Eplus(M: Array, x: Array, qs: int, out: Array) -> None:
    """``out = E⁺(x) M`` for M (n, c) → out (n_e, c)."""
    n, c = M.shape
    if qs < 0:
        for i in range(n):
            for j in range(c):
                out[i, j] = M[i, j]
        return
    for i in range(qs):
        for j in range(c):
            out[i, j] = M[i, j]
    for i in range(qs + 4, n):
        for j in range(c):
            out[i - 1, j] = M[i, j]
    _eplus_rows(M, x, qs, out[qs:qs + 3])


@njit(cache=True)
def jac_to_err(F: Array, x: Array, xn: Array, qs: int, work: Array, out: Array) -> None:
    """``out = E⁺(xn) F E(x)`` in one pass (work: ≥ 3 rows of ≥ n columns)."""
    n = F.shape[0]
    if qs < 0:
        copy2(out, F)
        return
    G = work
    _eplus_rows(F, xn, qs, G)
    for i in range(n - 1):
        if qs <= i < qs + 3:
            _row_times_E(G, i - qs, x, qs, out, i)
        else:
            _row_times_E(F, i if i < qs else i + 1, x, qs, out, i)


@njit(cache=True)
def cov_to_err(Q: Array, xn: Array, qs: int, work: Array, work2: Array, out: Array) -> None:
    """``out = E⁺(xn) Q E⁺(xn)ᵀ`` for symmetric Q in one pass (work: ≥ 3 rows of ≥ n columns;
    work2 unused, kept for the call signature)."""
    n = Q.shape[0]
    if qs < 0:
        copy2(out, Q)
        return
    w, qx, qy, qz = xn[qs], xn[qs + 1], xn[qs + 2], xn[qs + 3]
    G = work
    _eplus_rows(Q, xn, qs, G)
    for i in range(n - 1):
        if qs <= i < qs + 3:
            a = i - qs
            for j in range(qs):
                out[i, j] = G[a, j]
            for j in range(qs + 4, n):
                out[i, j - 1] = G[a, j]
            for c in range(3):
                m0, m1, m2, m3 = G[a, qs], G[a, qs + 1], G[a, qs + 2], G[a, qs + 3]
                if c == 0:
                    v = -qx * m0 + w * m1 + qz * m2 - qy * m3
                elif c == 1:
                    v = -qy * m0 - qz * m1 + w * m2 + qx * m3
                else:
                    v = -qz * m0 + qy * m1 - qx * m2 + w * m3
                out[i, qs + c] = 2.0 * v
        else:
            r = i if i < qs else i + 1
            for j in range(qs):
                out[i, j] = Q[r, j]
            for j in range(qs + 4, n):
                out[i, j - 1] = Q[r, j]
            for c in range(3):
                out[i, qs + c] = G[c, r]
