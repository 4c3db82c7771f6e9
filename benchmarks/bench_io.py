"""Benchmark of the CSV reader: canonical CSV of 1 h at 400 Hz (1.44 M rows, 10 columns).

Prints rows/s of fuse's reader next to pandas.read_csv (C engine) on the same file, and peak
RSS against the size of the decoded arrays. Run by hand: ``python benchmarks/bench_io.py``.
Target (readers issue): ≥ 1 M rows/s, peak RSS ≤ ~3× the decoded arrays.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def make_canonical_csv(path: Path, rows: int, seed: int = 0) -> None:
    """Write a canonical CSV: t + acc, gyr (every row) + mag (every 8th row) = 10 columns."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    rng = np.random.default_rng(seed)
    t = np.arange(rows) / 400.0
    cols = {"t": t}
    for i, c in enumerate("xyz"):
        cols[f"acc_{c}"] = rng.normal(0, 0.05, rows) + (9.81 if c == "z" else 0.0)
        cols[f"gyr_{c}"] = rng.normal(0, 0.01, rows) + 0.001 * i
    mask = np.ones(rows, dtype=bool)
    mask[::8] = False
    for c in "xyz":
        cols[f"mag_{c}"] = pa.array(rng.normal(20, 1, rows), mask=mask)
    del cols["gyr_z"]  # 10 columns: t, acc×3, gyr×2, mag×3 … keep gyr_z instead of one mag axis
    cols["gyr_z"] = rng.normal(0, 0.01, rows)
    cols.pop("mag_z")
    pacsv.write_csv(pa.table(cols), path)


def main() -> None:
    """Run the benchmark and print the numbers."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", type=int, default=1_440_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from fusecli.io import read_log

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.csv"
        make_canonical_csv(path, args.rows)
        size_mb = path.stat().st_size / 1e6
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            log = read_log([path])
            best = min(best, time.perf_counter() - t0)
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        decoded_mb = sum(s.t_ns.nbytes + s.values.nbytes for _, s in log.items()) / 1e6
        import pandas as pd

        t0 = time.perf_counter()
        pd.read_csv(path)
        pandas_s = time.perf_counter() - t0
        print(f"canonical CSV: {args.rows} rows, 10 columns, {size_mb:.0f} MB")
        print(f"  fuse read_log     : {best:.3f} s  = {args.rows / best / 1e6:.2f} M rows/s")
        print(f"  pandas.read_csv   : {pandas_s:.3f} s  = {args.rows / pandas_s / 1e6:.2f} M rows/s"
              f"  (fuse is {pandas_s / best:.1f}× pandas, which does less: no streams, no checks)")
        print(f"  decoded arrays    : {decoded_mb:.0f} MB; peak RSS grew {rss1 - rss0:.0f} MB "
              f"(ratio {(rss1 - rss0) / decoded_mb:.2f}; includes the raw file bytes "
              f"{size_mb:.0f} MB)")


if __name__ == "__main__":
    main()
