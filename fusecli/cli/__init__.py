"""The ``fuse`` command line: a thin click group whose commands load lazily.

Each command lives in its own module ``fusecli.cli.<name>_cmd`` exposing ``command``; the group
imports it only when that command runs, so ``fuse --help`` and small commands start fast.
``main`` maps FuseError to its exit code (2 for user mistakes) with a one-line message, ends
quietly on a closed stdout pipe, and turns anything else into exit 1.
"""

from __future__ import annotations

import errno
import importlib
import importlib.util
import os
import sys

import click

from fusecli import __version__
from fusecli.errors import FuseError

#: command name → (module, one-line help shown by ``fuse --help``)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("fusecli.cli.run_cmd", "Run a YAML-configured filter (and smoother) over a log."),
    "calibrate": ("fusecli.cli.calibrate_cmd", "Calibrate sensors from a log; write YAML."),
    "inspect": ("fusecli.cli.inspect_cmd", "Summarise the streams of a log: rates, gaps, units."),
    "convert": ("fusecli.cli.convert_cmd", "Convert a log to canonical CSV or ROS 2 MCAP."),
    "simulate": ("fusecli.cli.simulate_cmd", "Simulate a sensor log with known truth."),
    "evaluate": ("fusecli.cli.evaluate_cmd", "Score a trajectory against ground truth."),
    "models": ("fusecli.cli.models_cmd", "List the model library; show equations and F, G, Q."),
}


class LazyGroup(click.Group):
    """A click group that imports a command's module only when the command is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (module, _) in COMMANDS.items() if _available(module)]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = COMMANDS.get(cmd_name)
        if entry is None or not _available(entry[0]):
            return None
        return importlib.import_module(entry[0]).command

    def invoke(self, ctx: click.Context) -> object:
        """Run the command; a reader closing our stdout (``| head``) ends quietly with exit 0."""
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            _quiet_broken_pipe()
        except OSError as err:
            if err.errno == errno.EPIPE:
                _quiet_broken_pipe()
            raise
        return None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fuse")
def cli() -> None:
    """fuse — sensor-fusion log processing.

    \b
    Read IMU / wheel-speed / GNSS logs (CSV, Sensor Fusion app, ROS 2 MCAP), calibrate the
    sensors, run the motion and sensor models of a YAML config through a filter and smoother,
    and write trajectories and Rerun recordings.

    \b
    Examples:
      fuse inspect sample_logs/phone.csv
      fuse run configs/ahrs.yaml sample_logs/phone.csv -o out/
      fuse calibrate log.txt -o - | fuse run configs/ahrs.yaml log.txt --calibration - -o out/
    """


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``fuse`` console script."""
    try:
        cli.main(args=argv, prog_name="fuse", standalone_mode=False)
    except FuseError as err:
        click.echo(f"fuse: {err.kind}: {err.one_line()}", err=True)
        sys.exit(err.exit_code)
    except click.exceptions.Abort:
        click.echo("fuse: aborted", err=True)
        sys.exit(130)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
    except BrokenPipeError:
        _quiet_broken_pipe()
    except KeyboardInterrupt:
        click.echo("fuse: interrupted", err=True)
        sys.exit(130)
    except Exception as err:  # a bug: say so on one line; FUSE_DEBUG=1 shows the traceback
        if os.environ.get("FUSE_DEBUG"):
            raise
        click.echo(f"fuse: internal error: {type(err).__name__}: {err} — this is a bug in "
                   "fuse; rerun with FUSE_DEBUG=1 for the traceback and report it", err=True)
        sys.exit(1)
    try:
        sys.stdout.flush()
    except (BrokenPipeError, OSError):
        _quiet_broken_pipe()
    sys.exit(0)


def _quiet_broken_pipe() -> None:
    """A reader closed our stdout (``fuse … -o - | head``): end quietly, exit 0."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
    sys.exit(0)
