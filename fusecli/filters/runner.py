"""The multi-rate, asynchronous event runner: a SensorLog through a generic filter.

All bound streams' stamps are merged into one event array (sorted by stamp, ties in binding
order, output-grid events last) in numpy; the compiled loop (``kf_loop`` / ``pf_loop``, in
the module ``codegen`` generates for the model set, over ``records``) then, per event,
predicts to the event's stamp with that event's own ``dt`` and applies the event: an input
sample (zero-order hold of u), a gated measurement update, or an output-only row. A step
longer than ``spec.max_dt`` is a gap (flagged, counted, split into sub-steps). NIS is
recorded per update and tested against ``χ²_{1−p}(m)`` for a binding's false-alarm
probability p; a failed test skips the update and flags the event. A non-finite state or a
covariance that is not positive definite raises ``NumericalError`` naming the event time and
the update that failed. The final ``FilterState`` can be passed back (``state=``) to resume
on later samples bit-identically.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np

from fusecli import progress
from fusecli.errors import ConfigError, ModelError, NumericalError
from fusecli.filters import codegen, loop, records, smoother
from fusecli.filters.process import METHODS, ROUTE_JACOBIAN, ROUTE_ZOH
from fusecli.filters.spec import FilterSpec, SensorBinding
from fusecli.log import SensorLog, Stream
from fusecli.models.base import MotionModel, SensorModel

Array = np.ndarray

#: largest state dimension the particle filter accepts
PF_MAX_STATES = 6


@dataclasses.dataclass(frozen=True)
class FilterState:
    """Everything needed to resume a run: time, x, P (or particles), held input, RNG."""

    t_ns: int
    x: Array
    P: Array
    u: Array
    particles: Array | None = None
    logw: Array | None = None  # particle log-weights, up to an additive constant
    rng: Array | None = None
    rejecting: Array | None = None  # per binding: start [ns] of its rejection run (NO_RUN)


@dataclasses.dataclass(frozen=True)
class FilterResult:
    """Output rows (x, P), per-event NIS and flags, NEES, counts, smoothed rows, final state."""

    t_ns: Array
    x: Array
    P: Array
    state_names: tuple[str, ...]
    error_names: tuple[str, ...]
    event_t_ns: Array
    event_stream: Array
    nis: Array
    flags: Array
    streams: tuple[str, ...]
    nees: Array | None
    counts: dict[str, dict[str, int]]
    gaps: Array
    final_state: FilterState
    x_smooth: Array | None = None
    P_smooth: Array | None = None
    ess: Array | None = None

    def nis_of(self, stream: str) -> tuple[Array, Array]:
        """(stamps, NIS) of the updates of one stream (rejected ones included)."""
        k = self.streams.index(stream)
        sel = (self.event_stream == k) & ((self.flags & (loop.UPDATED | loop.REJECTED)) > 0)
        return self.event_t_ns[sel], self.nis[sel]

    def rejected(self, stream: str) -> Array:
        """Per-update rejection flags of one stream."""
        k = self.streams.index(stream)
        sel = (self.event_stream == k) & ((self.flags & (loop.UPDATED | loop.REJECTED)) > 0)
        return (self.flags[sel] & loop.REJECTED) > 0

    def std(self) -> Array:
        """Standard deviations of the error state per output row."""
        d = self.P[:, :, 0] if self.P.shape[2] == 1 else np.einsum("nii->ni", self.P)
        return np.sqrt(np.maximum(d, 0.0))


def suitable(motion: MotionModel, kind: str) -> bool:
    """Whether a filter kind suits a motion model (the PF: low-dimensional, no quaternion)."""
    if kind == "pf":
        return motion.n <= PF_MAX_STATES and motion.quaternion_slice is None
    return True


def _error_names(motion: MotionModel, qs: int) -> tuple[str, ...]:
    names = list(motion.state_names)
    if qs >= 0:
        names[qs:qs + 4] = ["dtheta_x", "dtheta_y", "dtheta_z"]
    return tuple(names)


def _stream_columns(stream: Stream, cols: Sequence[str] | None, want: int, what: str) -> Array:
    if cols is None:
        v = stream.values
    else:
        try:
            v = np.stack([stream.column(c) for c in cols], axis=1)
        except KeyError as exc:
            raise ConfigError(str(exc.args[0]), where=what) from None
    if v.shape[1] != want:
        raise ConfigError(f"stream gives {v.shape[1]} values per sample, {what} needs {want}",
                          where=what, hint="select the components with 'columns'")
    return v


def _truth_rows(truth: Stream, motion: MotionModel, t_out: Array) -> Array:
    """Truth interpolated to the output stamps (NaN rows outside its span)."""
    v = truth.values
    if v.shape[1] != motion.n:
        v = _stream_columns(truth, motion.state_names, motion.n, "truth")
    tt = truth.t_ns.astype(np.float64)
    to = t_out.astype(np.float64)
    out = np.empty((t_out.shape[0], motion.n))
    for j in range(motion.n):
        out[:, j] = np.interp(to, tt, v[:, j])
    if motion.quaternion_slice is not None:
        s = motion.quaternion_slice
        out[:, s] /= np.linalg.norm(out[:, s], axis=1, keepdims=True)
    out[(to < tt[0]) | (to > tt[-1])] = np.nan
    return np.ascontiguousarray(out)


def run_filter(
    log: SensorLog,
    motion: MotionModel,
    bindings: Sequence[SensorBinding],
    spec: FilterSpec,
    x0: Array | None = None,
    P0: Array | None = None,
    truth: Stream | None = None,
    *,
    state: FilterState | None = None,
    t0_ns: int | None = None,
    filtered_cov: bool = True,
    chunk: int | None = None,
) -> FilterResult:
    """Run the filter of ``spec`` over the bound streams of ``log``; nothing is mutated.

    x0 (n,) and P0 (n_e × n_e, error-state covariance) hold at ``t0_ns`` (default: the first
    event). With ``state`` the run resumes from a previous ``final_state`` and uses only the
    events after its stamp. ``filtered_cov=False`` with the smoother keeps only the smoothed
    covariance rows (``P`` is then ``P_smooth``, one N × n_e² array less on a long log).
    The compiled loop runs in chunks (``loop.run_chunked``; ``chunk`` events each, default
    adapted to a quarter second) reporting to ``fusecli.progress``: the result is the same
    for any chunking, bit for bit.
    """
    kind = spec.type
    if not suitable(motion, kind):
        raise ModelError(f"the particle filter is for models with at most {PF_MAX_STATES} "
                         f"states and no quaternion; '{motion.name}' has {motion.n}",
                         hint="use filter.type: ekf or ukf")
    n = motion.n
    nu = len(motion.input_names)
    if len(motion.noise_psd) != len(motion.noise_names):  # the loops size B_w by the PSDs
        raise ModelError(f"'{motion.name}' has {len(motion.noise_psd)} noise PSDs for "
                         f"{len(motion.noise_names)} noises ({', '.join(motion.noise_names)})",
                         hint="give one value per noise in model.params.noise")
    has_q = motion.quaternion_slice is not None
    mult = has_q and spec.attitude == "multiplicative" and kind != "pf"
    qs = motion.quaternion_slice.start if mult else -1
    ne = n - 1 if mult else n
    qn = -1
    virtual: SensorModel | None = None
    if has_q and not mult and kind != "pf":
        if getattr(motion.params, "norm", "projection") == "virtual_measurement":
            virtual = motion.norm_sensor()  # type: ignore[attr-defined]
        else:
            qn = motion.quaternion_slice.start

    # ---------------------------------------------------------------- bindings → arrays
    nb = len(bindings)
    sensors: list[SensorModel | None] = []
    t_list, s_list, y_list = [], [], []
    kmax = max(1, nu)
    for b in bindings:
        if b.role == "measurement":
            sensors.append(b.sensor.bind(motion.state_names))  # type: ignore[union-attr]
        else:
            sensors.append(None)
    if virtual is not None:
        sensors.append(virtual)
    mlen = np.zeros(len(sensors), dtype=np.int64)
    for k, s in enumerate(sensors):
        if s is not None:
            mlen[k] = len(s.meas_names)
    mmax = int(max(1, mlen.max(initial=1)))
    kmax = max(kmax, mmax)
    in_map = -np.ones((len(sensors), kmax), dtype=np.int64)
    role = np.zeros(len(sensors), dtype=np.int64)
    thr = np.zeros(len(sensors))
    gto = np.zeros(len(sensors), dtype=np.int64)
    u0 = np.zeros(nu)
    for k, b in enumerate(bindings):
        stream = log[b.stream]
        where = f"sensors.{b.stream}"
        if b.role == "input":
            names = b.inputs or motion.input_names
            bad = [v for v in names if v not in motion.input_names]
            if bad:
                raise ConfigError(f"'{motion.name}' has no input {bad[0]!r} "
                                  f"(inputs: {', '.join(motion.input_names) or 'none'})",
                                  where=where)
            vals = _stream_columns(stream, b.columns, len(names), where)
            role[k] = 1
            for c, name in enumerate(names):
                in_map[k, c] = motion.input_names.index(name)
                if len(vals):
                    u0[motion.input_names.index(name)] = vals[0, c]
        else:
            vals = _stream_columns(stream, b.columns, int(mlen[k]), where)
            if b.gate is not None:
                from scipy.special import chdtri  # χ² isf (scipy.stats: ~0.7 s of import)

                thr[k] = float(chdtri(int(mlen[k]), b.gate))
                if b.gate_timeout is not None and b.gate_timeout < 9e9:  # longer: never
                    gto[k] = max(1, round(b.gate_timeout * 1e9))
        y = np.zeros((len(stream), kmax))
        y[:, : vals.shape[1]] = vals
        t_list.append(stream.t_ns)
        s_list.append(np.full(len(stream), k, dtype=np.int64))
        y_list.append(y)
    ev_t = np.concatenate(t_list) if t_list else np.zeros(0, dtype=np.int64)
    ev_s = np.concatenate(s_list) if s_list else np.zeros(0, dtype=np.int64)
    ev_y = np.concatenate(y_list) if y_list else np.zeros((0, kmax))
    del t_list, s_list, y_list  # long logs: every event array counts (issue 13)
    if state is not None:
        keep = ev_t > state.t_ns
        ev_t, ev_s, ev_y = ev_t[keep], ev_s[keep], ev_y[keep]
    if ev_t.size == 0:
        raise ConfigError("no samples to filter in the bound streams", where="sensors")
    if state is not None:
        t_start = int(state.t_ns)
    else:
        t_start = int(ev_t.min()) if t0_ns is None else int(t0_ns)
    if spec.output_rate is not None:
        step = 1e9 / spec.output_rate
        # rows from the start on (a resumed run's start is the previous run's last row)
        first = 1 if state is not None else 0
        t_grid = (t_start + np.arange(first, int((ev_t.max() - t_start) / step) + 1) * step)
        t_grid = np.round(t_grid).astype(np.int64)
        ev_t = np.concatenate([ev_t, t_grid])
        ev_s = np.concatenate([ev_s, np.full(t_grid.size, -1, dtype=np.int64)])
        ev_y = np.concatenate([ev_y, np.zeros((t_grid.size, kmax))])
    order_key = np.where(ev_s < 0, nb + 1, ev_s)
    order = np.lexsort((order_key, ev_t))
    ev_t = np.ascontiguousarray(ev_t[order])
    ev_s = np.ascontiguousarray(ev_s[order])
    ev_y = np.ascontiguousarray(ev_y[order])
    del order, order_key
    n_ev = ev_t.size
    if spec.output_rate is None:
        # a row per distinct stamp, after every event at that stamp (acc and gyro samples at
        # the same time give one row, not two with equal times)
        last = np.ones(n_ev, dtype=bool)
        last[:-1] = ev_t[1:] != ev_t[:-1]
        ev_out = np.full(n_ev, -1, dtype=np.int64)
        ev_out[last] = np.arange(int(last.sum()))
    else:
        ev_out = np.full(n_ev, -1, dtype=np.int64)
        grid = ev_s < 0
        ev_out[grid] = np.arange(int(grid.sum()))
    n_out = int((ev_out >= 0).sum())
    t_out = ev_t[ev_out >= 0]

    # ---------------------------------------------------------------- sensor params
    li = max([len(s.idx) for s in sensors if s is not None] + [1])
    lp = max([len(s.p) for s in sensors if s is not None] + [1])
    sidx = np.zeros((len(sensors), li), dtype=np.int64)
    sp = np.zeros((len(sensors), lp))
    R = np.zeros((len(sensors), mmax, mmax))
    sens_kern = []
    for k, s in enumerate(sensors):
        if s is None:
            continue
        sidx[k, : len(s.idx)] = s.idx
        sp[k, : len(s.p)] = s.p
        m = int(mlen[k])
        R[k, :m, :m] = s.R
        sens_kern.append((s.kernels.h, s.kernels.H))
    mk = motion.kernels
    mkern = (mk.f, mk.jac, mk.A, mk.Bw)
    mslots, sslots = codegen.slots(mkern, sens_kern)
    mod = codegen.load(codegen.source(kind, mslots, sslots))
    motion_slot = [[codegen._key(f) for f in ms] for ms in mslots].index(
        [codegen._key(f) for f in mkern])
    skeys = [[codegen._key(f) for f in ss] for ss in sslots]
    sensor_slot = -np.ones(len(sensors), dtype=np.int64)
    n_idx = np.zeros(len(sensors), dtype=np.int64)
    n_par = np.zeros(len(sensors), dtype=np.int64)
    for k, s in enumerate(sensors):
        if s is not None:
            sensor_slot[k] = skeys.index([codegen._key(s.kernels.h),
                                          codegen._key(s.kernels.H)])
            n_idx[k], n_par[k] = len(s.idx), len(s.p)
    route = (ROUTE_ZOH if motion.params.route == "discretized_linearization"
             else ROUTE_JACOBIAN)
    qmeth = METHODS[motion.params.noise_discretization]

    # ---------------------------------------------------------------- state
    if state is not None:
        x = np.array(state.x, dtype=np.float64)
        P = np.array(state.P, dtype=np.float64)
        u = np.array(state.u, dtype=np.float64)
    else:
        if x0 is None or P0 is None:
            raise ConfigError("x0 and P0 (or a saved state) are needed", where="filter")
        x = np.array(x0, dtype=np.float64).reshape(n)
        P = np.array(P0, dtype=np.float64).reshape(ne, ne)
        u = u0
        if has_q:
            sl = motion.quaternion_slice
            x[sl] /= np.linalg.norm(x[sl])
    t_last = np.array([t_start], dtype=np.int64)
    rej = np.full(len(sensors), loop.NO_RUN, dtype=np.int64)
    if state is not None and state.rejecting is not None and len(state.rejecting) == len(rej):
        rej[:] = state.rejecting
    smooth = spec.smoother == "rts"
    full = spec.covariance == "full"
    alpha, beta, kappa = spec.ukf.effective()
    cfg = records.Settings(
        quat=int(qs), quat_normalize=int(qn),
        virtual_sensor=len(sensors) - 1 if virtual is not None else -1,
        full_cov=bool(full), smooth=bool(smooth),
        max_dt=float(spec.max_dt), sub_dt=float(spec.sub_dt or spec.max_dt),
        ess_threshold=float(spec.pf.ess_threshold), resampling=int(_resampling_code(spec)),
        ukf_alpha=float(alpha), ukf_beta=float(beta), ukf_kappa=float(kappa))
    model = records.Motion(
        slot=int(motion_slot), p=np.ascontiguousarray(motion.p, dtype=np.float64),
        noise_psd=np.ascontiguousarray(motion.noise_psd, dtype=np.float64),
        noise_method=int(qmeth), route=int(route))
    sens = records.Bindings(slot=sensor_slot, role=role, input_map=in_map, m=mlen,
                            n_idx=n_idx, n_par=n_par, idx=sidx, par=sp, R=R,
                            nis_threshold=thr, gate_timeout_ns=gto)
    events = records.Events(t=ev_t, stream=ev_s, y=ev_y, out=ev_out)
    out_x = np.zeros((n_out, n))
    out_P = np.zeros((n_out, ne, ne if full else 1))
    ev_nis = np.full(n_ev, np.nan)
    ev_flag = np.zeros(n_ev, dtype=np.int64)
    truth_rows = _truth_rows(truth, motion, t_out) if truth is not None else np.zeros((0, n))
    out_nees = np.full(n_out, np.nan)
    ess = None
    if kind == "pf":
        X, logw, rng = _pf_state(state, x, P, spec)
        ess = np.full(n_ev, np.nan)
        outs = records.Outputs(out_x, out_P, ev_nis, ev_flag, truth_rows, out_nees, ess)
        pf_state = records.PfState(X, logw, u, t_last, rej, rng)

        def pf(a: int, b: int) -> tuple[int, int]:
            return mod.run(events, a, b, pf_state, model, sens, cfg, outs)

        with progress.task("filtering (pf)", total=n_ev, unit="sample") as bar:
            err_e, code = loop.run_chunked(pf, 0, n_ev, bar.update, chunk)
        wn = np.exp(logw)
        wn /= wn.sum()  # the loop keeps log-weights up to a constant (maximum 0)
        xm = X.T @ wn
        d = X - xm
        final = FilterState(int(t_last[0]), xm, (d.T * wn) @ d, u.copy(), X.copy(),
                            logw.copy(), rng.copy(), rej.copy())
    else:
        outs = records.Outputs(out_x, out_P, ev_nis, ev_flag, truth_rows, out_nees,
                               np.zeros(0))

        def kf(c0: int, c1: int, kst: records.KfState, tape: smoother.Tape,
               seg0: int) -> tuple[int, int]:
            # events c0 … c1−1; the tape's row 0 is event seg0 (its segment's first), so the
            # chunk's rows start at c0 − seg0
            rows = records.Tape(*(arr[c0 - seg0:] for arr in tape.arrays()))
            return mod.run(events, c0, c1, kst, model, sens, cfg, outs, rows)

        tape = smoother.Tape(0, n, ne)
        bounds = [0, n_ev]
        if smooth:
            per_ck = 8 * (x.size + P.size + u.size + rej.size + 1)
            seg = smoother.segment_length(n_ev, smoother.bytes_per_event(n, ne), per_ck,
                                          int(spec.memory_budget))
            bounds = [*range(0, n_ev, seg), n_ev]
            tape = smoother.Tape(seg, n, ne)
        checkpoints = []
        err_e, code = -1, 0
        with progress.task("filtering", total=n_ev, unit="sample") as bar:
            for a, b in itertools.pairwise(bounds):
                if smooth:
                    checkpoints.append((x.copy(), P.copy(), u.copy(), t_last.copy(),
                                        rej.copy()))
                kst = records.KfState(x, P, u, t_last, rej)
                err_e, code = loop.run_chunked(
                    lambda c0, c1, a=a, kst=kst: kf(c0, c1, kst, tape, a),
                    a, b, bar.update, chunk)
                if err_e >= 0:
                    break
        final = FilterState(int(t_last[0]), x.copy(), P.copy(), u.copy(), rejecting=rej.copy())
    names = tuple(b.stream for b in bindings) + (("quaternion_norm",) if virtual else ())
    if err_e >= 0:
        s = int(ev_s[err_e])
        what = "time update" if code == loop.ERR_PREDICT else (
            f"update of {names[s]!r}" if s >= 0 else "output")
        raise NumericalError(
            f"{loop.ERR_MESSAGES[int(code)]} at t = {ev_t[err_e] * 1e-9:.9f} s "
            f"(event {err_e}, last update: {what})",
            hint="check the noise parameters, the initial covariance and the units of the log")
    x_s = P_s = None
    if smooth:
        # the backward pass, last segment first; earlier segments filtered again from their
        # checkpoint (on copies: the outputs they rewrite are the same, bit for bit)
        # (without filtered_cov the smoothed rows overwrite the filtered ones: a segment's
        # re-run rewrites only its own rows, before they are smoothed)
        x_s = np.zeros((n_out, n))
        P_s = np.zeros((n_out, ne, ne if full else 1)) if filtered_cov else out_P
        with progress.task("smoothing", total=n_ev, unit="sample") as bar:
            for j in range(len(checkpoints) - 1, -1, -1):
                a, b = bounds[j], bounds[j + 1]
                if j < len(checkpoints) - 1:
                    kst = records.KfState(*(c.copy() for c in checkpoints[j]))
                    loop.run_chunked(lambda c0, c1, a=a, kst=kst: kf(c0, c1, kst, tape, a),
                                     a, b, None, chunk)
                tape.smooth(a, b - a, qs, ev_out, x_s, P_s, report=bar.update, chunk=chunk)
    counts: dict[str, dict[str, int]] = {}
    for k, b in enumerate(bindings):
        fl = ev_flag[ev_s == k]
        counts[b.stream] = {
            "samples": int(fl.size),
            "updates": int(((fl & loop.UPDATED) > 0).sum()),
            "rejected": int(((fl & loop.REJECTED) > 0).sum()),
            "forced": int(((fl & loop.FORCED) > 0).sum()),
        }
    gap_mask = (ev_flag & loop.GAP) > 0
    counts["all"] = {"events": n_ev, "gaps": int(gap_mask.sum()),
                     "resampled": int(((ev_flag & loop.RESAMPLED) > 0).sum())}
    return FilterResult(
        t_ns=t_out, x=out_x, P=out_P, state_names=motion.state_names,
        error_names=_error_names(motion, qs), event_t_ns=ev_t, event_stream=ev_s, nis=ev_nis,
        flags=ev_flag, streams=names, nees=out_nees if truth is not None else None,
        counts=counts, gaps=ev_t[gap_mask], final_state=final, x_smooth=x_s, P_smooth=P_s,
        ess=ess)


def _resampling_code(spec: FilterSpec) -> int:
    from fusecli.filters.pf import RESAMPLING

    return RESAMPLING[spec.pf.resampling]


def _pf_state(state: FilterState | None, x: Array, P: Array,
              spec: FilterSpec) -> tuple[Array, Array, Array]:
    """Particles, log-weights and RNG state: from a saved state or drawn from N(x0, P0)."""
    if state is not None and state.particles is not None:
        return (np.array(state.particles, dtype=np.float64),
                np.array(state.logw, dtype=np.float64),
                np.array(state.rng, dtype=np.uint64))
    npart = int(spec.pf.n_particles)
    rng = np.array([(int(spec.pf.seed) * 0x2545F4914F6CDD1D + 1) % 2**64], dtype=np.uint64)
    g = np.random.default_rng(int(spec.pf.seed))
    L = np.linalg.cholesky(P + 1e-300 * np.eye(P.shape[0]))
    X = x + g.standard_normal((npart, x.size)) @ L.T
    return np.ascontiguousarray(X), np.full(npart, -np.log(npart)), rng
