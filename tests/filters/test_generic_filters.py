"""Generic EKF / UKF / PF, RTS smoother and the event runner over the model registry.

The generated kernel modules use the registry scope (one compiled module per filter type for
every model), so the whole file compiles three modules once; later sessions load them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from fusecli.errors import ConfigError, ModelError, NumericalError
from fusecli.filters import codegen, testing
from fusecli.filters.process import METHODS, discrete_q
from fusecli.filters.runner import run_filter, suitable
from fusecli.filters.spec import FilterSpec, PFParams, SensorBinding, UKFParams
from fusecli.models.registry import MODELS, create_model

codegen.set_scope("registry")

RATE = 20.0


# ------------------------------------------------------------------------------ scenarios
def _scenario(name: str, noise: float | None = None):
    """(motion, x0, input fn of t, [(stream, sensor, role)]) for a registry motion model."""
    kw = {} if noise is None else {"noise": noise}
    if name == "kinematic":
        m = create_model(name, {"dim": 2, "order": 2, **kw})
        return m, np.array([0.0, 0.0, 1.0, 0.5]), None, [("gnss", "gnss_position", {"dim": 2})]
    if name == "yaw":
        m = create_model(name, {"order": 2, **kw})
        return m, np.array([0.1, 0.2]), None, [("yr", "wheel_virtual_yaw_rate", {})]
    if name == "euler":
        m = create_model(name, kw)
        return m, np.array([0.1, -0.2, 0.3]), lambda t: np.array([0.1, 0.2, -0.1]), []
    if name == "quaternion":
        m = create_model(name, kw)
        return (m, np.array([1.0, 0.1, -0.1, 0.2]) / np.sqrt(1.06),
                lambda t: np.array([0.3 * np.sin(t), 0.2, -0.1]),
                [("acc", "accelerometer", {"std": 0.1}), ("mag", "magnetometer", {"std": 1.0})])
    if name == "quaternion_double_integrated":
        m = create_model(name, kw)
        return (m, np.array([1.0, 0.0, 0.0, 0.0, 0.2, -0.1, 0.3]), None,
                [("acc", "accelerometer", {"std": 0.1}), ("gyr", "gyroscope", {})])
    if name == "rigid_body":
        m = create_model(name, kw)
        x0 = np.zeros(22)
        x0[3:6] = [1.0, 0.5, 0.0]
        x0[9] = 1.0
        x0[13:16] = [0.1, -0.2, 0.3]
        return m, x0, None, [("acc", "accelerometer", {"std": 0.1}), ("gyr", "gyroscope", {}),
                             ("gnss", "gnss_position", {"dim": 3})]
    if name == "ct_cartesian":
        m = create_model(name, kw)
        return (m, np.array([0.0, 0.0, 10.0, 0.0, 0.1]), None,
                [("gnss", "gnss_position", {"dim": 2}), ("speed", "wheel_virtual_speed", {})])
    if name == "ct_polar":
        m = create_model(name, kw)
        return (m, np.array([0.0, 0.0, 10.0, 0.3, 0.1]), None,
                [("gnss", "gnss_position", {"dim": 2}), ("yr", "wheel_virtual_yaw_rate", {})])
    if name == "ct_body":
        m = create_model(name, kw)
        return m, np.array([0.0, 0.01]), lambda t: np.array([10.0]), [("curv", "curvature", {})]
    if name == "odometry":
        m = create_model(name, kw)
        return (m, np.array([0.0, 0.0, 0.2]), lambda t: np.array([5.0, 0.1 * np.cos(t)]),
                [("gnss", "gnss_position", {"dim": 2})])
    # any other registry model: its default state, unit inputs, every sensor that binds
    m = create_model(name, kw)
    sens = []
    for sname, spec in MODELS.items():
        if spec.kind != "sensor" or sname == "quaternion_norm":
            continue
        try:
            spec.default().bind(m.state_names)
        except ModelError:
            continue
        sens.append((sname, sname, {}))
    nu = len(m.input_names)
    return m, m.default_state(), (lambda t: 0.1 * np.ones(nu)) if nu else None, sens


def _simulate(name: str, n: int = 60, seed: int = 0, noise: bool = True,
              model_noise: float | None = None, jitter: float = 0.2):
    """A log with truth for one scenario: input stream 'u' (if any) and its sensors."""
    motion, x0, ufn, sensors = _scenario(name, model_noise)
    t = testing.jittered_stamps(n, RATE, jitter, seed=seed)
    U = None if ufn is None else np.array([ufn(ti * 1e-9) for ti in t])
    X = testing.simulate_states(motion, x0, t, U, seed=seed + 1, noise=noise)
    streams, bindings = {}, []
    if U is not None:
        streams["u"] = (t, U)
        bindings.append(SensorBinding("u", role="input"))
    for k, (stream, sname, params) in enumerate(sensors):
        sensor = create_model(sname, params)
        Y = testing.measure(sensor.bind(motion.state_names), X, seed=seed + 10 + k, noise=noise)
        streams[stream] = (t, Y)
        bindings.append(SensorBinding(stream, sensor=sensor))
    return motion, testing.make_log(streams), bindings, X, t


def _P0(motion, spec: FilterSpec, scale: float) -> np.ndarray:
    mult = motion.quaternion_slice is not None and spec.attitude == "multiplicative" \
        and spec.type != "pf"
    return scale * np.eye(motion.n - 1 if mult else motion.n)


MOTION_NAMES = [n for n, s in MODELS.items() if s.kind == "motion"]


# ------------------------------------------------------------------------------ registry
@pytest.mark.parametrize("name", MOTION_NAMES)
def test_every_filter_runs_every_registry_model_noiseless(name: str) -> None:
    """Noiseless simulation started at the truth → error ≈ 0 for EKF, UKF and (suitable) PF."""
    motion, log, bindings, X, t = _simulate(name, noise=False, model_noise=1e-6)
    for kind in ("ekf", "ukf", "pf"):
        spec = FilterSpec(type=kind, pf=PFParams(n_particles=200, seed=3))
        if not suitable(motion, kind):
            with pytest.raises(ModelError):
                run_filter(log, motion, bindings, spec, X[0], _P0(motion, spec, 1e-12))
            continue
        res = run_filter(log, motion, bindings, spec, X[0], _P0(motion, spec, 1e-12))
        idx = np.searchsorted(t, res.t_ns)
        assert np.array_equal(t[idx], res.t_ns) and res.x.shape[1] == motion.n
        # EKF: exact (innovations stay 0); UKF/PF: second-order mean terms of the spread
        tol = {"ekf": 1e-6, "ukf": 1e-3, "pf": 1e-2}[kind]
        assert np.max(np.abs(res.x - X[idx])) < tol, (name, kind)
        assert np.all(np.isfinite(res.P))


# ------------------------------------------------------------------------------ linear
def _kf_reference(motion, sensor, t, Y, x0, P0):
    """A plain numpy Kalman filter with the model's F, Q and the sensor's H."""
    x, P = x0.copy(), P0.copy()
    H = sensor.H(x0)
    R = sensor.R
    out = [x.copy()]
    for k in range(1, len(t)):
        T = (t[k] - t[k - 1]) * 1e-9
        F, _ = motion.jacobians(x, None, T)
        x = F @ x
        P = F @ P @ F.T + motion.Q(T)
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (Y[k] - H @ x)
        P = (np.eye(len(x)) - K @ H) @ P
        out.append(x.copy())
    return np.array(out), P


@pytest.mark.parametrize("route", ["linearized_discretization", "discretized_linearization"])
def test_kf_equals_ekf_equals_ukf_on_a_linear_model(route: str) -> None:
    """Same numbers to 1e-9 on a constant-velocity model with position measurements."""
    motion = create_model("kinematic", {"dim": 2, "order": 2, "noise": 0.3, "route": route})
    sensor = create_model("gnss_position", {"dim": 2, "std": 1.5})
    t = testing.jittered_stamps(80, 10.0, 0.3, seed=5)
    X = testing.simulate_states(motion, np.array([0, 0, 1.0, -1.0]), t, seed=6)
    Y = testing.measure(sensor.bind(motion.state_names), X, seed=7)
    # the first sample initialises: drop its update by starting one sample before
    log = testing.make_log({"gnss": (t[1:], Y[1:])})
    x0, P0 = X[0] + 0.5, np.diag([4.0, 4.0, 1.0, 1.0])
    ref, P_ref = _kf_reference(motion, sensor.bind(motion.state_names), t, Y, x0, P0)
    b = [SensorBinding("gnss", sensor=sensor)]
    for spec in (FilterSpec(type="ekf", covariance="full"),
                 FilterSpec(type="ukf", covariance="full"),
                 FilterSpec(type="ukf", ukf=UKFParams(cubature=True), covariance="full"),
                 FilterSpec(type="ukf", ukf=UKFParams(alpha=0.5, beta=2.0, kappa=1.0),
                            covariance="full")):
        res = run_filter(log, motion, b, spec, x0, P0, t0_ns=int(t[0]))
        np.testing.assert_allclose(res.x, ref[1:], atol=1e-9, rtol=0)
        np.testing.assert_allclose(res.P[-1], P_ref, atol=1e-9, rtol=0)


def test_compiled_process_noise_matches_model_Q() -> None:
    """The loop's Q̄ (series + doubling for Van Loan, TQ, TGQGT) equals MotionModel.Q."""
    rng = np.random.default_rng(0)
    for name in ("ct_cartesian", "quaternion_double_integrated", "rigid_body", "odometry"):
        for method in ("van_loan", "TQ", "TGQGT"):
            m = create_model(name, {"noise_discretization": method, "noise": 0.7})
            x = m.default_state() + 0.1 * rng.standard_normal(m.n)
            x = m.normalize(x)
            u = np.ones(len(m.input_names))
            for T in (0.01, 0.5, 7.0):
                A, Bw = m.A(x, u), m.Bw(x, u)
                F, _ = m.jacobians(x, u, T)
                out, W1, W2 = np.zeros((m.n, m.n)), np.zeros((m.n, m.n)), np.zeros((m.n, m.n))
                discrete_q(METHODS[method], A, Bw, F, m.noise_psd, T, out, W1, W2)
                ref = m.Q(T, x, u)
                np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())



