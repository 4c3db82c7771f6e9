"""``fuse evaluate``: attitude and position errors of a trajectory against ground truth."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path
from typing import Any

import click
import numpy as np

from fusecli.errors import InputError


def load_trajectory(path: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(t_ns, quaternion w x y z or None, position or None) from a TUM file or a fuse CSV."""
    t, q, pos, _ = load_trajectory_columns(path)
    return t, q, pos


def load_trajectory_columns(path: str) -> tuple[np.ndarray, np.ndarray | None,
                                                np.ndarray | None, dict[str, np.ndarray]]:
    """As ``load_trajectory``, plus all columns of a CSV (empty for TUM); ``-`` reads stdin
    (a TUM file when its first data line is eight numbers, else a CSV)."""
    from fusecli.io.sniff import binary_problem
    from fusecli.io.table import HEAD_BYTES, read_head, read_table

    if path == "-":
        data = sys.stdin.buffer.read()
        problem = binary_problem(data[:HEAD_BYTES])
        if problem is not None or data[:5] == b"\x89MCAP":
            raise InputError(problem or "an MCAP file, not a trajectory", where="<stdin>",
                             hint="pass a trajectory.csv / .tum written by fuse run")
        if _looks_like_tum(data):
            from fusecli.io.trajectory import read_tum

            t, pos, q = read_tum(io.BytesIO(data))  # type: ignore[arg-type]
            return (t, *_tum_parts(q, pos), {})
        table = read_table(data, "<stdin>", int_columns=("t_ns",))
        source = "<stdin>"
    else:
        p = Path(path)
        head = read_head(p, HEAD_BYTES)
        problem = binary_problem(head)
        if problem is not None or head[:5] == b"\x89MCAP":
            raise InputError(problem or "an MCAP file, not a trajectory", where=str(p),
                             hint="pass a trajectory.csv / .tum written by fuse run")
        if p.suffix.lower() in (".tum", ".txt"):
            from fusecli.io.trajectory import read_tum

            first = _first_data_line(head)
            if "," not in first:
                t, pos, q = read_tum(p)
                return (t, *_tum_parts(q, pos), {})
            if _all_numbers(first.split(",")) and len(first.split(",")) == 8:
                # TUM rows written with commas: the same columns
                t, pos, q = read_tum(io.BytesIO(p.read_bytes().replace(b",", b" ")))  # type: ignore[arg-type]
                return (t, *_tum_parts(q, pos), {})
            # a CSV (header t,…) under a .tum/.txt name: read it as what it is
        table = read_table(p, str(p), int_columns=("t_ns",))
        source = str(p)
    cols = table.columns
    if "t_ns" in cols:
        t = cols["t_ns"].astype(np.int64)
    elif "t" in cols:
        if not np.isfinite(cols["t"]).all():
            i = int(np.argmin(np.isfinite(cols["t"])))
            raise InputError(f"time column 't' holds {cols['t'][i]} at row {i + 1}",
                             where=source)
        t = np.round(cols["t"] * 1e9).astype(np.int64)
    else:
        raise InputError("no time column 't' or 't_ns'", where=source)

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


