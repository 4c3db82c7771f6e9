"""End-to-end benchmark of ``fuse run configs/ahrs.yaml`` on a long simulated log.

Simulates 1 h of a 400 Hz IMU + 50 Hz magnetometer as a canonical CSV (1.44 M rows), then runs
``fuse run configs/ahrs.yaml LOG -o OUT`` in a fresh process (parsing, calibration, filter,
smoother, CSV + TUM + RRD writing) and prints the wall time, the peak RSS and the per-stage
timings of report.json. Target (run issue): ≤ 15 s wall, ≤ 1.5 GB peak RSS.

    python benchmarks/bench_run.py [--minutes 60] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def make_log(path: Path, minutes: float, seed: int = 5) -> None:
    """Write the simulated canonical CSV (and its truth) with ``fuse simulate``."""
    subprocess.run([sys.executable, "-m", "fusecli", "simulate", "phone", "-o", str(path),
                    "--duration", str(minutes * 60), "--rate", "400", "--mag-rate", "50",
                    "--seed", str(seed)], check=True)


def main() -> None:
    """Run the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", type=Path, default=None, help="Keep the log and outputs here.")
    ap.add_argument("--config", default=str(REPO / "configs" / "ahrs.yaml"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        log = work / "long.csv"
        if not log.exists():
            t0 = time.perf_counter()
            make_log(log, args.minutes)
            print(f"simulated {args.minutes:g} min in {time.perf_counter() - t0:.1f} s "
                  f"({log.stat().st_size / 1e6:.0f} MB)")
        out = work / "out"
        # warm the numba cache once (a user's second run), then measure a fresh process
        subprocess.run([sys.executable, "-m", "fusecli", "run", args.config,
                        str(REPO / "sample_logs" / "phone.csv"), "-o", str(work / "warm"),
                        "-q"], check=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "fusecli", "run", args.config, str(log),
                               "-o", str(out), "-q"], check=True)
        wall = time.perf_counter() - t0
        del proc
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        report = json.loads((out / "report.json").read_text())
        print(f"fuse run {Path(args.config).name}: {wall:.2f} s wall (target ≤ 15 s), "
              f"peak RSS {peak_mb:.0f} MB (target ≤ 1500 MB)")
        print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in report["timings"].items()))
        for name in ("trajectory.csv", "trajectory.tum", "recording.rrd", "report.json"):
            p = out / name
            if p.exists():
                print(f"  {name}: {p.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
