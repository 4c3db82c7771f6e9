"""``fuse batch``: one ``fuse run`` per log on a Dask cluster, plus a summary of all of them.

``plan_jobs`` expands the log arguments (globs, ``**`` recursive), names one output folder per
log from its path relative to the logs' common folder, and marks the logs whose outputs are
complete and newer than their inputs (skipped unless forced). ``run_job`` is the task a worker
runs: ``fusecli.api.run`` then ``Result.write`` — exactly what ``fuse run`` does — and returns a
summary row; it never raises (a bad log fails alone, its row says why). ``run_batch`` submits
the jobs to a ``dask.distributed`` client and collects the rows as they finish;
``write_summary`` writes ``summary.csv`` and ``summary.json``.

Dask is imported only by ``run_batch``'s caller (``fusecli.cli.batch_cmd``) and by
``run_batch`` itself, so the rest of fuse does not need it.
"""

from __future__ import annotations

import contextlib
import glob
import io
import json
import logging
import os
import re
import shlex
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fusecli.errors import FuseError, InputError

#: a file named like this beside a log is its ground truth (scored as ``fuse evaluate``)
TRUTH_SUFFIX = ".truth.csv"
_GLOB_CHARS = set("*?[")
#: = fusecli.io.rerun_writer.OFF_VALUES (not imported here: that module loads the Rerun SDK)
_RERUN_OFF = frozenset({"off", "0", "false", "no"})


@dataclass
class Job:
    """One log of a batch: where it is, where its outputs go, the equivalent ``fuse run``."""

    log: str
    outdir: str
    config: str
    overrides: tuple[str, ...] = ()
    mapping: str | None = None
    calibration: str | None = None
    rerun: bool = True
    truth: str | None = None
    up_to_date: bool = False
    shown: str = ""  #: the log as the user named it (the paths above are absolute)

    @property
    def command(self) -> str:
        """The ``fuse run`` command writing the same files (recorded in the manifest)."""
        args = ["fuse", "run", self.config, self.log, "-o", self.outdir]
        for o in self.overrides:
            args += ["--set", o]
        if self.mapping:
            args += ["-i", self.mapping]
        if self.calibration:
            args += ["-c", self.calibration]
        if not self.rerun:
            args.append("--no-rerun")
        return " ".join(shlex.quote(a) for a in args)

    @property
    def inputs(self) -> list[str]:
        """The files the run reads (never replaced by its outputs; their age decides skips)."""
        return [p for p in (self.config, self.log, self.mapping, self.calibration) if p]


# ----------------------------------------------------------------------------- planning


def expand_logs(patterns: Sequence[str], outroot: str | None = None
                ) -> tuple[list[str], list[str]]:
    """The logs named by the arguments (globs expanded, ``**`` recursive), and notes.

    A glob never picks up ``*.truth.csv`` files (the truth beside a log, not a log) nor
    anything inside ``outroot`` (earlier outputs); a glob matching nothing is a note, a plain
    path that does not exist is kept (its row fails).
    """
    logs: list[str] = []
    notes: list[str] = []
    seen: set[str] = set()
    out = os.path.abspath(outroot) if outroot else None

    def taken(p: str) -> bool:
        if p.endswith(TRUTH_SUFFIX) or _is_output_file(p):
            return False
        return out is None or os.path.commonpath([out, os.path.abspath(p)]) != out

    for pat in patterns:
        if _GLOB_CHARS & set(pat) and not os.path.exists(pat):  # 'run[1].csv' named as is
            found = sorted(p for p in glob.glob(pat, recursive=True) if taken(p))
            if not found:
                notes.append(f"{pat!r} matched no file")
        else:
            found = [pat]
        for p in found:
            key = os.path.abspath(p)
            if key not in seen:
                seen.add(key)
                logs.append(p)
    return logs, notes


def _is_output_file(path: str) -> bool:
    """A file a run wrote (a glob over a folder holding earlier outputs must not take them)."""
    return Path(path).name in ("trajectory.csv", "summary.csv")


