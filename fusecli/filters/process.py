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

  The integral is evaluated per block: the indices are split into the connected components
  of the non-zero pattern of A and Q_c (a component with Q_c = 0 has Q̄ = 0, one with A = 0
  has Q̄ = T Q_c), so the 22-state rigid body costs three 3×3 integrators and one 7×7
  block instead of a dense 22×22 series. When A, B_w and T repeat (|T − T_prev| < 1e-9·T,
  an LTI model at a constant rate) the previous Q̄ is reused (``discrete_q_ws``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

Array = np.ndarray

#: noise discretisation codes (``Motion.noise_method``): Q̄ = T Q, T G Q Gᵀ, or Van Loan's
TQ, TGQGT, VAN_LOAN = 0, 1, 2
METHODS = {"TQ": TQ, "TGQGT": TGQGT, "van_loan": VAN_LOAN}
#: linearisation routes (``Motion.route``): the model's Jacobian of its discretised f, or
#: F = e^{A T} of the continuous model's A (``discretized_linearization``)
ROUTE_JACOBIAN, ROUTE_ZOH = 0, 1


@njit(cache=True)
def _qc(Bw: Array, qw: Array, out: Array) -> None:
    """``out = B_w diag(qw) B_wᵀ`` (column by column over the non-zeros of B_w)."""
    n, m = Bw.shape
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
    for k in range(m):
        q = qw[k]
        if q == 0.0:
            continue
        for i in range(n):
            bi = Bw[i, k]
            if bi != 0.0:
                c = bi * q
                for j in range(n):
                    bj = Bw[j, k]
                    if bj != 0.0:
                        out[i, j] += c * bj


_NWS0 = 9  # fixed work planes of ``discrete_q_ws``; then 2n + 1 planes of block coefficients
_ST = 4  # leading entries of ``st``: T_prev, Q̄ reusable, Q_c cached, out layout valid


def q_work(n: int, nw: int | None = None) -> tuple[Array, Array, Array]:
    """Work arrays of ``discrete_q_ws`` for an n-state model with nw noises: (ws, iws, st)."""
    nw = n if nw is None else nw
    return (np.zeros((_NWS0 + 2 * n + 1, n, max(n, nw))), np.zeros(7 * n + 8, dtype=np.int64),
            np.zeros(_ST + nw))


@njit(cache=True)
def q_work_nb(n: int, nw: int) -> tuple[Array, Array, Array]:
    """``q_work`` inside compiled code."""
    return (np.zeros((_NWS0 + 2 * n + 1, n, max(n, nw))), np.zeros(7 * n + 8, dtype=np.int64),
            np.zeros(_ST + nw))


@njit(cache=True)
def discrete_q(method: int, A: Array, Bw: Array, F: Array, qw: Array, T: float,
               out: Array, W1: Array, W2: Array) -> None:
    """Discrete process-noise covariance into ``out`` (n×n); W1, W2 are n×n work arrays."""
    ws, iws, st = q_work_nb(out.shape[0], Bw.shape[1])
    discrete_q_ws(method, A, Bw, F, qw, T, out, W1, W2, ws, iws, st)


@njit(cache=True)
def _find(par: Array, i: int) -> int:
    while par[i] != i:
        par[i] = par[par[i]]
        i = par[i]
    return i


@njit(cache=True)
def _qc_cached(Bw: Array, qw: Array, ws: Array, st: Array, iws: Array) -> Array:
    """``Q_c = B_w diag(qw) B_wᵀ`` in plane 8 of ws, recomputed only when B_w or qw changed.

    A change also invalidates the block partition and the layout of ``out``.
    """
    n, m = Bw.shape
    Qc = ws[8, :, :n]
    pb = ws[7]
    same = st[2] == 1.0
    if same:
        for j in range(m):
            if qw[j] != st[_ST + j]:
                same = False
                break
    if same:
        for i in range(n):
            for j in range(m):
                if Bw[i, j] != pb[i, j]:
                    same = False
                    break
            if not same:
                break
    if same:
        return Qc
    _qc(Bw, qw, Qc)
    for i in range(n):
        for j in range(m):
            pb[i, j] = Bw[i, j]
    for j in range(m):
        st[_ST + j] = qw[j]
    st[1] = 0.0
    st[2] = 1.0
    st[3] = 0.0
    iws[3 * n + 2] = 0
    return Qc


@njit(cache=True)
def _same_A(A: Array, ws: Array) -> bool:
    n = A.shape[0]
    pa = ws[6]
    for i in range(n):
        for j in range(n):
            if A[i, j] != pa[i, j]:
                return False
    return True


@njit(cache=True)
def discrete_q_ws(method: int, A: Array, Bw: Array, F: Array, qw: Array, T: float,
                  out: Array, W1: Array, W2: Array, ws: Array, iws: Array,
                  st: Array) -> None:
    """``discrete_q`` with preallocated work (``q_work``): block-wise Van Loan, reuses.

    ``out`` must hold the previous call's result (the caller passes the same ``out`` every
    step; another writer must reset ``st[1] = st[3] = 0``). Kept between calls: Q_c (while
    B_w and qw repeat), the block partition (while A's pattern stays inside it; entries of
    ``out`` between blocks stay zero), Q̄ itself while (A, B_w, T) repeat (an LTI model at a
    constant rate: A is stored only once T has repeated, so a jittered log pays no copy).
    """
    n = out.shape[0]
    if method == 1:
        m = Bw.shape[1]
        Gb = ws[0]
        for i in range(n):
            for j in range(m):
                Gb[i, j] = 0.0
            for k in range(n):
                f = F[i, k]
                if f != 0.0:
                    for j in range(m):
                        Gb[i, j] += f * Bw[k, j]
        _qc(Gb[:, :m], qw, out)
        for i in range(n):
            for j in range(n):
                out[i, j] *= T
        st[1] = 0.0  # out no longer holds a Van Loan result or its block layout
        st[3] = 0.0
        return
    Qc = _qc_cached(Bw, qw, ws, st, iws)
    if method == 0:
        for i in range(n):
            for j in range(n):
                out[i, j] = T * Qc[i, j]
        st[1] = 0.0
        st[3] = 0.0
        return
    repeat = abs(T - st[0]) < 1e-9 * T
    if repeat and st[1] == 1.0 and st[3] == 1.0 and _same_A(A, ws):
        return
    # blocks: connected components of the pattern of A and Q_c. The partition (labels
    # iws[0:n], members grouped by block iws[n:2n], block offsets iws[2n:3n+1], count
    # iws[3n+1], valid flag iws[3n+2]) is kept while A's pattern stays inside it (Q_c's
    # pattern is inside by construction while Q_c is cached).
    lab = iws[0:n]
    order = iws[n:2 * n]
    off = iws[2 * n:3 * n + 1]
    valid = iws[3 * n + 2] == 1
    if valid:
        for i in range(n):
            li = lab[i]
            for j in range(n):
                if A[i, j] != 0.0 and lab[j] != li:
                    valid = False
                    break
            if not valid:
                break
    mb = 4 * n + 4  # per-block metadata: has noise, coefficient state, number of terms
    if not valid:
        _partition(A, Qc, iws)
        st[3] = 0.0
        for blk in range(iws[3 * n + 1]):
            mem = order[off[blk]:off[blk + 1]]
            qnz = 0
            for a in range(mem.shape[0]):
                for b in range(mem.shape[0]):
                    if Qc[mem[a], mem[b]] != 0.0:
                        qnz = 1
            iws[mb + 3 * blk] = qnz
            iws[mb + 3 * blk + 1] = 0
            iws[mb + 3 * blk + 2] = 0
    if st[3] != 1.0:
        for i in range(n):
            for j in range(n):
                out[i, j] = 0.0
    cbuf = ws[_NWS0:].reshape(-1)
    Ab = ws[0]
    for blk in range(iws[3 * n + 1]):
        meta = mb + 3 * blk
        if iws[meta] == 0:  # no noise enters this block: Q̄ = 0 there
            continue
        mem = order[off[blk]:off[blk + 1]]
        k = mem.shape[0]
        base = off[blk] * (2 * n + 1) * n
        anz = False
        same = iws[meta + 1] == 1
        for a in range(k):
            for b in range(k):
                v = A[mem[a], mem[b]]
                Ab[a, b] = v
                if v != 0.0:
                    anz = True
                if same and cbuf[base + a * k + b] != v:
                    same = False
        if not anz:
            for a in range(k):
                for b in range(k):
                    out[mem[a], mem[b]] = T * Qc[mem[a], mem[b]]
            continue
        if not same and iws[meta + 1] != -1:
            same = _nilpotent_coefficients(Ab, Qc, mem, cbuf, base, iws, meta)
        if same:  # Q̄ = Σ_t T^{t+1} C_t, a polynomial (Horner)
            nt = iws[meta + 2]
            for a in range(k):
                for b in range(a, k):
                    acc = 0.0
                    for t in range(nt - 1, -1, -1):
                        acc = (acc + cbuf[base + (t + 1) * k * k + a * k + b]) * T
                    out[mem[a], mem[b]] = acc
                    out[mem[b], mem[a]] = acc
            continue
        Qb, Ob = ws[1], ws[2]
        for a in range(k):
            for b in range(k):
                Qb[a, b] = Qc[mem[a], mem[b]]
        _van_loan_k(Ab, Qb, T, k, Ob, ws[3], ws[4], ws[5])
        for a in range(k):
            for b in range(k):
                out[mem[a], mem[b]] = Ob[a, b]
    st[3] = 1.0
    st[1] = 0.0
    if repeat:  # a constant rate: keep A so that the next equal step reuses Q̄
        pa = ws[6]
        for i in range(n):
            for j in range(n):
                pa[i, j] = A[i, j]
        st[1] = 1.0
    st[0] = T


@njit(cache=True)
def _nilpotent_coefficients(Ab: Array, Qc: Array, mem: Array, cbuf: Array, base: int,
                            iws: Array, meta: int) -> bool:
    """Try the finite Van Loan series of a block: ``C_0 = Q_c``, ``C_t = 𝓛(C_{t−1})/(t+1)``.

    For nilpotent A (integrator chains) some ``C_t`` is exactly zero within 2k terms; the
    coefficients and A are stored at ``cbuf[base:]`` (A first, then ``C_0 …``) and True is
    returned, so that Q̄ = Σ T^{t+1} C_t is a polynomial in T while A repeats. Otherwise the
    block is marked (``iws[meta+1] = −1``) and False is returned.
    """
    k = mem.shape[0]
    kk = k * k
    for a in range(k):
        for b in range(k):
            cbuf[base + a * k + b] = Ab[a, b]
            cbuf[base + kk + a * k + b] = Qc[mem[a], mem[b]]
    for t in range(1, 2 * k):
        prev = base + t * kk
        cur = base + (t + 1) * kk
        nonzero = False
        for a in range(k):
            for b in range(a, k):
                s = 0.0
                for c in range(k):
                    s += Ab[a, c] * cbuf[prev + c * k + b] + cbuf[prev + a * k + c] * Ab[b, c]
                s /= t + 1
                cbuf[cur + a * k + b] = s
                cbuf[cur + b * k + a] = s
                if s != 0.0:
                    nonzero = True
        if not nonzero:
            iws[meta + 1] = 1
            iws[meta + 2] = t
            return True
    iws[meta + 1] = -1
    return False


@njit(cache=True)
def _partition(A: Array, W1: Array, iws: Array) -> None:
    """Connected components of the non-zero pattern of A and W1 into iws (see caller)."""
    n = A.shape[0]
    par = iws[0:n]
    order = iws[n:2 * n]
    off = iws[2 * n:3 * n + 1]
    for i in range(n):
        par[i] = i
    for i in range(n):
        for j in range(n):
            if i != j and (A[i, j] != 0.0 or W1[i, j] != 0.0):
                ri = _find(par, i)
                rj = _find(par, j)
                if ri != rj:
                    par[max(ri, rj)] = min(ri, rj)
    for i in range(n):
        par[i] = _find(par, i)
    nb = 0
    c = 0
    for r in range(n):
        if par[r] != r:
            continue
        off[nb] = c
        for i in range(r, n):
            if par[i] == r:
                order[c] = i
                c += 1
        nb += 1
    off[nb] = c
    iws[3 * n + 1] = nb
    iws[3 * n + 2] = 1


@njit(cache=True)
def _van_loan_k(A: Array, W1: Array, T: float, n: int, out: Array, W2: Array, Phi: Array,
                M: Array) -> None:
    """Van Loan integral on the leading n×n block of the work arrays (W1: Q_c, destroyed)."""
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
    _series(A, W1, h, norm, out, W2, n)
    if k > 0:
        _expm_series(A, h, Phi, W2, M, n)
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
def _expm_series(A: Array, h: float, E: Array, W: Array, term: Array, n: int) -> None:
    """``E = e^{Ah}`` by its Taylor series (for ‖A‖h ≤ 1/4), leading n×n blocks."""
    for i in range(n):
        for j in range(n):
            term[i, j] = 0.0
            E[i, j] = 0.0
        term[i, i] = 1.0
        E[i, i] = 1.0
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
def _series(A: Array, W1: Array, T: float, norm: float, out: Array, W2: Array,
            n: int) -> None:
    """Van Loan series ``Σ T^{k+1}/(k+1)! 𝓛ᵏ(Q_c)`` for Q_c in W1 (overwritten), n×n blocks."""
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
