"""Options shared by several commands (log paths, input mapping, output)."""

from __future__ import annotations

import click

LOGS = click.argument("logs", nargs=-1, required=True, metavar="LOG...")
INPUT = click.option(
    "--input", "-i", "mapping", type=click.Path(dir_okay=False), default=None,
    help="YAML mapping (or config with an 'input:' section) describing the log's layout; "
         "see configs/inputs/.",
)
FORMAT = click.option(
    "--format", "fmt", type=click.Choice(["auto", "canonical", "csv", "sfapp", "mcap"]),
    default=None, help="Force the reader instead of detecting it.",
)
