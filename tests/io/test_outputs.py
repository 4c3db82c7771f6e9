"""Outputs: never an input, never ``-o ""``, OS errors named (exit 2), no temp file left behind.

Every case writes real files into tmp_path and checks that the inputs are byte-for-byte intact
and that no ``.part`` file is left.
"""

from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import run_cli

FUSE = [sys.executable, "-m", "fusecli"]
LOG = "t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n" + "".join(
    f"{i * 0.01:.2f},0.1,0.2,9.8,0.001,0.002,0.003\n" for i in range(300))


def _one_line_exit_2(r, *needles: str, progress: bool = False) -> str:
    assert r.code == 2, (r.code, r.out, r.err)
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    if progress:  # commands that print progress first: the error is the last line
        lines = [ln for ln in lines if not ln.startswith("fuse calibrate:")]
    assert len(lines) == 1 and "Traceback" not in r.err, r.err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _no_temp_files(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if p.name.endswith((".part", ".old", ".tmp"))]
    assert not left, left


@pytest.fixture
def log(tmp_path) -> Path:
    p = tmp_path / "v.csv"
    p.write_text(LOG)
    return p


def _mcap(tmp_path: Path) -> Path:
    from fusecli.io import read_log
    from fusecli.io.mcap_writer import write_mcap

    p = tmp_path / "v.csv"
    p.write_text(LOG)
    out = tmp_path / "h.mcap"
    write_mcap(read_log(p), out)
    return out


# --------------------------------------------------------------------------- output = input

def _case_same(tmp: Path, log: Path):
    return ["calibrate", str(log), "-o", str(log)], log


def _case_dotdot(tmp: Path, log: Path):
    (tmp / "sub").mkdir()
    return ["calibrate", str(log), "-o", str(tmp / "sub" / ".." / "v.csv")], log


def _case_symlink(tmp: Path, log: Path):
    (tmp / "link.csv").symlink_to(log)
    return ["calibrate", str(log), "-o", str(tmp / "link.csv")], log


def _case_hardlink(tmp: Path, log: Path):
    os.link(log, tmp / "hard.csv")
    return ["convert", str(tmp / "hard.csv"), "-o", str(log)], log


def _case_convert_mcap(tmp: Path, log: Path):
    m = _mcap(tmp)
    return ["convert", str(m), "-o", str(m)], m


def _case_convert_csv(tmp: Path, log: Path):
    return ["convert", str(log), "-o", str(log)], log


def _case_mapping(tmp: Path, log: Path):
    m = tmp / "m.yaml"
    m.write_text("input:\n  time: {column: t}\n  streams:\n    acc: {columns: [acc_x, acc_y, "
                 "acc_z]}\n")
    return ["calibrate", str(log), "-i", str(m), "-o", str(m)], m


def _case_folder_input(tmp: Path, log: Path):
    d = tmp / "logs"
    d.mkdir()
    inner = d / "a.csv"
    inner.write_text(LOG)
    m = tmp / "m.yaml"
    m.write_text("input:\n  files:\n    - match: '*.csv'\n      time: {column: t}\n"
                 "      streams:\n        acc: {columns: [acc_x, acc_y, acc_z]}\n")
    return ["calibrate", str(d), "-i", str(m), "-o", str(inner)], inner


def _case_run_previous_output(tmp: Path, log: Path):
    from tests.conftest import REPO

    out = tmp / "out"
    out.mkdir()
    traj = out / "trajectory.csv"
    traj.write_text(LOG)
    return ["run", str(REPO / "configs/imu.yaml"), str(traj), "-o", str(out)], traj


def _case_run_config_in_outdir(tmp: Path, log: Path):
    from tests.conftest import REPO

    out = tmp / "out"
    out.mkdir()
    cfg = out / "report.json"  # a config (JSON is YAML) that a run into out/ would replace
    cfg.write_text((REPO / "configs/imu.yaml").read_text())
    return ["run", str(cfg), str(log), "-o", str(out)], cfg


@pytest.mark.parametrize("case", [
    _case_same, _case_dotdot, _case_symlink, _case_hardlink, _case_convert_mcap,
    _case_convert_csv, _case_mapping, _case_folder_input, _case_run_previous_output,
    _case_run_config_in_outdir,
], ids=lambda f: f.__name__.removeprefix("_case_"))
def test_output_that_is_an_input_is_refused(tmp_path, log, case):
    args, protected = case(tmp_path, log)
    before = protected.read_bytes()
    r = run_cli(args)
    _one_line_exit_2(r, "is one of the inputs")
    assert protected.read_bytes() == before
    _no_temp_files(tmp_path)