def _tum_parts(q: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """A TUM file's orientations and positions, None for the part that is only filler: a TUM
    row needs both, so ``fuse run`` writes position 0 0 0 for a model without one (attitude
    only) and the identity for one without an orientation; scored, such filler would be a
    trajectory.tum error that trajectory.csv (which has no such columns) does not have."""
    filler_pos = len(pos) > 0 and not np.any(pos)
    filler_q = len(q) > 0 and bool(np.all(q[:, 0] == 1.0) and not np.any(q[:, 1:]))
    if filler_pos and filler_q:  # nothing but filler: leave it to the "nothing to compare"
        return q, pos
    return (None if filler_q else q), (None if filler_pos else pos)


#: NED ↔ ENU: (east, north, up) = (n_E, n_N, −n_D); the same matrix maps both ways
NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def declared_frame(path: str) -> str | None:
    """The world frame ("ENU"/"NED") a fuse output declares in the report.json beside it."""
    if path == "-":
        return None
    report = Path(path).with_name("report.json")
    try:
        doc = json.loads(report.read_text())
        frame = doc.get("frame") or (doc.get("local_frame") or {}).get("axes")
    except (OSError, ValueError, AttributeError):
        return None
    return frame.upper() if isinstance(frame, str) and frame.upper() in ("ENU", "NED") else None


def to_other_frame(q: np.ndarray | None, pos: np.ndarray | None
                   ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Body-to-world quaternions and positions turned from NED into ENU (or back)."""
    from fusecli.evaluate import rotate_world

    return (None if q is None else rotate_world(NED_ENU, q),
            None if pos is None else pos @ NED_ENU.T)


def _first_data_line(data: bytes) -> str:
    """The first line that is neither blank nor a # comment."""
    for line in data[:65536].decode("utf-8", errors="replace").splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            return line
    return ""


def _all_numbers(cells: list[str]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True


def _looks_like_tum(data: bytes) -> bool:
    """True when the first non-comment line holds eight numbers (t tx ty tz qx qy qz qw)."""
    for line in data[:65536].decode("utf-8", errors="replace").splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = line.split()
        try:
            [float(c) for c in cells]
        except ValueError:
            return False
        return len(cells) == 8
    return False


def heading_quaternions(cols: dict[str, np.ndarray]) -> np.ndarray | None:
    """Yaw quaternions (w x y z) from a table's heading column (``h``, ``psi``, ``psi_v`` …)."""
    from fusecli.heading import heading_column, yaw_quaternion

    found = heading_column(cols) if cols else None
    return None if found is None else yaw_quaternion(found[0])


def is_planar(q: np.ndarray, tol: float = 1e-9) -> bool:
    """True when every (finite) orientation is a rotation about z alone (a planar trajectory)."""
    ok = np.isfinite(q).all(axis=1)
    return bool(ok.any()) and bool(np.all(np.abs(q[ok][:, 1:3]) <= tol))


def _what(q: np.ndarray | None, pos: np.ndarray | None) -> str:
    parts = [w for w, a in (("orientations", q), ("positions", pos)) if a is not None]
    return " and ".join(parts) or "neither orientations nor positions"


@click.command("evaluate")
@click.argument("trajectory", type=click.Path(exists=True, dir_okay=False, allow_dash=True))
@click.argument("truth", type=click.Path(exists=True, dir_okay=False, allow_dash=True))
@click.option("--all-samples", is_flag=True,
              help="RMS over all samples (default: over the moving part when the truth has a "
                   "'moving' column).")
@click.option("--skip", type=float, default=0.0, show_default=True,
              help="Ignore the first seconds (filter convergence).")
@click.option("--align", is_flag=True,
              help="Rigidly align the estimated positions to the truth first (Umeyama; for "
                   "dead reckoning, whose frame is its start pose); orientations turn with them.")
@click.option("--align-heading", is_flag=True,
              help="Remove one constant heading (yaw) offset from the orientations before "
                   "scoring (6-D attitude without magnetometer, map frames of unknown "
                   "orientation); prints the offset removed.")
@click.option("--heading-only", is_flag=True,
              help="Score a 3-D attitude against a planar truth's heading (or a planar "
                   "trajectory against a 3-D truth) on heading (yaw) alone; refused otherwise.")
@click.option("--truth-frame", type=click.Choice(["ENU", "NED"], case_sensitive=False),
              default=None,
              help="World frame of the truth [default: its report.json's, else ENU, as fuse's "
                   "simulated truths and TUM/evo files]. A trajectory whose report.json says "
                   "another frame is turned into the truth's before scoring.")
@click.option("--json", "as_json", is_flag=True, help="Print the scores as JSON.")
def command(trajectory: str, truth: str, all_samples: bool, skip: float, align: bool,
            align_heading: bool, heading_only: bool, truth_frame: str | None,
            as_json: bool) -> None:
    """Score TRAJECTORY (trajectory.csv or .tum) against TRUTH (a truth CSV or TUM file).

    Either may be - (stdin). Both must overlap in time and share something to compare
    (orientations and/or positions); quaternions must be unit and finite.

    Attitude error of e = q_est ⊗ q_ref⁻¹: total 2·acos|w|, heading 2·atan|z/w|, inclination
    2·acos√(w²+z²), RMS in degrees; position RMSE, final and maximum error in metres. A planar
    trajectory (a heading column h/psi, the course of vx vy, or yaw-only quaternions) is scored
    on heading alone, against the truth's heading column (psi_v, ct_h …) or quaternion yaw.

    \b
    Examples:
      fuse run configs/ahrs.yaml sample_logs/phone.csv -o out/
      fuse evaluate out/trajectory.csv sample_logs/phone.truth.csv
      fuse evaluate out/trajectory.tum groundtruth.tum --all-samples --json
      fuse evaluate odo/trajectory.csv sample_logs/car.truth.csv --align
      fuse evaluate imu/trajectory.csv sample_logs/phone.truth.csv --align-heading
      fuse run configs/imu.yaml sample_logs/phone.csv -o - | fuse evaluate - truth.csv
    """
    from fusecli.evaluate import (
        enu_frame_shift,
        finite_json,
        increasing_times,
        overlap_check,
        score,
        unit_quaternions,
    )

    if trajectory == "-" and truth == "-":
        raise InputError("stdin can carry the trajectory or the truth, not both",
                         where="fuse evaluate")
    if not np.isfinite(skip) or skip < 0:
        raise InputError(f"--skip must be a number of seconds ≥ 0, got {skip}",
                         where="fuse evaluate --skip")
    t, q, pos, est_cols = load_trajectory_columns(trajectory)
    tr, qr, pr, cols = load_trajectory_columns(truth)
    src_t, src_r = ("<stdin>" if x == "-" else x for x in (trajectory, truth))
    # planar: a heading column (CSV), or a TUM file whose every rotation is about z alone (a
    # CSV with quaternion columns is a 3-D model's, even when it happens to stay level)
    est_heading = q is None and (q := heading_quaternions(est_cols)) is not None
    # a planar TUM of an output.frame NED run: the yaw about up, turned into NED (body z up =
    # world −z), is planar once turned back (its w and z are 0, not its x and y)
    est_heading = est_heading or (not est_cols and q is not None and (is_planar(q) or (
        declared_frame(trajectory) == "NED" and is_planar(to_other_frame(q, None)[0]))))
    ref_heading = qr is None and (qr := heading_quaternions(cols)) is not None
    est_declared = est_heading and bool(est_cols)  # a heading column, not inferred from values
    if q is not None and qr is not None and not heading_only and (
            (ref_heading and not est_heading) or (est_declared and not ref_heading)):
        from fusecli.heading import heading_column

        def holds(side_cols: dict, heading: bool, p: np.ndarray | None) -> str:
            found = heading_column(side_cols) if heading and side_cols else None
            what = (f"a planar heading ({found[1]})" if found else "a planar heading") \
                if heading else "3-D attitude quaternions"
            return what + (" and positions" if p is not None else "")
        raise InputError(
            f"nothing to compare: the trajectory holds {holds(est_cols, est_heading, pos)}, the "
            f"truth {holds(cols, ref_heading, pr)} — a 3-D attitude cannot be scored against a "
            "planar heading", where=src_r,
            hint="is this the truth of the same kind of recording? pass --heading-only to "
                 "score the heading (yaw) alone")
    if q is None and pos is None:
        raise InputError("the trajectory has neither quaternion nor position columns",
                         where=src_t)
    if (q is None or qr is None) and (pos is None or pr is None):
        raise InputError(f"nothing to compare: the trajectory has {_what(q, pos)}, the truth "
                         f"{_what(qr, pr)}", where=src_r,
                         hint="is this the truth of the same kind of recording?")
    increasing_times(t, "trajectory", src_t)
    increasing_times(tr, "truth", src_r)
    pos_t, pos_r = pos, pr
    if q is None or qr is None:
        q = qr = None
    if pos is None or pr is None:
        pos = pr = None
    if align and pos is None:
        click.echo(f"fuse: warning: --align ignored: no positions to align (the trajectory has "
                   f"{_what(q, pos_t)}, the truth {_what(qr, pos_r)})", err=True)
    if align_heading and q is None:
        click.echo("fuse: warning: --align-heading ignored: the trajectory and the truth do not "
                   "both have orientations or headings", err=True)
    if q is not None:
        q = unit_quaternions(t, q, "trajectory", src_t)
    est_frame, ref_frame = declared_frame(trajectory), declared_frame(truth)
    ref_frame_said = (truth_frame.upper() if truth_frame else None) or ref_frame
    if est_frame is not None and est_frame != (ref_frame_said or "ENU"):
        q, pos = to_other_frame(q, pos)
        click.echo(f"fuse: note: the trajectory is in {est_frame} (its report.json), the truth "
                   f"in {ref_frame_said or 'ENU'} ("
                   + ("--truth-frame" if truth_frame else "its report.json" if ref_frame
                      else "assumed; pass --truth-frame NED if it is not")
                   + f"): the trajectory was turned into {ref_frame_said or 'ENU'} before "
                     "scoring", err=True)
    if pos is not None and not np.isfinite(pos).all():
        i = int(np.argmin(np.isfinite(pos).all(axis=1)))
        raise InputError(f"the trajectory's position at t = {t[i] * 1e-9:.6g} s (row {i + 1}) "
                         "is not finite", where=src_t)
    shift = (enu_frame_shift(trajectory, cols) if pos is not None and not align
             and trajectory != "-" else None)
    if shift is not None and pos is not None:
        if (not any(c in est_cols for c in ("z", "pz", "pos_z")) if est_cols
                else not np.any(pos[:, 2])):
            shift[2] = 0.0  # a planar trajectory (TUM: z = 0 on every row): east and north
        # the positions are in the truth's frame by now: a NED truth takes (north, east, down)
        truth_ned = (ref_frame_said or "ENU") == "NED"
        if truth_ned:
            shift = shift @ NED_ENU.T
        pos = pos + shift
        click.echo(f"fuse: positions shifted by ({shift[0]:.2f}, {shift[1]:.2f}, {shift[2]:.2f}) m "
                   f"({'north, east, down' if truth_ned else 'east, north, up'}) from fuse's "
                   "ENU origin (first GNSS fix, report.json) to the truth's", err=True)
    moving = None
    if not all_samples:
        for name in ("moving", "moving_v"):
            if name in cols:
                moving = np.nan_to_num(cols[name]) > 0.5
    # truth rows without a value (NaN: "no truth here") are left out of that comparison
    tr_q, tr_p = tr, tr
    if qr is not None:
        keep = np.all(np.isfinite(qr), axis=1)
        if not keep.any():
            raise InputError("the truth has no finite quaternion", where=src_r)
        tr_q, qr = tr[keep], unit_quaternions(tr[keep], qr[keep], "truth", src_r)
        moving = moving[keep] if moving is not None else None
    if pr is not None:
        keep = np.all(np.isfinite(pr), axis=1)
        if keep.sum() < 2:
            raise InputError("the truth has fewer than 2 finite positions", where=src_r)
        tr_p, pr = tr[keep], pr[keep]
    covered = min(overlap_check(t, ref, skip, src_r) for ref, on in ((tr_q, qr), (tr_p, pr))
                  if on is not None)
    for ref, on, what in ((tr_q, qr, "orientation"), (tr_p, pr, "position")):
        if on is not None and ref.size > 2 and t.size > 2:
            step_ref, step = float(np.median(np.diff(ref))), float(np.median(np.diff(t)))
            if step_ref > 5 * step and step_ref > 5e7:
                click.echo(f"fuse: warning: the truth has one {what} every {step_ref * 1e-9:.3g}"
                           f" s, the trajectory one every {step * 1e-9:.3g} s: the truth is "
                           "interpolated in between, so the errors include its interpolation "
                           "error", err=True)
    if covered < 0.5:
        click.echo(f"fuse: warning: the truth covers only {covered:.0%} of the trajectory's "
                   "time span; only that part is scored", err=True)
    heading_only = q is not None and (heading_only or ref_heading or est_heading)
    s = _score_parts(score, t, q, pos, tr_q, qr, tr_p, pr, moving, skip, align,
                     align_heading=align_heading, heading_only=heading_only)
    out = s.as_dict()
    out["over"] = "moving samples" if moving is not None else "all samples"
    if s.attitude_inclination_deg is not None and 60.0 < s.attitude_inclination_deg <= 120.0:
        click.echo(f"fuse: warning: inclination RMS {s.attitude_inclination_deg:.1f}°: no "
                   "working filter tilts that far from its truth — are the trajectory and the "
                   "truth of the same recording, in the same frame and convention?", err=True)
    if s.attitude_inclination_deg is not None and s.attitude_inclination_deg > 120.0:
        said = (f"the trajectory declares {est_frame or 'no frame'}, the truth "
                f"{ref_frame_said or 'no frame (ENU assumed)'}")
        click.echo(f"fuse: warning: inclination RMS {s.attitude_inclination_deg:.1f}°: the "
                   "two files' world frames likely differ (z up vs z down: ENU vs NED) or one "
                   f"is world-to-body; {said} — pass --truth-frame, or check the conventions "
                   "(body-to-world, w x y z)", err=True)
    if as_json:
        click.echo(json.dumps(finite_json(out), indent=2, allow_nan=False))
        return
    parts = []
    if s.attitude_heading_deg is not None:
        parts.append(f"{s.attitude_samples} {'heading' if s.heading_only else 'attitude'} "
                     f"samples ({out['over']})")
    if s.position_rmse_m is not None:
        parts.append(f"{s.position_samples} position samples")
    click.echo(f"compared {', '.join(parts)} of {s.samples} in the common time span")
    offset = ("" if s.heading_offset_deg is None else
              f" (after removing a constant heading offset of {s.heading_offset_deg:.3f}°)")
    if s.attitude_total_deg is not None:
        click.echo(f"attitude RMS: total {s.attitude_total_deg:.3f}°, heading "
                   f"{s.attitude_heading_deg:.3f}°, inclination {s.attitude_inclination_deg:.3f}°"
                   + offset)
    elif s.attitude_heading_deg is not None:
        click.echo(f"heading RMS: {s.attitude_heading_deg:.3f}° (planar: heading only){offset}")
    if s.position_rmse_m is not None:
        click.echo(f"position: RMSE {s.position_rmse_m:.3f} m, final {s.position_final_m:.3f} m, "
                   f"max {s.position_max_m:.3f} m")


def _score_parts(score: Any, t: np.ndarray, q: np.ndarray | None, pos: np.ndarray | None,
                 tr_q: np.ndarray, qr: np.ndarray | None, tr_p: np.ndarray,
                 pr: np.ndarray | None, moving: np.ndarray | None, skip: float,
                 align: bool, *, align_heading: bool = False, heading_only: bool = False) -> Any:
    """Score attitude and position, each against the truth rows that hold it."""
    import dataclasses

    from fusecli.evaluate import fit_alignment

    opts = {"align_heading": align_heading, "heading_only": heading_only}
    if q is not None and pos is not None and not np.array_equal(tr_q, tr_p):
        rot = fit_alignment(t, pos, tr_p, pr, skip)[0] if align and pr is not None else None
        sa = score(t, q, None, tr_q, qr, None, moving, skip_s=skip, align=align,
                   world_rotation=rot, **opts)
        sp = score(t, None, pos, tr_p, None, pr, None, skip_s=skip, align=align)
        return dataclasses.replace(sp, samples=max(sa.samples, sp.samples),
                                   attitude_samples=sa.attitude_samples,
                                   attitude_total_deg=sa.attitude_total_deg,
                                   attitude_heading_deg=sa.attitude_heading_deg,
                                   attitude_inclination_deg=sa.attitude_inclination_deg,
                                   heading_only=sa.heading_only,
                                   heading_offset_deg=sa.heading_offset_deg)
    ref = tr_q if q is not None else tr_p
    return score(t, q, pos, ref, qr, pr, moving, skip_s=skip, align=align, **opts)
