"""``fuse batch``: ``fuse run`` over many logs on Dask, one output folder each, plus a summary."""

from __future__ import annotations

import sys
from typing import Any

import click

from fusecli.errors import ConfigError


@click.command("batch")
@click.argument("config", type=click.Path(dir_okay=False))
@click.argument("logs", nargs=-1, metavar="LOG...")
@click.option("-o", "--output", "outroot", default=None, metavar="OUTROOT",
              help="Folder for one output folder per log, summary.csv and summary.json.")
@click.option("--input", "-i", "mapping", type=click.Path(dir_okay=False), default=None,
              help="YAML mapping describing the logs' layout (as fuse run --input).")
@click.option("--calibration", "-c", default=None, metavar="CALIB.yaml",
              help="Calibration from `fuse calibrate`, applied to every log.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a config key, e.g. --set filter.smoother=none (repeatable).")
@click.option("--workers", "-w", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local cluster (default: one per core).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Use a running Dask scheduler (e.g. tcp://host:8786) instead of a local "
                   "cluster; its workers must see the same files.")
@click.option("--force", is_flag=True, help="Redo logs whose outputs are up to date.")
@click.option("--no-rerun", is_flag=True, help="Do not write recording.rrd.")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress on stderr (failures and the final line are still printed).")
def command(config: str, logs: tuple[str, ...], outroot: str | None, mapping: str | None,
            calibration: str | None, overrides: tuple[str, ...], workers: int | None,
            scheduler: str | None, force: bool, no_rerun: bool, quiet: bool) -> None:
    """Run CONFIG over each LOG separately (in parallel) and summarise the runs.

    Each log gets the files `fuse run` writes, in OUTROOT/<its path below the logs' common
    folder, without suffix>; OUTROOT/summary.csv and summary.json hold one row per log
    (status, samples, duration, wall time, NIS means and rejected fractions per sensor,
    rests, and the errors against X.truth.csv when one lies beside X.csv). Logs whose outputs
    are complete and newer than the log and the config are skipped (--force redoes them). A
    log that fails does not stop the others; the exit code is 2 if any failed.

    \b
    Examples:
      fuse batch configs/ahrs.yaml sample_logs/phone.csv sample_logs/walk.csv -o out/
      fuse batch configs/imu.yaml 'logs/**/*.mcap' -o results/ --workers 4
      fuse batch configs/ahrs.yaml 'logs/*.csv' -o results/ --scheduler tcp://head:8786
    """
    from fusecli.batch import plan_jobs, write_summary
    from fusecli.config import load_config, load_input_mapping
    from fusecli.io.outputs import check_output_arg

    if not logs:
        raise ConfigError("no log given", where="fuse batch",
                          hint="fuse batch CONFIG LOG... -o OUTROOT (globs in quotes)")
    if outroot is None:
        raise ConfigError("no output folder given", where="fuse batch",
                          hint="-o OUTROOT: one folder per log is written inside it")
    check_output_arg(outroot)
    if outroot == "-":
        raise ConfigError("fuse batch writes folders, not a stream", where="-o/--output",
                          hint="name a folder (fuse run -o - streams one log's trajectory)")
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers sizes the local cluster; with --scheduler the cluster's "
                          "own workers are used", where="fuse batch --workers",
                          hint="drop --workers, or drop --scheduler")
    if "-" in (config, calibration, *logs):
        raise ConfigError("fuse batch reads files, not stdin (-)", where="fuse batch",
                          hint="save the input to a file first")
    from fusecli.io.staging import check_output_folder

    check_output_folder(outroot)
    load_config(config, list(overrides))  # a bad config or --set fails before any work
    if mapping is not None:
        load_input_mapping(mapping)
    jobs, notes = plan_jobs(config, logs, outroot, overrides=overrides, mapping=mapping,
                            calibration=calibration, rerun=not no_rerun, force=force)
    for note in notes:
        click.echo(f"fuse: warning: {note}", err=True)
    fresh = sum(not j.up_to_date for j in jobs)
    if not quiet:
        click.echo(f"fuse: batch of {len(jobs)} logs ({len(jobs) - fresh} up to date) → "
                   f"{outroot}", err=True)
    from fusecli import progress

    with progress.shown(not quiet):  # logs done / total, failed, ETA: on a terminal only
        outcome = _on_cluster(jobs, workers, scheduler)
    meta = {"config": config, "set": list(overrides), "scheduler": scheduler or "local",
            "workers": outcome_workers(workers, scheduler, fresh)}
    csv_path, _ = write_summary(outroot, outcome, meta=meta)
    for row in outcome.failed:
        click.echo(f"fuse: failed: {row['log']}: {row.get('error')}", err=True)
    counts = {s: sum(r.get("status") == s for r in outcome.rows)
              for s in ("ok", "skipped", "failed")}
    click.echo(f"fuse: {len(jobs)} logs: {counts['ok']} done, {counts['skipped']} up to date "
               f"(skipped), {counts['failed']} failed in {outcome.wall_s:.1f} s; summary: "
               f"{csv_path}", err=True)
    if counts["failed"]:
        sys.exit(2)


def outcome_workers(workers: int | None, scheduler: str | None, fresh: int) -> int | None:
    """The number of local worker processes started (None for an external scheduler)."""
    import os

    return None if scheduler else min(workers or os.cpu_count() or 1, fresh)


def _on_cluster(jobs: list[Any], workers: int | None, scheduler: str | None) -> Any:
    """Start (or connect to) the cluster, warm its workers, run the jobs."""
    from fusecli.batch import local_client, run_batch, warm_cluster

    if all(j.up_to_date for j in jobs):
        return run_batch(None, jobs)
    first = next(j for j in jobs if not j.up_to_date)
    if scheduler is None:
        n = outcome_workers(workers, None, sum(not j.up_to_date for j in jobs))
        with local_client(n) as client:  # no idle worker processes
            warm_cluster(client, first)
            return run_batch(client, jobs)
    import distributed

    try:
        client = distributed.Client(scheduler, timeout=10)
    except (OSError, TimeoutError, ValueError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: {err}",
                          where="fuse batch --scheduler",
                          hint="start one with `dask scheduler` (and `dask worker ADDRESS` "
                               "on each node), or drop --scheduler") from None
    with client:
        warm_cluster(client, first)
        return run_batch(client, jobs)
