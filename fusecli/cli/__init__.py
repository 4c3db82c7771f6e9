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
import warnings

import click

from fusecli import __version__
from fusecli.errors import FuseError

#: command name → (module, one-line help shown by ``fuse --help``)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("fusecli.cli.run_cmd", "Run a YAML-configured filter (and smoother) over a log."),
    "batch": ("fusecli.cli.batch_cmd", "Run a config over many logs in parallel (Dask)."),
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


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C, so temporary files are removed."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminate(signum: int, _frame: object) -> None:
    from fusecli.errors import TERMINATION_SIGNALS

    TERMINATION_SIGNALS.append(signum)
    raise Terminated(signum)


def install_signal_handlers() -> dict[int, object]:
    """Make SIGTERM and SIGHUP raise ``Terminated`` (main thread only); return the old handlers."""
    import signal
    import threading

    old: dict[int, object] = {}
    if threading.current_thread() is not threading.main_thread():
        return old
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is None or signal.getsignal(sig) == signal.SIG_IGN:
            continue  # nohup: a hang-up the user asked to ignore stays ignored
        old[sig] = signal.signal(sig, _terminate)
    return old


def _restore_signal_handlers(old: dict[int, object]) -> None:
    import signal

    for sig, handler in old.items():
        signal.signal(sig, handler)  # type: ignore[arg-type]


class _ClosedStdin:
    """Stands in for a closed standard input (``fuse … - <&-``): reading it is a user error."""

    @property
    def buffer(self) -> _ClosedStdin:
        return self

    def read(self, *_args: object) -> str:
        from fusecli.errors import InputError

        raise InputError("standard input is closed", where="-",
                         hint="pipe the data in (cat log.csv | fuse …) or name the file")

    readline = read

    def isatty(self) -> bool:
        return False


_ARGV: list[str] = []


def invocation() -> list[str]:
    """The arguments ``fuse`` was called with (for the run manifest)."""
    return list(_ARGV)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``fuse`` console script."""
    _ARGV[:] = list(argv) if argv is not None else sys.argv[1:]
    if not os.environ.get("FUSE_DEBUG"):
        # numpy's "invalid value"/"divide by zero" notes are not messages for a user: results
        # are checked (non-finite estimates and inputs are errors that say what and where)
        warnings.filterwarnings("ignore", category=RuntimeWarning)
    if sys.stdin is None:
        sys.stdin = _ClosedStdin()  # type: ignore[assignment]
    from fusecli.errors import TERMINATION_SIGNALS

    TERMINATION_SIGNALS.clear()
    old_handlers = install_signal_handlers()
    try:
        _main(argv)
    finally:
        _restore_signal_handlers(old_handlers)


def _main(argv: list[str] | None) -> None:
    """``main`` without the process set-up: run the command, map its outcome to an exit code."""
    try:
        cli.main(args=argv, prog_name="fuse", standalone_mode=False)
    except FuseError as err:
        click.echo(f"fuse: {err.kind}: {err.one_line()}", err=True)
        sys.exit(err.exit_code)
    except Terminated as err:
        _terminated(err)
    except click.exceptions.Abort as err:
        if isinstance(err.__cause__, Terminated):  # click wraps KeyboardInterrupt in Abort
            _terminated(err.__cause__)
        from fusecli.errors import TERMINATION_SIGNALS

        if TERMINATION_SIGNALS:  # an output's check after a swallowed Terminated
            _terminated(Terminated(TERMINATION_SIGNALS[-1]))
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
        from fusecli.errors import TERMINATION_SIGNALS

        if TERMINATION_SIGNALS:  # raised by an output's check after a swallowed Terminated
            _terminated(Terminated(TERMINATION_SIGNALS[-1]))
        click.echo("fuse: interrupted", err=True)
        sys.exit(130)
    except OSError as err:
        from fusecli.io.outputs import USER_ERRNOS, final_name

        if err.errno not in USER_ERRNOS or os.environ.get("FUSE_DEBUG"):
            _internal_error(err)
        # the environment refused (disk full, permissions, …): name the path, exit 2
        where = f"{final_name(err.filename)}: " if err.filename else ""
        name = errno.errorcode.get(err.errno or 0, "")
        click.echo(f"fuse: error: {where}{err.strerror or err} ({name})", err=True)
        sys.exit(2)
    except Exception as err:
        _internal_error(err)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_broken_pipe()
    except OSError as err:
        if err.errno == errno.EPIPE:
            _quiet_broken_pipe()
        click.echo(f"fuse: output error: stdout: cannot write: {err.strerror or err}", err=True)
        sys.exit(2)
    sys.exit(0)


def _terminated(err: Terminated) -> None:
    import signal

    click.echo(f"fuse: terminated ({signal.Signals(err.signum).name})", err=True)
    sys.exit(128 + err.signum)


def _internal_error(err: Exception) -> None:
    """A bug: say so on one line and exit 1; FUSE_DEBUG=1 shows the traceback."""
    if os.environ.get("FUSE_DEBUG"):
        raise err
    from fusecli.errors import printable

    text = printable(str(err), 300)
    click.echo(f"fuse: internal error: {type(err).__name__}: {text} — this is a bug in "
               "fuse; rerun with FUSE_DEBUG=1 for the traceback and report it", err=True)
    sys.exit(1)


def _quiet_broken_pipe() -> None:
    """A reader closed our stdout (``fuse … -o - | head``): end quietly, exit 0."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
    sys.exit(0)