def test_output_beside_the_input_is_fine(tmp_path, log):
    r = run_cli(["convert", str(log), "-o", str(tmp_path / "v2.csv")])
    assert r.code == 0, r.err
    assert (tmp_path / "v2.csv").read_text().startswith("t,")


# --------------------------------------------------------------------------- -o ""

@pytest.mark.parametrize("command", ["run", "calibrate", "convert", "simulate"])
@pytest.mark.parametrize("empty", ["", "  "])
def test_empty_output_is_refused(tmp_path, log, command, empty, monkeypatch):
    from tests.conftest import REPO

    monkeypatch.chdir(tmp_path)
    args = {"run": ["run", str(REPO / "configs/imu.yaml"), str(log)],
            "calibrate": ["calibrate", str(log)], "convert": ["convert", str(log)],
            "simulate": ["simulate", "phone", "--duration", "2"]}[command]
    r = run_cli([*args, "-o", empty])
    _one_line_exit_2(r, "-o/--output: the output path is empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.csv"]


# --------------------------------------------------------------------------- OS errors

def _err_outdir_is_file(tmp: Path, log: Path):
    from tests.conftest import REPO

    f = tmp / "taken"
    f.write_text("x")
    return ["run", str(REPO / "configs/imu.yaml"), str(log), "-o", str(f)], "exists and is not"


def _err_outdir_dev_null(tmp: Path, log: Path):
    from tests.conftest import REPO

    return ["run", str(REPO / "configs/imu.yaml"), str(log), "-o", "/dev/null"], "/dev/null"


def _err_outdir_under_file(tmp: Path, log: Path):
    from tests.conftest import REPO

    return (["run", str(REPO / "configs/imu.yaml"), str(log), "-o", str(log / "out")],
            "is not a folder")


def _err_target_is_folder(tmp: Path, log: Path):
    (tmp / "d.csv").mkdir()
    return ["convert", str(log), "-o", str(tmp / "d.csv")], "is a folder"


def _err_parent_is_file(tmp: Path, log: Path):
    return ["convert", str(log), "-o", str(log / "x.csv")], "is not a folder"


def _err_name_too_long(tmp: Path, log: Path):
    return ["convert", str(log), "-o", str(tmp / ("n" * 300 + ".csv"))], "ENAMETOOLONG"


def _err_symlink_loop(tmp: Path, log: Path):
    (tmp / "loop").symlink_to(tmp / "loop")
    return ["convert", str(log), "-o", str(tmp / "loop" / "x.csv")], "loop"


def _err_dev_full(tmp: Path, log: Path):
    return ["calibrate", str(log), "-o", "/dev/full"], "No space left on device (ENOSPC)"


@pytest.mark.parametrize("case", [
    _err_outdir_is_file, _err_outdir_dev_null, _err_outdir_under_file, _err_target_is_folder,
    _err_parent_is_file, _err_name_too_long, _err_symlink_loop, _err_dev_full,
], ids=lambda f: f.__name__.removeprefix("_err_"))
def test_unwritable_output_exits_2_naming_the_path(tmp_path, log, case):
    args, needle = case(tmp_path, log)
    before = log.read_bytes()
    r = run_cli(args)
    line = _one_line_exit_2(r, needle, progress=True)
    assert "output error" in line
    assert log.read_bytes() == before
    _no_temp_files(tmp_path)
    assert Path("/dev/null").is_char_device() and Path("/dev/full").is_char_device()


@pytest.mark.parametrize("code", [errno.EACCES, errno.EROFS, errno.ENOSPC, errno.EDQUOT,
                                  errno.EIO])