def test_process_noise_reuse_and_block_partition_follow_the_model() -> None:
    """Q̄ is reused only for a repeated (A, B_w, T); a new coupling rebuilds the blocks."""
    from fusecli.filters.process import discrete_q_ws, q_work
    from fusecli.models.sampling import van_loan

    m = create_model("rigid_body", {"noise": 0.7})
    x = m.normalize(m.default_state() + 0.1)
    u = np.zeros(0)
    n = m.n
    ws, iws, st = q_work(n)
    out, W1, W2 = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    qw = np.ascontiguousarray(m.noise_psd, dtype=np.float64)
    A, Bw = m.A(x, u), m.Bw(x, u)
    A2 = A.copy()
    A2[0, 9] = 0.3  # couples a kinematic block with the attitude block
    for Am, T in ((A, 0.01), (A, 0.01), (A, 0.02), (A2, 0.02), (A2, 0.02), (A, 0.02)):
        discrete_q_ws(2, Am, Bw, Am, qw, T, out, W1, W2, ws, iws, st)
        ref = van_loan(Am, Bw, np.diag(qw), T)[1]
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_process_noise_after_a_method_switch_on_the_same_work() -> None:
    """TQ / TGQGT calls between Van Loan calls on one work set leave no stale cache."""
    from fusecli.filters.process import discrete_q_ws, q_work
    from fusecli.models.sampling import van_loan

    m = create_model("rigid_body", {"noise": 0.7})
    x = m.normalize(m.default_state() + 0.1)
    u = np.zeros(0)
    n = m.n
    A, Bw = m.A(x, u), m.Bw(x, u)
    F = m.jacobians(x, u, 0.01)[0]
    qw = np.ascontiguousarray(m.noise_psd, dtype=np.float64)
    ws, iws, st = q_work(n, Bw.shape[1])
    out, W1, W2 = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for method, T in ((2, 0.01), (2, 0.01), (0, 0.01), (2, 0.01), (1, 0.01), (2, 0.02)):
        discrete_q_ws(method, A, Bw, F, qw, T, out, W1, W2, ws, iws, st)
        if method == 2:
            ref = van_loan(A, Bw, np.diag(qw), T)[1]
            np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def _into(fn, suffix: str):
    import importlib

    py = getattr(fn, "py_func", fn)
    return getattr(importlib.import_module(py.__module__), py.__name__ + suffix, None)


