"""The EKF / UKF event loop (compiled): events e0 … e1−1 of one run, state updated in place.

Per event (``loop`` has the flags and error codes): the time update to the event's stamp
(a step longer than ``max_dt`` is a gap, split into sub-steps); an input sample sets the
held input; after a time update, the quaternion-norm virtual measurement if the model has
one; a measurement runs the gated update (forced once after ``gate_timeout`` of
rejections, with covariance matching); an output row is recorded. With ``cfg.smooth`` the
prior, transition and posterior of every event go to the smoother's tape.

This file is ordinary source. codegen's generated module for a set of models is this text
followed by the definitions of the ``dispatch`` names (the per-model calls) and ``IS_EKF``;
see ``fusecli.filters.dispatch`` for their contract.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fusecli.filters import ekf as _ekf
from fusecli.filters import linalg as _la
from fusecli.filters import loop as _lp
from fusecli.filters import manifold as _mf
from fusecli.filters import process as _pr
from fusecli.filters import ukf as _ukf
from fusecli.filters.dispatch import (
    IS_EKF,
    error_state,
    linearize,
    measure,
    measure_points,
    propagate,
    propagate_points,
)
from fusecli.filters.records import Bindings, Events, KfState, Motion, Outputs, Settings, Tape


@njit(cache=True)
def run(ev: Events, e0: int, e1: int, st: KfState, model: Motion, sens: Bindings,
        cfg: Settings, out: Outputs, tape: Tape) -> tuple[int, int]:
    """Filter events e0 … e1−1; returns (−1, 0), or (event, ``loop.ERR_*``) on failure."""
    # the records' fields, taken out once per call (short names: legend on each line)
    x, P, u, t_last, rej = st.x, st.P, st.u, st.t_last, st.rejecting  # rej: run starts [ns]
    mid, mp, qw = model.slot, model.p, model.noise_psd  # motion slot, its params, noise PSD
    qmeth, route = model.noise_method, model.route  # process.TQ/TGQGT/VAN_LOAN, ROUTE_*
    qs, qn, vsens = cfg.quat, cfg.quat_normalize, cfg.virtual_sensor
    smooth = cfg.smooth
    R, mlen, thr, gto = sens.R, sens.m, sens.nis_threshold, sens.gate_timeout_ns
    n = x.shape[0]
    ne = P.shape[0]  # error-state dimension (n − 1 with a multiplicative quaternion)
    ns = 2 * ne + 1  # sigma points
    nw = qw.shape[0]  # process-noise dimension
    mmax = R.shape[1]  # longest measurement (≥ 1)
    mm = max(mmax, 1)
    # work arrays, allocated once per call (who uses them)
    Qf, W1, W2 = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))  # Q̄ and its work
    Fne, Ene, Qe, Pn = np.zeros((ne, n)), np.zeros((n, ne)), np.zeros((ne, ne)), np.zeros((ne, ne))
    nz, cnt = np.zeros((ne + 1, ne), dtype=np.int64), np.zeros(ne, dtype=np.int64)  # sparsity
    upd = _ekf.update_work(ne, mm)  # ekf_update_auto / ukf_update
    xtmp, err = np.zeros(n), np.zeros(ne)
    He, L, SW = np.zeros((mm, ne)), np.zeros((ne, ne)), np.zeros((ne, ne))
    chi, chin = np.zeros((ns, n)), np.zeros((ns, n))  # UKF sigma points before / after f
    Dn, D0, Y = np.zeros((ns, ne)), np.zeros((ns, ne)), np.zeros((ns, mm))  # UKF deviations, h
    wm, wc, gam, xm = np.zeros(ns), np.zeros(ns), np.zeros(1), np.zeros(n)  # UKF weights
    Fe = np.zeros((ne, ne))  # error-state transition
    xn = np.zeros(n)  # f(x)
    Am, Bwm, Fm = np.zeros((n, n)), np.zeros((n, nw)), np.zeros((n, n))  # linearize
    yh = np.zeros(mm)  # h(x)
    Hm = np.zeros((mm, n))  # ∂h/∂x
    nzi = np.zeros((mm, ne + 1), dtype=np.int64)  # H's nonzero columns
    qws, qiws, qst = _pr.q_work_nb(n, nw)  # discrete_q_ws
    rdiag = np.zeros(R.shape[0], dtype=np.bool_)
    for s in range(R.shape[0]):
        rdiag[s] = _ekf.is_diagonal(R[s, :mlen[s], :mlen[s]])
    need_F = IS_EKF or qmeth == _pr.TGQGT
    need_A = qmeth == _pr.VAN_LOAN or (route == _pr.ROUTE_ZOH and need_F)
    _ukf.weights(ne, cfg.ukf_alpha, cfg.ukf_beta, cfg.ukf_kappa, wm, wc, gam)
    w0 = np.zeros(nw)
    ones = np.ones(mmax)  # the virtual measurement: |q| = 1
    Phi = np.eye(ne)
    if IS_EKF:  # P exactly symmetric from here on (the EKF's products rely on it)
        _la.symmetrize(P)
    for e in range(e0, e1):
        t = ev.t[e]
        dt = (t - t_last[0]) * 1e-9
        flag = _lp.GAP if dt > cfg.max_dt else 0  # a gap: split into sub-steps
        if smooth:
            _la.eye_into(Phi)
        predicted = False
        if dt > 0.0:
            nsub, h = _lp.substeps(dt, cfg.max_dt, cfg.sub_dt)
            for _k in range(nsub):
                # ---------------------------------------------------- time update
                if IS_EKF:
                    propagate(mid, x, u, w0, h, mp, xn)
                    fast = False
                    if route == _pr.ROUTE_JACOBIAN and qmeth == _pr.VAN_LOAN and qs >= 0:
                        fast = error_state(mid, x, u, h, mp, qw, Fe, Qe)
                    if fast:
                        ok = _ekf.ekf_predict_err(x, P, xn, Fe, Qe, qs, qn, smooth, Phi, Pn, SW,
                                                  nz, cnt)
                    else:
                        linearize(mid, x, u, h, mp, need_A, need_F, route, Am, Bwm, Fm)
                        _pr.discrete_q_ws(qmeth, Am, Bwm, Fm, qw, h, Qf, W1, W2, qws, qiws, qst)
                        ok = _ekf.ekf_predict(x, P, xn, Fm, Qf, qs, qn, smooth, Phi, Fe, Qe,
                                              Ene, Fne, Pn, SW, nz, cnt)
                else:
                    ok = _ukf.sigma_points(x, P, qs, gam[0], chi, L, D0)
                    if ok:
                        propagate_points(mid, chi, u, w0, h, mp, chin)
                        linearize(mid, x, u, h, mp, need_A, need_F, route, Am, Bwm, Fm)
                        _pr.discrete_q_ws(qmeth, Am, Bwm, Fm, qw, h, Qf, W1, W2, qws, qiws, qst)
                        ok = _ukf.ukf_predict(x, P, chin, wm, wc, qs, qn, smooth, Phi, Qf, D0,
                                              Dn, L, xm, Pn, Qe, Fne, Ene, Fe, SW)
                if not ok:
                    return e, _lp.ERR_PREDICT
            t_last[0] = t
            predicted = True
        if smooth:
            _la.copy1(tape.xp[e - e0], x)
            _la.copy2(tape.Pp[e - e0], P)
            _la.copy2(tape.Phi[e - e0], Phi)
        s0 = ev.stream[e]
        if s0 >= 0 and sens.role[s0] == 1:
            flag |= _lp.INPUT
            for c in range(sens.input_map.shape[1]):
                j = sens.input_map[s0, c]
                if j >= 0:
                    u[j] = ev.y[e, c]
        elif s0 < 0:
            flag |= _lp.OUTPUT_ONLY
        # stage 0: the virtual measurement after a time update; stage 1: the event's own
        for stage in range(2):
            if stage == 0:
                if vsens < 0 or not predicted:
                    continue
                s = vsens
                yv = ones
                ts = 0.0
            else:
                s = s0
                if s < 0 or sens.role[s] == 1:
                    break
                yv = ev.y[e]
                ts = thr[s]
            m = mlen[s]
            kid = sens.slot[s]
            idx = sens.idx[s, :sens.n_idx[s]]
            par = sens.par[s, :sens.n_par[s]]
            nis_gate = np.nan
            for attempt in range(2):
                # ---------------------------------------------------- measurement update
                if IS_EKF:
                    measure(kid, x, idx, par, yh, Hm)
                    status, nis = _ekf.ekf_update_auto(x, P, yv[:m], yh[:m], Hm[:m],
                                                       R[s, :m, :m], ts, qs, He, upd, xtmp,
                                                       nzi, rdiag[s])
                else:
                    status = -1
                    nis = np.nan
                    if _ukf.sigma_points(x, P, qs, gam[0], chi, L, D0):
                        measure_points(kid, chi, idx, par, Y)
                        status, nis = _ukf.ukf_update(x, P, yv[:m], Y[:, :m], D0, wm, wc,
                                                      R[s, :m, :m], ts, qs, upd, xtmp)
                if (attempt == 0 and status == 1 and gto[s] > 0 and rej[s] != _lp.NO_RUN
                        and t - rej[s] >= gto[s]):
                    # rejected for gate_timeout: inflate P by covariance matching (E NIS = m)
                    # and apply this one ungated; NIS reported is the one the gate saw
                    lam = max(1.0, nis / m)
                    inflated = False
                    if IS_EKF:  # on the measured states only (ekf.inflate_measured)
                        if smooth:
                            inflated = _ekf.inflate_measured(P, He[:m], lam, tape.Pp[e - e0],
                                                             True)
                        else:
                            inflated = _ekf.inflate_measured(P, He[:m], lam, P, False)
                    if not inflated:
                        _la.scale(P, lam)
                        if smooth:  # the smoother's prior at this event is the inflated one
                            _la.scale(tape.Pp[e - e0], lam)
                    nis_gate = nis
                    ts = 0.0
                    flag |= _lp.FORCED
                else:
                    break
            if nis_gate == nis_gate:
                nis = nis_gate
            if status < 0:
                return e, _lp.ERR_UPDATE
            _mf.normalize_quat(x, qn)
            if stage == 1:
                out.nis[e] = nis
                if status == 0:
                    flag |= _lp.UPDATED
                    if thr[s] <= 0.0 or nis <= thr[s]:  # passed the test: no rejection run
                        rej[s] = _lp.NO_RUN
                else:
                    flag |= _lp.REJECTED
                    if rej[s] == _lp.NO_RUN:
                        rej[s] = t
            if not (_la.all_finite(x) and _la.diag_ok(P)):
                return e, _lp.ERR_NONFINITE
        out.flags[e] = flag
        if smooth:
            _la.copy1(tape.xf[e - e0], x)
            _la.copy2(tape.Pf[e - e0], P)
        o = ev.out[e]
        if o >= 0:
            _lp.record(o, x, P, cfg.full_cov, out.x, out.P, out.truth, out.nees, qs, err, L,
                       xtmp)
    return -1, 0
