"""``fuse convert``: a log in any readable format to canonical CSV or ROS 2 MCAP.

A trajectory.csv of ``fuse run`` becomes the estimate's ROS 2 messages (nav_msgs/Odometry,
/tf, and sensor_msgs/NavSatFix when the report.json beside it has the ENU origin), every row.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from fusecli.cli.options import FORMAT, INPUT, LOGS
from fusecli.errors import ConfigError
from fusecli.io import read_log
from fusecli.io.csv_writer import write_canonical_csv
from fusecli.io.outputs import check_output_arg, refuse_inputs
from fusecli.log import SensorLog

if TYPE_CHECKING:
    from fusecli.calibration.result import Calibration
    from fusecli.results import RunResult


@click.command("convert")
@LOGS
@INPUT
@FORMAT
@click.option("-o", "--output", required=True, metavar="OUT",
              help="Output file: .csv (canonical CSV), .mcap (ROS 2 MCAP), or - for CSV on stdout.")
@click.option("--calibration", "-c", "calibration", default=None, metavar="CALIB.yaml",
              help="Apply a calibration from `fuse calibrate` (every part: gyro/acc offset, "
                   "sensitivity, misalignment, bias track; magnetometer hard/soft iron and "
                   "its nonlinear section; wheel radii) before writing; - reads it from stdin.")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress bars on stderr (messages and warnings are still printed).")
def command(logs: tuple[str, ...], mapping: str | None, fmt: str | None, output: str,
            calibration: str | None = None, quiet: bool = False) -> None:
    """Convert a log to canonical CSV (SI units, one wide file) or to ROS 2 MCAP.

    A trajectory.csv written by `fuse run` converts to nav_msgs/Odometry and /tf (every row;
    NavSatFix too when the report.json beside it gives the ENU origin), as trajectory.mcap;
    so does a TUM file (t tx ty tz qx qy qz qw) to .mcap.

    The output is written to a temporary file and renamed when complete. Reader warnings
    (dropped NaNs, duplicate stamps, …) go to stderr.

    \b
    Examples:
      fuse convert ../shared/data/sfapp/rotation.txt -o rotation.csv
      fuse convert ../shared/data/xio_fusion/sensor_data.csv -i configs/inputs/xio_fusion.yaml \\
          -o xio.mcap
      fuse convert log.mcap -o - | head
      fuse calibrate log.csv -o - | fuse convert log.csv --calibration - -o calibrated.csv
      fuse convert out/trajectory.csv -o estimate.mcap
    """
    check_output_arg(output)
    suffix = Path(output).suffix.lower()
    if output != "-" and suffix not in (".csv", ".mcap"):
        raise ConfigError(f"cannot tell the output format from {output!r}",
                          where="--output", hint="use a .csv or .mcap file name, or -")
    refuse_inputs([output], [*logs, mapping, calibration])
    if calibration == "-" and "-" in logs:
        raise ConfigError("stdin cannot carry both the log and the calibration",
                          where="fuse convert", hint="stdin carries one file: name the other")
    calib = None
    if calibration is not None:  # read first: a bad calibration fails before a long read
        from fusecli.calibration.result import load_calibration

        calib = load_calibration(calibration)
    if suffix == ".mcap" and logs and all(Path(p).suffix.lower() == ".tum" for p in logs):
        _tum_mcap(logs, output)  # a TUM trajectory (t tx ty tz qx qy qz qw): Odometry, /tf
        return
    from fusecli import progress

    with progress.shown(not quiet):  # bars (reading, writing) on a terminal unless -q
        log = read_log(list(logs), mapping, fmt)
        for w in log.warnings:
            click.echo(f"fuse: warning: {w}", err=True)
        if calib is not None:
            log = _calibrated(log, calib)
        with progress.task(f"writing {Path(output).name if output != '-' else 'stdout'}"):
            if output == "-" or suffix == ".csv":
                write_canonical_csv(log, output)
            elif suffix == ".mcap":
                from fusecli.io.trajectory_mcap import trajectory_from_log

                traj = trajectory_from_log(log)
                if traj is not None:  # a trajectory.csv: Odometry, /tf (and NavSatFix)
                    _trajectory_mcap(traj, logs, output)
                else:
                    from fusecli.io.mcap_writer import write_mcap

                    write_mcap(log, output)
    if output != "-":
        counts = [f"{k} {len(s)}" for k, s in log.items()]
        more = f", and {len(counts) - 12} more streams" if len(counts) > 12 else ""
        click.echo(f"fuse: wrote {output} ({', '.join(counts[:12])}{more})", err=True)


def _calibrated(log: SensorLog, calib: Calibration) -> SensorLog:
    """The log with the calibration applied, as ``fuse run --calibration`` applies it."""
    from fusecli.calibration.result import apply_calibration

    out = apply_calibration(log, calib)
    done = out.meta.get("calibrated") or []
    if done:
        click.echo(f"fuse: calibrated {', '.join(done)}", err=True)
    else:
        click.echo("fuse: warning: the calibration has no section for any stream of the log "
                   f"(streams: {', '.join(log)}); written uncalibrated", err=True)
    return out


def _trajectory_mcap(traj: object, logs: tuple[str, ...], output: str) -> None:
    """Write a trajectory's Odometry, /tf (and NavSatFix) to ``output`` atomically."""
    import json

    from fusecli.io.atomic import atomic_path
    from fusecli.io.trajectory_mcap import write_trajectory_mcap

    ref = None
    report = Path(logs[0]).parent / "report.json" if logs and logs[0] != "-" else None
    if report is not None and report.is_file():
        try:
            ref = json.loads(report.read_text()).get("enu_reference")
        except (OSError, ValueError, AttributeError):
            ref = None
    if logs and logs[0] != "-":
        from fusecli.cli.evaluate_cmd import declared_frame

        if declared_frame(logs[0]) == "NED":  # output.frame NED: MCAP is ENU (REP 103)
            traj = _ned_to_enu(traj)  # type: ignore[arg-type]
    with atomic_path(output) as tmp:
        write_trajectory_mcap(traj, tmp, rate_hz=None, enu_reference=ref)  # type: ignore[arg-type]


