"""``fuse batch``: one ``fuse run`` per log on Dask, a summary, resume, failures that stay alone.

The CLI runs in-process on a LocalCluster of two *threads* (``fusecli.batch.local_client``
patched to ``processes=False``) so the tests need no worker start-up, except the one test of
worker processes dying; the logs are cut to a few seconds.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
from pathlib import Path

import pytest
from distributed.diagnostics.plugin import WorkerPlugin

from fusecli import batch
from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[2]
AHRS = str(REPO / "configs" / "ahrs.yaml")


@pytest.fixture
def threads_cluster(monkeypatch):
    """fuse batch on two worker threads in this process (fast start, same code path)."""
    real = batch.local_client

    @contextlib.contextmanager
    def local(workers=None, *, processes=True):
        with real(2, processes=False) as client:
            yield client

    monkeypatch.setattr(batch, "local_client", local)


@pytest.fixture
def logs(tmp_path) -> Path:
    """Three short logs in two folders (one with its truth beside it) and a broken one."""
    lines = (REPO / "sample_logs" / "phone.csv").read_text().splitlines()
    truth = (REPO / "sample_logs" / "phone.truth.csv").read_text()
    root = tmp_path / "logs"
    (root / "a").mkdir(parents=True)
    (root / "b").mkdir()
    (root / "a" / "phone.csv").write_text("\n".join(lines[:500]) + "\n")
    (root / "a" / "phone.truth.csv").write_text(truth)
    (root / "b" / "phone.csv").write_text("\n".join(lines[:1:] + lines[300:700]) + "\n")
    (root / "b" / "broken.csv").write_text("\n".join(lines[:5]) + "\n1.0,2.0\n")
    return root


def _batch(logs: Path, out: Path, *extra: str):
    return run_cli(["batch", AHRS, str(logs / "**" / "*.csv"), "-o", str(out), "--no-rerun",
                    *extra])


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with (out / "summary.csv").open() as fh:
        return {Path(r["log"]).parent.name + "/" + Path(r["log"]).name: r
                for r in csv.DictReader(fh)}


def test_batch_fails_alone_matches_fuse_run_and_resumes(tmp_path, logs, threads_cluster):
    out = tmp_path / "out"
    r = _batch(logs, out)
    assert r.code == 2, r.err  # one log failed, after the others finished
    assert "broken.csv" in r.err and "failed" in r.err
    assert "\r" not in r.err and "/3 logs" not in r.err  # no progress line off a terminal
    rows = _rows(out)
    assert set(rows) == {"a/phone.csv", "b/phone.csv", "b/broken.csv"}  # truth not a log
    assert rows["b/broken.csv"]["status"] == "failed"
    assert "broken.csv:6" in rows["b/broken.csv"]["error"]  # names the file and line
    for name in ("a/phone.csv", "b/phone.csv"):
        assert rows[name]["status"] == "ok", rows[name]
        report = json.loads((out / name.replace(".csv", "") / "report.json").read_text())
        assert int(rows[name]["samples"]) == report["samples"] > 0
        assert float(rows[name]["nis_mean_acc"]) == pytest.approx(
            report["sensors"]["acc"]["nis_mean_accepted"], rel=1e-5)
    # the truth beside a/phone.csv is scored as `fuse evaluate` scores it
    assert rows["a/phone.csv"]["truth"].endswith("phone.truth.csv")
    ev = run_cli(["evaluate", str(out / "a" / "phone" / "trajectory.csv"),
                  str(logs / "a" / "phone.truth.csv"), "--json"])
    assert float(rows["a/phone.csv"]["attitude_total_deg"]) == pytest.approx(
        json.loads(ev.out)["attitude_total_deg"], rel=1e-5)
    assert rows["b/phone.csv"]["truth"] == ""
    doc = json.loads((out / "summary.json").read_text())
    assert (doc["ok"], doc["failed"], len(doc["rows"])) == (2, 1, 3)

    # bit-identical to `fuse run` on each log
    for name in ("a/phone", "b/phone"):
        single = tmp_path / "single" / name
        s = run_cli(["run", AHRS, str(logs / f"{name}.csv"), "-o", str(single), "-q",
                     "--no-rerun"])
        assert s.code == 0, s.err
        for f in ("trajectory.csv", "trajectory.tum"):
            assert (out / name / f).read_bytes() == (single / f).read_bytes(), (name, f)

    # a re-run skips the complete, newer outputs and retries the failed log
    manifest = out / "a" / "phone" / "manifest.json"
    before = manifest.read_text()
    r = _batch(logs, out)
    assert r.code == 2
    rows = _rows(out)
    assert [rows[n]["status"] for n in ("a/phone.csv", "b/phone.csv", "b/broken.csv")] == [
        "skipped", "skipped", "failed"]
    assert rows["a/phone.csv"]["samples"] != "" and rows["a/phone.csv"]["attitude_total_deg"]
    assert manifest.read_text() == before  # not rewritten

    # a log newer than its outputs is redone; so is an output folder that lost a file
    log_b = logs / "b" / "phone.csv"
    later = manifest.stat().st_mtime + 5
    os.utime(log_b, (later, later))
    (out / "a" / "phone" / "trajectory.tum").unlink()
    r = _batch(logs, out)
    rows = _rows(out)
    assert rows["a/phone.csv"]["status"] == rows["b/phone.csv"]["status"] == "ok"
    assert (out / "a" / "phone" / "trajectory.tum").is_file()

    # other --set values are another command: redone (and all good: exit 0; -q: one line)
    os.utime(log_b, None)
    r = run_cli(["batch", AHRS, str(logs / "a" / "phone.csv"), str(log_b), "-o", str(out),
                 "--no-rerun", "-q", "--set", "filter.smoother=none"])
    assert r.code == 0, r.err
    assert r.err.count("\n") == 1, r.err  # -q: only the final line
    assert {row["status"] for row in _rows(out).values()} == {"ok"}
    report = json.loads((out / "a" / "phone" / "report.json").read_text())
    assert report["filter"]["smoother"] == "none"
    # --force: nothing counts as up to date
    both = [str(logs / "a" / "phone.csv"), str(log_b)]
    kw = {"overrides": ["filter.smoother=none"], "rerun": False}
    assert [j.up_to_date for j in batch.plan_jobs(AHRS, both, str(out), **kw)[0]] == [True] * 2
    assert [j.up_to_date for j in batch.plan_jobs(AHRS, both, str(out), force=True, **kw)[0]
            ] == [False] * 2


def test_progress_on_a_terminal_only(tmp_path, logs, threads_cluster):
    """On a terminal (a real pty) the fusecli.progress bar counts the logs done / total with
    the failed ones after it; -q draws none (off a terminal: the first test)."""
    from tests.run.test_progress import _run_on_pty

    args = [str(logs / "a" / "phone.csv"), str(logs / "b" / "broken.csv"), "-o",
            str(tmp_path / "o"), "--no-rerun"]
    code, text = _run_on_pty(["batch", AHRS, *args])
    assert code == 2, text
    assert "\rlogs:" in text and "/2 [" in text and "log/s" in text, text  # done/total
    assert "1 failed" in text.split("fuse: failed:")[0], text  # in the bar, before the end
    code, text = _run_on_pty(["batch", AHRS, *args, "--force", "-q"])
    assert code == 2
    text = text.replace("\r\n", "\n")  # the terminal's line ends
    assert "\r" not in text and "log/s" not in text and "/2 [" not in text, text
    assert text.count("fuse: ") == 2, text  # -q: the failure and the final line


class _DieReading(WorkerPlugin):
    """Installed in every worker process of the cluster, restarted ones too: a worker that
    reads one of the named logs sends itself the signal (SIGKILL: what the OOM killer does,
    SIGSEGV: a crash in a compiled kernel) and dies for real, nanny and scheduler seeing it.
    Each log name read is appended to ``record`` first, as ``warm <name>`` when the read is
    the warm-up's (``batch.warm_worker``: how many workers it reaches depends on timing) and
    ``task <name>`` otherwise."""

    name = "fuse-test-die-reading"

    def __init__(self, deaths: dict[str, int], record: str) -> None:
        self.deaths, self.record = deaths, record

    def setup(self, worker) -> None:
        import fusecli.io

        real, deaths, record = fusecli.io.read_log, self.deaths, self.record

        def read_log(paths, *args, **kwargs):
            import sys

            names = [Path(str(p)).name for p in paths]
            warm = sys._getframe(1).f_code.co_name == "warm_worker"
            with open(record, "a") as fh:
                fh.write("".join(("warm " if warm else "task ") + n + "\n" for n in names))
            for n in names:
                if n in deaths:
                    os.kill(os.getpid(), deaths[n])
            return real(paths, *args, **kwargs)

        fusecli.io.read_log = read_log


def test_a_worker_process_that_dies_fails_its_log_alone(tmp_path, logs, monkeypatch):
    """Two real worker processes; one log kills its worker with SIGKILL, another with SIGSEGV
    (the first of them also kills both workers while warming them up): those two rows fail
    naming the crash and the signal, at once (no retry on other workers), the other logs are
    done and not run twice, the summary is written, exit code 2, in bounded time."""
    import signal
    import time

    reads = tmp_path / "reads.txt"
    real = batch.local_client

    @contextlib.contextmanager
    def local(workers=None, *, processes=True):
        assert processes and workers == 2
        with real(workers) as client:
            client.register_plugin(_DieReading({"killed.csv": signal.SIGKILL,
                                                "segfault.csv": signal.SIGSEGV}, str(reads)))
            yield client

    monkeypatch.setattr(batch, "local_client", local)
    good = [logs / "a" / "phone.csv", logs / "b" / "phone.csv"]
    for name in ("killed.csv", "segfault.csv"):
        (logs / "b" / name).write_bytes(good[0].read_bytes())
    order = [logs / "b" / "killed.csv", good[0], logs / "b" / "segfault.csv", good[1]]
    t0 = time.monotonic()
    r = run_cli(["batch", AHRS, *map(str, order), "-o", str(tmp_path / "out"), "--no-rerun",
                 "--workers", "2"])
    assert time.monotonic() - t0 < 60, "a dead worker must not hang the batch"
    assert r.code == 2, r.err
    rows = _rows(tmp_path / "out")
    assert [rows[n]["status"] for n in ("b/killed.csv", "a/phone.csv", "b/segfault.csv",
                                        "b/phone.csv")] == ["failed", "ok", "failed", "ok"]
    for name, sig in (("killed.csv", "SIGKILL"), ("segfault.csv", "SIGSEGV")):
        error = rows["b/" + name]["error"]
        assert error.startswith(batch.WORKER_CRASH + ": ") and sig in error, error
        assert f"fuse: failed: {logs / 'b' / name}: worker crash" in r.err
    assert "workers, one after the other" not in r.err  # failed on its first death
    for name in ("a/phone", "b/phone"):
        assert (tmp_path / "out" / name / "trajectory.csv").is_file()
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (doc["ok"], doc["failed"]) == (2, 2)
    # each log's task once: no retry of the crashing logs, no re-run of a finished log whose
    # worker died later; the warm-up reads only killed.csv's head, on at most both workers
    lines = [line.split() for line in reads.read_text().splitlines()]
    tasks = sorted(name for kind, name in lines if kind == "task")
    warm = [name for kind, name in lines if kind == "warm"]
    assert tasks == sorted(["killed.csv", "phone.csv", "segfault.csv", "phone.csv"]), lines
    assert set(warm) <= {"killed.csv"} and len(warm) <= 2, lines
    assert "Traceback" not in r.err, r.err


def test_user_errors_before_any_work(tmp_path, logs):
    assert "no output folder" in run_cli(["batch", AHRS, str(logs / "a" / "phone.csv")]).err
    r = run_cli(["batch", AHRS, str(logs / "nothing*.csv"), "-o", str(tmp_path / "o")])
    assert r.code == 2 and "no log to process" in r.err and "matched no file" in r.err
    r = run_cli(["batch", AHRS, str(logs / "a" / "phone.csv"), "-o", str(tmp_path / "o"),
                 "--set", "filter.smoother=sometimes"])
    assert r.code == 2 and "smoother" in r.err
    r = run_cli(["batch", AHRS, str(logs / "a" / "phone.csv"), "-o", str(tmp_path / "o"),
                 "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert r.code == 2 and "--workers" in r.err
    assert not (tmp_path / "o").exists()


def test_output_folder_names_do_not_collide(tmp_path):
    names = batch.output_names([str(tmp_path / "a" / "x.csv"), str(tmp_path / "b" / "x.csv"),
                                str(tmp_path / "c" / "y.csv"), str(tmp_path / "c" / "y.mcap")])
    assert names == ["a/x", "b/x", "c/y.csv", "c/y.mcap"]
    assert batch.output_names([str(tmp_path / "only.csv")]) == ["only"]


def test_globs_skip_truth_files_and_earlier_outputs(tmp_path):
    for name in ("x.csv", "x.truth.csv", "out/x/trajectory.csv", "out/x/other.csv", "sub/y.csv"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("t\n")
    logs, notes = batch.expand_logs([str(tmp_path / "**" / "*.csv"), str(tmp_path / "z*.csv")],
                                    str(tmp_path / "out"))
    assert [Path(p).relative_to(tmp_path).as_posix() for p in logs] == ["sub/y.csv", "x.csv"]
    assert len(notes) == 1 and "z*.csv" in notes[0]
