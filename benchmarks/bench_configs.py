"""Accuracy of every shipped config on simulated logs: RMS errors and NEES against the truth.

For each config, simulates ``--seeds`` logs of its scenario with ``fuse simulate``, runs
``fuse run`` (library calls), and prints attitude RMSE (total / heading / inclination, degrees),
position RMSE (m) and the average NEES of the evaluated states from the written standard
deviations (diagonal covariance: a NEES near the number of states means consistent σ).

    python benchmarks/bench_configs.py [--seeds 3] [--duration 120]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CASES = {  # config: (scenario, evaluate with --align, simulate rate)
    "ahrs.yaml": ("phone", False, 200),
    "imu.yaml": ("phone", False, 200),
    "rigid_body.yaml": ("phone", False, 100),
    "odometry.yaml": ("car", True, None),
    "vehicle.yaml": ("car", False, None),
    "tracking_cv.yaml": ("target", False, None),
    "tracking_ct.yaml": ("target", False, None),
}


def _nees_attitude(traj: dict, truth: dict, t: np.ndarray) -> float:
    from fusecli.evaluate import interpolate_quaternions, quat_multiply

    q = np.column_stack([traj[c] for c in ("qw", "qx", "qy", "qz")])
    qr = interpolate_quaternions(truth["t_ns"], truth["q"], t)
    e = quat_multiply(q, qr * [1, -1, -1, -1])
    e *= np.sign(e[:, :1])
    dtheta = 2 * e[:, 1:]  # world-frame small-angle error, as the filter defines it
    sig = np.column_stack([traj["std_tilt_x"], traj["std_tilt_y"], traj["std_heading"]])
    return float(np.mean(np.sum((dtheta / sig) ** 2, axis=1)))


def run_case(config: str, seed: int, duration: float, work: Path) -> dict[str, float]:
    """Simulate, run and score one config on one seed."""
    from fusecli.cli.evaluate_cmd import load_trajectory
    from fusecli.config import load_config
    from fusecli.evaluate import enu_frame_shift, score
    from fusecli.io.table import read_table
    from fusecli.pipeline import run, write_outputs

    scenario, align, rate = CASES[config]
    log = work / f"{scenario}_{seed}.csv"
    if not log.exists():
        cmd = [sys.executable, "-m", "fusecli", "simulate", scenario, "-o", str(log),
               "--duration", str(duration), "--seed", str(seed)]
        if rate:
            cmd += ["--rate", str(rate)]
        subprocess.run(cmd, check=True, capture_output=True)
    truth_path = log.with_name(log.name.replace(".csv", ".truth.csv"))
    cfg = load_config(REPO / "configs" / config)
    res = run(cfg, [str(log)])
    out = work / f"out_{config}_{seed}"
    write_outputs(res, cfg, out, rerun=False)
    t, q, pos = load_trajectory(str(out / "trajectory.csv"))
    tr, qr, pr = load_trajectory(str(truth_path))
    cols = read_table(truth_path, str(truth_path)).columns
    shift = enu_frame_shift(out / "trajectory.csv", cols) if pos is not None else None
    if shift is not None and not align:  # into the truth's ENU frame (planar: east, north)
        shift[2] = 0.0 if "pz" not in res.state_names else shift[2]
        pos = pos + shift
    moving = (np.nan_to_num(cols["moving_v"]) > 0.5) if "moving_v" in cols else None
    s = score(t, q, pos, tr, qr, pr, moving, skip_s=2.0, align=align)
    row = {k: v for k, v in s.as_dict().items() if isinstance(v, float)}
    traj = {c: res.x[:, i] for i, c in enumerate(res.state_names)}
    traj.update({f"std_{c}": res.std[:, i] for i, c in enumerate(res.state_names)})
    traj.update(res.extra)
    if q is not None and qr is not None and "std_heading" in traj:
        keep = np.all(np.isfinite(qr), axis=1)
        row["nees_attitude"] = _nees_attitude(traj, {"t_ns": tr[keep], "q": qr[keep]}, t)
    if pos is not None and pr is not None and not align and "std_px" in traj:
        pi = np.column_stack([np.interp(t, tr, pr[:, j]) for j in (0, 1)])
        e = np.column_stack([traj["px"], traj["py"]]) - pi
        if shift is not None:
            e += shift[:2]
        sig = np.column_stack([traj["std_px"], traj["std_py"]])
        row["nees_position_xy"] = float(np.mean(np.sum((e / sig) ** 2, axis=1)))
    return row


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=120.0)
    args = ap.parse_args()
    keys = ["attitude_total_deg", "attitude_heading_deg", "attitude_inclination_deg",
            "position_rmse_m", "nees_attitude", "nees_position_xy"]
    print(f"{'config':18s}" + "".join(f"{k:>26s}" for k in keys))
    with tempfile.TemporaryDirectory() as tmp:
        for config in CASES:
            rows = [run_case(config, seed, args.duration, Path(tmp))
                    for seed in range(args.seeds)]
            line = f"{config:18s}"
            for k in keys:
                vals = [r[k] for r in rows if r.get(k) is not None]
                line += f"{np.mean(vals):26.3f}" if vals else f"{'—':>26s}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