def output_names(logs: Sequence[str]) -> list[str]:
    """One relative folder name per log: its path below the logs' common folder, no suffix.

    ``a/x.csv`` and ``b/x.csv`` → ``a/x``, ``b/x``; ``x.csv`` and ``x.mcap`` side by side
    keep their suffixes (``x.csv``, ``x.mcap``) so no two logs share a folder.
    """
    if not logs:
        return []
    absolute = [os.path.abspath(p) for p in logs]
    root = os.path.commonpath([os.path.dirname(p) for p in absolute])
    rel = [os.path.relpath(p, root) for p in absolute]
    stems = [_strip_suffix(r) for r in rel]
    names = [s if stems.count(s) == 1 else r for s, r in zip(stems, rel, strict=True)]
    # a folder name equal to another log's relative path (x vs x.csv) cannot happen: the
    # suffix-less one is unique by construction; still, refuse duplicates loudly
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"two logs would write into the same folder {dup!r}",
                         hint="rename one of them")
    return names


def _strip_suffix(rel: str) -> str:
    p = Path(rel)
    return str(p.with_suffix("")) if p.suffix and p.stem else rel


def truth_beside(log: str) -> str | None:
    """``x.truth.csv`` beside ``x.csv`` (or beside a bag folder ``x/``), if there is one."""
    p = Path(log)
    stem = p.name if p.is_dir() else p.stem
    cand = p.with_name(stem + TRUTH_SUFFIX)
    return str(cand) if cand.is_file() and cand != p else None


def is_up_to_date(job: Job) -> bool:
    """True when the job's folder holds a complete run of the same command, newer than its
    inputs: every file of the manifest present with its size, report.json among them."""
    from fusecli.io.staging import MANIFEST, read_manifest

    out = Path(job.outdir)
    doc = read_manifest(out)
    if doc is None or "report.json" not in doc["files"] or doc.get("command") != job.command:
        return False
    try:
        for name, info in doc["files"].items():
            if (out / name).stat().st_size != info.get("bytes"):
                return False
        written = (out / MANIFEST).stat().st_mtime
        newest_input = max(_newest_mtime(Path(p)) for p in job.inputs)
    except (OSError, TypeError, ValueError):
        return False
    return written > newest_input


def _newest_mtime(path: Path) -> float:
    """The modification time of a file, or of the newest file in a folder (a rosbag2 bag, a
    folder of per-sensor files: a file rewritten in place does not touch its folder's)."""
    newest = path.stat().st_mtime
    if path.is_dir():
        for q in path.iterdir():
            with contextlib.suppress(OSError):
                if q.is_file():
                    newest = max(newest, q.stat().st_mtime)
    return newest


def plan_jobs(config: str, patterns: Sequence[str], outroot: str, *,
              overrides: Sequence[str] = (), mapping: str | None = None,
              calibration: str | None = None, rerun: bool = True,
              force: bool = False) -> tuple[list[Job], list[str]]:
    """The jobs of a batch (and notes for the user), up-to-date ones marked."""
    # RERUN=off writes no recording: recorded as --no-rerun, so that a later batch without it
    # does not take the folder (no recording.rrd) for up to date
    rerun = rerun and os.environ.get("RERUN", "").strip().lower() not in _RERUN_OFF
    logs, notes = expand_logs(patterns, outroot)
    if not logs:
        raise InputError("no log to process" + (f" ({'; '.join(notes)})" if notes else ""),
                         where="fuse batch",
                         hint="name log files or quoted globs, e.g. 'logs/**/*.mcap'")
    jobs = []

    def absolute(p: str | None) -> str | None:
        return None if p is None else os.path.abspath(p)

    # absolute paths: a worker's current folder is not ours (a remote cluster's never is)
    for log, name in zip(logs, output_names(logs), strict=True):
        job = Job(log=os.path.abspath(log), outdir=os.path.abspath(Path(outroot) / name),
                  config=os.path.abspath(config), overrides=tuple(overrides),
                  mapping=absolute(mapping), calibration=absolute(calibration), rerun=rerun,
                  truth=absolute(truth_beside(log)), shown=log)
        if os.path.isdir(job.log) and os.path.realpath(job.outdir) == os.path.realpath(job.log):
            raise InputError(f"the output folder of {log} would be that bag folder itself "
                             "(OUTROOT is the folder holding the logs)", where="-o/--output",
                             hint="choose an OUTROOT outside the logs' folder, e.g. -o results/")
        job.up_to_date = not force and is_up_to_date(job)
        jobs.append(job)
    return jobs, notes


# ----------------------------------------------------------------------------- one job


_EVAL_LOCK = threading.Lock()  # ``fuse evaluate`` prints: one capture at a time per process


