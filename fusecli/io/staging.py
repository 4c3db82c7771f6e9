"""All-or-nothing output of a run's files into one folder, with a manifest of the run.

``Staging(outdir)`` hands out temporary paths inside ``outdir``. When the block ends without an
exception the staged files are committed together: each replaces its target, files of the
previous run that this run did not write are removed, and ``manifest.json`` is written last,
naming the run every file came from. When the block fails, or any step of the commit fails (a
target that is a folder, a full disk, SIGTERM), everything is put back: the previous files and
manifest are restored and the temporary files removed — the folder holds the outputs of exactly
one run, the old one or the new one.

The previous run's files are taken from its manifest; a folder written by a fuse without
manifests counts the known output names as the previous run's when its report.json is there.
Files fuse never wrote are never removed. A concurrent commit into the same folder waits
(an advisory lock on the folder).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import secrets
import shutil
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from fusecli.errors import OutputError
from fusecli.io.atomic import temp_beside
from fusecli.io.outputs import output_errors, same_file

MANIFEST = "manifest.json"
#: output names of ``fuse run`` (a folder without a manifest: these are the earlier run's)
KNOWN_OUTPUTS = ("trajectory.csv", "trajectory.tum", "report.json", "recording.rrd",
                 "trajectory.mcap", "report.html")


def new_run_id() -> str:
    """A unique, sortable id of one run: UTC time and a random suffix."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) + "-" + secrets.token_hex(3)


def read_manifest(outdir: str | Path) -> dict[str, Any] | None:
    """The manifest of a folder (None when there is none or it is not one of fuse's)."""
    p = Path(outdir) / MANIFEST
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
        return None
    return doc


def previous_files(outdir: Path) -> list[str]:
    """Names of the files the folder's previous run wrote (manifest, else known names)."""
    doc = read_manifest(outdir)
    if doc is not None:
        names = [str(n) for n in doc["files"]]
    elif (outdir / "report.json").is_file():
        names = list(KNOWN_OUTPUTS)
    else:
        names = []
    return [n for n in names if _plain_name(n) and (outdir / n).is_file()]


def check_output_folder(outdir: str | Path) -> None:
    """Refuse an output folder that exists as something else, or lies under a file."""
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise OutputError("the output folder exists and is not a folder", where=str(out),
                          hint="-o names a folder for the run's files (created if missing); "
                               "-o - streams the trajectory to stdout")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"cannot create the output folder: {parent} is not a folder",
                                  where=str(out), hint="choose another output folder")
            break


def planned_targets(outdir: str | Path) -> list[Path]:
    """Every path a run into ``outdir`` may replace or remove (to check against its inputs)."""
    out = Path(outdir)
    names = {*KNOWN_OUTPUTS, MANIFEST, *previous_files(out)} if out.is_dir() else set()
    return [out / n for n in sorted(names)]


def _plain_name(name: str) -> bool:
    return bool(name) and "/" not in name and name not in (".", "..", MANIFEST)


