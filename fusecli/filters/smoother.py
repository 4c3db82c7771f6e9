"""Rauch–Tung–Striebel smoother over the stored filter pass (EKF and UKF), on the error state.

For events k = N−2 … 0, with the filtered ``x_k, P_k``, the predicted ``x⁻_{k+1}, P⁻_{k+1}``
and the transition ``Φ_{k+1}`` from event k to k+1 (EKF: the product of the sub-step
Jacobians F_e; UKF: the statistical linearisation ``F̃ = Cᵀ P⁻¹``):

    G_k = P_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹
    x^s_k = x_k ⊕ G_k (x^s_{k+1} ⊖ x⁻_{k+1})
    P^s_k = P_k + G_k (P^s_{k+1} − P⁻_{k+1}) G_kᵀ

starting from ``x^s_{N−1} = x_{N−1}``, ``P^s_{N−1} = P_{N−1}``. An event without a time
update (a second sample at the same stamp: Φ = I, x⁻, P⁻ = the previous posterior) has
G = I exactly, so its step copies x^s, P^s (``held``).

Bounded memory (``rts_segment``): the runner stores the forward pass (the *tape*: x_k, P_k,
x⁻_k, P⁻_k, Φ_k per event, 8·(2n + 3n_e²) bytes) only for one segment of events at a time,
and the filter state at the start of every segment (a checkpoint). The backward pass runs
the segments last to first: each one is filtered again from its checkpoint (the same
compiled loop on the same inputs, so the tape is bit-identical to the one of the first
pass), then smoothed, handing ``x^s, P^s`` and the predicted values of its first event to the
segment before. Only the output rows' smoothed x and P (full or diagonal) are kept. The
arithmetic of a step is that of ``rts`` (the whole-pass form, kept as the reference), so
the result does not depend on the segmentation, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numba import njit

from fusecli.errors import NumericalError
from fusecli.filters.linalg import chol, chol_solve, symmetrize
from fusecli.filters.manifold import boxminus, boxplus

Array = np.ndarray


@njit(cache=True)
def held(xf: Array, Pf: Array, xp1: Array, Pp1: Array, Phi1: Array) -> bool:
    """Whether event k+1 had no time update (x⁻ = x_k, P⁻ = P_k, Φ = I, exactly).

    Then G = P Iᵀ P⁻¹ = I and the step is x^s_k = x^s_{k+1}, P^s_k = P^s_{k+1}: copied, not
    computed (acc and gyro samples at one stamp are two events, one of them such a step).
    """
    for i in range(xf.shape[0]):
        if xp1[i] != xf[i]:
            return False
    ne = Pf.shape[0]
    for i in range(ne):
        for j in range(ne):
            if Phi1[i, j] != (1.0 if i == j else 0.0) or Pp1[i, j] != Pf[i, j]:
                return False
    return True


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
        if held(xf[k], Pf[k], xp[k + 1], Pp[k + 1], Phi[k + 1]):
            xs[k] = xs[k + 1]
            Ps[k] = Ps[k + 1]
            continue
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


@njit(cache=True)
def _solve_rows(L: Array, X: Array) -> None:
    """``X ← (L Lᵀ)⁻¹ X`` in place, row by row: per element the operations of
    ``linalg.chol_solve`` in the same order (bit-identical), the inner loops contiguous."""
    m, k = X.shape
    for i in range(m):
        Xi = X[i]
        for j in range(i):
            a = L[i, j]
            Xj = X[j]
            for c in range(k):
                Xi[c] -= a * Xj[c]
        d = L[i, i]
        for c in range(k):
            Xi[c] = Xi[c] / d
    for i in range(m - 1, -1, -1):
        Xi = X[i]
        for j in range(i + 1, m):
            a = L[j, i]
            Xj = X[j]
            for c in range(k):
                Xi[c] -= a * Xj[c]
        d = L[i, i]
        for c in range(k):
            Xi[c] = Xi[c] / d


@njit(cache=True)
def _step(xf: Array, Pf: Array, xp1: Array, Pp1: Array, Phi1: Array, xs1: Array,
          Ps1: Array, qs: int, L: Array, B: Array, G: Array, D: Array, GD: Array, e: Array,
          d: Array, xs: Array, Ps: Array) -> bool:
    """One backward step with the result of ``_rts``'s, bit for bit; False if P⁻ is not PD.

    Every sum runs over the same terms in the same order (from +0.0, so the exact zeros of Φ
    skipped add nothing), arranged as row updates whose inner loops vectorise.
    """
    ne = Pf.shape[0]
    if held(xf, Pf, xp1, Pp1, Phi1):
        xs[:] = xs1
        Ps[:] = Ps1
        return True
    if not chol(Pp1, L):
        return False
    for i in range(ne):  # B = Φ P
        Bi = B[i]
        for j in range(ne):
            Bi[j] = 0.0
        for t in range(ne):
            f = Phi1[i, t]
            if f != 0.0:
                Pt = Pf[t]
                for j in range(ne):
                    Bi[j] += f * Pt[j]
    _solve_rows(L, B)  # B = Gᵀ
    for i in range(ne):
        for j in range(ne):
            G[i, j] = B[j, i]
    boxminus(xs1, xp1, qs, e)
    for i in range(ne):
        s = 0.0
        for j in range(ne):
            s += G[i, j] * e[j]
        d[i] = s
    boxplus(xf, d, qs, xs)
    for i in range(ne):
        for j in range(ne):
            D[i, j] = Ps1[i, j] - Pp1[i, j]
    for i in range(ne):  # GD = G D, then Ps = P + GD Gᵀ (Gᵀ = B)
        Gi = GD[i]
        for j in range(ne):
            Gi[j] = 0.0
        for t in range(ne):
            g = G[i, t]
            Dt = D[t]
            for j in range(ne):
                Gi[j] += g * Dt[j]
    for i in range(ne):
        Psi = Ps[i]
        for j in range(ne):
            Psi[j] = Pf[i, j]
        for t in range(ne):
            g = GD[i, t]
            Bt = B[t]
            for j in range(ne):
                Psi[j] += g * Bt[j]
    symmetrize(Ps)
    return True


@njit(cache=True)
def _rts_segment(xf: Array, Pf: Array, xp: Array, Pp: Array, Phi: Array, m: int, qs: int,
                 has_next: bool, nx: Array, nP: Array, nxp: Array, nPp: Array, nPhi: Array,
                 ev_out: Array, out_x: Array, out_P: Array) -> int:
    ne = Pf.shape[1]
    L = np.zeros((ne, ne))
    B = np.zeros((ne, ne))
    G = np.zeros((ne, ne))
    D = np.zeros((ne, ne))
    GD = np.zeros((ne, ne))
    e = np.zeros(ne)
    d = np.zeros(ne)
    XS = np.zeros((2, xf.shape[1]))
    PS = np.zeros((2, ne, ne))
    XS[1] = nx
    PS[1] = nP
    cur = 0
    for k in range(m - 1, -1, -1):
        if k == m - 1 and not has_next:
            XS[cur] = xf[k]
            PS[cur] = Pf[k]
        elif k == m - 1:
            if not _step(xf[k], Pf[k], nxp, nPp, nPhi, XS[1 - cur], PS[1 - cur], qs, L, B, G,
                         D, GD, e, d, XS[cur], PS[cur]):
                return k
        elif not _step(xf[k], Pf[k], xp[k + 1], Pp[k + 1], Phi[k + 1], XS[1 - cur],
                       PS[1 - cur], qs, L, B, G, D, GD, e, d, XS[cur], PS[cur]):
            return k
        o = ev_out[k]
        if o >= 0:
            out_x[o] = XS[cur]
            if out_P.shape[2] == ne:
                out_P[o] = PS[cur]
            else:
                for i in range(ne):
                    out_P[o, i, 0] = PS[cur, i, i]
        cur = 1 - cur
    nx[:] = XS[1 - cur]
    nP[:] = PS[1 - cur]
    if m > 0:
        nxp[:] = xp[0]
        nPp[:] = Pp[0]
        nPhi[:] = Phi[0]
    return -1


class Tape:
    """The stored forward pass of one segment and the backward pass's hand-over values."""

    def __init__(self, length: int, n: int, ne: int) -> None:
        """Buffers for ``length`` events of an n-state (n_e error states) filter."""
        self.xf = np.zeros((length, n))
        self.Pf = np.zeros((length, ne, ne))
        self.xp = np.zeros((length, n))
        self.Pp = np.zeros((length, ne, ne))
        self.Phi = np.zeros((length, ne, ne))
        self.has_next = False
        self.nx = np.zeros(n)
        self.nP = np.zeros((ne, ne))
        self.nxp = np.zeros(n)
        self.nPp = np.zeros((ne, ne))
        self.nPhi = np.zeros((ne, ne))

    def arrays(self) -> tuple[Array, Array, Array, Array, Array]:
        """(x, P, x⁻, P⁻, Φ) buffers: the fields of ``records.Tape``."""
        return self.xf, self.Pf, self.xp, self.Pp, self.Phi

    def smooth(self, start: int, m: int, qs: int, ev_out: Array, out_x: Array,
               out_P: Array, report: Callable[[int], None] | None = None,
               chunk: int | None = None) -> None:
        """Smooth events start … start+m−1 (on the tape), the later segments already done.

        Writes the rows ``ev_out[k] ≥ 0`` of out_x (N_out × n) and out_P (N_out × n_e ×
        n_e, or × 1 for the diagonal); raises NumericalError if a P⁻ is not PD. The rows are
        smoothed in pieces, last first (``chunk`` events, default adapted to
        ``loop.CHUNK_SECONDS``), each handing over to the one before as segments do, so the
        result is that of one call bit for bit; ``report(k)`` hears of each piece's k events.
        """
        from fusecli.filters import loop

        size = loop.CHUNK_FIRST if chunk is None else max(1, int(chunk))
        k1 = m
        while k1 > 0:
            k0 = max(0, k1 - size)
            t0 = time.perf_counter()
            bad = _rts_segment(self.xf[k0:k1], self.Pf[k0:k1], self.xp[k0:k1],
                               self.Pp[k0:k1], self.Phi[k0:k1], k1 - k0, qs, self.has_next,
                               self.nx, self.nP, self.nxp, self.nPp, self.nPhi,
                               ev_out[start + k0:start + k1], out_x, out_P)
            if bad >= 0:
                raise NumericalError(f"RTS smoother: predicted covariance of event "
                                     f"{start + k0 + bad + 1} is not positive definite")
            self.has_next = True
            if report is not None:
                report(k1 - k0)
            if chunk is None:
                spent = time.perf_counter() - t0
                grow = 4.0 if spent <= 0.0 else min(4.0, loop.CHUNK_SECONDS / spent)
                size = int(min(loop.CHUNK_MAX, max(loop.CHUNK_MIN, size * grow)))
            k1 = k0


def bytes_per_event(n: int, ne: int) -> int:
    """Tape bytes per event: x, x⁻ (n) and P, P⁻, Φ (n_e × n_e), float64."""
    return 8 * (2 * n + 3 * ne * ne)


def segment_length(n_events: int, per_event: int, per_checkpoint: int, budget: int) -> int:
    """Events per segment so that one segment's tape plus all checkpoints fit ``budget``.

    The whole pass when it fits (no recomputation); otherwise the longest segment that fits,
    but never shorter than the one of least total memory, √(N·checkpoint/event).
    """
    if n_events * per_event + per_checkpoint <= budget:
        return max(n_events, 1)
    best = max(1, int(np.sqrt(n_events * per_checkpoint / per_event)))
    k = max(1, budget // per_event)
    while k > best and k * per_event + -(-n_events // k) * per_checkpoint > budget:
        k = int(k * 0.9)
    return max(k, best)
