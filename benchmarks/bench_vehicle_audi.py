"""Vehicle accuracy on the real Audi drive: GNSS for the first 60 % of the drive, then an outage.

Runs a vehicle config (default ``configs/vehicle.yaml``: ``vehicle_4w``, all four wheel speeds
+ gated GNSS; the drive has no gyro) on ``../shared/data/audi_odometry/drive1.csv`` with the
GNSS fixes after ``--fraction`` of the drive removed, and prints the distance to the held-back
GPS track after 20, 40 and 60 s of outage and at its end, as metres and as % of the distance
driven in the outage (integrated wheel speeds) — next to dead reckoning from the filter's
state at the cut with the rear wheels and nominal radii.

    python benchmarks/bench_vehicle_audi.py [--fraction 0.5 0.6 0.7] [--config CFG] [--set k=v]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "audi_odometry" / "drive1.csv"
NOMINAL_RADIUS = 0.31
REAR_TRACK = 1.62
MARKS_S = (0.0, 20.0, 40.0, 60.0)
#: the logger's GNSS latency on this drive (a fix stamped t is the position at t − 0.75 s:
#: lag scan against the smoothed wheel track, configs/vehicle.yaml); the held-back fixes are
#: compared with the estimate at that instant, whatever latency the config under test assumes
GNSS_LATENCY_S = 0.75


def outage_errors(fraction: float = 0.6, smoother: str = "none",
                  config: Path | None = None, overrides: tuple[str, ...] = (),
                  latency_s: float = GNSS_LATENCY_S) -> dict:
    """Run a vehicle config with GNSS cut at ``fraction``; errors against the held-back fixes
    (each at its stamp less the GNSS latency ``latency_s``)."""
    from fusecli.calibration.wheel_radius import dead_reckon
    from fusecli.config import load_config
    from fusecli.io import read_log
    from fusecli.io.csv_writer import write_canonical_csv
    from fusecli.models.sensors.gnss import LocalENU
    from fusecli.pipeline import run

    log = read_log([DATA], REPO / "configs" / "inputs" / "audi_odometry.yaml")
    gnss = log["gnss"]
    t0, t1 = log.t_start_ns, log.t_end_ns
    t_cut = t0 + int(fraction * (t1 - t0))
    held = gnss.between(t_cut, t1 + 1)
    log.streams["gnss"] = gnss.between(t0, t_cut)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "drive_cut.csv"
        write_canonical_csv(log, path)
        cfg = load_config(config or REPO / "configs" / "vehicle.yaml",
                          [f"filter.smoother={smoother}", *overrides])
        res = run(cfg, [str(path)])
    ref = res.report["enu_reference"]
    enu = LocalENU(ref["lat_deg"], ref["lon_deg"], ref["alt_m"]).to_enu(
        held.column("lat"), held.column("lon"), np.zeros(len(held)))[:, :2]
    # a fix stamped t describes t − τ: compare there (at t the along-track error gains v·τ)
    t_fix = held.t_ns - round(latency_s * 1e9)
    est = np.column_stack([np.interp(t_fix, res.t_ns, res.position[:, j]) for j in (0, 1)])
    err = np.linalg.norm(est - enu, axis=1)
    # distance driven in the outage and dead reckoning from the filter's state at the cut
    wheels = log["wheels"].between(t_cut, t1 + 1)
    tw = (wheels.t_ns - t_cut) * 1e-9
    speeds = np.column_stack([wheels.column(c) for c in ("fl", "fr", "rl", "rr")])
    dist = np.concatenate([[0.0], np.cumsum(np.diff(tw) * NOMINAL_RADIUS
                                            * speeds[1:].mean(axis=1))])
    k = int(np.searchsorted(res.t_ns, t_cut))
    h_col = res.column("h")
    p0 = res.position[k, :2]
    dr = np.column_stack(dead_reckon(tw, wheels.column("rl"), wheels.column("rr"), NOMINAL_RADIUS,
                                     NOMINAL_RADIUS, REAR_TRACK, float(h_col[k]),
                                     (float(p0[0]), float(p0[1])))[:2])
    dr_at = np.column_stack([np.interp(t_fix, wheels.t_ns, dr[:, j]) for j in (0, 1)])
    err_dr = np.linalg.norm(dr_at - enu, axis=1)
    th = (held.t_ns - t_cut) * 1e-9
    out = {"outage_s": (t1 - t_cut) * 1e-9, "distance_m": float(dist[-1]),
           "fixes_held_back": len(held), "final_m": float(err[-1]),
           "max_m": float(err.max()), "rms_m": float(np.sqrt(np.mean(err**2))),
           "dr_final_m": float(err_dr[-1]), "marks": {}}
    for s in (*MARKS_S, th[-1]):
        j = int(np.argmin(np.abs(th - s)))
        d = float(np.interp(th[j], tw, dist))
        out["marks"][float(th[j])] = (float(err[j]), d, float(err_dr[j]))
    scales = [n for n in ("kfl", "kfr", "krl", "krr", "kl", "kr") if n in res.state_names]
    out["scales"] = {n: float(res.column(n)[k]) for n in scales}
    gn = res.sensors.get("gnss")
    if gn is not None:
        out["gnss_rejected"] = int(np.sum(gn.rejected))
        out["gnss_updates"] = len(gn.t_ns)
    out["nis_mean"] = {n: (float(np.nanmean(st.nis)), st.dof) for n, st in res.sensors.items()}
    return out


def main() -> None:
    """Print the outage errors."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fraction", type=float, nargs="+", default=[0.6],
                    help="GNSS kept for this fraction of the drive (several: one run each)")
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--gnss-latency", type=float, default=GNSS_LATENCY_S,
                    help="age of a held-back fix at its stamp [s] (the reference's instant)")
    args = ap.parse_args()
    name = (args.config or Path("configs/vehicle.yaml")).name
    ends = []
    for fraction in args.fraction:
        r = outage_errors(fraction, config=args.config, overrides=tuple(args.overrides),
                          latency_s=args.gnss_latency)
        _print(name, fraction, r)
        e, d, _ = list(r["marks"].values())[-1]
        ends.append(100 * e / d)
    if len(ends) > 1:
        print("end-of-outage error, % of the distance: "
              + ", ".join(f"{f:.2f}: {e:.2f} %" for f, e in zip(args.fraction, ends, strict=True))
              + f"; mean {np.mean(ends):.2f} %")


