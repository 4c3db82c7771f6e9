"""Helpers for tests: run the fuse CLI in-process and capture exit code and output."""

from __future__ import annotations

import io
import sys
from dataclasses import dataclass

from fusecli.cli import main


@dataclass
class Result:
    """Exit code, stdout and stderr of one CLI call."""

    code: int
    out: str
    err: str


def run_cli(args: list[str], stdin: bytes = b"") -> Result:
    """Run ``fuse ARGS`` in-process, with ``stdin`` as standard input."""
    old = sys.stdin, sys.stdout, sys.stderr
    out_buf, err_buf = io.BytesIO(), io.BytesIO()
    sys.stdin = io.TextIOWrapper(io.BytesIO(stdin))
    sys.stdout = io.TextIOWrapper(out_buf, write_through=True)
    sys.stderr = io.TextIOWrapper(err_buf, write_through=True)
    code = 0
    try:
        main(args)
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        out, err = out_buf.getvalue().decode(), err_buf.getvalue().decode()
        for wrapper in (sys.stdin, sys.stdout, sys.stderr):
            wrapper.detach()
        sys.stdin, sys.stdout, sys.stderr = old
    return Result(code, out, err)
