"""``fuse run`` outputs: all files of a run or none, a manifest naming the run, no stale files.

The estimation is replaced by a small fixed result (``fusecli.pipeline.run`` patched), so these
tests exercise the real CLI, Staging and writers in well under a second each.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import OutputError
from fusecli.io import staging
from fusecli.io.staging import MANIFEST, Staging, read_manifest
from fusecli.results import RunResult
from tests.conftest import REPO
from tests.helpers import run_cli

CONFIG = str(REPO / "configs/imu.yaml")
CONFIG_AHRS = str(REPO / "configs/ahrs.yaml")


def _result(n: int = 40, offset: float = 0.0) -> RunResult:
    t = np.arange(n, dtype=np.int64) * 10_000_000
    q = np.tile([np.cos(offset), 0.0, 0.0, np.sin(offset)], (n, 1))
    return RunResult(t_ns=t, state_names=("qw", "qx", "qy", "qz"), x=q.copy(),
                     std=np.full((n, 4), 0.01), quaternion=q, report={"timings": {}})


@pytest.fixture
def fake_run(monkeypatch):
    """Patch the estimation: each call returns a slightly different fixed result."""
    import fusecli.pipeline

    calls = []

    def run(cfg, logs, **kw):
        calls.append(logs)
        return _result(offset=0.01 * len(calls))

    monkeypatch.setattr(fusecli.pipeline, "run", run)
    return calls


@pytest.fixture
def log(tmp_path) -> Path:
    p = tmp_path / "log.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n")
    return p


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _fuse_run(log: Path, out: Path, *extra: str):
    return run_cli(["run", CONFIG, str(log), "-o", str(out), "-q", *extra])


# --------------------------------------------------------------------------- manifest

def test_manifest_names_the_run_of_every_file(tmp_path, log, fake_run):
    out = tmp_path / "out"
    r = _fuse_run(log, out)
    assert r.code == 0, r.err
    man = read_manifest(out)
    report = json.loads((out / "report.json").read_text())
    assert man is not None and man["run"] == report["run"]
    assert set(man["files"]) == {"trajectory.csv", "trajectory.tum", "report.json",
                                 "recording.rrd", "trajectory.mcap"}
    assert {f["run"] for f in man["files"].values()} == {report["run"]}
    for name, f in man["files"].items():
        assert (out / name).stat().st_size == f["bytes"]
    assert man["command"].startswith("fuse run ") and str(log) in man["command"]


@pytest.mark.parametrize(("first", "second", "gone"), [
    ((), ("--no-rerun",), {"recording.rrd"}),
    ((), ("--no-rerun", "--set", "output.tum=false"), {"recording.rrd", "trajectory.tum"}),
    (("--no-rerun",), (), set()),
    ((), ("--set", "output.csv=false"), {"trajectory.csv"}),
    (("--set", "output.plots=true"), (), {"report.html"}),
])
def test_a_run_removes_the_earlier_runs_files_it_did_not_write(tmp_path, log, fake_run,
                                                               first, second, gone):
    out = tmp_path / "out"
    assert _fuse_run(log, out, *first).code == 0
    (out / "notes.txt").write_text("mine")  # never written by fuse: never removed
    before = set(os.listdir(out))
    r = _fuse_run(log, out, *second)
    assert r.code == 0, r.err
    now = set(os.listdir(out))
    assert now == (before - gone) | (now - before)
    assert not (gone & now) and "notes.txt" in now
    man = read_manifest(out)
    report = json.loads((out / "report.json").read_text())
    assert set(man["files"]) == now - {"notes.txt", MANIFEST}
    assert {f["run"] for f in man["files"].values()} == {report["run"]}
    assert sorted(man.get("removed_from_earlier_run", [])) == sorted(gone & before)


def test_folder_of_an_older_fuse_without_manifest(tmp_path, log, fake_run):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("trajectory.csv", "report.json", "recording.rrd"):
        (out / name).write_text("old")
    (out / "other.csv").write_text("kept")
    r = _fuse_run(log, out, "--no-rerun")
    assert r.code == 0, r.err
    assert not (out / "recording.rrd").exists()
    assert (out / "other.csv").read_text() == "kept"


def test_no_report_no_manifest_nothing_removed(tmp_path, log, fake_run):
    out = tmp_path / "out"
    out.mkdir()
    (out / "recording.rrd").write_text("someone else's")
    r = _fuse_run(log, out, "--no-rerun")
    assert r.code == 0, r.err
    assert (out / "recording.rrd").read_text() == "someone else's"


# --------------------------------------------------------------------------- all or nothing

def _previous(out: Path) -> dict[str, bytes]:
    with Staging(out, run_id="old") as st:
        for name in ("trajectory.csv", "report.json", "recording.rrd"):
            st.path(name).write_text(f"old {name}\n")
    snap = _snapshot(out)
    assert set(snap) == {"trajectory.csv", "report.json", "recording.rrd", MANIFEST}
    return snap


def _stage_new(st: Staging) -> None:
    for name in ("trajectory.csv", "trajectory.tum", "report.json"):
        st.path(name).write_text(f"new {name}\n")


def _no_temps(out: Path) -> None:
    assert not [p for p in os.listdir(out) if p.startswith(".")], os.listdir(out)


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt(),
                                 OutputError("disk full")])
def test_failure_before_commit_keeps_the_previous_set(tmp_path, exc):
    out = tmp_path / "o"
    before = _previous(out)
    with pytest.raises(type(exc)), Staging(out) as st:
        _stage_new(st)
        raise exc
    assert _snapshot(out) == before
    _no_temps(out)


#: os.replace calls of a commit of three files over a previous set: three files + manifest
N_REPLACES = 4


def test_commit_step_count(tmp_path, monkeypatch):
    out = tmp_path / "o"
    _previous(out)
    real, calls = os.replace, []
    monkeypatch.setattr(staging.os, "replace", lambda a, b: (calls.append(b), real(a, b)))
    with Staging(out) as st:
        _stage_new(st)
    assert len(calls) == N_REPLACES  # the parametrisation below covers every step


@pytest.mark.parametrize("fail_at", range(1, N_REPLACES + 1))
@pytest.mark.parametrize("kind", ["ENOSPC", "EACCES", "interrupt"])
def test_failure_at_any_step_of_the_commit_restores_the_previous_set(tmp_path, monkeypatch,
                                                                      fail_at, kind):
    out = tmp_path / "o"
    before = _previous(out)
    real = os.replace
    calls = {"n": 0}

    def flaky(a, b):
        calls["n"] += 1
        if calls["n"] == fail_at:
            if kind == "interrupt":
                raise KeyboardInterrupt
            code = getattr(errno, kind)
            raise OSError(code, os.strerror(code), str(b))
        return real(a, b)

    monkeypatch.setattr(staging.os, "replace", flaky)
    expected = KeyboardInterrupt if kind == "interrupt" else OutputError
    with pytest.raises(expected) as info, Staging(out) as st:
        _stage_new(st)
    monkeypatch.undo()
    if kind != "interrupt":
        assert os.strerror(getattr(errno, kind)) in str(info.value)
        assert info.value.exit_code == 2
    assert _snapshot(out) == before
    _no_temps(out)


def test_hard_links_refused_falls_back_to_copies(tmp_path, monkeypatch):
    out = tmp_path / "o"
    _previous(out)

    def no_link(*a, **k):
        raise OSError(errno.EPERM, "Operation not permitted")
    monkeypatch.setattr(staging.os, "link", no_link)
    with Staging(out) as st:
        _stage_new(st)
    assert (out / "report.json").read_text() == "new report.json\n"
    assert not (out / "recording.rrd").exists()
    _no_temps(out)


@pytest.mark.parametrize("blocker", ["trajectory.tum", "recording.rrd", MANIFEST])
def test_a_folder_in_the_way_fails_before_anything_changes(tmp_path, log, fake_run, blocker):
    out = tmp_path / "out"
    assert _fuse_run(log, out, "--no-rerun").code == 0
    if (out / blocker).exists():
        (out / blocker).unlink()
    (out / blocker).mkdir()
    before = {p.name: (p.read_bytes() if p.is_file() else None) for p in out.iterdir()}
    r = _fuse_run(log, out)
    assert r.code == 2, r.err
    assert "a folder of that name is in the way" in r.err and blocker in r.err
    assert {p.name: (p.read_bytes() if p.is_file() else None) for p in out.iterdir()} == before


def test_writer_failure_mid_run_keeps_previous_outputs(tmp_path, log, fake_run, monkeypatch):
    out = tmp_path / "out"
    assert _fuse_run(log, out).code == 0
    before = _snapshot(out)
    import fusecli.pipeline

    def broken_tum(result, path):
        Path(path).write_text("half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    monkeypatch.setattr(fusecli.pipeline, "write_tum", broken_tum)
    r = _fuse_run(log, out)
    assert r.code == 2 and "No space left on device" in r.err, r.err
    assert str(out / "trajectory.tum") in r.err and ".part" not in r.err, r.err
    assert _snapshot(out) == before
    _no_temps(out)


@pytest.mark.parametrize("gone_already", [False, True])
def test_removing_a_stale_file_that_fails_restores_everything(tmp_path, monkeypatch,
                                                               gone_already):
    out = tmp_path / "o"
    before = _previous(out)  # recording.rrd is stale for the new set
    real = Path.unlink
    state = {"failed": False}

    def unlink(self, missing_ok=False):
        if self.name == "recording.rrd" and not state["failed"]:
            state["failed"] = True
            if gone_already:  # someone removed it meanwhile: nothing to do, no error
                real(self)
                raise FileNotFoundError(2, "No such file or directory", str(self))
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real(self, missing_ok=missing_ok)

    monkeypatch.setattr(Path, "unlink", unlink)
    if gone_already:
        with Staging(out) as st:
            _stage_new(st)
        monkeypatch.undo()
        assert not (out / "recording.rrd").exists()
        assert (out / "report.json").read_text() == "new report.json\n"
    else:
        with pytest.raises(OutputError, match="cannot remove the earlier run's file"), \
                Staging(out) as st:
            _stage_new(st)
        monkeypatch.undo()
        assert _snapshot(out) == before
    _no_temps(out)


# --------------------------------------------------------------------------- issue 14


def _epoch_result(n: int = 30, t0: int = 1_700_000_000_123_456_789) -> RunResult:
    r = _result(n)
    r.t_ns = t0 + np.arange(n, dtype=np.int64) * 10_000_001  # not a whole ms: exactness shows
    return r


@pytest.mark.parametrize("epoch", [False, True])
def test_trajectory_csv_always_has_t_in_seconds_and_t_ns_for_epoch_stamps(tmp_path, epoch):
    from fusecli.cli.evaluate_cmd import load_trajectory
    from fusecli.io import read_log
    from fusecli.io.trajectory import write_trajectory_csv

    r = _epoch_result() if epoch else _result(30)
    path = tmp_path / "trajectory.csv"
    write_trajectory_csv(r, path)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:2] == (["t", "t_ns"] if epoch else ["t", "qw"])
    assert not any(ln.startswith("#") for ln in lines)  # plain CSV, no comment lines
    data = np.genfromtxt(path, delimiter=",", names=True, dtype=None)
    np.testing.assert_allclose(data["t"], r.t_ns * 1e-9, rtol=1e-15, atol=1e-9)
    if epoch:
        ns = [int(ln.split(",")[1]) for ln in lines[1:]]
        assert ns == r.t_ns.tolist()
    for t in (load_trajectory(str(path))[0], read_log([str(path)])["qw"].t_ns):
        np.testing.assert_array_equal(t, r.t_ns)  # the readers take the exact column


def test_report_json_describes_the_run_and_each_column(tmp_path, repo):
    """A real run: fuse's version, the resolved config, the --set overrides, the gate as
    probability and χ² threshold, the local frame, and a unit/frame entry per CSV column."""
    import fusecli
    from fusecli.config import load_config

    log = tmp_path / "phone.csv"
    log.write_text("".join((repo / "sample_logs/phone.csv").read_text().splitlines(True)[:301]))
    sets = ["filter.smoother=none", "sensors.acc.gate=0.99", "output.rerun=false",
            "output.mcap=false"]
    r = run_cli(["run", CONFIG_AHRS, str(log), "-o", str(tmp_path / "out"), "-q",
                 *(a for s in sets for a in ("--set", s))])
    assert r.code == 0, r.err
    rep = json.loads((tmp_path / "out/report.json").read_text())
    assert rep["fuse"]["version"] == fusecli.__version__
    assert rep["overrides"] == {"filter.smoother": "none", "sensors.acc.gate": 0.99,
                                "output.rerun": False, "output.mcap": False}
    resolved = json.loads(json.dumps(load_config(CONFIG_AHRS, sets).tree))
    assert rep["config_resolved"] == resolved
    assert rep["config_resolved"]["filter"]["smoother"] == "none"
    acc = rep["sensors"]["acc"]
    assert acc["gate_probability"] == pytest.approx(0.99, abs=1e-12)
    assert acc["gate_chi2"] == pytest.approx(11.3448667301, rel=1e-9)  # χ²₃ quantile 0.99
    assert acc["gate_false_alarm"] == pytest.approx(0.01, abs=1e-12)
    assert rep["local_frame"]["axes"] == "ENU" and rep["local_frame"]["origin"] is None
    header = (tmp_path / "out/trajectory.csv").read_text().splitlines()[0].split(",")
    assert list(rep["columns"]) == header
    assert rep["columns"]["t"]["unit"] == "s" and rep["columns"]["bgx"]["unit"] == "rad/s"
    assert rep["columns"]["qw"]["frame"].startswith("body-to-world")
    assert rep["columns"]["std_heading"]["unit"] == "rad"
    assert all(c["unit"] for c in rep["columns"].values())  # every column has a unit
    assert not (tmp_path / "out/report.html").exists()  # plots are opt-in (output.plots)


def test_local_frame_names_the_geodetic_origin_when_there_is_one():
    from fusecli.io.describe import local_frame

    ref = {"lat_deg": 58.4, "lon_deg": 15.6, "alt_m": 77.3}
    assert local_frame({"enu_reference": ref}, "NED")["origin"] == ref
    assert local_frame({"enu_reference": ref}, "NED")["axes"] == "NED"
    assert local_frame({}, "ENU")["origin"] is None


@pytest.mark.real_plots
def test_report_html_is_staged_with_the_other_files(tmp_path, log, fake_run):
    out = tmp_path / "out"
    assert _fuse_run(log, out, "--set", "output.plots=true").code == 0
    man = read_manifest(out)
    assert man is not None and man["files"]["report.html"]["run"] == man["run"]
    text = (out / "report.html").read_text()
    assert text.startswith("<!DOCTYPE html>") and "data:image/png;base64," in text
    report = json.loads((out / "report.json").read_text())
    assert report["outputs"]["plots"] == str(out / "report.html")
    assert report["timings"]["plots_s"] > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_an_input_named_report_html_in_the_output_folder_is_refused(tmp_path, fake_run):
    out = tmp_path / "out"
    out.mkdir()
    log = out / "report.html"  # a log that happens to be named like an output
    log.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n")
    r = _fuse_run(log, out)
    assert r.code == 2 and "one of the inputs" in r.err
    assert log.read_text().startswith("t,acc_x")
