"""Car IMU + GNSS on the real highway log: GNSS outages of 30 s, error at the end of each.

Runs ``configs/car_ins.yaml`` (``planar_ins``: forward acceleration and the gyros as
inputs, pitch and gyro biases as states, GNSS positions) on ``../shared/data/car_imu_gps/``
with the fixes in (t₀, t₀ + 30 s] withheld, for t₀ = 210, 240, 270, 300 s, and prints the
distance between the *forward* filter's position at t₀ + 30 s (causal: no smoother, no fix
after t₀) and the withheld fix there — as metres and as % of the distance driven in the
outage (the GPS path length) — next to constant-velocity extrapolation from the last two
fixes (t₀ − 1, t₀).

    python benchmarks/bench_car_ins.py [--set key=value ...] [--starts 210 240 ...]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "car_imu_gps"
MAPPING = REPO / "configs" / "inputs" / "car_imu_gps.yaml"
STARTS = (210.0, 240.0, 270.0, 300.0)
OUTAGE_S = 30.0


def outages(starts: tuple[float, ...] = STARTS, overrides: tuple[str, ...] = (),
            outage_s: float = OUTAGE_S) -> list[dict]:
    """One row per outage: end error of the filter and of CV extrapolation, distance driven."""
    from fusecli.config import load_config
    from fusecli.io import read_log
    from fusecli.io.csv_writer import write_canonical_csv
    from fusecli.pipeline import run

    log = read_log([DATA], MAPPING)
    gnss = log["gnss"]
    tg = gnss.t_ns
    pg = gnss.values[:, :2]
    rows = []
    for t0 in starts:
        a_ns, b_ns = round(t0 * 1e9), round((t0 + outage_s) * 1e9)
        end = int(np.flatnonzero(tg == b_ns)[0])
        last = int(np.flatnonzero(tg == a_ns)[0])
        keep = (tg <= a_ns) | (tg > b_ns)
        cut = dict(log.streams)
        cut["gnss"] = type(gnss)(tg[keep], gnss.values[keep], gnss.components, gnss.unit,
                                 gnss.frame)
        log_cut = type(log)(cut, list(log.sources))
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "car_cut.csv"
            write_canonical_csv(log_cut, path)
            cfg = load_config(REPO / "configs" / "car_ins.yaml",
                              ["filter.smoother=none", *overrides])
            res = run(cfg, [str(path)])
        k = int(np.searchsorted(res.t_ns, b_ns))
        k = min(k, len(res.t_ns) - 1)
        est = res.position[k, :2]
        err = float(np.linalg.norm(est - pg[end]))
        v = (pg[last] - pg[last - 1]) / ((tg[last] - tg[last - 1]) * 1e-9)
        cv = pg[last] + v * outage_s
        dist = float(np.sum(np.linalg.norm(np.diff(pg[last:end + 1], axis=0), axis=1)))
        rows.append({"start_s": t0, "distance_m": dist, "error_m": err,
                     "error_pct": 100 * err / dist,
                     "cv_error_m": float(np.linalg.norm(cv - pg[end])),
                     "cv_pct": 100 * float(np.linalg.norm(cv - pg[end])) / dist,
                     "t_est_s": float(res.t_ns[k] * 1e-9),
                     "theta_deg": float(np.degrees(res.column("theta")[k])),
                     "b_gz": float(res.column("b_gz")[k])})
    return rows


def main() -> None:
    """Print the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="config override key=value")
    ap.add_argument("--starts", type=float, nargs="*", default=list(STARTS))
    a = ap.parse_args()
    rows = outages(tuple(a.starts), tuple(a.set))
    print(f"{'outage':>12s} {'driven m':>9s} {'fuse m':>8s} {'fuse %':>7s} {'CV m':>7s} "
          f"{'CV %':>6s}  θ, b_gz at the end")
    for r in rows:
        print(f"{r['start_s']:5.0f}–{r['start_s'] + OUTAGE_S:<5.0f} {r['distance_m']:9.0f} "
              f"{r['error_m']:8.1f} {r['error_pct']:7.2f} {r['cv_error_m']:7.0f} "
              f"{r['cv_pct']:6.1f}  {r['theta_deg']:.2f}°, {r['b_gz']:.5f} rad/s")
    pct = [r["error_pct"] for r in rows]
    print(f"worst {max(pct):.2f} % of the distance driven, mean {np.mean(pct):.2f} %")


if __name__ == "__main__":
    main()