@contextlib.contextmanager
def _locked(outdir: Path) -> Iterator[None]:
    """Hold an advisory lock on the folder (two commits into one folder do not interleave)."""
    with output_errors(outdir, action="cannot open the output folder"):
        fd = os.open(outdir, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


class Staging:
    """Context manager staging files for an all-or-nothing commit into one folder."""

    def __init__(self, outdir: str | Path, *, run_id: str | None = None,
                 inputs: Iterable[Path] = (), command: str | None = None) -> None:
        self.outdir = Path(outdir)
        self.run_id = run_id or new_run_id()
        self.inputs = list(inputs)
        self.command = command
        self._staged: dict[str, Path] = {}
        self.removed: list[str] = []

    def __enter__(self) -> Staging:
        check_output_folder(self.outdir)
        with output_errors(self.outdir, action="cannot create the output folder"):
            self.outdir.mkdir(parents=True, exist_ok=True)
        return self

    def path(self, name: str) -> Path:
        """A temporary path in the folder that becomes ``name`` on commit."""
        if not _plain_name(name):
            raise ValueError(f"not a plain output name: {name!r}")
        if name not in self._staged:
            self._staged[name] = temp_beside(self.outdir / name)
        return self._staged[name]

    def discard(self, name: str) -> None:
        """Drop a staged file (it will not be committed)."""
        tmp = self._staged.pop(name, None)
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                self._commit()
        finally:
            for tmp in self._staged.values():
                with contextlib.suppress(OSError):
                    tmp.unlink()
            self._staged.clear()

    # -- commit ----------------------------------------------------------------------------
    def _check_targets(self, names: Iterable[str]) -> None:
        for name in names:
            target = self.outdir / name
            if target.is_dir() and not target.is_symlink():
                raise OutputError("cannot write: a folder of that name is in the way",
                                  where=str(target), hint="move or remove that folder")
            for f in self.inputs:
                if target.exists() and same_file(target, f):
                    raise OutputError(f"the output {target} is one of the inputs; replacing "
                                      "it would destroy the input", where=str(target),
                                      hint="choose another output folder")

    def _manifest(self) -> dict[str, Any]:
        files = {}
        for name, tmp in sorted(self._staged.items()):
            if name == MANIFEST:
                continue
            files[name] = {"run": self.run_id, "bytes": tmp.stat().st_size}
        doc: dict[str, Any] = {"fuse_manifest": 1, "run": self.run_id,
                               "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                               "files": files}
        if self.command:
            doc["command"] = self.command
        if self.removed:
            doc["removed_from_earlier_run"] = list(self.removed)
        return doc

    def _commit(self) -> None:
        from fusecli.errors import check_not_terminated

        check_not_terminated()  # a SIGTERM whose exception a finaliser swallowed
        out = self.outdir
        with _locked(out):
            stale = [n for n in previous_files(out) if n not in self._staged]
            self._check_targets([*self._staged, *stale, MANIFEST])
            self.removed = stale
            manifest_tmp = temp_beside(out / MANIFEST)
            self._staged[MANIFEST] = manifest_tmp
            with output_errors(out / MANIFEST):
                manifest_tmp.write_text(json.dumps(self._manifest(), indent=2) + "\n")
            backups: dict[str, Path] = {}  # name → the previous file, kept until the end
            placed: list[str] = []
            try:
                for name in [*self._staged, *stale]:
                    target = out / name
                    if target.is_file() or target.is_symlink():
                        bak = temp_beside(target, ".old")
                        _keep_old(target, bak)
                        backups[name] = bak
                for name, tmp in self._staged.items():
                    if name == MANIFEST:
                        continue
                    _replace(tmp, out / name)
                    placed.append(name)
                for name in stale:
                    with output_errors(out / name, action="cannot remove the earlier run's "
                                       "file"), contextlib.suppress(FileNotFoundError):
                        (out / name).unlink()
                _replace(manifest_tmp, out / MANIFEST)
                placed.append(MANIFEST)
            except BaseException:
                self._roll_back(placed, backups)
                raise
            for bak in backups.values():
                with contextlib.suppress(OSError):
                    bak.unlink()

    def _roll_back(self, placed: list[str], backups: dict[str, Path]) -> None:
        """Put the previous files back (best effort: every step is tried)."""
        for name in placed:
            if name not in backups:
                with contextlib.suppress(OSError):
                    (self.outdir / name).unlink()
        for name, bak in backups.items():
            with contextlib.suppress(OSError):
                os.replace(bak, self.outdir / name)
            with contextlib.suppress(OSError):
                bak.unlink()  # still there when it was a second name of the same file


def _keep_old(target: Path, bak: Path) -> None:
    """Make ``bak`` a second name of the file at ``target`` (a copy where links are refused)."""
    with contextlib.suppress(FileNotFoundError):
        bak.unlink()
    try:
        os.link(target, bak, follow_symlinks=False)
    except OSError:
        with output_errors(target, action="cannot keep a copy of the previous file"):
            shutil.copy2(target, bak, follow_symlinks=False)


def _replace(src: Path, dst: Path) -> None:
    with output_errors(dst):
        os.replace(src, dst)
