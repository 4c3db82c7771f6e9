"""``fuse calibrate``: read a log, run ``calibrate_log``, write one calibration YAML."""

from __future__ import annotations

import sys

import click

from fusecli.cli.options import FORMAT, INPUT


@click.command("calibrate")
@click.argument("logs", nargs=-1, required=True)
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    help="YAML with a `calibrate:` section (noise, standstill, vehicle, …).",
)
@INPUT
@FORMAT
@click.option(
    "-o", "--output", default="-", show_default=True, help="Output YAML path, or - for stdout."
)
@click.option("--quiet", "-q", is_flag=True,
              help="No progress bars or progress messages on stderr (results and warnings "
                   "are still printed).")
def command(
    logs: tuple[str, ...],
    config_path: str | None,
    mapping: str | None,
    fmt: str | None,
    output: str,
    quiet: bool = False,
) -> None:
    """Calibrate sensors from a log and write one YAML with every parameter.

    \b
    Runs what the log allows: rests → gyro bias (track) and noise; rests in several
    attitudes → accelerometer ellipsoid; a turned magnetometer → hard/soft iron;
    wheels + GNSS → rear-wheel radii. Parameters use the x-io Fusion form
    (misalignment @ (sensitivity * (raw − offset)); soft_iron @ (raw − hard_iron)),
    with uncertainties, fit quality, and `not_calibrated` reasons.

    \b
    Examples:
      fuse calibrate ../shared/data/sfapp/rotation.txt -o calib.yaml
      fuse calibrate ../shared/data/mag_sphere/full_sphere -i configs/inputs/mag_sphere.yaml -o -
      fuse calibrate drive1.csv -i configs/inputs/audi_odometry.yaml --config car.yaml -o -
    \b
    car.yaml:
      calibrate:
        vehicle: {track: 1.62, nominal_radius: 0.31, left: rl, right: rr}
    """
    from fusecli.calibration.pipeline import calibrate_log
    from fusecli.calibration.result import dump_calibration
    from fusecli.io import read_log
    from fusecli.io.outputs import check_output_arg, refuse_inputs

    check_output_arg(output)
    refuse_inputs([output], [*logs, mapping, config_path])
    from fusecli.config import CalibrateConfig, load_calibrate_config

    cfg = load_calibrate_config(config_path) if config_path is not None else CalibrateConfig()
    from fusecli import progress
    from fusecli.jitnotice import compile_notice

    with progress.shown(not quiet):  # bars (reading, calibrating) on a terminal unless -q
        log = read_log(list(logs), mapping if mapping is not None else cfg.input, fmt)
        for w in log.warnings:
            click.echo(f"fuse: warning: {w}", err=True)
        with progress.task("calibrating", unit="step") as bar:
            def note(msg: str) -> None:
                if not quiet:
                    progress.echo(f"fuse calibrate: {msg}")

            def step(msg: str) -> None:
                bar.update()  # a step of the calibration finished
                note(msg)

            with compile_notice(note):
                calib = calibrate_log(log, cfg, progress=step)
    for what, why in calib.not_calibrated.items():
        click.echo(f"fuse calibrate: not calibrated: {what}: {why}", err=True)
    text = dump_calibration(calib)
    if output == "-":
        from fusecli.io.outputs import stdout_errors

        with stdout_errors():
            sys.stdout.write(text)
            sys.stdout.flush()
        return
    from fusecli.io.atomic import atomic_open

    with atomic_open(output, "w") as fh:
        fh.write(text)
    click.echo(f"fuse calibrate: wrote {output}", err=True)
