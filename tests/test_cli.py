"""The command line as a process: help, exit codes, pipelines."""

from __future__ import annotations

import subprocess
import sys

from tests.helpers import run_cli

FUSE = [sys.executable, "-m", "fusecli"]


def test_top_level_help_lists_commands():
    r = run_cli(["--help"])
    assert r.code == 0
    for name in ("inspect", "convert", "simulate"):
        assert name in r.out


def test_closed_stdout_pipe_ends_quietly(repo):
    # `fuse convert … -o - | head -1`: the reader closes the pipe; fuse exits 0 without noise.
    cmd = " ".join(FUSE) + f" convert {repo / 'sample_logs/phone.csv'} -o - | head -1"
    proc = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True,
                          timeout=120)
    assert proc.stdout.startswith("t,acc_x")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


def test_stdin_to_stdout_pipeline(repo):
    data = (repo / "sample_logs/phone.csv").read_bytes()
    proc = subprocess.run([*FUSE, "convert", "-", "-o", "-"], input=data, capture_output=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == data.splitlines()[0]
    assert len(proc.stdout.splitlines()) == len(data.splitlines())


def test_user_error_exit_code_2_as_process(tmp_path):
    proc = subprocess.run([*FUSE, "inspect", str(tmp_path / "missing.csv")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "file not found" in proc.stderr


def test_first_compilation_is_announced_once():
    """A numba compilation inside compile_notice is announced once; none: silent."""
    from numba import njit

    from fusecli.jitnotice import NOTICE, compile_notice

    said: list[str] = []

    @njit  # not cached: compiles in every process
    def _twice(x):
        return 2 * x

    @njit
    def _thrice(x):
        return 3 * x

    with compile_notice(said.append):
        _twice(1)
        _thrice(1)
    assert said == [NOTICE]
    said.clear()
    with compile_notice(said.append):
        _twice(2)  # already compiled
    assert said == []
