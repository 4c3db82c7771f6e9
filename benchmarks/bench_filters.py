"""Throughput of fuse's attitude EKF vs VQF, imufusion and ahrs on the same arrays.

Run: ``python benchmarks/bench_filters.py [--seconds 1000] [--repeat 7]``. Prints samples/s
(median and best of ``--repeat`` rounds; each round runs every compiled filter once, side by
side in one process, so machine load hits all of them alike) and the ratio of medians
(fuse / peer); gyro + acc + mag every sample, bias states on. Slow Python peers (imufusion
loop, ahrs) run on a shorter slice and their rate is scaled. Finally the start-up time of
fresh processes that import fuse and filter 1000 samples (numba cache warm). Other processes
on the machine affect the numbers: repeat runs.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

from fusecli.filters.attitude import AttitudeParams, run_attitude
from fusecli.simulate.imu import simulate_imu

STARTUP = """
import time
t0 = time.perf_counter()
import numpy as np
from fusecli.filters.attitude import run_attitude
n = 1000; t = np.arange(n, dtype=np.int64) * 3_500_000
g = np.zeros((n, 3)); a = np.tile([0, 0, 9.81], (n, 1)); m = np.tile([0, 20, -40.0], (n, 1))
run_attitude(t, g, t, a, t, m)
print(time.perf_counter() - t0)
"""


def timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of fn [s]."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def rates(cases: dict[str, tuple[Callable[[], object], int]],
          repeat: int) -> dict[str, list[float]]:
    """samples/s of each case over repeat rounds, the cases interleaved within a round."""
    out: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeat):
        for k, (fn, n) in cases.items():
            out[k].append(n / timed(fn))
    return out


def main() -> None:
    """Print the throughput table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=1000.0, help="simulated log length")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    rate = 285.0
    sim = simulate_imu(args.seconds, rate_hz=rate, seed=0, mag_rate_hz=None)
    t = sim.t_ns
    g, a, m = (np.ascontiguousarray(x) for x in (sim.gyr, sim.acc, sim.mag))
    n = t.size
    p = AttitudeParams()
    run_attitude(t[:100], g[:100], t[:100], a[:100], t[:100], m[:100], smoother=True)  # warm
    run_attitude(t[:100], g[:100], t[:100], a[:100], params=AttitudeParams(use_mag=False))
    cases: dict[str, tuple[Callable[[], object], int]] = {
        "fuse attitude EKF (gyr+acc+mag, bias)": (
            lambda: run_attitude(t, g, t, a, t, m, params=p), n),
        "fuse EKF + RTS smoother": (
            lambda: run_attitude(t, g, t, a, t, m, params=p, smoother=True), n),
        "fuse 6D (no mag)": (
            lambda: run_attitude(t, g, t, a, params=AttitudeParams(use_mag=False)), n),
    }
    try:
        import vqf

        cases["vqf.VQF(Ts).updateBatch(gyr, acc, mag)"] = (
            lambda: vqf.VQF(1.0 / rate).updateBatch(g, a, m), n)
        cases["vqf.offlineVQF(gyr, acc, mag, Ts)"] = (
            lambda: vqf.offlineVQF(g, a, m, 1.0 / rate), n)
    except ImportError:
        print("vqf not installed", file=sys.stderr)
    meas = rates(cases, args.repeat)
    rows: list[tuple[str, float, float]] = [
        (k, statistics.median(v), max(v)) for k, v in meas.items()]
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

        r = rates({"x": (run_imufusion, ns)}, max(1, args.repeat // 3))["x"]
        rows.append((f"imufusion.Ahrs Python loop ({ns} samples, scaled)",
                     statistics.median(r), max(r)))
    except ImportError:
        print("imufusion not installed", file=sys.stderr)
    try:
        from ahrs.filters import EKF, Madgwick

        nsa = min(n, 5000)
        r1 = nsa / timed(lambda: Madgwick(gyr=g[:nsa], acc=a[:nsa], mag=m[:nsa], frequency=rate))
        rows.append((f"ahrs.filters.Madgwick batch ({nsa} samples, scaled)", r1, r1))
        nse = min(n, 2000)
        r2 = nse / timed(
            lambda: EKF(gyr=g[:nse], acc=a[:nse], mag=m[:nse], frequency=rate, frame="ENU"))
        rows.append((f"ahrs.filters.EKF batch ({nse} samples, scaled)", r2, r2))
    except ImportError:
        print("ahrs not installed", file=sys.stderr)
    fuse = rows[0][1]
    print(f"{n} samples at {rate:.0f} Hz, median (best) of {args.repeat} interleaved rounds")
    print(f"{'filter':58s} {'median/s':>10s} {'best/s':>10s} {'fuse EKF / this':>16s}")
    for name, med, best in rows:
        print(f"{name:58s} {med / 1e6:8.3f} M {best / 1e6:8.3f} M {fuse / med:15.2f}x")
    starts, firsts = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", STARTUP], check=True, capture_output=True,
                           text=True)
        starts.append(time.perf_counter() - t0)
        firsts.append(float(r.stdout.strip().splitlines()[-1]))
    print(f"start-up of a fresh process (import + 1000 samples, cache warm): "
          f"median {statistics.median(starts):.2f} s, all {', '.join(f'{v:.2f}' for v in starts)}"
          f"; until filtered (after interpreter start): median {statistics.median(firsts):.2f} s")


if __name__ == "__main__":
    main()