def _print(name: str, fraction: float, r: dict) -> None:
    print(f"Audi drive1, GNSS for the first {100 * fraction:.0f} %, then a "
          f"{r['outage_s']:.0f} s outage ({r['fixes_held_back']} fixes held back, "
          f"{r['distance_m']:.0f} m driven):")
    print(f"  {name}: scales at the cut " + ", ".join(f"{k} {v:.5f}"
                                                     for k, v in r["scales"].items()))
    if "gnss_updates" in r:
        print(f"  GNSS updates {r['gnss_updates']}, rejected by the gate {r['gnss_rejected']}")
    print("  NIS mean (expected: the dof) " + ", ".join(
        f"{n} {m:.2f} (dof {d})" for n, (m, d) in r["nis_mean"].items()))
    print("  after outage [s]   distance [m]   fuse error [m] (% of distance)   "
          "rear-wheel DR, nominal radii [m]")
    for s, (e, d, edr) in r["marks"].items():
        pct = 100 * e / d if d > 0 else float("nan")
        print(f"  {s:14.0f}   {d:12.0f}   {e:14.1f} ({pct:5.2f} %)            {edr:10.1f}")
    print(f"  over the outage: max {r['max_m']:.1f} m, RMS {r['rms_m']:.1f} m")

if __name__ == "__main__":
    main()
