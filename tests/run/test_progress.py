"""Progress bars on stderr: drawn on a terminal (a real pty), absent when stderr is a file or
a pipe and with -q; the library API (``fusecli.progress``) is silent unless switched on."""

from __future__ import annotations

import io
import os
import sys
import threading
from pathlib import Path

import pytest

from fusecli import progress
from tests.helpers import run_cli

#: what the bars of ``fuse run`` write (stage names, tqdm's rate unit), never a message's text
BAR_MARKS = ("\r", "filtering", "smoothing", "sample/s", "reading ", "writing")


def _run_on_pty(args: list[str]) -> tuple[int, str]:
    """``fuse ARGS`` in-process with stderr a real terminal (the slave of a pty); returns the
    exit code and everything the terminal received."""
    import fcntl
    import pty
    import struct
    import termios

    from fusecli.cli import main

    master, slave = pty.openpty()
    # a terminal of 24 × 100 (a new pty has 0 × 0, on which tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # the slave side closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    old = sys.stderr
    tty = io.TextIOWrapper(os.fdopen(slave, "wb", buffering=0), write_through=True)
    assert tty.isatty()
    sys.stderr = tty
    code = 0
    try:
        main(args)
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.stderr = old
        tty.close()
        reader.join(5)
        os.close(master)
    return code, b"".join(chunks).decode(errors="replace")


@pytest.fixture
def rigid_body_args(repo: Path) -> list[str]:
    """A generic-filter run with the smoother on the sample log (filter and smoother bars)."""
    return ["run", str(repo / "configs/rigid_body.yaml"), str(repo / "sample_logs/phone.csv"),
            "--no-rerun"]


def test_bars_on_a_terminal(rigid_body_args: list[str], tmp_path: Path) -> None:
    """On a pty: a bar for reading (bytes), filtering and smoothing (samples, rate), writing;
    the messages are there too and the bars are cleared (leave=False) between them."""
    code, text = _run_on_pty([*rigid_body_args, "-o", str(tmp_path / "out")])
    assert code == 0, text
    for mark in BAR_MARKS:
        assert mark in text, (mark, text[-2000:])
    assert "phone.csv" in text and "B/s" in text  # the reading bar counts bytes
    assert "fuse: wrote report" in text
    assert (tmp_path / "out" / "trajectory.csv").exists()


def test_no_bars_with_quiet_on_a_terminal(rigid_body_args: list[str], tmp_path: Path) -> None:
    """-q on a terminal: neither bars nor progress messages."""
    code, text = _run_on_pty([*rigid_body_args, "-o", str(tmp_path / "out"), "-q"])
    assert code == 0, text
    for mark in (*BAR_MARKS, "fuse: "):
        assert mark not in text, (mark, text)


def test_no_bars_when_stderr_is_not_a_terminal(rigid_body_args: list[str],
                                               tmp_path: Path) -> None:
    """stderr a file: the progress messages only, one per line, no bar (no carriage return,
    no rate); the outputs are the same files as with bars."""
    r = run_cli([*rigid_body_args, "-o", str(tmp_path / "out")])
    assert r.code == 0, r.err
    assert "fuse: wrote report" in r.err
    for mark in ("\r", "sample/s", "B/s", "%|"):
        assert mark not in r.err, (mark, r.err)
    assert all(line.startswith("fuse: ") for line in r.err.splitlines())


def test_library_calls_are_silent(capsys: pytest.CaptureFixture[str]) -> None:
    """Outside ``shown`` (an API user, a batch worker) a task is a no-op that still counts;
    ``shown`` needs a terminal as well as being asked."""
    assert not progress.active()
    with progress.task("work", total=10, unit="sample") as bar:
        bar.update(3)
        bar.set(10)
        assert bar.done == 10
    with progress.shown(True) as on:  # pytest's captured stderr is not a terminal
        assert on is False and not progress.active()
        with progress.task("work", total=2) as bar:
            bar.update(2)
    progress.echo("a message")
    captured = capsys.readouterr()
    assert captured.err == "a message\n" and captured.out == ""


@pytest.mark.parametrize("command", ["convert", "calibrate"])
def test_convert_and_calibrate_bars(command: str, repo: Path, tmp_path: Path) -> None:
    """fuse convert / calibrate on a terminal: the reading bar (and writing / calibrating);
    with -q none."""
    out = str(tmp_path / ("log.csv" if command == "convert" else "calib.yaml"))
    short = tmp_path / "short.csv"  # 15 s of the sample: enough for a rest and a mag fit
    lines = (repo / "sample_logs/phone.csv").read_text().splitlines(keepends=True)
    short.write_text("".join(lines[:1500]))
    args = [command, str(short), "-o", out]
    code, text = _run_on_pty(args)
    assert code == 0, text
    assert "reading short.csv" in text and "B/s" in text, text
    assert ("writing log.csv" if command == "convert" else "calibrating") in text, text
    code, text = _run_on_pty([*args, "-q"])
    assert code == 0, text
    assert "reading" not in text and "B/s" not in text and "%|" not in text, text


def test_reading_counts_the_bytes_of_each_file(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """read_log reports each file's size as it is read (two logs: two steps), the total known
    before the first."""
    from fusecli.io import read_log

    files = []
    for k, stream in enumerate(("acc", "gyr")):
        f = tmp_path / f"{stream}.csv"
        rows = "".join(f"{0.01 * i:.2f},{i},{k},9.81\n" for i in range(50 + 100 * k))
        f.write_text(f"t,{stream}_x,{stream}_y,{stream}_z\n{rows}")
        files.append(f)
    seen: list[tuple[float | None, float]] = []
    update = progress.Bar.update

    def record(self: progress.Bar, n: float = 1) -> None:
        seen.append((self.total, n))
        update(self, n)

    monkeypatch.setattr(progress.Bar, "update", record)
    log = read_log(files)
    assert set(log) == {"acc", "gyr"}
    sizes = [f.stat().st_size for f in files]
    assert seen[:2] == [(sum(sizes), sizes[0]), (sum(sizes), sizes[1])]
    assert sum(n for _t, n in seen) == sum(sizes)  # then complete, nothing counted twice


def test_initial_work_and_postfix() -> None:
    """A task may start with work done (fuse batch's up-to-date logs) and show a postfix
    (its failed count); on a silent bar both are still kept."""
    with progress.task("logs", total=3, unit="log", initial=1) as bar:
        assert bar.done == 1
        bar.set_postfix("1 failed")
        bar.update(2)
        assert (bar.done, bar.postfix) == (3, "1 failed")