@pytest.mark.parametrize("when", ["create", "write", "rename"])
def test_os_errors_while_writing_become_exit_2(tmp_path, log, monkeypatch, code, when):
    import builtins

    from fusecli.io import atomic

    out = tmp_path / "o.csv"
    out.write_text("previous\n")
    err = OSError(code, os.strerror(code))
    if when == "create":
        def mkstemp(*a, **k):
            raise err
        monkeypatch.setattr(atomic.tempfile, "mkstemp", mkstemp)
    elif when == "rename":
        def replace(*a, **k):
            raise err
        monkeypatch.setattr(atomic.os, "replace", replace)
    else:
        real_open = builtins.open

        class Full:
            def __init__(self, fh):
                self.fh = fh

            def write(self, b):
                raise err

            def __getattr__(self, k):
                return getattr(self.fh, k)

            def __enter__(self):
                return self

            def __exit__(self, *a):
                self.fh.close()

        def fake_open(path, mode="r", *a, **k):
            fh = real_open(path, mode, *a, **k)
            return Full(fh) if ".part" in str(path) and "w" in mode else fh
        monkeypatch.setattr(atomic, "open", fake_open, raising=False)
    r = run_cli(["convert", str(log), "-o", str(out)])
    line = _one_line_exit_2(r, str(out), os.strerror(code), errno.errorcode[code])
    assert line.startswith("fuse: output error:")
    assert out.read_text() == "previous\n"
    monkeypatch.undo()
    _no_temp_files(tmp_path)


def test_file_size_limit_is_a_user_error(tmp_path, log):
    # a real EFBIG from the kernel: ulimit -f smaller than the output
    big = tmp_path / "big.csv"
    big.write_text(LOG * 1 + "".join(f"{3 + i * 0.01:.2f},0.1,0.2,9.8,0.001,0.002,0.003\n"
                                     for i in range(3000)))

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    out = tmp_path / "o.csv"
    proc = subprocess.run([*FUSE, "convert", str(big), "-o", str(out)], capture_output=True,
                          text=True, preexec_fn=limit, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "File too large (EFBIG)" in proc.stderr and str(out) in proc.stderr
    assert not out.exists()
    _no_temp_files(tmp_path)


def test_stdout_full_is_a_user_error(tmp_path, log):
    with open("/dev/full", "wb") as full:
        proc = subprocess.run([*FUSE, "convert", str(log), "-o", "-"], stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "<stdout>: cannot write: No space left on device" in proc.stderr


# --------------------------------------------------------------------------- signals

_SLOW_WRITER = textwrap.dedent("""
    import contextlib, sys, time
    from fusecli.io import atomic, csv_writer

    real = atomic.atomic_open

    @contextlib.contextmanager
    def slow(path, mode="w", **kw):
        with real(path, mode, **kw) as fh:
            fh.write(b"t,acc_x\\n")
            fh.flush()
            print("writing", flush=True)
            time.sleep(30)
            yield fh

    csv_writer.atomic_open = slow
    from fusecli.cli import main
    main(sys.argv[1:])
""")


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129),
                                           (signal.SIGINT, 130)])
def test_signal_while_writing_leaves_no_temp_file(tmp_path, log, sig, code):
    out = tmp_path / "o.csv"
    out.write_text("previous\n")
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, "convert", str(log), "-o",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    assert any(p.name.endswith(".part") for p in tmp_path.iterdir())
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert out.read_text() == "previous\n"
    _no_temp_files(tmp_path)


def _fail_on_truth(exc: BaseException):
    """A write_canonical_csv that writes the log but fails while writing the truth."""
    from fusecli.io.csv_writer import write_canonical_csv

    def write(log, fh):
        if "truth" in log.sources[0]:
            fh.write(b"t,half")
            raise exc
        write_canonical_csv(log, fh)
    return write


@pytest.mark.parametrize(("exc", "code"), [
    (KeyboardInterrupt(), 130),
    (OSError(errno.ENOSPC, "No space left on device", "sim.truth.csv"), 2),
])
def test_simulate_writes_through_the_same_guards(tmp_path, monkeypatch, exc, code):
    # log and truth are committed together: a failure while writing the truth keeps both
    # previous files and leaves no temporary file
    out, truth = tmp_path / "sim.csv", tmp_path / "sim.truth.csv"
    r = run_cli(["simulate", "target", "-o", str(out), "--duration", "3"])
    assert r.code == 0, r.err
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.size > 10
    before = out.read_bytes(), truth.read_bytes()
    monkeypatch.setattr("fusecli.cli.simulate_cmd.write_canonical_csv", _fail_on_truth(exc))
    r = run_cli(["simulate", "target", "-o", str(out), "--duration", "5", "--seed", "2"])
    assert r.code == code, r.err
    assert "Traceback" not in r.err
    assert (out.read_bytes(), truth.read_bytes()) == before
    _no_temp_files(tmp_path)
    out.unlink()
    truth.unlink()  # a first simulation that fails writes neither file
    r = run_cli(["simulate", "target", "-o", str(out), "--duration", "5"])
    assert r.code == code and not out.exists() and not truth.exists()
    _no_temp_files(tmp_path)
