"""Speed of the generic filters, side by side in one process (run by hand, not in CI).

    python benchmarks/bench_generic_filters.py [--quick] [--repeats5]

Prints samples/s (best of several repeats, compile excluded) for

* the 22-state rigid-body EKF with accelerometer + gyroscope updates at every IMU sample
  (alone, and with the RTS smoother in bounded memory),
* the coordinated-turn (polar) UKF with a position update per sample,
* the particle filter (1,000 particles, odometry with GNSS updates),

each also as its CPU-time rate scaled by the machine check to a quiet VM (the targets of
issue 13 are judged by that: a shared VM's wall time says little), and the ratio against a
plain numpy per-sample Python loop over the same model kernels and
against filterpy's ExtendedKalmanFilter / UnscentedKalmanFilter loops (if installed), plus the
start-up time of a second process (import + cached kernels + first filtered sample).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from fusecli.filters import testing
from fusecli.filters.runner import run_filter
from fusecli.filters.spec import FilterSpec, PFParams, SensorBinding
from fusecli.models.registry import create_model

CPU: dict[float, float] = {}


def best(fn, repeats: int = 3) -> float:
    """Best wall time of fn() over repeats (the best CPU time is kept in ``CPU[wall]``).

    The CPU time (``time.process_time``) is what the run costs on an idle core; on a loaded
    machine it is the better estimate, so both are printed.
    """
    out = np.inf
    cpu = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        c0 = time.process_time()
        fn()
        cpu = min(cpu, time.process_time() - c0)
        out = min(out, time.perf_counter() - t0)
    CPU[out] = cpu
    return out


def rigid_body_case(n: int):
    """Log of n IMU samples (acc + gyro) for the 22-state rigid body."""
    m = create_model("rigid_body", {"noise": 0.1})
    acc = create_model("accelerometer", {"std": 0.05})
    gyr = create_model("gyroscope", {"std": 0.01})
    t = testing.jittered_stamps(n, 100.0, 0.1, seed=1)
    x0 = np.zeros(22)
    x0[9] = 1.0
    x0[13:16] = [0.1, 0.2, 0.3]
    rng = np.random.default_rng(0)
    ya = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    yg = np.tile([0.1, 0.2, 0.3], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    log = testing.make_log({"acc": (t, ya), "gyr": (t, yg)})
    b = [SensorBinding("acc", sensor=acc), SensorBinding("gyr", sensor=gyr)]
    return m, log, b, x0, np.eye(21) * 1e-2


def ct_case(n: int):
    """Log of n position fixes for the polar coordinated turn."""
    m = create_model("ct_polar", {"noise": 0.05})
    g = create_model("gnss_position", {"dim": 2, "std": 1.0})
    t = testing.jittered_stamps(n, 10.0, 0.1, seed=2)
    x0 = np.array([0.0, 0.0, 10.0, 0.3, 0.1])
    X = testing.simulate_states(m, x0, t[:2000], seed=3)
    X = np.resize(X, (n, 5))
    Y = testing.measure(g.bind(m.state_names), X, seed=4)
    return m, testing.make_log({"gnss": (t, Y)}), [SensorBinding("gnss", sensor=g)], x0, Y, t


def numpy_ekf(m, sensor, t, Y, x0, P0) -> None:
    """The plain per-sample Python loop: model kernels via their wrappers, numpy algebra."""
    x, P = x0.copy(), P0.copy()
    R = sensor.R
    for k in range(1, len(t)):
        T = (t[k] - t[k - 1]) * 1e-9
        F, _ = m.jacobians(x, None, T)
        Q = m.Q(T, x)
        x = m.f(x, None, None, T)
        P = F @ P @ F.T + Q
        H = sensor.H(x)
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        x = x + K @ (Y[k] - sensor.h(x))
        IKH = np.eye(len(x)) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T


LOAD = [0.0]
#: the machine check on this VM when it is quiet [s] (the rates' scale reference)
QUIET_CHECK = 0.19
#: targets of issue 13 (item 5), per row name, on a quiet machine
TARGETS = {"rigid_body EKF (22 states, acc+gyro per sample)": 200_000.0,
           "odometry PF, 1000 particles (input + gnss update)": 20_000.0}


def machine_check() -> float:
    """Best CPU time of a fixed scalar numba loop (2·10⁸ iterations): how fast the VM is now.

    On this shared VM the same code runs up to ~1.75× slower in some periods; this number,
    printed next to the rates, tells such a period from a regression.
    """
    from numba import njit

    @njit
    def spin(n: int) -> float:
        s = 0.0
        for i in range(n):
            s += (i % 7) * 1e-9
        return s

    spin(10)
    best_t = np.inf
    for _ in range(3):
        c0 = time.process_time()
        spin(200_000_000)
        best_t = min(best_t, time.process_time() - c0)
    return best_t


def main() -> None:
    """Run all benchmarks and print the table."""
    LOAD[0] = os.getloadavg()[0]
    check_before = machine_check()
    quick = "--quick" in sys.argv
    repeats = 5 if "--repeats5" in sys.argv else 3
    rows = []
    # --- rigid body EKF
    n = 20_000 if quick else 100_000
    m, log, b, x0, P0 = rigid_body_case(n)
    run_filter(log, m, b, FilterSpec(), x0, P0)  # compile / load
    dt = best(lambda: run_filter(log, m, b, FilterSpec(), x0, P0), repeats)
    rows.append(("rigid_body EKF (22 states, acc+gyro per sample)", n / dt, "samples/s",
                 n / CPU[dt]))
    # the same with the RTS smoother in its default memory budget (forward pass, the pass
    # filtered again segment by segment from checkpoints, backward pass)
    rts = FilterSpec(smoother="rts")
    run_filter(log, m, b, rts, x0, P0)
    dt = best(lambda: run_filter(log, m, b, rts, x0, P0), repeats)
    rows.append(("rigid_body EKF + RTS smoother (64 MiB budget)", n / dt, "samples/s",
                 n / CPU[dt]))
    # --- CT UKF and EKF
    n = 50_000 if quick else 200_000
    m, log, b, x0, Y, t = ct_case(n)
    P0 = np.eye(5)
    for kind in ("ukf", "ekf"):
        spec = FilterSpec(type=kind)
        run_filter(log, m, b, spec, x0, P0)
        dt = best(lambda spec=spec: run_filter(log, m, b, spec, x0, P0), repeats)
        rows.append((f"ct_polar {kind.upper()} (gnss update per sample)", n / dt, "updates/s",
                     n / CPU[dt]))
    ukf_rate = rows[2][1]
    ekf_rate = rows[3][1]
    gb = b[0].sensor.bind(m.state_names)
    k = 2000
    dt = best(lambda: numpy_ekf(m, gb, t[:k], Y[:k], x0, P0), 1)
    np_rate = k / dt
    rows.append(("ct_polar EKF, plain numpy per-sample Python loop", np_rate, "updates/s",
                 k / CPU[dt]))
    try:
        from filterpy.kalman import (
            ExtendedKalmanFilter,
            MerweScaledSigmaPoints,
            UnscentedKalmanFilter,
        )

        T0 = 0.1
        F_of = lambda x: m.jacobians(x, None, T0)[0]  # noqa: E731
        Q0 = m.Q(T0, x0)
        ekf = ExtendedKalmanFilter(5, 2)
        ekf.x, ekf.P, ekf.R, ekf.Q = x0.copy(), P0.copy(), gb.R, Q0

        def fp_ekf() -> None:
            for kk in range(1, k):
                ekf.F = F_of(ekf.x)
                ekf.x = m.f(ekf.x, None, None, T0)
                ekf.P = ekf.F @ ekf.P @ ekf.F.T + ekf.Q
                ekf.update(Y[kk], HJacobian=gb.H, Hx=gb.h)

        dt = best(fp_ekf, 1)
        rows.append(("ct_polar filterpy ExtendedKalmanFilter loop", k / dt, "updates/s",
                     k / CPU[dt]))
        pts = MerweScaledSigmaPoints(5, alpha=1.0, beta=2.0, kappa=0.0)
        ukf = UnscentedKalmanFilter(5, 2, T0, hx=gb.h,
                                    fx=lambda x, dt: m.f(x, None, None, dt), points=pts)
        ukf.x, ukf.P, ukf.R, ukf.Q = x0.copy(), P0.copy(), gb.R, Q0

        def fp_ukf() -> None:
            for kk in range(1, k):
                ukf.predict()
                ukf.update(Y[kk])

        dt = best(fp_ukf, 1)
        fp_ukf_rate = k / dt
        rows.append(("ct_polar filterpy UnscentedKalmanFilter loop", fp_ukf_rate, "updates/s",
                     k / CPU[dt]))
    except ImportError:
        fp_ukf_rate = np.nan
    # --- PF
    mo = create_model("odometry", {"noise": 0.01})
    g = create_model("gnss_position", {"dim": 2, "std": 1.0})
    n = 2_000 if quick else 10_000
    t = testing.jittered_stamps(n, 10.0, 0.1, seed=5)
    U = np.tile([5.0, 0.1], (n, 1))
    X = testing.simulate_states(mo, np.zeros(3), t, U, seed=6, noise=False)
    Yg = testing.measure(g.bind(mo.state_names), X, seed=7)
    plog = testing.make_log({"u": (t, U), "gnss": (t, Yg)})
    pb = [SensorBinding("u", role="input"), SensorBinding("gnss", sensor=g)]
    spec = FilterSpec(type="pf", pf=PFParams(n_particles=1000))
    run_filter(plog, mo, pb, spec, np.zeros(3), np.eye(3) * 0.01)
    dt = best(lambda: run_filter(plog, mo, pb, spec, np.zeros(3), np.eye(3) * 0.01), repeats)
    rows.append(("odometry PF, 1000 particles (input + gnss update)", n / dt, "updates/s",
                 n / CPU[dt]))
    # --- second process
    code = ("import time; t0 = time.perf_counter(); import numpy as np; "
            "from fusecli.filters import testing; from fusecli.filters.runner import run_filter;"
            "from fusecli.filters.spec import FilterSpec, SensorBinding;"
            "from fusecli.models.registry import create_model;"
            "m = create_model('ct_polar', {'noise': 0.05});"
            "g = create_model('gnss_position', {'dim': 2, 'std': 1.0});"
            "log = testing.make_log({'gnss': (np.arange(10) * 100_000_000, np.zeros((10, 2)))});"
            "run_filter(log, m, [SensorBinding('gnss', sensor=g)], FilterSpec(type='ukf'),"
            " np.array([0, 0, 10.0, 0.3, 0.1]), np.eye(5));"
            "print(time.perf_counter() - t0)")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    wall = time.perf_counter() - t0
    check_after = machine_check()
    check = 0.5 * (check_before + check_after)
    print(f"load average before the run: {LOAD[0]:.2f}; best of {repeats} (Python loops: 1)")
    print(f"machine check: a fixed compiled loop took {check_before:.3f} s before and "
          f"{check_after:.3f} s after the runs ({QUIET_CHECK} s on this 2-core VM when it is "
          "not throttled; rates scale inversely)")
    print(f"{'test':58s} {'rate (wall)':>12s} {'':9s} {'rate (CPU)':>12s} "
          f"{'CPU x check/' + str(QUIET_CHECK):>16s}")
    for name, rate, unit, cpu_rate in rows:
        print(f"{name:58s} {rate:12,.0f} {unit:9s} {cpu_rate:12,.0f} "
              f"{cpu_rate * check / QUIET_CHECK:16,.0f}")
    for name, target in TARGETS.items():
        cpu_rate = next(r[3] for r in rows if r[0] == name)
        quiet = cpu_rate * check / QUIET_CHECK
        print(f"target (issue 13) {name.split(' (')[0]} >= {target:,.0f} on a quiet machine: "
              f"{'met' if quiet >= target else 'NOT met'} (CPU rate {cpu_rate:,.0f} at machine "
              f"check {check:.3f} s ~ {quiet:,.0f} at {QUIET_CHECK} s)")
    print(f"ratio ct EKF compiled / plain numpy loop      {ekf_rate / np_rate:8.0f}x")
    print(f"ratio ct UKF compiled / filterpy UKF loop      {ukf_rate / fp_ukf_rate:8.0f}x")
    print(f"second process: filter done {float(out.stdout.strip()):.2f} s after start of "
          f"the script ({wall:.2f} s incl. interpreter start)")


if __name__ == "__main__":
    main()
