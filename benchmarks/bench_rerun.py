"""Benchmark the Rerun writer: a synthetic 1 M-sample RunResult → .rrd, wall time and size.

Run by hand: ``python benchmarks/bench_rerun.py [--n 1000000] [--out /tmp/bench.rrd]``.
The result has raw acc/gyr/mag streams (N samples each), calibrated acc/gyr, an attitude
(quaternion) and position trajectory, 16 states with σ, gyro/acc biases ±σ, NIS of acc and mag
(N each, 1 % rejected) and a stand-still statistic.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from fusecli.io.rerun_writer import write_recording
from fusecli.log import SensorLog, Stream
from fusecli.results import RunResult, SensorStats

T0_NS = 1_700_000_000_000_000_000


def synthetic_result(n: int, seed: int = 0) -> RunResult:
    """A RunResult with n samples at 100 Hz in every series (attitude, biases, NIS, raw …)."""
    rng = np.random.default_rng(seed)
    t = T0_NS + np.arange(n, dtype=np.int64) * 10_000_000
    s = np.arange(n) * 0.01
    half = 0.5 * 0.1 * s  # yaw turning at 0.1 rad/s
    quat = np.stack([np.cos(half), np.zeros(n), np.zeros(n), np.sin(half)], axis=1)
    pos = np.stack([10 * np.cos(0.01 * s), 10 * np.sin(0.01 * s), 0.001 * s], axis=1)
    vel = np.gradient(pos, 0.01, axis=0)
    bg = 0.01 + 1e-4 * rng.standard_normal((n, 3)).cumsum(axis=0) * 0.01
    ba = 0.05 + 1e-4 * rng.standard_normal((n, 3)).cumsum(axis=0) * 0.01
    x = np.hstack([quat, pos, vel, bg, ba])
    names = ("qw", "qx", "qy", "qz", "px", "py", "pz", "vx", "vy", "vz",
             "bgyro_x", "bgyro_y", "bgyro_z", "bacc_x", "bacc_y", "bacc_z")
    std = np.abs(1e-3 + 1e-4 * rng.standard_normal(x.shape))
    xyz = ("x", "y", "z")
    acc = np.array([0.0, 0.0, 9.81]) + 0.05 * rng.standard_normal((n, 3))
    gyr = np.array([0.0, 0.0, 0.1]) + 0.01 * rng.standard_normal((n, 3))
    mag = np.array([20.0, 0.0, -40.0]) + 0.5 * rng.standard_normal((n, 3))
    raw = SensorLog({"acc": Stream(t, acc, xyz, "m/s^2"), "gyr": Stream(t, gyr, xyz, "rad/s"),
                     "mag": Stream(t, mag, xyz, "uT")})
    cal = SensorLog({"acc": Stream(t, acc - ba, xyz, "m/s^2"),
                     "gyr": Stream(t, gyr - bg, xyz, "rad/s")})
    sensors = {}
    for name in ("acc", "mag"):
        nis = rng.chisquare(3, n)
        sensors[name] = SensorStats(name, t, nis, nis > 11.34, 11.34, 3)
    stat = rng.chisquare(6, n)
    rests = [(int(t[i]), int(t[min(i + 500, n - 1)])) for i in range(0, n, 10_000)]
    return RunResult(
        t_ns=t, state_names=names, x=x, std=std, quaternion=quat, position=pos,
        sensors=sensors, rests=rests, standstill_stat=(t, stat, 12.6),
        biases={"gyr": (bg, std[:, 10:13]), "acc": (ba, std[:, 13:16])},
        gnss_enu=(t[::100], pos[::100] + rng.standard_normal((len(t[::100]), 3))),
        raw=raw, calibrated=cal, report={"n": n},
    )


def main() -> None:
    """Build the synthetic result, write it, print wall time and file size."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    t_build = time.perf_counter()
    result = synthetic_result(args.n)
    t_write = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        out = args.out or Path(d) / "bench.rrd"
        ok = write_recording(result, out, title="bench")
        t_end = time.perf_counter()
        size = os.path.getsize(out) if ok else 0
    samples = args.n * (3 + 2 + 1 + 2 + 1)  # streams, attitude, NIS, stand-still
    print(f"build {t_write - t_build:.2f} s (not counted)")
    print(f"write_recording: n={args.n:,} ({samples:,} timestamped rows): "
          f"{t_end - t_write:.2f} s, {size / 1e6:.1f} MB, "
          f"{samples / (t_end - t_write) / 1e6:.1f} M rows/s")


if __name__ == "__main__":
    main()
