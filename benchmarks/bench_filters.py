"""Throughput of fuse's attitude EKF vs VQF, imufusion and ahrs on the same arrays.

Run: ``python benchmarks/bench_filters.py [--seconds 1000] [--repeat 5]``. Prints samples/s
(best of ``--repeat``) and ratios (fuse / peer) measured side by side in one process; gyro +
acc + mag every sample, bias states on. Slow Python peers (imufusion loop, ahrs) run on a
shorter slice and their rate is scaled. Finally the start-up time of a fresh process that
imports fuse and filters 1000 samples (numba cache warm). Other processes on the machine
affect the numbers: repeat runs.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

from fusecli.filters.attitude import AttitudeParams, run_attitude
from fusecli.simulate.imu import simulate_imu

STARTUP = """
import numpy as np
from fusecli.filters.attitude import run_attitude
n = 1000; t = np.arange(n, dtype=np.int64) * 3_500_000
g = np.zeros((n, 3)); a = np.tile([0, 0, 9.81], (n, 1)); m = np.tile([0, 20, -40.0], (n, 1))
run_attitude(t, g, t, a, t, m)
"""


def best_rate(fn: Callable[[], object], n: int, repeat: int) -> float:
    """Best samples/s over repeat calls of fn processing n samples."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return n / min(times)


def main() -> None:
    """Print the throughput table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=1000.0, help="simulated log length")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rate = 285.0
    sim = simulate_imu(args.seconds, rate_hz=rate, seed=0, mag_rate_hz=None)
    t = sim.t_ns
    g, a, m = (np.ascontiguousarray(x) for x in (sim.gyr, sim.acc, sim.mag))
    n = t.size
    p = AttitudeParams()
    run_attitude(t[:100], g[:100], t[:100], a[:100], t[:100], m[:100], smoother=True)  # warm
    rows: list[tuple[str, float]] = []
    fuse = best_rate(lambda: run_attitude(t, g, t, a, t, m, params=p), n, args.repeat)
    rows.append(("fuse attitude EKF (gyr+acc+mag, bias)", fuse))
    rows.append(("fuse EKF + RTS smoother", best_rate(
        lambda: run_attitude(t, g, t, a, t, m, params=p, smoother=True), n, args.repeat)))
    rows.append(("fuse 6D (no mag)", best_rate(
        lambda: run_attitude(t, g, t, a, params=AttitudeParams(use_mag=False)), n,
        args.repeat)))
    try:
        import vqf

        rows.append(("vqf.VQF(Ts).updateBatch(gyr, acc, mag)", best_rate(
            lambda: vqf.VQF(1.0 / rate).updateBatch(g, a, m), n, args.repeat)))
        rows.append(("vqf.offlineVQF(gyr, acc, mag, Ts)", best_rate(
            lambda: vqf.offlineVQF(g, a, m, 1.0 / rate), n, args.repeat)))
    except ImportError:
        print("vqf not installed", file=sys.stderr)
    ns = min(n, 20000)
    try:
        import imufusion

        gd, ag = np.degrees(g[:ns]), a[:ns] / 9.81

        def run_imufusion() -> None:
            ahrs = imufusion.Ahrs()
            s = imufusion.AhrsSettings()
            s.convention = imufusion.CONVENTION_ENU
            s.sample_rate = int(rate)
            ahrs.set_settings(s)
            for k in range(ns):
                ahrs.update(gd[k], ag[k], m[k])
                ahrs.get_quaternion()

        rows.append((f"imufusion.Ahrs Python loop ({ns} samples, scaled)",
                     best_rate(run_imufusion, ns, max(1, args.repeat // 2))))
    except ImportError:
        print("imufusion not installed", file=sys.stderr)
    try:
        from ahrs.filters import EKF, Madgwick

        nsa = min(n, 5000)
        rows.append((f"ahrs.filters.Madgwick batch ({nsa} samples, scaled)", best_rate(
            lambda: Madgwick(gyr=g[:nsa], acc=a[:nsa], mag=m[:nsa], frequency=rate), nsa, 1)))
        nse = min(n, 2000)
        rows.append((f"ahrs.filters.EKF batch ({nse} samples, scaled)", best_rate(
            lambda: EKF(gyr=g[:nse], acc=a[:nse], mag=m[:nse], frequency=rate, frame="ENU"),
            nse, 1)))
    except ImportError:
        print("ahrs not installed", file=sys.stderr)
    print(f"{n} samples at {rate:.0f} Hz, best of {args.repeat}")
    print(f"{'filter':58s} {'samples/s':>12s} {'fuse EKF / this':>16s}")
    for name, r in rows:
        print(f"{name:58s} {r / 1e6:10.3f} M {fuse / r:15.2f}x")
    starts = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", STARTUP], check=True)
        starts.append(time.perf_counter() - t0)
    print(f"start-up of a fresh process (import + 1000 samples, cache warm): "
          f"min {min(starts):.2f} s, all {', '.join(f'{s:.2f}' for s in starts)}")


if __name__ == "__main__":
    main()