def test_in_place_kernels_equal_the_allocating_ones() -> None:
    """Every ``*_into`` / ``*_F_into`` variant the generated loops call gives the same result."""
    rng = np.random.default_rng(1)
    checked = 0
    motions = []
    for spec in MODELS.values():
        if spec.kind != "motion":
            continue
        try:
            m = spec.default()
        except Exception:
            continue
        motions.append(m)
        k = m.kernels
        for _ in range(3):
            x = m.normalize(m.default_state() + 0.3 * rng.standard_normal(m.n))
            u = rng.standard_normal(len(m.input_names))
            w = 0.1 * rng.standard_normal(len(m.noise_names)) * rng.integers(0, 2)
            T = float(rng.uniform(0.001, 0.3))
            cases = ((k.f, "_into", (x, u, w, T, m.p)), (k.jac, "_F_into", (x, u, T, m.p)),
                     (k.A, "_into", (x, u, m.p)), (k.Bw, "_into", (x, u, m.p)))
            for fn, suf, args in cases:
                g = _into(fn, suf)
                if g is not None:
                    r = fn(*args)
                    r = r[0] if suf == "_F_into" else r
                    out = np.full(r.shape, np.nan)
                    g(*args, out)
                    np.testing.assert_allclose(out, r, rtol=1e-13, atol=1e-13)
                    checked += 1
            g = _into(k.f, "_rows_into")
            if g is not None:
                Xr = np.array([m.normalize(x + 0.3 * rng.standard_normal(m.n)) for _ in range(4)])
                out = np.full(Xr.shape, np.nan)
                g(Xr, u, w, T, m.p, out)
                ref = np.array([k.f(xr, u, w, T, m.p) for xr in Xr])
                np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-12)
                checked += 1
    for spec in MODELS.values():
        if spec.kind == "motion":
            continue
        try:
            s = spec.default()
        except Exception:
            continue
        for m in motions:
            try:
                b = s.bind(m.state_names)
            except Exception:
                continue
            x = m.normalize(m.default_state() + 0.3 * rng.standard_normal(m.n))
            for fn in (s.kernels.h, s.kernels.H):
                g = _into(fn, "_into")
                if g is not None:
                    r = fn(x, b.idx, b.p)
                    out = np.full(r.shape, np.nan)
                    g(x, b.idx, b.p, out)
                    np.testing.assert_allclose(out, r, rtol=1e-12, atol=1e-12)
                    checked += 1
    assert checked >= 20


