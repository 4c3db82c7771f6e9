"""Extended Kalman filter steps (compiled, allocation-light) on the error state of ``manifold``.

Time update over T (u held, w = 0), with ``F = ∂f/∂x`` by the route the model's params choose
— ``linearized_discretization`` (``kernels.jac``) or ``discretized_linearization``
(``F = e^{A T}`` from ``zoh_nb(A, B_w, T)``), lecture 5:

    x⁻ = f(x, u, 0, T),   P⁻ = F_e P F_eᵀ + Q_e,   F_e = E⁺(x⁻) F E(x),  Q_e = E⁺ Q̄ E⁺ᵀ

with Q̄ the model's discrete process noise (``process.discrete_q``). A model with a quaternion
may give ``F_e`` and ``Q_e`` itself (``<jac>_Fe_into``, ``<Bw>_Qe_into``: the exact
discretisation of its linearised error dynamics, used with the default route and van_loan
noise), which ``ekf_predict_err`` applies directly. Measurement update
(H_e = H E(x⁻), ν = y − h(x⁻)):

    S = H_e P Hₑᵀ + R,   K = P Hₑᵀ S⁻¹,   NIS = νᵀ S⁻¹ ν
    x⁺ = x⁻ ⊕ K ν,      P⁺ = (I − K H_e) P (I − K H_e)ᵀ + K R Kᵀ     (Joseph form)

The update is skipped (gated) when NIS exceeds the χ² threshold ``thr`` (> 0). The Joseph
product is evaluated as ``M = P − K Uᵀ`` (U = P Hₑᵀ), ``P⁺ = M − (M Hₑᵀ) Kᵀ + K R Kᵀ``:
O(n²m), never O(n³).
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
    sandwich_inplace,
    symmetrize,
)
from fusecli.filters.manifold import (
    boxplus,
    cov_to_err,
    jac_to_err,
    normalize_quat,
    right_E,
)

Array = np.ndarray


@njit(cache=True)
def innovation_test(S: Array, y: Array, yhat: Array, nu: Array, L: Array, tmp: Array,
                    thr: float) -> tuple[int, float]:
    """Symmetrise S, form ν = y − ŷ, factor S = L Lᵀ and test the NIS νᵀS⁻¹ν against ``thr``.

    Returns (status, NIS): 0 accepted, 1 rejected by the gate (thr > 0), −1 S not positive
    definite (NIS NaN).
    """
    m = yhat.shape[0]
    for a in range(m):
        for b in range(a + 1, m):
            v = 0.5 * (S[a, b] + S[b, a])
            S[a, b] = v
            S[b, a] = v
        nu[a] = y[a] - yhat[a]
    if not chol(S, L):
        return -1, np.nan
    nis = chol_quad(L, nu, tmp)
    if thr > 0.0 and nis > thr:
        return 1, nis
    return 0, nis


@njit(cache=True)
def ekf_update(x: Array, P: Array, y: Array, yhat: Array, He: Array, R: Array, thr: float,
               qs: int, W: Array, xtmp: Array) -> tuple[int, float]:
    """Joseph-form EKF update in place; returns (status, NIS).

    status 0: applied; 1: rejected by the gate; −1: innovation covariance not PD.
    W is a work array of ≥ 2·n_e + 3m + 3 rows of ≥ max(n_e, m) columns (``update_work``).
    """
    m = yhat.shape[0]
    ne = P.shape[0]
    U = W[0:ne, 0:m]            # P Heᵀ
    Kt = W[ne:2 * ne, 0:m]      # K
    S = W[2 * ne:2 * ne + m, 0:m]
    L = W[2 * ne + m:2 * ne + 2 * m, 0:m]
    nu = W[2 * ne + 2 * m, 0:m]
    tmp = W[2 * ne + 2 * m + 1, 0:m]
    d = W[2 * ne + 2 * m + 2, 0:ne]
    # U = P Heᵀ (skip zeros of He)
    for i in range(ne):
        for a in range(m):
            U[i, a] = 0.0
    for a in range(m):
        for k in range(ne):
            h = He[a, k]
            if h != 0.0:
                for i in range(ne):
                    U[i, a] += P[i, k] * h
    for a in range(m):
        for b in range(m):
            s = R[a, b]
            for k in range(ne):
                h = He[a, k]
                if h != 0.0:
                    s += h * U[k, b]
            S[a, b] = s
    st, nis = innovation_test(S, y, yhat, nu, L, tmp, thr)
    if st != 0:
        return st, nis
    # Kᵀ = S⁻¹ Uᵀ, stored transposed in Kt (ne × m): solve row by row
    KT = W[2 * ne + 2 * m + 3:2 * ne + 3 * m + 3, 0:ne]
    for a in range(m):
        for i in range(ne):
            KT[a, i] = U[i, a]
    chol_solve(L, KT, KT)
    for i in range(ne):
        for a in range(m):
            Kt[i, a] = KT[a, i]
    for i in range(ne):
        s = 0.0
        for a in range(m):
            s += Kt[i, a] * nu[a]
        d[i] = s
    boxplus(x, d, qs, xtmp)
    for i in range(x.shape[0]):
        x[i] = xtmp[i]
    # Joseph: M = P − K Uᵀ ; P⁺ = M − (M Heᵀ) Kᵀ + K R Kᵀ
    for i in range(ne):
        for j in range(ne):
            s = P[i, j]
            for a in range(m):
                s -= Kt[i, a] * U[j, a]
            P[i, j] = s
    MH = U  # reuse: MH = M Heᵀ
    for i in range(ne):
        for a in range(m):
            MH[i, a] = 0.0
    for a in range(m):
        for k in range(ne):
            h = He[a, k]
            if h != 0.0:
                for i in range(ne):
                    MH[i, a] += P[i, k] * h
    # KR = K R into S rows? use KT (m × ne) as (K R)ᵀ
    for a in range(m):
        for i in range(ne):
            s = 0.0
            for b in range(m):
                s += R[a, b] * Kt[i, b]
            KT[a, i] = s
    for i in range(ne):
        for j in range(ne):
            s = P[i, j]
            for a in range(m):
                s += Kt[j, a] * (KT[a, i] - MH[i, a])
            P[i, j] = s
    symmetrize(P)
    return 0, nis


@njit(cache=True)
def update_work(ne: int, mmax: int) -> Array:
    """Work array for ``ekf_update``, ``ekf_update_seq`` (and the UKF update)."""
    return np.zeros((2 * ne + 3 * mmax + 4, max(ne, mmax, 1)))


@njit(cache=True)
def is_diagonal(R: Array) -> bool:
    """True when the off-diagonal entries of R are all zero (sequential updates apply)."""
    m = R.shape[0]
    for a in range(m):
        for b in range(m):
            if a != b and R[a, b] != 0.0:
                return False
    return True


@njit(cache=True)
def ekf_update_seq(x: Array, P: Array, y: Array, yhat: Array, He: Array, R: Array,
                   thr: float, qs: int, W: Array, xtmp: Array, nzi: Array) -> tuple[int, float]:
    """``ekf_update`` for a diagonal R: m sequential scalar updates, no m×m inverse.

    NIS (and the gate) use the full ``S = Hₑ P Hₑᵀ + R`` before any change; then for each
    component a (``h = Hₑ[a]``, ``u = P_a hᵀ`` with ``P_a = P − Σ_{b<a} v_b v_bᵀ`` the
    covariance after the components before, formed as ``u_a(P) − Σ_b v_b (v_b·h)``,
    ``s = h u + R_aa``, ``K = u/s``, innovation corrected by the state change so far,
    ``ν_a − h d``): ``d += K ν̃_a`` and ``P_{a+1} = P_a − K uᵀ − u Kᵀ + s K Kᵀ = P_a − v_a
    v_aᵀ``, ``v_a = u/√s`` (the Joseph form of a scalar update with the optimal gain). P is
    rewritten once at the end, on whole rows (contiguous, vectorised; all m downdates in one
    pass for m ≤ 3; exactly symmetric, as ``v_i v_j = v_j v_i`` in IEEE arithmetic). Equal to
    the batch update in exact arithmetic; O(m·n_e²).
    W: work array of ≥ 3m + 4 rows of ≥ n_e columns; nzi: int work (≥ m, ≥ n_e + 1).
    """
    m = yhat.shape[0]
    ne = P.shape[0]
    U = W[0:m, 0:ne]            # row a: u_a = P h_aᵀ = Σ_k h_ak P[k, :] (P symmetric)
    S = W[m:2 * m, 0:m]
    L = W[2 * m:3 * m, 0:m]
    nu = W[3 * m, 0:m]
    tmp = W[3 * m + 1, 0:m]
    d = W[3 * m + 2, 0:ne]
    ub = W[3 * m + 3, 0:ne]
    for a in range(m):
        c = 0
        Ua = W[a, 0:ne]  # a row by itself is contiguous (a row of U has a run-time stride)
        for i in range(ne):
            Ua[i] = 0.0
        for k in range(ne):
            h = He[a, k]
            if h != 0.0:
                nzi[a, c] = k
                c += 1
                Pk = P[k]
                for i in range(ne):
                    Ua[i] += h * Pk[i]
        nzi[a, ne] = c
    for a in range(m):
        for b in range(m):
            sab = R[a, b]
            for t in range(nzi[a, ne]):
                k = nzi[a, t]
                sab += He[a, k] * U[b, k]
            S[a, b] = sab
    st, nis = innovation_test(S, y, yhat, nu, L, tmp, thr)
    if st != 0:
        return st, nis
    for i in range(ne):
        d[i] = 0.0
        ub[i] = U[0, i]
    for a in range(m):
        c = nzi[a, ne]
        if a > 0:  # u of this component from the current P = P₀ − Σ_{b<a} v_b v_bᵀ:
            Ua = W[a, 0:ne]  # u = u_a(P₀) − Σ_b v_b (v_b·h), v_b kept in U[b]
            for i in range(ne):
                ub[i] = Ua[i]
            for b in range(a):
                Vb = W[b, 0:ne]
                vh = 0.0
                for t in range(c):
                    k = nzi[a, t]
                    vh += Vb[k] * He[a, k]
                for i in range(ne):
                    ub[i] -= vh * Vb[i]
        s = R[a, a]
        hd = 0.0
        for t in range(c):
            k = nzi[a, t]
            s += He[a, k] * ub[k]
            hd += He[a, k] * d[k]
        if not s > 0.0:
            return -1, np.nan
        g = (nu[a] - hd) / s
        for i in range(ne):
            d[i] += ub[i] * g
        r = 1.0 / math.sqrt(s)  # v = u/√s
        Va = W[a, 0:ne]
        for i in range(ne):
            Va[i] = ub[i] * r
    # P −= v_a v_aᵀ for a = 0, 1, … (exactly symmetric in IEEE: v_i v_j = v_j v_i), in one
    # pass for m ≤ 3 (the same operations in the same order as m passes)
    if m <= 3:
        _downdate_fused(P, W, m)
    else:
        for a in range(m):
            Va = W[a, 0:ne]
            for i in range(ne):
                vi = Va[i]
                Pi = P[i]
                for j in range(ne):
                    Pi[j] -= vi * Va[j]
    boxplus(x, d, qs, xtmp)
    for i in range(x.shape[0]):
        x[i] = xtmp[i]
    return 0, nis


@njit(cache=True)
def _downdate_fused(P: Array, V: Array, m: int) -> None:
    """``P ← P − v_0 v_0ᵀ − … − v_{m−1} v_{m−1}ᵀ`` (v_a: row a of V, m ≤ 3) in one pass."""
    ne = P.shape[0]
    V0 = V[0, 0:ne]
    V1 = V[min(1, m - 1), 0:ne]
    V2 = V[min(2, m - 1), 0:ne]
    for i in range(ne):
        Pi = P[i]
        a0 = V0[i]
        if m == 1:
            for j in range(ne):
                Pi[j] -= a0 * V0[j]
        elif m == 2:
            a1 = V1[i]
            for j in range(ne):
                Pi[j] = (Pi[j] - a0 * V0[j]) - a1 * V1[j]
        else:
            a1 = V1[i]
            a2 = V2[i]
            for j in range(ne):
                Pi[j] = ((Pi[j] - a0 * V0[j]) - a1 * V1[j]) - a2 * V2[j]


@njit(cache=True)
def ekf_predict(x: Array, P: Array, xn: Array, F: Array, Qf: Array, qs: int, qn: int,
                smooth: bool, Phi: Array, Fe: Array, Qe: Array, Ene: Array, Fne: Array,
                Pn: Array, W: Array, nz: Array, cnt: Array) -> bool:
    """``x ← x⁻ = xn``, ``P ← F_e P F_eᵀ + Q_e`` (error coordinates); False if non-finite.

    With ``smooth`` the transition is accumulated, ``Φ ← F_e Φ``. ``qn ≥ 0`` projects the
    quaternion of an additive-form state onto the unit sphere.
    """
    normalize_quat(xn, qs)
    jac_to_err(F, x, xn, qs, Fne, Fe)
    cov_to_err(Qf, xn, qs, Fne, Ene, Qe)
    symmetrize(Qe)  # (B_w diag(q) B_wᵀ etc. are symmetric only up to rounding)
    return ekf_predict_err(x, P, xn, Fe, Qe, qs, qn, smooth, Phi, Pn, W, nz, cnt)


@njit(cache=True)
def ekf_predict_err(x: Array, P: Array, xn: Array, Fe: Array, Qe: Array, qs: int, qn: int,
                    smooth: bool, Phi: Array, Pn: Array, W: Array, nz: Array,
                    cnt: Array) -> bool:
    """``ekf_predict`` with the model's own error-state ``F_e`` and ``Q_e`` (no E maps; P and
    Q_e exactly symmetric, as ``linalg.sandwich_inplace`` needs)."""
    normalize_quat(xn, qs)
    if smooth:
        matmul_into(Fe, Phi, Pn)
        copy2(Phi, Pn)
    sandwich_inplace(Fe, P, Qe, W, Pn, nz, cnt)
    copy1(x, xn)
    normalize_quat(x, qn)
    return all_finite(x) and diag_ok(P)


@njit(cache=True)
def ekf_update_h(x: Array, P: Array, y: Array, yhat: Array, H: Array, R: Array, thr: float,
                 qs: int, He: Array, W: Array, xtmp: Array) -> tuple[int, float]:
    """``ekf_update`` with the Jacobian H (m × n) of the full state mapped by E(x)."""
    m = yhat.shape[0]
    Hm = He[:m]
    right_E(H, x, qs, Hm)
    return ekf_update(x, P, y, yhat, Hm, R, thr, qs, W, xtmp)


@njit(cache=True)
def ekf_update_auto(x: Array, P: Array, y: Array, yhat: Array, H: Array, R: Array,
                    thr: float, qs: int, He: Array, W: Array, xtmp: Array, nzi: Array,
                    diag: bool) -> tuple[int, float]:
    """``ekf_update_h``, by sequential scalar updates when R is diagonal (``diag``)."""
    m = yhat.shape[0]
    Hm = He[:m]
    right_E(H, x, qs, Hm)
    if diag:
        return ekf_update_seq(x, P, y, yhat, Hm, R, thr, qs, W, xtmp, nzi)
    return ekf_update(x, P, y, yhat, Hm, R, thr, qs, W, xtmp)


@njit(cache=True)
def inflate_measured(P: Array, He: Array, lam: float, P2: Array, both: bool) -> bool:
    """Covariance matching after a gate timeout, additive and without new correlations:
    ``ΔP = (λ−1) Mᵀ S_p M`` with ``S_p = Hₑ P Hₑᵀ``, ``M = S_d⁻¹ Hₑ D``, ``D = diag(P)``,
    ``S_d = Hₑ D Hₑᵀ``, so that ``Hₑ (P + ΔP) Hₑᵀ = λ S_p`` — the innovation covariance that
    scaling all of P by λ gives — while the increment lies on the states the measurement
    sees, spread by their variances. A GNSS run rejected for the timeout then makes the
    position uncertain, not the wheel-radius scales or biases merely correlated with it:
    scaling P by λ (up to NIS/m ≈ 10³ after a long run) let the next fix rewrite those
    through their inflated correlations (radius scales driven negative on a real drive).
    The same ΔP goes to ``P2`` when ``both`` (the smoother's stored prior). ``S_d⁻¹`` is the
    pseudo-inverse when Hₑ's rows are dependent. False when ``S_d`` or ``S_p`` has a
    non-positive diagonal (nothing changed)."""
    m = He.shape[0]
    n = P.shape[0]
    U = np.empty((n, m))
    for i in range(n):
        for k in range(m):
            U[i, k] = P[i, i] * He[k, i]
    Sd = He @ U
    Sp = He @ (P @ He.T)
    for i in range(m):
        if not Sd[i, i] > 0.0 or not Sp[i, i] > 0.0:
            return False
        for j in range(i):
            a = 0.5 * (Sp[i, j] + Sp[j, i])
            Sp[i, j] = a
            Sp[j, i] = a
            b = 0.5 * (Sd[i, j] + Sd[j, i])
            Sd[i, j] = b
            Sd[j, i] = b
    # M = S_d⁺ U^T by the pseudo-inverse: S_d is singular when H's rows are dependent (four
    # wheels at standstill with equal tracks: rank 2 of 4), where a solve raised LinAlgError
    # out of the compiled loop; range(S_p) ⊆ range(S_d), so H ΔP Hᵀ = (λ−1) S_p still holds
    ev, V = np.linalg.eigh(Sd)
    emax = ev.max()
    if not emax > 0.0:
        return False
    Sdi = np.zeros((m, m))
    for k in range(m):
        if ev[k] > 1e-12 * emax:
            for i in range(m):
                for j in range(m):
                    Sdi[i, j] += V[i, k] * V[j, k] / ev[k]
    M = Sdi @ U.T  # (m, n)
    SM = Sp @ M
    c = lam - 1.0
    for i in range(n):
        for j in range(i + 1):
            acc = 0.0
            for k in range(m):
                acc += M[k, i] * SM[k, j]
            d = c * acc
            P[i, j] += d
            if i != j:
                P[j, i] += d
            if both:
                P2[i, j] += d
                if i != j:
                    P2[j, i] += d
    return True