def run_job(job: Job) -> dict[str, Any]:
    """Run one log as ``fuse run`` would and return its summary row (never raises)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"log": job.shown or job.log, "output": job.outdir}
    try:
        from fusecli.api import run
        from fusecli.config import load_config

        cfg = load_config(job.config, list(job.overrides))
        mapping: Any = None
        if job.mapping is not None:
            from fusecli.config import load_input_mapping

            mapping = load_input_mapping(job.mapping)
        result = run(cfg, [job.log], calibration=job.calibration, mapping=mapping)
        result.inputs = [i for i in (job.config, job.log, mapping, job.calibration) if i]
        written = result.write(job.outdir, rerun=job.rerun, command=job.command)
        report = json.loads(Path(written["report"]).read_text())  # as a skipped row reads it
    except FuseError as err:
        row.update(status="failed", error=f"{err.kind}: {err.one_line()}")
        row["task_s"] = time.perf_counter() - t0
        return row
    except MemoryError:
        row.update(status="failed", error="out of memory")
        row["task_s"] = time.perf_counter() - t0
        return row
    except Exception as err:  # a bug in fuse: this log fails, the batch goes on
        from fusecli.errors import printable

        row.update(status="failed", error=f"internal error: {type(err).__name__}: "
                                          f"{printable(str(err), 200)}")
        row["task_s"] = time.perf_counter() - t0
        return row
    row.update(status="ok", **report_fields(report))
    row.update(truth_fields(job))
    row["task_s"] = time.perf_counter() - t0
    return row


def skipped_row(job: Job) -> dict[str, Any]:
    """The row of a log whose outputs are up to date, from the report.json already there."""
    row: dict[str, Any] = {"log": job.shown or job.log, "output": job.outdir,
                           "status": "skipped"}
    try:
        report = json.loads((Path(job.outdir) / "report.json").read_text())
    except (OSError, ValueError) as err:
        row.update(status="failed", error=f"cannot read the earlier report.json: {err}")
        return row
    row.update(report_fields(report))
    row.update(truth_fields(job))
    return row


def report_fields(report: dict[str, Any]) -> dict[str, Any]:
    """The summary columns taken from a report.json: samples, duration, NIS, rejections, rests."""
    timings = report.get("timings") or {}
    rests = report.get("rest_intervals_s") or []
    span = report.get("time_span_s")
    out: dict[str, Any] = {
        "samples": report.get("samples"),
        "duration_s": (span[1] - span[0]) if isinstance(span, list) and len(span) == 2
        else None,
        "wall_s": sum(float(timings.get(k) or 0.0) for k in _STAGES),
        "rests": len(rests),
        "rest_s": sum(b - a for a, b in rests),
        "warnings": len(report.get("warnings") or []),
    }
    for name, s in sorted((report.get("sensors") or {}).items()):
        out[f"nis_mean_{name}"] = s.get("nis_mean_accepted")
        out[f"rejected_{name}"] = s.get("rejected_fraction")
    return out


#: the top-level stages of report.json's timings (their sub-steps are inside write_s …)
_STAGES = ("read_s", "calibration_s", "estimation_s", "write_s")
_TRUTH_KEYS = ("attitude_total_deg", "attitude_heading_deg", "attitude_inclination_deg",
               "position_rmse_m", "position_final_m", "position_max_m")


def truth_fields(job: Job) -> dict[str, Any]:
    """Errors against the ``*.truth.csv`` beside the log, as ``fuse evaluate --json`` gives
    them for the run's trajectory (nothing when there is no truth)."""
    if job.truth is None:
        return {}
    out: dict[str, Any] = {"truth": job.truth}
    traj = Path(job.outdir) / "trajectory.csv"
    if not traj.is_file():
        traj = Path(job.outdir) / "trajectory.tum"
    if not traj.is_file():
        out["truth_error"] = "no trajectory file to score"
        return out
    from fusecli.cli.evaluate_cmd import command as evaluate

    buf, err = io.StringIO(), io.StringIO()
    try:
        with _EVAL_LOCK, contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
            evaluate.main(args=[str(traj), job.truth, "--json"], standalone_mode=False)
        scores = json.loads(buf.getvalue())
    except FuseError as e:
        out["truth_error"] = e.one_line()
        return out
    except (ValueError, SystemExit) as e:
        out["truth_error"] = f"fuse evaluate failed: {e}"
        return out
    for key in _TRUTH_KEYS:
        if scores.get(key) is not None:
            out[key] = scores[key]
    return out


# ----------------------------------------------------------------------------- the batch