# ------------------------------------------------------------------------------ consistency
def _bounds(dof: int, runs: int) -> tuple[float, float]:
    return chi2.ppf(0.025, dof * runs) / runs, chi2.ppf(0.975, dof * runs) / runs


MC_CASES = [
    ("kinematic", "ekf", 0.5), ("ct_cartesian", "ekf", 0.002), ("ct_polar", "ekf", 0.05),
    ("odometry", "ekf", 0.01), ("quaternion", "ekf", 1e-3), ("ct_polar", "ukf", 0.05),
    ("quaternion", "ukf", 1e-3),
]


@pytest.mark.parametrize(("name", "kind", "q"), MC_CASES)
def test_monte_carlo_nees_and_nis_inside_chi2_bounds(name: str, kind: str, q: float) -> None:
    """Average NEES and NIS over 50 seeded runs lie inside the two-sided 95 % χ² bounds."""
    runs = 50
    nees, nis, dof_x, dof_y = [], [], 0, 0
    for r in range(runs):
        motion, log, bindings, X, t = _simulate(name, n=40, seed=100 * r, model_noise=q)
        spec = FilterSpec(type=kind)
        P0 = _P0(motion, spec, 1e-4)
        # the initial error is drawn from P0 so the first NEES values are consistent too
        rng = np.random.default_rng(r)
        x0 = np.empty(motion.n)
        from fusecli.filters.manifold import boxplus

        qs = motion.quaternion_slice.start if motion.quaternion_slice is not None else -1
        boxplus(X[0], 1e-2 * rng.standard_normal(P0.shape[0]), qs, x0)
        res = run_filter(log, motion, bindings, spec, x0, P0,
                         truth=testing.truth_stream(motion, t, X))
        nees.append(res.nees)
        dof_x = P0.shape[0]
        meas = [b for b in bindings if b.role == "measurement"]
        _tt, v = res.nis_of(meas[0].stream)
        nis.append(v)
        dof_y = len(meas[0].sensor.meas_names)
    anees = np.mean(np.array(nees), axis=0).mean()
    anis = np.mean(np.array(nis), axis=0).mean()
    lo, hi = _bounds(dof_x, runs)
    assert lo < anees < hi, (name, kind, anees, lo, hi)
    lo, hi = _bounds(dof_y, runs)
    assert lo < anis < hi, (name, kind, anis, lo, hi)


# ------------------------------------------------------------------------------ smoother
@pytest.mark.parametrize(("name", "kind"), [("kinematic", "ekf"), ("ct_polar", "ekf"),
                                            ("ct_polar", "ukf"), ("quaternion", "ekf")])
def test_rts_smoother_rmse_below_filter_rmse(name: str, kind: str) -> None:
    """On simulated data the smoothed RMSE is strictly below the filtered RMSE."""
    motion, log, bindings, X, _t = _simulate(name, n=200, seed=42, model_noise=0.05)
    spec = FilterSpec(type=kind, smoother="rts")
    res = run_filter(log, motion, bindings, spec, X[0], _P0(motion, spec, 1e-2))
    qs = motion.quaternion_slice.start if motion.quaternion_slice is not None and \
        spec.attitude == "multiplicative" else -1
    from fusecli.filters.manifold import boxminus

    def rmse(est: np.ndarray) -> float:
        e = np.zeros((len(X), res.P.shape[1]))
        for k in range(len(X)):
            boxminus(est[k], X[k], qs, e[k])
        return float(np.sqrt(np.mean(e**2)))

    assert res.x_smooth is not None
    assert rmse(res.x_smooth) < rmse(res.x)
    assert np.all(res.P_smooth[:, :, 0] <= res.P[:, :, 0] + 1e-12)


# ------------------------------------------------------------------------------ PF
def test_pf_converges_to_ekf_as_particles_grow() -> None:
    """On a near-linear case the PF mean approaches the EKF mean as N grows."""
    motion, log, bindings, X, _t = _simulate("kinematic", n=60, seed=9, model_noise=0.5)
    P0 = np.eye(4) * 0.1
    ekf = run_filter(log, motion, bindings, FilterSpec(type="ekf"), X[0], P0)
    errs = []
    for npart in (100, 5000):
        e = []
        for seed in range(3):
            spec = FilterSpec(type="pf", pf=PFParams(n_particles=npart, seed=seed))
            pf = run_filter(log, motion, bindings, spec, X[0], P0)
            e.append(np.sqrt(np.mean((pf.x - ekf.x) ** 2)))
        errs.append(np.mean(e))
    assert errs[1] < 0.5 * errs[0]


