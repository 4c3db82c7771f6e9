"""``fuse inspect``: per-stream summary of one or more logs."""

from __future__ import annotations

import json

import click

from fusecli.cli.options import FORMAT, INPUT, LOGS
from fusecli.inspect import format_report, inspect_log
from fusecli.io import read_log


@click.command("inspect")
@LOGS
@INPUT
@FORMAT
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON (for scripts).")
def command(logs: tuple[str, ...], mapping: str | None, fmt: str | None, as_json: bool) -> None:
    """Summarise the streams of a log: samples, rate, jitter, gaps, repairs, ranges, units.

    Likely unit mistakes (a gyro in deg/s read as rad/s, an accelerometer in g) are flagged.

    \b
    Examples:
      fuse inspect sample_logs/phone.csv
      fuse inspect ../shared/data/sfapp/rotation.txt --json
      fuse inspect ../shared/data/xio_fusion/sensor_data.csv -i configs/inputs/xio_fusion.yaml
      fuse inspect ../shared/data/mag_sphere/full_sphere -i configs/inputs/mag_sphere.yaml
      cat log.csv | fuse inspect -
    """
    log = read_log(list(logs), mapping, fmt)
    report = inspect_log(log)
    if as_json:
        click.echo(json.dumps(report, indent=2))
    else:
        click.echo(format_report(report))
