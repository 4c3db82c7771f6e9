"""Unscented Kalman filter steps (scaled unscented transform; cubature as a special case).

Sigma points on the error state (``manifold``), n_e = error dimension, ``P = L Lᵀ``
(Cholesky), ``λ = α²(n_e + κ) − n_e``, ``γ = √(n_e + λ)``:

    χ₀ = x,   χᵢ = x ⊕ γ Lᵢ,   χ_{n_e+i} = x ⊕ (−γ Lᵢ)
    w₀ᵐ = λ/(n_e + λ),  w₀ᶜ = w₀ᵐ + 1 − α² + β,  wᵢᵐ = wᵢᶜ = 1/(2(n_e + λ))

Cubature (third-degree spherical-radial rule) is ``α = 1, β = 0, κ = 0``: 2n_e points at
``±√n_e Lᵢ`` with weights 1/(2n_e) (the centre point gets weight 0).
Time update: ``χᵢ⁻ = f(χᵢ, u, 0, T)``; the mean on the manifold is ``x⁻ = r ⊕ Σ wᵢᵐ (χᵢ⁻ ⊖ r)``
with r = χ₀⁻ (one Gauss–Newton step of the intrinsic mean), ``P⁻ = Σ wᵢᶜ δᵢ δᵢᵀ + Q_e`` with
``δᵢ = χᵢ⁻ ⊖ x⁻``. Measurement update (sigma points redrawn from x⁻, P⁻; ``Yᵢ = h(χᵢ)``):

    ȳ = Σ wᵢᵐ Yᵢ,  S = Σ wᵢᶜ (Yᵢ − ȳ)(Yᵢ − ȳ)ᵀ + R,  C = Σ wᵢᶜ Dᵢ (Yᵢ − ȳ)ᵀ,  K = C S⁻¹
    x⁺ = x⁻ ⊕ K ν,   P⁺ = P⁻ − K S Kᵀ (symmetrised),   NIS = νᵀ S⁻¹ ν

For the RTS smoother the time update also returns the statistical linearisation
``F̃ = Cₓₓ⁺ᵀ P⁻¹`` with ``Cₓₓ⁺ = Σ wᵢᶜ Dᵢ δᵢᵀ`` (exact F for a linear model).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fusecli.filters.linalg import (
    all_finite,
    chol,
    chol_quad,
    chol_solve,
    copy1,
    copy2,
    diag_ok,
    matmul_into,
    symmetrize,
)
from fusecli.filters.manifold import boxminus, boxplus, cov_to_err, normalize_quat

Array = np.ndarray


@njit(cache=True)
def weights(ne: int, alpha: float, beta: float, kappa: float, wm: Array, wc: Array,
            gamma: Array) -> None:
    """Scaled-UT weights into wm, wc (2n_e+1) and the spread γ into gamma[0]."""
    lam = alpha * alpha * (ne + kappa) - ne
    c = ne + lam
    wm[0] = lam / c
    wc[0] = lam / c + 1.0 - alpha * alpha + beta
    for i in range(1, 2 * ne + 1):
        wm[i] = 0.5 / c
        wc[i] = 0.5 / c
    gamma[0] = math.sqrt(c) if c > 0.0 else 0.0


@njit(cache=True)
def sigma_points(x: Array, P: Array, qs: int, gamma: float, chi: Array, L: Array,
                 D: Array) -> bool:
    """Sigma points ``χ = x ⊕ D`` with D = (0, γL, −γL) rows; False if P is not PD."""
    ne = P.shape[0]
    if not chol(P, L):
        return False
    for j in range(ne):
        D[0, j] = 0.0
    for i in range(ne):
        for j in range(ne):
            v = gamma * L[j, i]
            D[1 + i, j] = v
            D[1 + ne + i, j] = -v
    for k in range(2 * ne + 1):
        boxplus(x, D[k], qs, chi[k])
    return True


@njit(cache=True)
def mean_cov(chin: Array, wm: Array, wc: Array, qs: int, xmean: Array, Pn: Array,
             Dn: Array) -> None:
    """Weighted mean on the manifold and covariance of propagated points; Dn = χᵢ ⊖ x̄."""
    mean_cov_ws(chin, wm, wc, qs, xmean, Pn, Dn, np.zeros(Dn.shape[1]))


@njit(cache=True)
def mean_cov_ws(chin: Array, wm: Array, wc: Array, qs: int, xmean: Array, Pn: Array,
                Dn: Array, dbar: Array) -> None:
    """``mean_cov`` with the work vector dbar (n_e) supplied."""
    ns, ne = Dn.shape
    for j in range(ne):
        dbar[j] = 0.0
    for k in range(ns):
        boxminus(chin[k], chin[0], qs, Dn[k])
        for j in range(ne):
            dbar[j] += wm[k] * Dn[k, j]
    boxplus(chin[0], dbar, qs, xmean)
    if qs >= 0:
        for k in range(ns):
            boxminus(chin[k], xmean, qs, Dn[k])
    else:
        for k in range(ns):
            for j in range(ne):
                Dn[k, j] -= dbar[j]
    for i in range(ne):
        for j in range(i, ne):
            s = 0.0
            for k in range(ns):
                s += wc[k] * Dn[k, i] * Dn[k, j]
            Pn[i, j] = s
            Pn[j, i] = s


@njit(cache=True)
def transition(D0: Array, Dn: Array, wc: Array, P: Array, L: Array, Pn: Array, Phi: Array,
               C: Array, tmp: Array) -> None:
    """``Φ ← F̃ Φ`` with the statistical linearisation ``F̃ = Cᵀ P⁻¹`` (L = chol P)."""
    ns, ne = D0.shape
    for i in range(ne):
        for j in range(ne):
            s = 0.0
            for k in range(ns):
                s += wc[k] * D0[k, i] * Dn[k, j]
            C[i, j] = s
    chol_solve(L, C, C)          # C ← P⁻¹ C = F̃ᵀ
    Ft = np.ascontiguousarray(C.T)
    matmul_into(Ft, Phi, tmp)
    copy2(Phi, tmp)


@njit(cache=True)
def ukf_update(x: Array, P: Array, y: Array, Y: Array, D0: Array, wm: Array, wc: Array,
               R: Array, thr: float, qs: int, W: Array, xtmp: Array) -> tuple[int, float]:
    """UKF measurement update in place; returns (status, NIS) as ``ekf.ekf_update``."""
    ns, m = Y.shape
    ne = P.shape[0]
    C = W[0:ne, 0:m]
    Kt = W[ne:2 * ne, 0:m]
    S = W[2 * ne:2 * ne + m, 0:m]
    L = W[2 * ne + m:2 * ne + 2 * m, 0:m]
    nu = W[2 * ne + 2 * m, 0:m]
    tmp = W[2 * ne + 2 * m + 1, 0:m]
    d = W[2 * ne + 2 * m + 2, 0:ne]
    ybar = W[2 * ne + 2 * m + 2, 0:m]   # shares d's row: ybar is dead once ν is formed
    for a in range(m):
        ybar[a] = 0.0
    for k in range(ns):
        for a in range(m):
            ybar[a] += wm[k] * Y[k, a]
    for a in range(m):
        for b in range(m):
            S[a, b] = R[a, b]
        for i in range(ne):
            C[i, a] = 0.0
    for k in range(ns):
        w = wc[k]
        for a in range(m):
            da = Y[k, a] - ybar[a]
            for b in range(m):
                S[a, b] += w * da * (Y[k, b] - ybar[b])
            for i in range(ne):
                C[i, a] += w * D0[k, i] * da
    for a in range(m):
        nu[a] = y[a] - ybar[a]
    if not chol(S, L):
        return -1, np.nan
    nis = chol_quad(L, nu, tmp)
    if thr > 0.0 and nis > thr:
        return 1, nis
    # Kt[i] = S⁻¹ C[i] (forward and back substitution per row)
    for i in range(ne):
        for a in range(m):
            v = C[i, a]
            for b in range(a):
                v -= L[a, b] * Kt[i, b]
            Kt[i, a] = v / L[a, a]
        for a in range(m - 1, -1, -1):
            v = Kt[i, a]
            for b in range(a + 1, m):
                v -= L[b, a] * Kt[i, b]
            Kt[i, a] = v / L[a, a]
    for i in range(ne):
        s = 0.0
        for a in range(m):
            s += Kt[i, a] * nu[a]
        d[i] = s
    boxplus(x, d, qs, xtmp)
    copy1(x, xtmp)
    # P ← P − K S Kᵀ = P − C Kᵀ
    for i in range(ne):
        for j in range(ne):
            s = 0.0
            for a in range(m):
                s += C[i, a] * Kt[j, a]
            P[i, j] -= s
    symmetrize(P)
    return 0, nis


@njit(cache=True)
def ukf_predict(x: Array, P: Array, chin: Array, wm: Array, wc: Array, qs: int, qn: int,
                smooth: bool, Phi: Array, Qf: Array, D0: Array, Dn: Array, L: Array,
                xm: Array, Pn: Array, Qe: Array, Fne: Array, Ene: Array, C: Array,
                tmp: Array) -> bool:
    """Finish the UKF time update from the propagated sigma points ``chin``; False if bad."""
    mean_cov_ws(chin, wm, wc, qs, xm, Pn, Dn, tmp[0])
    cov_to_err(Qf, xm, qs, Fne, Ene, Qe)
    if smooth:
        transition(D0, Dn, wc, P, L, Pn, Phi, C, tmp)
    ne = P.shape[0]
    for i in range(ne):
        for j in range(ne):
            P[i, j] = Pn[i, j] + Qe[i, j]
    copy1(x, xm)
    normalize_quat(x, qn)
    return all_finite(x) and diag_ok(P)