@pytest.mark.parametrize("method", ["systematic", "stratified", "residual", "multinomial"])
def test_pf_resampling_schemes_are_seeded_and_reproducible(method: str) -> None:
    """Each scheme tracks the truth, resamples on ESS, and repeats bit-identically per seed."""
    motion, log, bindings, X, t = _simulate("odometry", n=80, seed=4, model_noise=0.01)
    spec = FilterSpec(type="pf", pf=PFParams(n_particles=500, resampling=method, seed=11))
    a = run_filter(log, motion, bindings, spec, X[0], np.eye(3) * 0.01)
    b = run_filter(log, motion, bindings, spec, X[0], np.eye(3) * 0.01)
    assert np.array_equal(a.x, b.x)
    assert a.counts["all"]["resampled"] > 0
    Xa = X[np.searchsorted(t, a.t_ns)]
    assert np.sqrt(np.mean((a.x[:, :2] - Xa[:, :2]) ** 2)) < 3.0


# ------------------------------------------------------------------------------ runner
@pytest.mark.parametrize("kind", ["ekf", "ukf", "pf"])
def test_save_and_restore_is_bit_identical(kind: str) -> None:
    """200 samples in one go = 100 + saved state restored into a fresh run + 100."""
    motion, log, bindings, X, _t = _simulate("odometry", n=200, seed=2, model_noise=0.01)
    spec = FilterSpec(type=kind, pf=PFParams(n_particles=300, seed=1))
    P0 = np.eye(3) * 0.01
    full = run_filter(log, motion, bindings, spec, X[0], P0)
    first = testing.make_log({k: (log[k].t_ns[:100], log[k].values[:100]) for k in log})
    second = testing.make_log({k: (log[k].t_ns[100:], log[k].values[100:]) for k in log})
    a = run_filter(first, motion, bindings, spec, X[0], P0)
    b = run_filter(second, motion, bindings, spec, state=a.final_state)
    assert np.array_equal(np.vstack([a.x, b.x]), full.x)
    assert np.array_equal(np.vstack([a.P, b.P]), full.P)


def test_irregular_multi_rate_streams_and_gaps() -> None:
    """Two rates with jitter, a 3 s hole: the gap is flagged, P grows, nothing is NaN."""
    motion = create_model("kinematic", {"dim": 2, "order": 2, "noise": 0.2})
    t_fast = testing.jittered_stamps(300, 50.0, 0.3, seed=1)
    t_fast = np.concatenate([t_fast[:150], t_fast[150:] + 3_000_000_000])
    X = testing.simulate_states(motion, np.array([0, 0, 1.0, 0.0]), t_fast, seed=2)
    g = create_model("gnss_position", {"dim": 2, "std": 0.5})
    sp = create_model("wheel_virtual_speed", {"std": 0.05})
    Yg = testing.measure(g.bind(motion.state_names), X, seed=3)
    Ys = testing.measure(sp.bind(motion.state_names), X, seed=4)
    slow = np.arange(0, 300, 7)
    log = testing.make_log({"gnss": (t_fast[slow], Yg[slow]), "speed": (t_fast, Ys)})
    b = [SensorBinding("gnss", sensor=g), SensorBinding("speed", sensor=sp)]
    res = run_filter(log, motion, b, FilterSpec(type="ekf", max_dt=0.5, sub_dt=0.1),
                     X[0], np.eye(4), truth=testing.truth_stream(motion, t_fast, X))
    assert res.counts["all"]["gaps"] == 1
    k = int(np.searchsorted(res.t_ns, res.gaps[0]))
    assert res.P[k, 0, 0] > 10 * res.P[k - 1, 0, 0]
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.P))
    assert res.counts["gnss"]["updates"] == len(slow)
    assert res.counts["speed"]["updates"] == 300
    assert np.all(np.diff(res.t_ns) >= 0)


def test_output_rate_grid() -> None:
    """A configured output rate gives rows on a regular grid (predicted to each time)."""
    motion, log, bindings, X, _t = _simulate("kinematic", n=100, seed=1, model_noise=0.3)
    res = run_filter(log, motion, bindings, FilterSpec(output_rate=5.0), X[0], np.eye(4))
    assert np.allclose(np.diff(res.t_ns), 2e8, atol=1)
    assert res.x.shape[0] == len(res.t_ns)


def test_one_output_row_per_stamp_after_all_its_updates() -> None:
    """Two sensors sampled at the same stamps give one row per stamp (strictly increasing
    times, as TUM/evo need), holding the state after both updates."""
    motion, log, bindings, X, t = _simulate("ct_cartesian", n=80, seed=4, model_noise=0.1)
    assert len(bindings) == 2 and np.array_equal(log["gnss"].t_ns, log["speed"].t_ns)
    res = run_filter(log, motion, bindings, FilterSpec(), X[0], np.eye(5))
    assert np.array_equal(res.t_ns, t) and np.all(np.diff(res.t_ns) > 0)
    only_gnss = run_filter(log, motion, bindings[:1], FilterSpec(), X[0], np.eye(5))
    assert not np.allclose(res.x, only_gnss.x)  # the speed update is in the rows
    assert res.counts["speed"]["updates"] == 80


