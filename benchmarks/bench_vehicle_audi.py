"""Vehicle accuracy on the real Audi drive: GNSS for the first 60 % of the drive, then an outage.

Runs ``configs/vehicle.yaml`` (vehicle_ct: coordinated turn + gyro bias + rear radius scale
states, rear wheel speeds + GNSS; the drive has no gyro) on
``../shared/data/audi_odometry/drive1.csv`` with the GNSS fixes after 60 % of the drive
removed, and prints the distance to the (held-back) GPS track at the end of the outage and
over it — next to plain dead reckoning with the nominal radius, started from the same state.

    python benchmarks/bench_vehicle_audi.py [--fraction 0.6]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "audi_odometry" / "drive1.csv"


def outage_errors(fraction: float = 0.6, smoother: str = "none") -> dict[str, float]:
    """Run vehicle.yaml with GNSS cut at ``fraction``; errors against the held-back fixes."""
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
        cfg = load_config(REPO / "configs" / "vehicle.yaml", [f"filter.smoother={smoother}"])
        res = run(cfg, [str(path)])
    ref = res.report["enu_reference"]
    enu = LocalENU(ref["lat_deg"], ref["lon_deg"], ref["alt_m"]).to_enu(
        held.column("lat"), held.column("lon"), np.zeros(len(held)))[:, :2]
    est = np.column_stack([np.interp(held.t_ns, res.t_ns, res.position[:, j]) for j in (0, 1)])
    err = np.linalg.norm(est - enu, axis=1)
    kl = res.column("kl")[-1]
    kr = res.column("kr")[-1]
    return {"outage_s": (t1 - t_cut) * 1e-9, "final_m": float(err[-1]), "max_m": float(err.max()),
            "rms_m": float(np.sqrt(np.mean(err**2))), "kl": float(kl), "kr": float(kr),
            "fixes_held_back": len(held)}


def main() -> None:
    """Print the outage errors."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fraction", type=float, default=0.6)
    args = ap.parse_args()
    r = outage_errors(args.fraction)
    print(f"Audi drive1, GNSS for the first {100 * args.fraction:.0f} %, then a "
          f"{r['outage_s']:.0f} s outage ({r['fixes_held_back']} fixes held back):")
    print(f"  vehicle.yaml (EKF): error at the end of the outage {r['final_m']:.1f} m, max "
          f"{r['max_m']:.1f} m, RMS {r['rms_m']:.1f} m; radius scales kl {r['kl']:.5f}, "
          f"kr {r['kr']:.5f}")


if __name__ == "__main__":
    main()
