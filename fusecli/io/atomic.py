"""Atomic file output: write to a temporary name beside the target, rename when complete.

A crash, an error, Ctrl-C, SIGTERM or SIGHUP mid-write leaves the previous file (if any)
untouched and no half-written file behind (the CLI turns SIGTERM/SIGHUP into an exception, so
the cleanup below runs for them as for Ctrl-C). A target that exists but is not a regular file
(``/dev/null``, ``/dev/full``, a named pipe) is written directly: renaming over it would replace
the device or pipe. OS errors become an OutputError naming the target and the errno text.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from fusecli.errors import OutputError, check_not_terminated
from fusecli.io.outputs import output_errors


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def special_target(path: Path) -> bool:
    """True when ``path`` exists and is neither a regular file nor a folder (device, pipe)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def temp_beside(target: Path, suffix: str = ".part") -> Path:
    """Create an empty temporary file beside ``target`` with the permissions of a new file."""
    with output_errors(target):
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
        os.close(fd)
        try:
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give normal permissions
        except BaseException:
            os.unlink(tmp)
            raise
    return Path(tmp)


def prepare_parent(target: Path) -> None:
    """Create the target's folder; refuse a target that is a folder."""
    with output_errors(target):
        _prepare_parent(target)


def _prepare_parent(target: Path) -> None:
    if target.is_dir():
        raise OutputError("is a folder, not a file", where=str(target),
                          hint="name a file inside it")
    parent = target.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError("cannot write: its folder is not a folder", where=str(target),
                          hint=f"{parent} exists and is a file or device")
    with output_errors(parent, action="cannot create the folder"):
        parent.mkdir(parents=True, exist_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to ``path`` on success."""
    target = Path(path)
    if special_target(target):
        with output_errors(target):
            yield target
        return
    prepare_parent(target)
    tmp_path = temp_beside(target)
    try:
        with output_errors(target):
            yield tmp_path
            check_not_terminated()
            os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: object) -> Iterator[IO]:
    """Open a temporary file for writing; it replaces ``path`` only when the block succeeds."""
    with atomic_path(path) as tmp, output_errors(path), open(tmp, mode, **kwargs) as fh:
        yield fh
