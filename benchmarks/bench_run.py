"""End-to-end benchmark of ``fuse run configs/ahrs.yaml`` on a long simulated log.

Simulates 1 h of a 400 Hz IMU + 50 Hz magnetometer as a canonical CSV (1.44 M rows), then runs
``fuse run configs/ahrs.yaml LOG -o OUT`` in a fresh process (parsing, calibration, filter,
smoother, CSV + TUM + RRD writing) and prints the wall time, the peak RSS (of that process
alone, from ``wait4``) and the per-stage timings of report.json. Targets: ahrs ≤ 15 s wall,
≤ 1.5 GB peak RSS (run issue); rigid_body with the RTS smoother ≤ 2 GB (issue 13).

    python benchmarks/bench_run.py [--minutes 60] [--keep DIR]
    python benchmarks/bench_run.py --config configs/rigid_body.yaml [--set output.rerun=false]
        [--estimate-only]   (read + filter + smoother in a process, no files written)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: peak RSS target per config [MB]
TARGET_MB = {"ahrs.yaml": 1500, "rigid_body.yaml": 2000}


def measured(cmd: list[str]) -> tuple[float, float, int]:
    """(wall s, peak RSS MB, exit code) of one command, its own rusage (not the max over all
    children so far, which ``RUSAGE_CHILDREN`` would give)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_maxrss / 1024, proc.returncode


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
    ap.add_argument("--set", action="append", default=[], help="Passed to fuse run --set.")
    ap.add_argument("--estimate-only", action="store_true",
                    help="Also measure fusecli.pipeline.run alone (no output files).")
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
        sets = [a for s in args.set for a in ("--set", s)]
        wall, peak_mb, code = measured([sys.executable, "-m", "fusecli", "run", args.config,
                                        str(log), "-o", str(out), "-q", *sets])
        if code:
            raise SystemExit(f"fuse run failed (exit {code})")
        report = json.loads((out / "report.json").read_text())
        name = Path(args.config).name
        target = TARGET_MB.get(name)
        print(f"fuse run {name} {' '.join(args.set)}: {wall:.2f} s wall"
              + (" (target ≤ 15 s)" if name == "ahrs.yaml" else "")
              + f", peak RSS {peak_mb:.0f} MB"
              + (f" (target ≤ {target} MB)" if target else ""))
        if args.estimate_only:
            src = ("from fusecli.config import load_config; from fusecli.pipeline import run; "
                   f"r = run(load_config({args.config!r}, {args.set!r}), [{str(log)!r}]); "
                   "print(r.report['timings'])")
            wall_e, peak_e, _ = measured([sys.executable, "-c", src])
            print(f"  estimation only (read, filter, smoother; no writing): {wall_e:.2f} s "
                  f"wall, peak RSS {peak_e:.0f} MB")
        print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in report["timings"].items()))
        for name in ("trajectory.csv", "trajectory.tum", "recording.rrd", "report.json"):
            p = out / name
            if p.exists():
                print(f"  {name}: {p.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