@dataclass
class BatchOutcome:
    """The rows of a batch in the order of the logs, and how long it took."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of the logs that failed."""
        return [r for r in self.rows if r.get("status") == "failed"]


def warm_worker(job: Job | None = None, seconds: float = 3.0) -> float:
    """Load the pipeline in a worker and, given a job, run it on the first seconds of its log
    into a temporary folder: numba loads the compiled kernels from its file cache (or
    compiles them, when the cache is cold) and every writer makes its first call (matplotlib,
    rerun …) before the first log. Returns the seconds it took; a log that cannot be read or
    run here is left to its task to report."""
    t0 = time.perf_counter()
    import fusecli.api
    import fusecli.engines  # the estimators of every model

    if job is None:
        return time.perf_counter() - t0
    with contextlib.suppress(Exception):
        from fusecli.config import load_config, load_input_mapping
        from fusecli.io import read_log
        from fusecli.log import SensorLog

        cfg = load_config(job.config, list(job.overrides))
        mapping = load_input_mapping(job.mapping) if job.mapping else None
        log = read_log([job.log], mapping if mapping is not None else cfg.input)
        t_end = log.t_start_ns + int(seconds * 1e9)
        head = SensorLog(sources=list(log.sources), meta=dict(log.meta))
        for name, st in log.items():
            n = int(st.t_ns.searchsorted(t_end))
            if n:
                head.streams[name] = st.replace(t_ns=st.t_ns[:n], values=st.values[:n])
        res = fusecli.api.run(cfg, head, calibration=job.calibration)
        import tempfile

        with tempfile.TemporaryDirectory(prefix="fuse-warm-") as tmp:
            res.write(tmp, rerun=job.rerun)  # every writer's first call (imports, kernels)
    return time.perf_counter() - t0


def warm_cluster(client: Any, job: Job | None) -> float:
    """Warm every worker process at once (``warm_worker``); workers sharing a process
    (threads) are warmed once, and not at all in this process. Returns the seconds taken.

    All at once: with one worker per core a cold numba cache costs one compile's wall time
    either way (each compiles on its own core), and a warm one is loaded in parallel.
    """
    t0 = time.perf_counter()
    workers = client.scheduler_info().get("workers", {})
    pids = client.run(os.getpid)
    procs: dict[tuple[str, Any], str] = {}
    for addr, info in workers.items():
        if pids.get(addr) == os.getpid():
            continue  # a thread of this process: its first task warms what it shares with us
        procs.setdefault((str(info.get("host", addr)), pids.get(addr, addr)), addr)
    if procs:
        # a log that kills its worker on its first seconds kills each warming worker: they
        # are restarted (cold) and the log's own task fails its row, the batch goes on
        with _scheduler_lines_dropped("broadcast to "):
            client.run(warm_worker, job, workers=list(procs.values()), on_error="ignore")
    return time.perf_counter() - t0


def run_batch(client: Any, jobs: Sequence[Job],
              progress: Callable[[int, int, int, float], None] | None = None) -> BatchOutcome:
    """Run the jobs not up to date on the Dask client's workers; rows in the jobs' order.

    The logs done / total, with the ETA and the count of failed logs, are a
    ``fusecli.progress`` bar (drawn only inside ``progress.shown``, as ``fuse batch`` does);
    ``progress(done, total, failed, elapsed_s)``, if given, is called after every finished log.

    A worker process that dies running a log (killed, over its memory limit, a crash in
    compiled code) fails that log's row (``worker crash: …``, with the signal or exit status
    when the worker was local); the other logs go on, on the restarted worker.
    """
    from fusecli.progress import task

    t0 = time.perf_counter()
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    total, done, failed = len(jobs), 0, 0
    todo = []
    for i, job in enumerate(jobs):
        if job.up_to_date:
            rows[i] = skipped_row(job)
            done += 1
            failed += rows[i]["status"] == "failed"  # type: ignore[index]
        else:
            todo.append(i)
    deaths: dict[int, int] = {}  # row → pid of the worker that died running it
    with task("logs", total=total, unit="log", initial=done) as bar, \
            _worker_deaths() as causes:
        bar.set_postfix(f"{failed} failed" if failed else "")
        if progress is not None and done:
            progress(done, total, failed, time.perf_counter() - t0)
        futures: dict[Any, int] = {}
        if todo:
            from distributed import as_completed
        for i in todo:
            # pure=False: a re-run of the same job is new work, not a cached result
            fut = client.submit(run_job, jobs[i], pure=False, key=f"fuse-run-{i}-{os.getpid()}-"
                                f"{time.monotonic_ns()}")
            futures[fut] = i
        for fut in as_completed(futures) if futures else ():
            i = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as err:  # the task never returned: its worker died, or no worker
                row = _lost_row(jobs[i], err)
                pid = getattr(getattr(err, "last_worker", None), "pid", None)
                if isinstance(pid, int):
                    deaths[i] = pid
            # forget the result on the cluster now: a worker dying later would otherwise take
            # it along and the scheduler would run that (finished) log again
            fut.release()
            rows[i] = row
            done += 1
            failed += row.get("status") == "failed"
            bar.update(1)
            bar.set_postfix(f"{failed} failed" if failed else "")
            if progress is not None:
                progress(done, total, failed, time.perf_counter() - t0)
        if deaths:
            _name_causes(rows, deaths, causes)
    return BatchOutcome(rows=[r for r in rows if r is not None],
                        wall_s=time.perf_counter() - t0)


