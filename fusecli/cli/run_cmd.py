"""``fuse run``: run a YAML-configured pipeline over a log and write its results."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable

import click

from fusecli.cli.options import INPUT
from fusecli.config import Config, load_config
from fusecli.io.outputs import check_output_arg, refuse_inputs


@click.command("run")
@click.argument("config", type=click.Path(dir_okay=False, allow_dash=True))
@click.argument("logs", nargs=-1, metavar="LOG...")
@click.option("-o", "--output", default=None, metavar="OUTDIR",
              help="Folder for trajectory.csv, trajectory.tum, trajectory.mcap (ROS 2), "
                   "report.json, recording.rrd (report.html with output.plots: true); - "
                   "streams trajectory.csv to stdout.")
@INPUT
@click.option("--calibration", "-c", default=None, metavar="CALIB.yaml",
              help="Calibration from `fuse calibrate` (- reads it from stdin).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a config key, e.g. --set filter.type=ukf (repeatable).")
@click.option("--print-config", is_flag=True, help="Print the fully resolved config and exit.")
@click.option("--no-rerun", is_flag=True, help="Do not write recording.rrd.")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress messages or bars on stderr (warnings are still printed).")
def command(config: str, logs: tuple[str, ...], output: str | None, mapping: str | None,
            calibration: str | None, overrides: tuple[str, ...], print_config: bool,
            no_rerun: bool, quiet: bool) -> None:
    """Run the models and filter of CONFIG over LOG(s) and write the results.

    \b
    Examples:
      fuse run configs/ahrs.yaml sample_logs/phone.csv -o out/
      fuse run configs/imu.yaml sample_logs/phone.csv -o out/ --set filter.smoother=none
      fuse run configs/sfapp_ahrs.yaml ../shared/data/sfapp/rotation.txt -o out/
      fuse calibrate log.txt -o - | fuse run configs/ahrs.yaml log.txt --calibration - -o out/
      cat log.csv | fuse run configs/imu.yaml - -o - | head
      fuse run configs/ahrs.yaml --print-config --set filter.type=ukf
    """
    from fusecli.errors import ConfigError

    stdin_users = [what for what, arg in (("the config", config), ("the calibration",
                                                                      calibration))
                   if arg == "-"] + ["the log"] * list(logs).count("-")
    if len(stdin_users) > 1:
        a, b = stdin_users[:2]
        raise ConfigError(f"stdin cannot carry both {a} and {b}" if a != b
                          else "stdin (-) is named twice as a log", where="fuse run",
                          hint="stdin carries one file: name the others")
    text = sys.stdin.read() if config == "-" else None
    cfg = load_config(config, list(overrides), text=text)
    if print_config:
        click.echo(cfg.to_yaml(), nl=False)
        return
    if not logs:
        raise ConfigError("no log given", where="fuse run",
                          hint="fuse run CONFIG LOG... -o OUTDIR (see --help)")
    if output is None:
        raise ConfigError("no output given", where="fuse run",
                          hint="-o OUTDIR writes the result files; -o - streams the trajectory")
    check_output_arg(output)
    inputs = [config, *logs, mapping, calibration]
    if output != "-":
        from fusecli.io.staging import check_output_folder, planned_targets

        check_output_folder(output)
        refuse_inputs(planned_targets(output), inputs)

    from fusecli import progress

    def say(msg: str) -> None:
        if not quiet:
            progress.echo(f"fuse: {msg}")

    from fusecli.jitnotice import compile_notice

    # bars (reading, filtering, smoothing, writing) on a terminal unless -q
    with compile_notice(say), progress.shown(not quiet):
        _run_and_write(cfg, logs, output, calibration, mapping, no_rerun, say, inputs)


def _run_and_write(cfg: Config, logs: tuple[str, ...], output: str, calibration: str | None,
                   mapping: str | None, no_rerun: bool, say: Callable[[str], None],
                   inputs: list[str | None]) -> None:
    """The job of ``fuse run`` once the arguments are checked (``fusecli.api.run``)."""
    from fusecli.api import run

    result = run(cfg, list(logs), calibration=calibration, mapping=mapping, progress=say)
    result.inputs = [i for i in inputs if i is not None]
    for w in result.warnings:  # warnings are never silenced (-q hides progress only)
        click.echo(f"fuse: warning: {w}", err=True)
    if output == "-":
        result.write_csv("-")
        return
    from fusecli.cli import invocation

    command = " ".join(["fuse", *(shlex.quote(a) for a in invocation())])
    result.write(output, rerun=not no_rerun, say=say, command=command)
