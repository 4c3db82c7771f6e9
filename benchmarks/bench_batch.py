"""``fuse batch`` against a shell loop of ``fuse run`` calls, on the same logs, in one run.

Simulates N phone logs (default 8 × 2 min of a 400 Hz IMU + 50 Hz magnetometer), then times

* serial: ``fuse run CONFIG LOG -o OUT -q`` once per log, each a fresh process (what a user's
  shell loop does: interpreter, imports and numba cache loading paid every time);
* batch: ``fuse batch CONFIG LOG... -o OUTROOT -q --workers W`` (a LocalCluster of W worker
  processes, each paying the start-up once);

and prints the ratio (target ≥ 1.8 with 2 workers on 2 cores), checks that every log's
trajectory.csv and trajectory.tum are byte-identical between the two, and splits the batch's
wall time into the work in the workers (Σ task_s from summary.json) and the rest (cluster
start, worker warm-up, scheduling, summary). Last it measures the scheduler's own overhead per
task: the round trip of 200 no-op tasks on a LocalCluster of W processes.

    python benchmarks/bench_batch.py [--logs 8] [--minutes 2] [--workers 2]
        [--config configs/ahrs.yaml] [--keep DIR]

The load average is printed before and after: on a shared machine other processes take cores
from both sides (a serial loop uses one core, the batch W).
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


def simulate(path: Path, minutes: float, seed: int) -> None:
    """One simulated phone log (and its truth) with ``fuse simulate``."""
    subprocess.run([sys.executable, "-m", "fusecli", "simulate", "phone", "-o", str(path),
                    "--duration", str(minutes * 60), "--rate", "400", "--mag-rate", "50",
                    "--seed", str(seed)], check=True, cwd=REPO)


def fuse(*args: str) -> float:
    """Wall seconds of one ``fuse`` command in a fresh process (it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fusecli", *args], check=True, cwd=REPO)
    return time.perf_counter() - t0


def noop() -> int:
    """A task that does nothing (the scheduler's round trip alone)."""
    return 0


def scheduler_overhead(workers: int, tasks: int = 200) -> tuple[float, float]:
    """(seconds to start a LocalCluster of ``workers`` processes, seconds per no-op task)."""
    import logging

    from distributed import Client, LocalCluster, wait

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        client.run(noop)
        start = time.perf_counter() - t0
        wait(client.map(lambda i: i, range(20), pure=False))  # warm the path once
        t1 = time.perf_counter()
        futures = [client.submit(noop, pure=False) for _ in range(tasks)]
        wait(futures)
        per_task = (time.perf_counter() - t1) / tasks
    return start, per_task


def main() -> None:
    """Run the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default=str(REPO / "configs" / "ahrs.yaml"))
    ap.add_argument("--keep", type=Path, default=None, help="Keep logs and outputs here.")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (1 min)")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        logs_dir = work / "logs"
        logs_dir.mkdir(parents=True, exist_ok=True)
        logs = [logs_dir / f"log{i}.csv" for i in range(args.logs)]
        for i, log in enumerate(logs):
            if not log.exists():
                simulate(log, args.minutes, seed=100 + i)
        size = sum(p.stat().st_size for p in logs) / 1e6
        print(f"{args.logs} logs of {args.minutes:g} min at 400 Hz ({size:.0f} MB), "
              f"config {Path(args.config).name}")
        fuse("run", args.config, str(logs[0]), "-o", str(work / "warm"), "-q")  # numba cache

        serial = work / "serial"
        t_serial = sum(fuse("run", args.config, str(log), "-o", str(serial / log.stem), "-q")
                       for log in logs)
        print(f"serial fuse run × {args.logs}: {t_serial:.2f} s "
              f"({t_serial / args.logs:.2f} s per log)")

        batch = work / "batch"
        t_batch = fuse("batch", args.config, *map(str, logs), "-o", str(batch), "-q",
                       "--workers", str(args.workers), "--force")
        doc = json.loads((batch / "summary.json").read_text())
        task_s = [r["task_s"] for r in doc["rows"] if r.get("task_s") is not None]
        print(f"fuse batch --workers {args.workers}: {t_batch:.2f} s, {doc['ok']} ok, "
              f"{doc['failed']} failed")
        print(f"ratio serial / batch: {t_serial / t_batch:.2f}× "
              f"(target ≥ 1.8× with 2 workers on 2 cores)")
        work_s = sum(task_s)
        rest = t_batch - work_s / args.workers
        print(f"in the workers: Σ task_s {work_s:.2f} s ({work_s / len(task_s):.2f} s per log); "
              f"the rest of the batch (cluster start, warm-up, scheduling, summary): "
              f"{rest:.2f} s")
        same = all((batch / log.stem / f).read_bytes() == (serial / log.stem / f).read_bytes()
                   for log in logs for f in ("trajectory.csv", "trajectory.tum"))
        print(f"trajectory.csv and .tum byte-identical to fuse run on every log: {same}")
        start, per_task = scheduler_overhead(args.workers)
        print(f"LocalCluster of {args.workers} processes: {start:.2f} s to start; scheduler "
              f"overhead {per_task * 1e3:.2f} ms per task (200 no-op tasks)")
    print(f"load average after: {os.getloadavg()[0]:.2f} (1 min)")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