def _ned_to_enu(traj: RunResult) -> RunResult:
    """A trajectory of a NED run (``output.frame: NED``) in ENU: positions, velocities,
    ``qw…qz``, a planar heading (ψ = π/2 − h) and yaw rate turned back (the NED↔ENU change is
    its own inverse); the quaternion of Euler or planar states is rebuilt from the ENU states
    (``fusecli.heading.state_orientation``, as ``fuse run`` builds it)."""
    import dataclasses

    from fusecli.heading import state_orientation
    from fusecli.pipeline import to_ned

    out = to_ned(traj)
    if not all(c in traj.state_names for c in ("qw", "qx", "qy", "qz")):
        cols = {n: out.x[:, j] for j, n in enumerate(out.state_names)}
        out = dataclasses.replace(out, quaternion=state_orientation(cols))
    return out


def _tum_mcap(logs: tuple[str, ...], output: str) -> None:
    """Write a TUM trajectory's poses as Odometry and /tf (no covariance: -1)."""
    import numpy as np

    from fusecli.io.trajectory import read_tum
    from fusecli.results import RunResult

    if len(logs) != 1:
        raise ConfigError("one TUM trajectory converts at a time", where="fuse convert",
                          hint="convert each .tum file on its own")
    t, pos, q = read_tum(logs[0])
    n = len(t)
    names = ("x", "y", "z", "qw", "qx", "qy", "qz")
    traj = RunResult(t_ns=t, state_names=names, x=np.column_stack([pos, q]),
                     std=np.full((n, 7), np.nan), quaternion=q, position=pos)
    _trajectory_mcap(traj, logs, output)
    click.echo(f"fuse: wrote {output} (Odometry and /tf, {n} poses)", err=True)
