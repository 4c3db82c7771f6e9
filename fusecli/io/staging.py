"""All-or-nothing output of several files into one folder.

``Staging(outdir)`` hands out temporary paths inside ``outdir``; when the block ends without an
exception every staged file is renamed to its final name, otherwise all are removed — so a
failed run never leaves half its outputs beside (or instead of) the good ones of an earlier run.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from types import TracebackType

from fusecli.io.atomic import _umask


class Staging:
    """Context manager staging files for an atomic-ish commit into one folder."""

    def __init__(self, outdir: str | Path) -> None:
        self.outdir = Path(outdir)
        self._staged: dict[str, Path] = {}

    def __enter__(self) -> Staging:
        self.outdir.mkdir(parents=True, exist_ok=True)
        return self

    def path(self, name: str) -> Path:
        """A temporary path in the folder that becomes ``name`` on commit."""
        if name not in self._staged:
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=self.outdir)
            os.close(fd)
            os.chmod(tmp, 0o666 & ~_umask())
            self._staged[name] = Path(tmp)
        return self._staged[name]

    def discard(self, name: str) -> None:
        """Drop a staged file (it will not be committed)."""
        tmp = self._staged.pop(name, None)
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            for name, tmp in self._staged.items():
                os.replace(tmp, self.outdir / name)
        else:
            for tmp in self._staged.values():
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
        self._staged.clear()