#: the first words of a log's row whose worker process died running it
WORKER_CRASH = "worker crash"


def _lost_row(job: Job, err: BaseException) -> dict[str, Any]:
    """The row of a log whose task never returned a row (its worker died, or none was left)."""
    name = type(err).__name__
    if name == "KilledWorker":
        tries = int(getattr(err, "allowed_failures", 0) or 0) + 1
        died = "died while running it" + (f" ({tries} workers, one after the other)"
                                           if tries > 1 else "")
        error = (f"{WORKER_CRASH}: the worker process {died}; try `fuse run` on this log "
                 "alone; re-running the batch retries only the failed logs")
    elif name == "NoWorkerError":
        wait = getattr(err, "timeout", None)
        error = ("not run: no Dask worker was left to run it" + (f" for {wait:g} s" if
                 isinstance(wait, (int, float)) else "") + " (the workers died and did not "
                 "come back); re-running the batch retries only the failed logs")
    else:
        error = (f"the task was lost ({name}: {str(err)[:160]}); re-running the batch "
                 "retries only the failed logs")
    return {"log": job.shown or job.log, "output": job.outdir, "status": "failed",
            "error": error}


class _DeathNotes(logging.Handler):
    """What the nannies of a local cluster (in this process) log when their worker process
    dies: ``Worker process 123 was killed by signal 9``, ``… exceeded 95% memory budget``."""

    _EXIT = re.compile(r"Worker process (\d+) (was killed by .*|exited with status .*)")
    _MEMORY = re.compile(r"Worker \S+ \(pid=(\d+)\) exceeded (\d+)% memory budget")

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.by_pid: dict[int, str] = {}

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the cause of a worker process's death, by its pid."""
        try:
            msg = record.getMessage()
        except Exception:  # a malformed record of someone else's
            return
        if m := self._MEMORY.match(msg):
            self.by_pid[int(m[1])] = (f"out of memory: over {m[2]}% of its memory limit, its "
                                      "nanny stopped it")
        elif (m := self._EXIT.match(msg)) and int(m[1]) not in self.by_pid:
            self.by_pid[int(m[1])] = _explain_exit(m[2])


def _explain_exit(text: str) -> str:
    """``was killed by signal 11`` → ``killed by signal 11 (SIGSEGV: …)``."""
    import signal

    text = text.removeprefix("was ")
    m = re.fullmatch(r"killed by signal (\d+)", text)
    if m is None:
        return text
    try:
        name = signal.Signals(int(m[1])).name
    except ValueError:
        return text
    why = {"SIGKILL": "the kernel's out-of-memory killer, or kill -9",
           "SIGSEGV": "a crash in compiled code", "SIGBUS": "a crash in compiled code",
           "SIGABRT": "an abort in compiled code", "SIGILL": "a crash in compiled code",
           "SIGFPE": "a crash in compiled code", "SIGTERM": "terminated"}.get(name)
    return f"{text} ({name}" + (f": {why})" if why else ")")


class _DropLines(logging.Filter):
    """Drop the records of a logger whose text starts with one of ``starts``."""

    def __init__(self, *starts: str) -> None:
        super().__init__()
        self.starts = starts

    def filter(self, record: logging.LogRecord) -> bool:
        """False for a record to drop."""
        return not str(record.msg).startswith(self.starts)