def test_gate_rejects_outliers_and_flags_them() -> None:
    """χ² gating (NIS test) rejects injected outliers, counts and flags them per sample."""
    motion, log, bindings, X, _t = _simulate("kinematic", n=100, seed=3, model_noise=0.3)
    y = log["gnss"].values.copy()
    bad = [30, 60]
    y[bad] += 50.0
    log2 = testing.make_log({"gnss": (log["gnss"].t_ns, y)})
    b = [SensorBinding("gnss", sensor=bindings[0].sensor, gate=0.001)]
    res = run_filter(log2, motion, b, FilterSpec(), X[0], np.eye(4))
    rej = res.rejected("gnss")
    assert res.counts["gnss"]["rejected"] == int(rej.sum()) >= 2
    assert rej[bad].all()
    thr = chi2.ppf(0.999, 2)
    _, nis = res.nis_of("gnss")
    assert np.all(nis[rej] > thr) and np.all(nis[~rej] <= thr)


def _jumped_log(kind_seed: int = 3, n: int = 200, jump_at: int = 80, jump: float = 80.0):
    """Kinematic (CV) positions at 20 Hz whose measurements jump by ``jump`` m at sample
    ``jump_at`` (a moved reference, a filter that drifted away): every later fix is far off."""
    motion, log, bindings, X, t = _simulate("kinematic", n=n, seed=kind_seed, model_noise=0.3)
    y = log["gnss"].values.copy()
    y[jump_at:] += jump
    return motion, testing.make_log({"gnss": (log["gnss"].t_ns, y)}), bindings[0].sensor, X, t


@pytest.mark.parametrize("kind", ["ekf", "ukf", "pf"])
def test_gate_timeout_ends_a_lockout_and_gating_resumes(kind: str) -> None:
    """After a jump the gate rejects every fix (lockout); with gate_timeout the filter
    applies them ungated after that long (flagged FORCED), follows the sensor again, and
    the gate works again afterwards (a later outlier is rejected)."""
    motion, log, sensor, X, _t = _jumped_log()
    y = log["gnss"].values.copy()
    y[170] += 60.0  # an outlier long after the recovery
    log = testing.make_log({"gnss": (log["gnss"].t_ns, y)})
    spec = FilterSpec(type=kind, pf=PFParams(n_particles=2000, seed=3))
    P0 = np.eye(4) * (0.5 if kind == "pf" else 1.0)
    locked = run_filter(log, motion, [SensorBinding("gnss", sensor=sensor, gate=1e-4)], spec,
                        X[0], P0)
    rej = locked.rejected("gnss")
    assert rej[80:].all() and locked.counts["gnss"]["forced"] == 0  # locked out for good
    b = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1.0)]
    res = run_filter(log, motion, b, spec, X[0], P0)
    forced = (res.flags[res.event_stream == 0] & 64) > 0
    t_s = log["gnss"].t_ns * 1e-9
    first = int(np.argmax(forced))
    assert forced.any() and 0.95 <= t_s[first] - t_s[80] <= 1.2  # after the timeout
    assert res.counts["gnss"]["forced"] == int(forced.sum())
    err = np.abs(res.x[150:168, :2] - (X[150:168, :2] + 80.0)).max()
    assert err < 3.0  # follows the (jumped) measurements again
    rej2 = res.rejected("gnss")
    assert rej2[170] and not forced[170]  # the gate is back in force


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_smoother_across_a_forced_update_and_shifted_stamps(kind: str) -> None:
    """The RTS smoother sees the inflated prior of a forced update (no smoothed variance
    above the filtered one, the jump is not smeared back), and the timeout works the same
    on a log whose stamps are negative."""
    motion, log, sensor, X, _t = _jumped_log()
    b = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1.0)]
    res = run_filter(log, motion, b, FilterSpec(type=kind, smoother="rts"), X[0], np.eye(4))
    ratio = res.P_smooth[:, :, 0] / res.P[:, :, 0]
    assert ratio.max() <= 1.0 + 1e-9
    before = np.abs(res.x_smooth[60:80, :2] - X[60:80, :2]).max()
    assert before < 3.0, before
    shifted = testing.make_log({"gnss": (log["gnss"].t_ns - 100_000_000_000,
                                         log["gnss"].values)})
    neg = run_filter(shifted, motion, b, FilterSpec(type=kind), X[0], np.eye(4))
    assert neg.counts["gnss"] == res.counts["gnss"] and neg.counts["gnss"]["forced"] > 0
    huge = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1e11)]
    never = run_filter(log, motion, huge, FilterSpec(type=kind), X[0], np.eye(4))
    assert never.counts["gnss"]["forced"] == 0


