"""Rauch–Tung–Striebel smoother over the stored filter pass (EKF and UKF), on the error state.

For events k = N−2 … 0, with the filtered ``x_k, P_k``, the predicted ``x⁻_{k+1}, P⁻_{k+1}``
and the transition ``Φ_{k+1}`` from event k to k+1 (EKF: the product of the sub-step
Jacobians F_e; UKF: the statistical linearisation ``F̃ = Cᵀ P⁻¹``):

    G_k = P_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹
    x^s_k = x_k ⊕ G_k (x^s_{k+1} ⊖ x⁻_{k+1})
    P^s_k = P_k + G_k (P^s_{k+1} − P⁻_{k+1}) G_kᵀ

starting from ``x^s_{N−1} = x_{N−1}``, ``P^s_{N−1} = P_{N−1}``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fusecli.errors import NumericalError
from fusecli.filters.linalg import chol, chol_solve, symmetrize
from fusecli.filters.manifold import boxminus, boxplus

Array = np.ndarray


@njit(cache=True)
def _rts(xf: Array, Pf: Array, xp: Array, Pp: Array, Phi: Array, qs: int,
         xs: Array, Ps: Array) -> int:
    N, ne = Pf.shape[0], Pf.shape[1]
    if N == 0:
        return -1
    xs[N - 1] = xf[N - 1]
    Ps[N - 1] = Pf[N - 1]
    L = np.zeros((ne, ne))
    B = np.zeros((ne, ne))
    G = np.zeros((ne, ne))
    D = np.zeros((ne, ne))
    GD = np.zeros((ne, ne))
    e = np.zeros(ne)
    d = np.zeros(ne)
    for k in range(N - 2, -1, -1):
        if not chol(Pp[k + 1], L):
            return k
        # B = Φ P_k  → Gᵀ = P⁻⁻¹ Φ P_k
        for i in range(ne):
            for j in range(ne):
                s = 0.0
                for t in range(ne):
                    s += Phi[k + 1, i, t] * Pf[k, t, j]
                B[i, j] = s
        chol_solve(L, B, B)
        for i in range(ne):
            for j in range(ne):
                G[i, j] = B[j, i]
        boxminus(xs[k + 1], xp[k + 1], qs, e)
        for i in range(ne):
            s = 0.0
            for j in range(ne):
                s += G[i, j] * e[j]
            d[i] = s
        boxplus(xf[k], d, qs, xs[k])
        for i in range(ne):
            for j in range(ne):
                D[i, j] = Ps[k + 1, i, j] - Pp[k + 1, i, j]
        for i in range(ne):
            for j in range(ne):
                s = 0.0
                for t in range(ne):
                    s += G[i, t] * D[t, j]
                GD[i, j] = s
        for i in range(ne):
            for j in range(ne):
                s = Pf[k, i, j]
                for t in range(ne):
                    s += GD[i, t] * G[j, t]
                Ps[k, i, j] = s
        symmetrize(Ps[k])
    return -1


def rts(xf: Array, Pf: Array, xp: Array, Pp: Array, Phi: Array,
        qs: int) -> tuple[Array, Array]:
    """Smoothed states and covariances for every stored event (see module doc)."""
    xs = np.zeros_like(xf)
    Ps = np.zeros_like(Pf)
    bad = _rts(xf, Pf, xp, Pp, Phi, qs, xs, Ps)
    if bad >= 0:
        raise NumericalError(f"RTS smoother: predicted covariance of event {bad + 1} is not "
                             "positive definite")
    return xs, Ps
