"""``fuse evaluate``: attitude and position errors of a trajectory against ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from fusecli.errors import InputError


def load_trajectory(path: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(t_ns, quaternion w x y z or None, position or None) from a TUM file or a fuse CSV."""
    t, q, pos, _ = load_trajectory_columns(path)
    return t, q, pos


def load_trajectory_columns(path: str) -> tuple[np.ndarray, np.ndarray | None,
                                                np.ndarray | None, dict[str, np.ndarray]]:
    """As ``load_trajectory``, plus all columns of a CSV (empty for TUM)."""
    p = Path(path)
    if p.suffix.lower() in (".tum", ".txt"):
        from fusecli.io.trajectory import read_tum

        t, pos, q = read_tum(p)
        return t, q, pos, {}
    from fusecli.io.table import read_table

    table = read_table(p, str(p), int_columns=("t_ns",))
    cols = table.columns
    if "t_ns" in cols:
        t = cols["t_ns"].astype(np.int64)
    elif "t" in cols:
        t = np.round(cols["t"] * 1e9).astype(np.int64)
    else:
        raise InputError("no time column 't' or 't_ns'", where=str(p))

    def group(*candidates: tuple[str, ...]) -> np.ndarray | None:
        for names in candidates:
            if all(n in cols for n in names):
                rows = np.column_stack([cols[n] for n in names])
                if rows.shape[1] == 2:  # planar: z = 0
                    rows = np.column_stack([rows, np.zeros(len(rows))])
                return rows
        return None

    q = group(("qw", "qx", "qy", "qz"), ("ori_w", "ori_x", "ori_y", "ori_z"))
    pos = group(("x", "y", "z"), ("px", "py", "pz"), ("pos_x", "pos_y", "pos_z"),
                ("px", "py"), ("x", "y"), ("pos_x", "pos_y"))
    return t, q, pos, cols


@click.command("evaluate")
@click.argument("trajectory", type=click.Path(exists=True, dir_okay=False))
@click.argument("truth", type=click.Path(exists=True, dir_okay=False))
@click.option("--all-samples", is_flag=True,
              help="RMS over all samples (default: over the moving part when the truth has a "
                   "'moving' column).")
@click.option("--skip", type=float, default=0.0, show_default=True,
              help="Ignore the first seconds (filter convergence).")
@click.option("--align", is_flag=True,
              help="Rigidly align the estimated positions to the truth first (Umeyama; for "
                   "dead reckoning, whose frame is its start pose).")
@click.option("--json", "as_json", is_flag=True, help="Print the scores as JSON.")
def command(trajectory: str, truth: str, all_samples: bool, skip: float, align: bool,
            as_json: bool) -> None:
    """Score TRAJECTORY (trajectory.csv or .tum) against TRUTH (a truth CSV or TUM file).

    Attitude error of e = q_est ⊗ q_ref⁻¹: total 2·acos|w|, heading 2·atan|z/w|, inclination
    2·acos√(w²+z²), RMS in degrees; position RMSE, final and maximum error in metres.

    \b
    Examples:
      fuse run configs/ahrs.yaml sample_logs/phone.csv -o out/
      fuse evaluate out/trajectory.csv sample_logs/phone.truth.csv
      fuse evaluate out/trajectory.tum groundtruth.tum --all-samples --json
      fuse evaluate odo/trajectory.csv sample_logs/car.truth.csv --align
    """
    from fusecli.evaluate import enu_frame_shift, score

    t, q, pos, est_cols = load_trajectory_columns(trajectory)
    tr, qr, pr, cols = load_trajectory_columns(truth)
    shift = enu_frame_shift(trajectory, cols) if pos is not None and not align else None
    if shift is not None:
        if est_cols and not any(c in est_cols for c in ("z", "pz", "pos_z")):
            shift[2] = 0.0  # a planar trajectory: compare east and north only
        pos = pos + shift
        click.echo(f"fuse: positions shifted by ({shift[0]:.2f}, {shift[1]:.2f}, {shift[2]:.2f}) m "
                   "from fuse's ENU origin (first GNSS fix, report.json) to the truth's",
                   err=True)
    moving = None
    if not all_samples:
        for name in ("moving", "moving_v"):
            if name in cols:
                moving = np.nan_to_num(cols[name]) > 0.5
    if q is None and pos is None:
        raise InputError("the trajectory has neither quaternion nor position columns",
                         where=trajectory)
    if qr is not None:
        keep = np.all(np.isfinite(qr), axis=1)
        tr_q, qr = tr[keep], qr[keep]
        moving = moving[keep] if moving is not None else None
    else:
        tr_q = tr
    s = score(t, q, pos, tr_q, qr, pr if pr is not None else None, moving, skip_s=skip,
              align=align)
    out = s.as_dict()
    out["over"] = "moving samples" if moving is not None else "all samples"
    if as_json:
        click.echo(json.dumps(out, indent=2))
        return
    click.echo(f"{s.samples} samples ({out['over']})")
    if s.attitude_total_deg is not None:
        click.echo(f"attitude RMS: total {s.attitude_total_deg:.3f}°, heading "
                   f"{s.attitude_heading_deg:.3f}°, inclination {s.attitude_inclination_deg:.3f}°")
    if s.position_rmse_m is not None:
        click.echo(f"position: RMSE {s.position_rmse_m:.3f} m, final {s.position_final_m:.3f} m, "
                   f"max {s.position_max_m:.3f} m")