def test_rejection_run_survives_save_and_restore() -> None:
    """A rejection run that spans the split of a resumed run times out at the same sample."""
    motion, log, sensor, X, _t = _jumped_log()
    b = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1.0)]
    full = run_filter(log, motion, b, FilterSpec(), X[0], np.eye(4))
    cut = 90  # inside the rejection run that starts at 80
    first = testing.make_log({"gnss": (log["gnss"].t_ns[:cut], log["gnss"].values[:cut])})
    second = testing.make_log({"gnss": (log["gnss"].t_ns[cut:], log["gnss"].values[cut:])})
    a = run_filter(first, motion, b, FilterSpec(), X[0], np.eye(4))
    assert a.final_state.rejecting is not None and a.final_state.rejecting[0] > 0
    c = run_filter(second, motion, b, FilterSpec(), state=a.final_state)
    assert np.array_equal(np.vstack([a.x, c.x]), full.x)
    assert np.array_equal(np.concatenate([a.flags, c.flags]), full.flags)


def test_non_finite_state_is_a_numerical_error_naming_time_and_update() -> None:
    """An infinite measurement makes the state non-finite → NumericalError, not NaNs."""
    motion, log, bindings, X, _t = _simulate("kinematic", n=50, seed=3, model_noise=0.3)
    y = log["gnss"].values.copy()
    y[20, 0] = np.inf
    log2 = testing.make_log({"gnss": (log["gnss"].t_ns, y)})
    with pytest.raises(NumericalError, match=r"t = .*gnss"):
        run_filter(log2, motion, bindings, FilterSpec(), X[0], np.eye(4))


@pytest.mark.parametrize("norm", ["projection", "virtual_measurement"])
def test_additive_quaternion_form_stays_selectable(norm: str) -> None:
    """The additive 4-state quaternion with projection or the virtual norm measurement."""
    motion = create_model("quaternion", {"norm": norm, "noise": 1e-3})
    _, log, bindings, X, t = _simulate("quaternion", n=100, seed=5, model_noise=1e-3)
    spec = FilterSpec(attitude="additive")
    res = run_filter(log, motion, bindings, spec, X[0], np.eye(4) * 1e-4)
    assert res.P.shape[1] == 4
    norms = np.linalg.norm(res.x, axis=1)
    assert np.max(np.abs(norms - 1)) < (1e-12 if norm == "projection" else 1e-2)
    Xr = X[np.searchsorted(t, res.t_ns)]
    err = np.minimum(np.linalg.norm(res.x - Xr, axis=1), np.linalg.norm(res.x + Xr, axis=1))
    assert err.max() < 0.1


def test_bad_configuration_is_a_config_error() -> None:
    """Unknown choices and column mismatches are ConfigErrors naming the key."""
    with pytest.raises(ConfigError, match=r"filter\.type"):
        FilterSpec(type="kalman")
    with pytest.raises(ConfigError, match="smoother"):
        FilterSpec(type="pf", smoother="rts")
    motion, log, bindings, X, _t = _simulate("kinematic", n=10, seed=1)
    g3 = create_model("gnss_position", {"dim": 3})
    with pytest.raises(ModelError):
        run_filter(log, motion, [SensorBinding("gnss", sensor=g3)], FilterSpec(), X[0],
                   np.eye(4))
    with pytest.raises(ConfigError, match=r"sensors\.gnss"):
        run_filter(log, motion, [SensorBinding("gnss", sensor=bindings[0].sensor,
                                               columns=("c0",))], FilterSpec(), X[0],
                   np.eye(4))


def test_inputs_are_not_mutated() -> None:
    """x0, P0 and the log are left untouched."""
    motion, log, bindings, X, _t = _simulate("ct_polar", n=30, seed=1, model_noise=0.05)
    x0, P0 = X[0].copy(), np.eye(5) * 0.1
    x0c, P0c = x0.copy(), P0.copy()
    run_filter(log, motion, bindings, FilterSpec(type="ukf", smoother="rts"), x0, P0)
    assert np.array_equal(x0, x0c) and np.array_equal(P0, P0c)


# ------------------------------------------------------------------------------ kernel module
DISPATCH_OF = {"ekf": {"propagate", "linearize", "error_state", "measure"},
               "ukf": {"propagate_points", "linearize", "measure_points"},
               "pf": {"propagate_particles", "linearize", "measure_points"}}


@pytest.mark.parametrize("kind", ["ekf", "ukf", "pf"])
def test_generated_module_is_the_loop_source_then_its_dispatch(kind: str) -> None:
    """The generated text = loop file verbatim + every dispatch name with the stub's
    parameters; the kind's own names get a branch per slot, and any other slot NaN."""
    import ast
    import inspect
    from pathlib import Path

    from fusecli.filters import dispatch

    motion, _log, bindings, _X, _t = _simulate("rigid_body", n=5)
    sens = [b.sensor.bind(motion.state_names) for b in bindings]
    k = motion.kernels
    text = codegen.source(kind, [(k.f, k.jac, k.A, k.Bw)],
                          [(s.kernels.h, s.kernels.H) for s in sens])
    loop_file = "pf_loop.py" if kind == "pf" else "kf_loop.py"
    loop_text = (Path(codegen.__file__).parent / loop_file).read_text()
    assert text.startswith(loop_text)  # numba's line numbers are the loop file's
    tail = ast.parse(text[len(loop_text):])
    defs = {node.name: node for node in tail.body if isinstance(node, ast.FunctionDef)}
    assert set(defs) == set(codegen._OTHERWISE)
    for name, node in defs.items():
        stub = inspect.signature(getattr(dispatch, name))
        assert [a.arg for a in node.args.args] == list(stub.parameters), name
        branches = [n for n in node.body if isinstance(n, ast.If)]
        assert bool(branches) is (name in DISPATCH_OF[kind]), name
        with pytest.raises(RuntimeError, match="generated"):
            getattr(dispatch, name)(*([0] * len(stub.parameters)))
    consts = [node for node in tail.body if isinstance(node, ast.Assign)
              and node.targets[0].id == "IS_EKF"]
    assert len(consts) == (kind != "pf")
    if consts:
        assert consts[0].value.value is (kind == "ekf")