@contextlib.contextmanager
def _scheduler_lines_dropped(*starts: str) -> Iterator[None]:
    """Within the block, the (in-process) scheduler's error lines starting so are not shown:
    the batch reports those events itself (and they would tear the progress bar)."""
    logger, drop = logging.getLogger("distributed.scheduler"), _DropLines(*starts)
    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


@contextlib.contextmanager
def _worker_deaths() -> Iterator[dict[int, str]]:
    """Collect, while the batch runs, why local worker processes died (pid → cause)."""
    notes, nanny = _DeathNotes(), logging.getLogger("distributed.nanny")
    level = nanny.level
    nanny.addHandler(notes)
    if not nanny.isEnabledFor(logging.INFO):
        nanny.setLevel(logging.INFO)
    try:
        # the row and fuse's 'failed:' line say it
        with _scheduler_lines_dropped("Task %s marked as failed because"):
            yield notes.by_pid
    finally:
        nanny.removeHandler(notes)
        nanny.setLevel(level)


def _name_causes(rows: list[dict[str, Any] | None], deaths: dict[int, int],
                 causes: dict[int, str], wait_s: float = 2.0) -> None:
    """Add to each worker-crash row what its nanny logged (it may come a little after)."""
    deadline = time.monotonic() + wait_s
    while any(pid not in causes for pid in deaths.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    for i, pid in deaths.items():
        row = rows[i]
        if row is not None and pid in causes:
            row["error"] = row["error"].replace(
                "died while running it", f"(pid {pid}) died while running it: {causes[pid]}", 1)


def _columns(rows: Iterable[dict[str, Any]]) -> list[str]:
    first = ["log", "status", "error", "output", "samples", "duration_s", "wall_s", "task_s",
             "rests", "rest_s", "warnings"]
    seen = {k for r in rows for k in r}
    rest = sorted(k for k in seen if k not in first and k != "truth"
                  and not k.startswith(("attitude_", "position_", "truth")))
    truth = ["truth", *(k for k in _TRUTH_KEYS if k in seen), "truth_error"]
    return [c for c in [*first, *rest, *truth] if c in seen]


def write_summary(outroot: str | Path, outcome: BatchOutcome, *,
                  meta: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``summary.csv`` and ``summary.json`` (one row per log) into outroot, atomically."""
    import csv

    from fusecli.evaluate import finite_json
    from fusecli.io.atomic import atomic_open
    from fusecli.io.outputs import output_errors

    root = Path(outroot)
    with output_errors(root, action="cannot create the output folder"):
        root.mkdir(parents=True, exist_ok=True)
    cols = _columns(outcome.rows)
    csv_path, json_path = root / "summary.csv", root / "summary.json"
    with atomic_open(csv_path, "w") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in outcome.rows:
            w.writerow({k: _cell(r.get(k)) for k in cols})
    doc = {"fuse_batch": 1, **(meta or {}), "wall_s": outcome.wall_s,
           "logs": len(outcome.rows),
           "ok": sum(r.get("status") == "ok" for r in outcome.rows),
           "skipped": sum(r.get("status") == "skipped" for r in outcome.rows),
           "failed": len(outcome.failed), "rows": outcome.rows}
    with atomic_open(json_path, "w") as fh:
        fh.write(json.dumps(finite_json(doc), indent=2) + "\n")
    return csv_path, json_path


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


#: how long the logs left of a batch wait for a worker of the local cluster to (re)start
NO_WORKERS_TIMEOUT = "60s"


@contextlib.contextmanager
def local_client(workers: int | None = None, *, processes: bool = True) -> Iterator[Any]:
    """A ``dask.distributed`` Client on a LocalCluster: ``workers`` single-threaded worker
    processes (default: one per core), no dashboard, quiet logs.

    A worker gets one log at a time (``worker-saturation`` 1: no log queued behind a running
    one), so a worker process that dies (killed, out of memory, a crash in compiled code)
    takes only the log it was running down with it. That log's row fails at once
    (``allowed-failures`` 0; Dask's default retries it on 3 more workers, each of which would
    most likely die the same way, a whole log's time each): a re-run of the batch retries
    only the failed logs. The nanny starts a fresh worker for the logs left; if none is
    running for a minute (``no-workers-timeout``: they keep dying at start-up) the logs left
    fail too, instead of the batch waiting for ever.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.no-workers-timeout": NO_WORKERS_TIMEOUT,
                          "distributed.scheduler.worker-saturation": 1.0}), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=processes,
                         dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client
