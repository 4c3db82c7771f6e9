"""End-to-end benchmark of ``fuse run`` on a long simulated log: ahrs and rigid_body + RTS.

Simulates 1 h of a 400 Hz IMU + 50 Hz magnetometer as a canonical CSV (1.44 M rows; or takes
``--log``), then runs ``fuse run CONFIG LOG -o OUT`` in a fresh process per config (parsing,
calibration, filter, smoother, all output files) and prints the wall time, the peak RSS (of
that process alone, from ``wait4``) and the per-stage timings of report.json. Configs: ahrs
(the attitude engine) and rigid_body (the 22-state generic EKF with the RTS smoother).
Targets: ahrs ≤ 15 s wall and ≤ 1.2 GB peak RSS, rigid_body + RTS ≤ 2 GB (issue 13). Beside
ahrs it runs the peer a user would write without fuse — pandas.read_csv, VQF's offline
filter (9D), DataFrame.to_csv of the quaternions — and prints the ratio of the wall times.

``--chunking`` measures instead, in one process, what running the generic filter's compiled
loop in chunks (so that it can report progress) costs against one call over the whole log:
rigid_body's forward pass over the log, the two ways alternated, loop time only; and the
same for the attitude engine's forward pass (ahrs, with the smoother's store). Times are the
CPU time of the calling thread (the compiled loops run in it), which a loaded machine
disturbs far less than wall time.

    python benchmarks/bench_run.py [--minutes 60] [--log LOG.csv] [--keep DIR]
    python benchmarks/bench_run.py --config configs/rigid_body.yaml [--set output.rerun=false]
        [--estimate-only]   (read + filter + smoother in a process, no files written)
    python benchmarks/bench_run.py --chunking --log /tmp/long/phone1h.csv [--repeat 2]
    python benchmarks/bench_run.py --batch   (fuse batch vs serial fuse run: bench_batch.py)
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
TARGET_MB = {"ahrs.yaml": 1200, "rigid_body.yaml": 2000}
#: wall-time target per config [s]
TARGET_S = {"ahrs.yaml": 15}
DEFAULT_CONFIGS = ("ahrs.yaml", "rigid_body.yaml")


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


def chunking_cost(log: Path, config: str, repeat: int) -> None:
    """Forward-pass loop time of the generic filter, chunked (adaptive) vs one call, in turn."""
    import numpy as np

    from fusecli.config import load_config
    from fusecli.engines import get_engine
    from fusecli.filters import loop
    from fusecli.io import read_log

    cfg = load_config(config, ["filter.smoother=none", "output.rerun=false"])
    data = read_log([str(log)], cfg.input)
    spent = {"chunked": [], "one call": []}
    calls = {"chunked": 0, "one call": 0}
    run_chunked = loop.run_chunked

    def timed(mode: str) -> None:
        def wrapper(call, a, b, report=None, chunk=None):  # type: ignore[no-untyped-def]
            def counted(c0: int, c1: int) -> tuple[int, int]:
                calls[mode] += 1
                return call(c0, c1)

            t0 = time.thread_time()
            out = run_chunked(counted, a, b, report, 1 << 62 if mode == "one call" else chunk)
            spent[mode][-1] += time.thread_time() - t0
            return out

        loop.run_chunked = wrapper
        spent[mode].append(0.0)
        try:
            get_engine(cfg.model_name)(cfg, data)
        finally:
            loop.run_chunked = run_chunked

    timed("chunked")  # warm-up (compilation, first touch of the arrays), not counted
    spent["chunked"].clear()
    calls["chunked"] = 0
    order = ["one call", "chunked", "chunked", "one call"] * repeat
    for mode in order[: 2 * repeat]:
        timed(mode)
    n_ev = 2 * len(data["acc"])  # acc and gyro events
    best = {m: min(v) for m, v in spent.items()}
    for m, v in spent.items():
        print(f"  {m:8s}: loop {', '.join(f'{x:.2f}' for x in v)} s "
              f"({calls[m] // len(v)} calls per pass); best {n_ev / best[m] / 1e3:.0f} k "
              "events/s")
    cost = best["chunked"] / best["one call"] - 1.0
    med = np.median(spent["chunked"]) / np.median(spent["one call"]) - 1.0
    print(f"chunking cost, {Path(config).stem} forward pass: {100 * cost:+.1f} % loop CPU time "
          f"(best of {repeat}; medians {100 * med:+.1f} %; target ≤ 3 %)")


def chunking_cost_attitude(log: Path, repeat: int) -> None:
    """The attitude engine's forward pass (with the smoother's store), in pieces vs one call."""
    import numpy as np

    from fusecli.config import load_config
    from fusecli.engines import get_engine
    from fusecli.filters import attitude as att
    from fusecli.io import read_log

    cfg = load_config(str(REPO / "configs" / "ahrs.yaml"), ["output.rerun=false"])
    data = read_log([str(log)], cfg.input)
    update = att.AttitudeFilter.update
    spent: dict[str, list[float]] = {"chunked": [], "one call": []}

    def timed(mode: str) -> None:
        def wrapper(self, *args, **kw):  # type: ignore[no-untyped-def]
            if mode == "one call":
                kw["_chunk"] = 1 << 62
            t0 = time.thread_time()
            out = update(self, *args, **kw)
            spent[mode].append(time.thread_time() - t0)
            return out

        att.AttitudeFilter.update = wrapper  # type: ignore[method-assign]
        try:
            get_engine(cfg.model_name)(cfg, data)
        finally:
            att.AttitudeFilter.update = update  # type: ignore[method-assign]

    timed("chunked")
    spent["chunked"].clear()
    for mode in (["one call", "chunked", "chunked", "one call"] * (3 * repeat))[: 6 * repeat]:
        timed(mode)
    best = {m: min(v) for m, v in spent.items()}
    for m, v in spent.items():
        print(f"  {m:8s}: forward pass {', '.join(f'{x:.2f}' for x in v)} s; best "
              f"{len(data['gyr']) / best[m] / 1e6:.2f} M gyro samples/s")
    med = np.median(spent["chunked"]) / np.median(spent["one call"]) - 1.0
    print(f"chunking cost, ahrs forward pass: {100 * (best['chunked'] / best['one call'] - 1):+.1f}"
          f" % CPU (best of {3 * repeat}; medians {100 * med:+.1f} %; target ≤ 3 %)")


#: the peer of the ahrs run: what a user writes without fuse (pandas, offline VQF, to_csv)
PEER_SCRIPT = """
import sys, numpy as np, pandas as pd
from vqf import offlineVQF
d = pd.read_csv(sys.argv[1])
t = d["t"].to_numpy()
ts = float(np.median(np.diff(t)))
acc = np.ascontiguousarray(d[["acc_x", "acc_y", "acc_z"]].to_numpy())
gyr = np.ascontiguousarray(d[["gyr_x", "gyr_y", "gyr_z"]].to_numpy())
mag = d[["mag_x", "mag_y", "mag_z"]].ffill().bfill().to_numpy()
q = offlineVQF(gyr, acc, np.ascontiguousarray(mag), ts, {})["quat9D"]
pd.DataFrame({"t": t, "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]}).to_csv(
    sys.argv[2], index=False)
"""


def run_peer(log: Path, out: Path) -> float | None:
    """Wall time of the pandas + offline VQF + to_csv script on the log (None: no vqf)."""
    try:
        import vqf  # noqa: F401
    except ImportError:
        print("peer (pandas + offline VQF + to_csv): vqf not installed (pip install vqf)")
        return None
    wall, peak_mb, code = measured([sys.executable, "-c", PEER_SCRIPT, str(log), str(out)])
    if code:
        raise SystemExit(f"the peer script failed (exit {code})")
    print(f"peer script (pandas.read_csv + offline VQF 9D + DataFrame.to_csv): {wall:.2f} s "
          f"wall, peak RSS {peak_mb:.0f} MB")
    return wall


def run_config(config: str, log: Path, out: Path, warm: Path, sets: list[str],
               estimate_only: bool) -> float:
    """Measure one ``fuse run`` of a config in a fresh process and print its numbers."""
    # warm the numba cache once (a user's second run), then measure a fresh process
    subprocess.run([sys.executable, "-m", "fusecli", "run", config,
                    str(REPO / "sample_logs" / "phone.csv"), "-o", str(warm), "-q"],
                   check=True)
    args = [a for s in sets for a in ("--set", s)]
    wall, peak_mb, code = measured([sys.executable, "-m", "fusecli", "run", config,
                                    str(log), "-o", str(out), "-q", *args])
    if code:
        raise SystemExit(f"fuse run failed (exit {code})")
    report = json.loads((out / "report.json").read_text())
    name = Path(config).name
    target, target_s = TARGET_MB.get(name), TARGET_S.get(name)
    smoother = report.get("filter", {}).get("smoother")
    print(f"fuse run {name} {' '.join(sets)} (smoother {smoother}): {wall:.2f} s wall"
          + (f" (target ≤ {target_s} s)" if target_s else "")
          + f", peak RSS {peak_mb:.0f} MB"
          + (f" (target ≤ {target} MB)" if target else ""))
    if estimate_only:
        src = ("from fusecli.config import load_config; from fusecli.pipeline import run; "
               f"r = run(load_config({config!r}, {sets!r}), [{str(log)!r}]); "
               "print(r.report['timings'])")
        wall_e, peak_e, _ = measured([sys.executable, "-c", src])
        print(f"  estimation only (read, filter, smoother; no writing): {wall_e:.2f} s "
              f"wall, peak RSS {peak_e:.0f} MB")
    print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in report["timings"].items()
                                   if isinstance(v, int | float)))
    for p in sorted(out.iterdir()):
        if p.is_file():
            print(f"  {p.name}: {p.stat().st_size / 1e6:.1f} MB")
    return wall


def main() -> None:
    """Run the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--log", type=Path, default=None,
                    help="Use this log instead of simulating one.")
    ap.add_argument("--keep", type=Path, default=None, help="Keep the log and outputs here.")
    ap.add_argument("--config", action="append", default=None,
                    help="Config to run (repeatable; default: ahrs and rigid_body).")
    ap.add_argument("--set", action="append", default=[], help="Passed to fuse run --set.")
    ap.add_argument("--estimate-only", action="store_true",
                    help="Also measure fusecli.pipeline.run alone (no output files).")
    ap.add_argument("--chunking", action="store_true",
                    help="Measure the cost of the chunked generic loop instead (one process).")
    ap.add_argument("--repeat", type=int, default=3,
                    help="Passes per mode for --chunking (ahrs: three times as many).")
    ap.add_argument("--batch", action="store_true",
                    help="Run the batch benchmark (benchmarks/bench_batch.py: 8 logs, serial "
                         "fuse run vs fuse batch --workers 2) instead.")
    ap.add_argument("--no-peer", action="store_true",
                    help="Skip the pandas + offline VQF script run beside ahrs.yaml.")
    args = ap.parse_args()
    if args.batch:
        subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_batch.py")], check=True)
        return
    configs = args.config or [str(REPO / "configs" / c) for c in DEFAULT_CONFIGS]
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        log = args.log or work / "long.csv"
        if not log.exists():
            t0 = time.perf_counter()
            make_log(log, args.minutes)
            print(f"simulated {args.minutes:g} min in {time.perf_counter() - t0:.1f} s "
                  f"({log.stat().st_size / 1e6:.0f} MB)")
        if args.chunking:
            chunking_cost_attitude(log, args.repeat)
            chunking_cost(log, args.config[0] if args.config else
                          str(REPO / "configs" / "rigid_body.yaml"), args.repeat)
            return
        walls = {}
        for config in configs:
            walls[Path(config).name] = run_config(
                config, log, work / f"out_{Path(config).stem}", work / f"warm_{Path(config).stem}",
                args.set, args.estimate_only)
        if "ahrs.yaml" in walls and not args.no_peer:
            peer = run_peer(log, work / "peer_quat.csv")
            if peer:
                print(f"ratio fuse run ahrs.yaml (all outputs) / peer script: "
                      f"{walls['ahrs.yaml'] / peer:.2f} (< 1: fuse is faster)")


if __name__ == "__main__":
    main()