def test_generated_dispatch_refuses_to_rebind_a_loop_name(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    """A loop helper named like a generated kernel alias would be replaced silently."""
    motion = create_model("ct_polar")
    k = motion.kernels
    real = codegen._top_level_names
    monkeypatch.setattr(codegen, "_top_level_names",
                        lambda text: real(text) | ({"_f0"} if "def run" in text else set()))
    with pytest.raises(RuntimeError, match="_f0"):
        codegen.source("ekf", [(k.f, k.jac, k.A, k.Bw)], [])


def test_one_compiled_specialisation_whatever_the_options() -> None:
    """Options change the records' values, never their types (no second numba compile)."""
    motion, log, bindings, X, t = _simulate("ct_polar", n=40, seed=3)
    truth = testing.make_log({"truth": (t, X)})["truth"]
    gated = [dataclasses.replace(b, gate=0.001, gate_timeout=1.0) for b in bindings]
    first = testing.make_log({k: (log[k].t_ns[:20], log[k].values[:20]) for k in log})
    specs = [FilterSpec(type="ekf"), FilterSpec(type="ekf", smoother="rts", covariance="full"),
             FilterSpec(type="ekf", output_rate=7.0, max_dt=0.01),
             FilterSpec(type="ekf", smoother="rts", memory_budget=20_000),
             FilterSpec(type="ukf"), FilterSpec(type="ukf", smoother="rts", ukf=UKFParams(
                 alpha=0.5)),
             FilterSpec(type="pf", pf=PFParams(n_particles=50)),
             FilterSpec(type="pf", covariance="full", pf=PFParams(n_particles=50, seed=4))]
    for spec in specs:
        P0 = _P0(motion, spec, 0.1)
        for bs in (bindings, gated):
            run_filter(log, motion, bs, spec, X[0], P0)
            run_filter(log, motion, bs, spec, X[0], P0, truth=truth, chunk=7)
            part = run_filter(first, motion, bs, spec, X[0], P0)
            run_filter(log, motion, bs, spec, state=part.final_state)
    used = [m for m in codegen._loaded.values() if m.run.signatures]  # any module, any test
    assert {len(m.run.signatures) for m in used} == {1}
    assert len(used) >= 3  # ekf, ukf and pf modules


def test_output_rate_grid_starts_at_the_first_sample_and_resumes_without_a_repeat() -> None:
    motion, log, bindings, X, t = _simulate("kinematic", n=100, seed=1, model_noise=0.3)
    spec = FilterSpec(output_rate=5.0)
    res = run_filter(log, motion, bindings, spec, X[0], np.eye(4))
    assert res.t_ns[0] == t[0]
    first = testing.make_log({k: (log[k].t_ns[:50], log[k].values[:50]) for k in log})
    a = run_filter(first, motion, bindings, spec, X[0], np.eye(4))
    b = run_filter(log, motion, bindings, spec, state=a.final_state)
    assert b.t_ns[0] > a.t_ns[-1] and np.all(np.diff(np.r_[a.t_ns, b.t_ns]) > 0)


def test_combination_scope_module_gives_the_registry_modules_result() -> None:
    """fuse run compiles one module per model set, these tests one for every model: the
    slot dispatch must not change a bit of the result."""
    motion, log, bindings, X, _t = _simulate("kinematic", n=60, seed=8, model_noise=0.2)
    spec = FilterSpec(smoother="rts")
    registry = run_filter(log, motion, bindings, spec, X[0], np.eye(4))
    k, s = motion.kernels, bindings[0].sensor.bind(motion.state_names).kernels
    codegen.set_scope("combination")
    try:
        alone = run_filter(log, motion, bindings, spec, X[0], np.eye(4))
        mslots, sslots = codegen.slots((k.f, k.jac, k.A, k.Bw), [(s.h, s.H)])
        lone = codegen.load(codegen.source("ekf", mslots, sslots))
    finally:
        codegen.set_scope("registry")
    assert np.array_equal(alone.x, registry.x) and np.array_equal(alone.P, registry.P)
    assert np.array_equal(alone.x_smooth, registry.x_smooth)
    assert (len(mslots), len(sslots)) == (1, 1) and lone.run.signatures  # the lone one ran
