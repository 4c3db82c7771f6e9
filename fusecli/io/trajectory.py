"""Trajectory files: fuse's CSV (state + ``std_`` columns) and the TUM format read by evo.

* ``trajectory.csv`` — ``t`` (seconds, on the log's own time axis) always; then ``t_ns``
  (the exact int64 stamp) when the log has epoch stamps (|t| > 1e6 s, where float seconds no
  longer hold every nanosecond); the named state columns (``qw qx qy qz`` body-to-world,
  ``x y z``, biases, …), then ``std_<name>`` for each state. Plain CSV: one header line, no
  comments; the unit and frame of every column are in report.json (``columns``).
* ``trajectory.tum`` — ``t tx ty tz qx qy qz qw`` separated by spaces, t in seconds, the
  body-to-world pose (position zero when the model has none), as evo's ``file_interface``
  reads it. Planar models carry the yaw quaternion of their heading (``RunResult.quaternion``,
  made by the engine with ``fusecli.heading``), so evo's ``-r angle_deg`` scores the heading.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import IO

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from fusecli.errors import InputError
from fusecli.io.atomic import atomic_open
from fusecli.io.outputs import stdout_errors
from fusecli.results import RunResult

_MAX_T_SECONDS = 1.0e6


def epoch_stamps(t_ns: np.ndarray) -> bool:
    """True when stamps are too large for float seconds to keep every nanosecond (epoch)."""
    return bool(t_ns.size) and max(abs(int(t_ns[0])), abs(int(t_ns[-1]))) > _MAX_T_SECONDS * 1e9


def time_columns(result: RunResult) -> list[str]:
    """The time columns of trajectory.csv: ``t`` [s], plus ``t_ns`` for epoch stamps."""
    return ["t", "t_ns"] if epoch_stamps(result.t_ns) else ["t"]


def trajectory_table(result: RunResult) -> pa.Table:
    """The trajectory as an Arrow table: time, states, then their standard deviations."""
    t = result.t_ns
    cols: dict[str, np.ndarray] = {"t": t * 1e-9}
    if epoch_stamps(t):
        cols["t_ns"] = t
    for j, name in enumerate(result.state_names):
        cols[name] = result.x[:, j]
    # standard deviations need no more than float32's 7 digits (shorter files, faster writing)
    for j, name in enumerate(result.state_names):
        cols[f"std_{name}"] = result.std[:, j].astype(np.float32)
    for name, values in result.extra.items():
        cols[name] = values.astype(np.float32) if name.startswith("std_") else values
    return pa.table(cols)


#: significant digits written: time (ns-exact below 1e6 s), states, standard deviations
T_DIGITS, STATE_DIGITS, STD_DIGITS = 16, 12, 6


def _columns(result: RunResult) -> list[tuple[str, np.ndarray, int]]:
    """(name, values (N,), significant digits) of every trajectory.csv column after ``t``."""
    cols = [(n, result.x[:, j], STATE_DIGITS) for j, n in enumerate(result.state_names)]
    cols += [(f"std_{n}", result.std[:, j], STD_DIGITS) for j, n in enumerate(result.state_names)]
    cols += [(n, v, STD_DIGITS if n.startswith("std_") else STATE_DIGITS)
             for n, v in result.extra.items()]
    return cols


def write_trajectory_csv(result: RunResult, path: str | Path | IO[bytes],
                         chunk_rows: int = 1 << 16) -> None:
    """Write trajectory.csv to a path (atomically), to ``-`` (stdout) or to a binary stream.

    Rows are formatted a block at a time straight from the result's arrays, so writing needs
    no second copy of the trajectory in memory.
    """
    t = result.t_ns
    use_ns = epoch_stamps(t)

    def write(fh: IO[bytes]) -> None:
        if use_ns:  # epoch stamps: t [s] and the exact integers t_ns, via pyarrow
            table = trajectory_table(result)
            fh.write((",".join(table.column_names) + "\n").encode())
            pacsv.write_csv(table, fh, write_options=pacsv.WriteOptions(
                include_header=False, quoting_style="none", batch_size=1 << 16))
            return
        from fusecli.io.numfmt import format_rows

        cols = _columns(result)
        fh.write((",".join(["t", *(c[0] for c in cols)]) + "\n").encode())
        digits = [T_DIGITS, *(c[2] for c in cols)]
        for i in range(0, result.n, chunk_rows):
            sl = slice(i, i + chunk_rows)
            block = np.column_stack([t[sl] * 1e-9, *(c[1][sl] for c in cols)])
            for chunk in format_rows(block, digits, chunk_rows=chunk_rows):
                fh.write(chunk)

    if str(path) == "-":
        with stdout_errors():
            write(sys.stdout.buffer)
            sys.stdout.buffer.flush()
    elif hasattr(path, "write"):
        write(path)  # type: ignore[arg-type]
    else:
        with atomic_open(path, "wb") as fh:
            write(fh)


def tum_array(result: RunResult, rows: slice = slice(None)) -> np.ndarray:
    """(N, 8) array ``t tx ty tz qx qy qz qw`` of a result's rows (needs a quaternion or
    position)."""
    if result.quaternion is None and result.position is None:
        raise ValueError("the result has neither attitude nor position")
    t = result.t_ns[rows]
    n = t.shape[0]
    pos = result.position[rows] if result.position is not None else np.zeros((n, 3))
    q = (result.quaternion[rows] if result.quaternion is not None
         else np.tile([1.0, 0, 0, 0], (n, 1)))
    return np.column_stack([t * 1e-9, pos, q[:, 1:4], q[:, 0]])


def write_tum(result: RunResult, path: str | Path, chunk_rows: int = 1 << 16) -> None:
    """Write a TUM trajectory file (atomically), ``chunk_rows`` rows at a time (a long log's
    text and (N, 8) table are never in memory at once)."""
    from fusecli.io.numfmt import format_rows

    if result.quaternion is None and result.position is None:
        raise ValueError("the result has neither attitude nor position")
    with atomic_open(path, "wb") as fh:
        fh.write(b"# t tx ty tz qx qy qz qw (body-to-world, written by fuse)\n")
        for i in range(0, result.n, chunk_rows):
            part = tum_array(result, slice(i, i + chunk_rows))
            for chunk in format_rows(part, [T_DIGITS] + [STATE_DIGITS] * 7, sep=" ",
                                     nan_empty=False):
                fh.write(chunk)


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a TUM file: (t_ns (N,), position (N,3), quaternion w x y z (N,4))."""
    try:
        data = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as err:
        raise InputError(f"cannot read TUM trajectory: {err}", where=str(path)) from None
    if data.shape[1] != 8:
        raise InputError(f"a TUM file has 8 columns (t tx ty tz qx qy qz qw), found "
                         f"{data.shape[1]}", where=str(path))
    t_ns = np.round(data[:, 0] * 1e9).astype(np.int64)
    return t_ns, data[:, 1:4], np.column_stack([data[:, 7], data[:, 4:7]])
