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
    chol_solve,
    copy1,
    copy2,
    diag_ok,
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
    if qs < 0:  # additive: χ written in the same pass (no per-row ⊕ calls)
        for j in range(ne):
            D[0, j] = 0.0
            chi[0, j] = x[j]
        for i in range(ne):
            for j in range(ne):
                v = gamma * L[j, i]
                D[1 + i, j] = v
                D[1 + ne + i, j] = -v
                chi[1 + i, j] = x[j] + v
                chi[1 + ne + i, j] = x[j] + (-v)
        return True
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
    # tmp = F̃ Φ = Cᵀ Φ (zero entries of F̃ skipped, as ``matmul_into``; no transposed copy)
    for i in range(ne):
        for j in range(ne):
            tmp[i, j] = 0.0
        for t in range(ne):
            a = C[t, i]
            if a != 0.0:
                for j in range(ne):
                    tmp[i, j] += a * Phi[t, j]
    copy2(Phi, tmp)


@njit(cache=True)
def ukf_update(x: Array, P: Array, y: Array, Y: Array, D0: Array, wm: Array, wc: Array,
               R: Array, thr: float, qs: int, W: Array, xtmp: Array) -> tuple[int, float]:
    """UKF measurement update in place; returns (status, NIS) as ``ekf.ekf_update``.

    W: work array of ≥ 2n_e + 2m + 3 rows of ≥ max(n_e, m) columns, indexed directly (row
    offsets below; no sub-array views, no calls in the additive case).
    """
    ns, m = Y.shape
    ne = P.shape[0]
    oK = ne                 # Kᵀ: rows oK + i (n_e × m); C = Σ wᶜ D (Y − ȳ)ᵀ: rows i
    oS = 2 * ne             # S: rows oS + a
    oL = 2 * ne + m         # chol S: rows oL + a
    rnu = 2 * ne + 2 * m    # ν
    rt = rnu + 1            # forward-substitution work
    rd = rnu + 2            # ȳ, then the state correction d = K ν
    for a in range(m):
        W[rd, a] = 0.0
    for k in range(ns):
        for a in range(m):
            W[rd, a] += wm[k] * Y[k, a]
    for a in range(m):
        for b in range(m):
            W[oS + a, b] = R[a, b]
        for i in range(ne):
            W[i, a] = 0.0
    for k in range(ns):
        w = wc[k]
        for a in range(m):
            da = Y[k, a] - W[rd, a]
            for b in range(m):
                W[oS + a, b] += w * da * (Y[k, b] - W[rd, b])
            for i in range(ne):
                W[i, a] += w * D0[k, i] * da
    for a in range(m):
        W[rnu, a] = y[a] - W[rd, a]
    # Cholesky of S (as ``linalg.chol``) and NIS = |L⁻¹ ν|² (as ``linalg.chol_quad``)
    for j in range(m):
        sj = W[oS + j, j]
        for k in range(j):
            sj -= W[oL + j, k] * W[oL + j, k]
        if not sj > 0.0:
            return -1, np.nan
        dj = math.sqrt(sj)
        W[oL + j, j] = dj
        for i in range(j + 1, m):
            t = W[oS + i, j]
            for k in range(j):
                t -= W[oL + i, k] * W[oL + j, k]
            W[oL + i, j] = t / dj
        for i in range(j):
            W[oL + i, j] = 0.0
    nis = 0.0
    for i in range(m):
        v = W[rnu, i]
        for j in range(i):
            v -= W[oL + i, j] * W[rt, j]
        W[rt, i] = v / W[oL + i, i]
        nis += W[rt, i] * W[rt, i]
    if thr > 0.0 and nis > thr:
        return 1, nis
    # Kt[i] = S⁻¹ C[i] (forward and back substitution per row)
    for i in range(ne):
        for a in range(m):
            v = W[i, a]
            for b in range(a):
                v -= W[oL + a, b] * W[oK + i, b]
            W[oK + i, a] = v / W[oL + a, a]
        for a in range(m - 1, -1, -1):
            v = W[oK + i, a]
            for b in range(a + 1, m):
                v -= W[oL + b, a] * W[oK + i, b]
            W[oK + i, a] = v / W[oL + a, a]
    for i in range(ne):
        s = 0.0
        for a in range(m):
            s += W[oK + i, a] * W[rnu, a]
        W[rd, i] = s
    if qs < 0:
        for i in range(ne):
            x[i] = x[i] + W[rd, i]
    else:
        boxplus(x, W[rd, 0:ne], qs, xtmp)
        copy1(x, xtmp)
    # P ← P − K S Kᵀ = P − C Kᵀ, symmetrised (both triangles in one pass)
    for i in range(ne):
        for j in range(i, ne):
            sij = 0.0
            sji = 0.0
            for a in range(m):
                sij += W[i, a] * W[oK + j, a]
                sji += W[j, a] * W[oK + i, a]
            if j == i:
                P[i, i] -= sij
            else:
                v = 0.5 * ((P[i, j] - sij) + (P[j, i] - sji))
                P[i, j] = v
                P[j, i] = v
    return 0, nis


@njit(cache=True)
def _predict_additive(x: Array, P: Array, chin: Array, wm: Array, wc: Array, qn: int,
                      smooth: bool, Phi: Array, Qf: Array, D0: Array, Dn: Array, L: Array,
                      C: Array, tmp: Array) -> bool:
    """``ukf_predict`` for an additive state (qs < 0) in one pass: x ← x̄, P ← P̄ + Q̄.

    The same operations in the same order as ``mean_cov_ws`` + ``cov_to_err`` (a copy for
    qs < 0) + the sum, without the intermediate x̄, P̄, Q_e arrays.
    """
    ns, ne = Dn.shape
    for j in range(ne):
        c0 = chin[0, j]
        s = 0.0
        for k in range(ns):
            d = chin[k, j] - c0
            Dn[k, j] = d
            s += wm[k] * d
        x[j] = c0 + s
        for k in range(ns):
            Dn[k, j] -= s
    if smooth:
        transition(D0, Dn, wc, P, L, P, Phi, C, tmp)
    for i in range(ne):
        for j in range(i, ne):
            s = 0.0
            for k in range(ns):
                s += wc[k] * Dn[k, i] * Dn[k, j]
            P[i, j] = s + Qf[i, j]
            P[j, i] = s + Qf[j, i]
    normalize_quat(x, qn)
    return all_finite(x) and diag_ok(P)


@njit(cache=True)
def ukf_predict(x: Array, P: Array, chin: Array, wm: Array, wc: Array, qs: int, qn: int,
                smooth: bool, Phi: Array, Qf: Array, D0: Array, Dn: Array, L: Array,
                xm: Array, Pn: Array, Qe: Array, Fne: Array, Ene: Array, C: Array,
                tmp: Array) -> bool:
    """Finish the UKF time update from the propagated sigma points ``chin``; False if bad."""
    if qs < 0:
        return _predict_additive(x, P, chin, wm, wc, qn, smooth, Phi, Qf, D0, Dn, L, C, tmp)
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
