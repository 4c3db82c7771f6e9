"""The particle filter's event loop (compiled): events e0 … e1−1, state updated in place.

Per event: propagate every particle to the event's stamp (``f`` plus process noise drawn
from Q̄, linearised at the weighted mean; a gap is split into sub-steps), then the event's
action — an input sample sets the held input; a measurement reweights by its likelihood
(NIS of the weighted-mean prediction gated by χ²; after ``gate_timeout`` of rejections one
ensemble Kalman step instead) and resamples when the effective sample size falls below
``ess_threshold``·N; an output row records the weighted mean and covariance.

Ordinary source: codegen's generated module is this text followed by the definitions of the
``dispatch`` names (see ``fusecli.filters.dispatch``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fusecli.filters import linalg as _la
from fusecli.filters import loop as _lp
from fusecli.filters import pf as _pf
from fusecli.filters import process as _pr
from fusecli.filters.dispatch import linearize, measure_points, propagate_particles
from fusecli.filters.records import Bindings, Events, Motion, Outputs, PfState, Settings


@njit(cache=True)
def run(ev: Events, e0: int, e1: int, st: PfState, model: Motion, sens: Bindings,
        cfg: Settings, out: Outputs) -> tuple[int, int]:
    """Filter events e0 … e1−1; returns (−1, 0), or (event, ``loop.ERR_NONFINITE``)."""
    # the records' fields, taken out once per call (short names: legend on each line)
    X, logw, u, t_last, rej, rng = st.X, st.logw, st.u, st.t_last, st.rejecting, st.rng
    mid, mp, qw = model.slot, model.p, model.noise_psd  # motion slot, its params, noise PSD
    qmeth, route = model.noise_method, model.route  # process.TQ/TGQGT/VAN_LOAN, ROUTE_*
    R, mlen, thr, gto = sens.R, sens.m, sens.nis_threshold, sens.gate_timeout_ns
    npart, n = X.shape
    nw = qw.shape[0]  # process-noise dimension
    mmax = R.shape[1]  # longest measurement (≥ 1)
    mm = max(mmax, 1)
    # work arrays, allocated once per call
    Qf, W1, Lq = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))  # Q̄, work, chol(Q̄)
    err, L, xtmp = np.zeros(n), np.zeros((n, n)), np.zeros(n)  # record's work
    w0 = np.zeros(nw)
    xm = np.empty(n)
    Pm = np.empty((n, n))
    Yh = np.empty((npart, mmax))
    tmp = np.empty(npart)
    lik = np.empty(npart)
    Lr = np.zeros((R.shape[0], mmax, mmax))
    for s in range(R.shape[0]):
        if mlen[s] > 0:
            _la.chol(R[s, :mlen[s], :mlen[s]], Lr[s, :mlen[s], :mlen[s]])
    Xb = np.empty_like(X)
    idx_r = np.empty(npart, dtype=np.int64)
    xn = np.zeros(n)
    Am, Bwm, Fm = np.zeros((n, n)), np.zeros((n, nw)), np.zeros((n, n))
    qws, qiws, qst = _pr.q_work_nb(n, nw)
    need_F = qmeth == _pr.TGQGT
    need_A = qmeth == _pr.VAN_LOAN or (route == _pr.ROUTE_ZOH and need_F)
    wl = np.empty(npart)
    _pf.exp_weights(logw, wl)
    _pf.moments_w(X, wl, xm, Pm)
    stale = False  # xm, Pm behind X, wl: formed only where read (Q's linearisation point,
    # the finiteness check, an output row), so a prediction followed by an update at the
    # same stamp pays one weighted-moment pass, not two; the values are the same bits
    Zf = np.empty(npart * n)
    pw = np.zeros((2 * mm + 3, mm))  # loglik_nis
    kw = np.zeros((n + 2 * mm + 2, max(n, mm)))  # ensemble_update
    Ze = np.empty(npart * mm)  # ensemble_update's normals
    for e in range(e0, e1):
        t = ev.t[e]
        dt = (t - t_last[0]) * 1e-9
        flag = _lp.GAP if dt > cfg.max_dt else 0  # a gap: split into sub-steps
        if dt > 0.0:
            nsub, h = _lp.substeps(dt, cfg.max_dt, cfg.sub_dt)
            for _k in range(nsub):
                if stale:
                    _pf.moments_w(X, wl, xm, Pm)
                    stale = False
                linearize(mid, xm, u, h, mp, need_A, need_F, route, Am, Bwm, Fm)
                _pr.discrete_q_ws(qmeth, Am, Bwm, Fm, qw, h, Qf, W1, Lq, qws, qiws, qst)
                _pf.chol_psd(Qf, Lq)
                propagate_particles(mid, X, u, w0, h, mp, Lq, Zf, Xb, xn, rng)
                stale = True
            t_last[0] = t
        s = ev.stream[e]
        if s >= 0:
            if sens.role[s] == 1:
                flag |= _lp.INPUT
                for c in range(sens.input_map.shape[1]):
                    j = sens.input_map[s, c]
                    if j >= 0:
                        u[j] = ev.y[e, c]
            else:
                m = mlen[s]
                measure_points(sens.slot[s], X, sens.idx[s, :sens.n_idx[s]],
                               sens.par[s, :sens.n_par[s]], Yh)
                nis = _pf.loglik_nis(Yh[:, :m], ev.y[e, :m], Lr[s, :m, :m], R[s, :m, :m], wl,
                                     lik, tmp, pw)
                out.nis[e] = nis
                if (thr[s] > 0.0 and nis > thr[s] and gto[s] > 0 and rej[s] != _lp.NO_RUN
                        and t - rej[s] >= gto[s]):
                    # rejected for gate_timeout: the weights would be degenerate, so the
                    # measurement enters by an ensemble Kalman step on the cloud, its spread
                    # inflated by covariance matching (E NIS = m); no reweighting
                    _pf.randn_zig(rng, Ze)
                    if _pf.ensemble_update(X, wl, Yh[:, :m], ev.y[e, :m], Lr[s, :m, :m],
                                           R[s, :m, :m], max(1.0, nis / m), Ze, kw):
                        flag |= _lp.FORCED | _lp.UPDATED
                    else:
                        flag |= _lp.REJECTED
                    stale = True
                elif thr[s] > 0.0 and nis > thr[s]:
                    flag |= _lp.REJECTED
                    if rej[s] == _lp.NO_RUN:
                        rej[s] = t
                else:
                    flag |= _lp.UPDATED
                    if thr[s] <= 0.0 or nis <= thr[s]:
                        rej[s] = _lp.NO_RUN
                    ess = _pf.reweight_w(logw, lik, wl)
                    out.ess[e] = ess
                    if ess < cfg.ess_threshold * npart:
                        flag |= _lp.RESAMPLED
                        _pf.resample_w(cfg.resampling, logw, wl, rng, idx_r, tmp)
                        _pf.take_w(X, idx_r, Xb, logw, wl)
                    stale = True
                if stale:
                    _pf.moments_w(X, wl, xm, Pm)
                    stale = False
                if not (_la.all_finite(xm) and _la.diag_ok(Pm)):
                    return e, _lp.ERR_NONFINITE
        else:
            flag |= _lp.OUTPUT_ONLY
        out.flags[e] = flag
        o = ev.out[e]
        if o >= 0:
            if stale:
                _pf.moments_w(X, wl, xm, Pm)
                stale = False
            _lp.record(o, xm, Pm, cfg.full_cov, out.x, out.P, out.truth, out.nees, -1, err, L,
                       xtmp)
    return -1, 0
