"""Fast reading of delimited text tables (CSV, TSV, …) into numpy columns, with exact errors.

Parsing uses pyarrow's multithreaded CSV reader (≥ 1 M rows/s). When it fails, a slow pass over
the text finds the offending line so that the error can say ``file:line`` and what is wrong.
Empty cells become NaN with a null mask (``Table.missing``) so callers can tell "no sample of
this sensor here" (empty) from a NaN written in the file.
"""

from __future__ import annotations

import contextlib
import csv
import io
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from fusecli.errors import InputError, printable

_DELIMITERS = [",", "\t", ";", "|", " "]


@dataclass
class Table:
    """Columns of a text table: name → float64 values, name → missing-cell mask."""

    source: str
    names: list[str]
    columns: dict[str, np.ndarray]
    missing: dict[str, np.ndarray]
    first_data_line: int  # 1-based line number of the first data row in the file
    delimiter: str
    uses: dict[str, int] = field(default_factory=dict)  # readers: streams still to use a column

    @property
    def n_rows(self) -> int:
        """Number of data rows."""
        return int(next(iter(self.columns.values())).shape[0]) if self.columns else 0


def read_bytes(path: str | Path, *, stdin: io.BufferedIOBase | None = None) -> tuple[bytes, str]:
    """Read a file (or ``-`` for stdin) fully; return (bytes, display name)."""
    if str(path) == "-":
        import sys

        stream = stdin if stdin is not None else sys.stdin.buffer
        return stream.read(), "<stdin>"
    p = Path(path)
    with _explained(p):
        return p.read_bytes(), str(p)


def read_head(path: Path, size: int = 1 << 16) -> bytes:
    """The first ``size`` bytes of a file (for format detection), with read errors explained."""
    with _explained(path), path.open("rb") as fh:
        return fh.read(size)


@contextlib.contextmanager
def _explained(path: Path) -> Iterator[None]:
    """Turn OS errors of reading ``path`` into InputErrors that name it and say what to do."""
    try:
        yield
    except FileNotFoundError:
        raise InputError("file not found", where=str(path), hint="check the path") from None
    except IsADirectoryError:
        raise InputError("is a directory, not a log file", where=str(path)) from None
    except OSError as err:
        raise InputError(f"cannot read: {err.strerror}", where=str(path)) from None


def sniff_delimiter(sample: bytes) -> str:
    """Guess the delimiter of a text table from its first lines (comma when unsure)."""
    text = sample[:8192].decode("utf-8", errors="replace")
    lines = [ln for ln in text.splitlines()[:20] if ln.strip() and not ln.startswith("#")]
    if not lines:
        return ","
    best, best_score = ",", -1.0
    for d in _DELIMITERS:
        counts = [len(ln.split(d)) if d != " " else len(ln.split()) for ln in lines]
        if min(counts) < 2:
            continue
        consistent = sum(c == counts[0] for c in counts) / len(counts)
        score = consistent * 10 + counts[0] / 100 - (0.5 if d == " " else 0.0)
        if score > best_score:
            best, best_score = d, score
    return best


HEAD_BYTES = 1 << 16


def is_blank(data: bytes) -> bool:
    """True for empty or whitespace-only bytes (without copying them)."""
    return not data or data.isspace()


def read_table(
    data: bytes | Path,
    source: str,
    *,
    delimiter: str | None = None,
    header: int | None = 0,
    skip_rows: int = 0,
    comment: str | None = "#",
    int_columns: tuple[str, ...] = (),
    include: list[str] | None = None,
) -> Table:
    """Parse a delimited text table; all columns float64 except ``int_columns`` (int64).

    ``data`` is the file's bytes or its path (then pyarrow reads it directly, no copy in
    Python). ``header`` is the index (after ``skip_rows``) of the header line, or None for no
    header, in which case columns are named "0", "1", …. Comment and blank lines before the
    table are skipped. Errors name the file, the line and the fix.
    """
    if isinstance(data, Path):
        head = read_head(data, HEAD_BYTES)
        size = data.stat().st_size
    else:
        head, size = data[:HEAD_BYTES], len(data)
    head = strip_bom(head)  # pyarrow skips a UTF-8 BOM itself; the header parse must too
    if is_blank(head) and (size <= HEAD_BYTES or is_blank(_full(data))):
        raise InputError("the file is empty", where=source, hint="record some data first")
    if b"\n" not in head and b"\r" in head:  # classic Mac line ends (CR only)
        data = _full(data).replace(b"\r", b"\n")
        head, size = data[:HEAD_BYTES], len(data)
    head = _wide_head(data, head, size, skip_rows + (header or 0) + 3)
    lines_skipped, offset = _leading_lines(head, comment, skip_rows, source)
    head = head[offset:]
    delim = delimiter if delimiter is not None else sniff_delimiter(head)
    if delim == " " and re.search(rb"(?m)  |^ | $", head):
        # columns aligned with runs of blanks: one blank between cells, none at the ends
        data = re.sub(rb"(?m)^ +| +(?=\r?$)", b"", re.sub(rb" {2,}", b" ", _full(data)))
        head = _wide_head(data, data[:HEAD_BYTES], len(data),
                          skip_rows + (header or 0) + 3)
        lines_skipped, offset = _leading_lines(head, comment, skip_rows, source)
        head = head[offset:]
    parse_opts = pacsv.ParseOptions(delimiter=delim, ignore_empty_lines=True)
    names = _header_names(head, delim, header)
    decimal = "," if delim != "," and _decimal_comma(head, delim, header) else "."
    wanted = include if include is not None else names
    have, want = set(names), set(wanted)  # sets: a table may have thousands of columns
    missing_cols = [c for c in wanted if c not in have]
    if missing_cols:
        raise InputError(
            f"column {missing_cols[0]!r} not found",
            where=source,
            hint=_columns_hint(names, head, delim),
        )
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"column name {dup!r} appears twice in the header", where=source)
    pa_names = [f"f{i}" for i in range(len(names))]
    rename = dict(zip(pa_names, names, strict=True))
    read_opts = pacsv.ReadOptions(
        skip_rows=lines_skipped + (header + 1 if header is not None else 0),
        column_names=pa_names,
        block_size=1 << 24,
    )
    types = {pa_name: (pa.int64() if name in int_columns else pa.float64())
             for pa_name, name in rename.items() if name in want}
    convert_opts = pacsv.ConvertOptions(
        column_types=types,
        include_columns=[p for p, n in rename.items() if n in want],
        null_values=_NULLS,
        strings_can_be_null=True,
        quoted_strings_can_be_null=True,
        decimal_point=decimal,
    )
    stream = pa.OSFile(str(data)) if isinstance(data, Path) else pa.BufferReader(data)
    try:
        table = pacsv.read_csv(stream, read_options=read_opts,
                               parse_options=parse_opts, convert_options=convert_opts)
    except (pa.ArrowInvalid, pa.ArrowTypeError, UnicodeDecodeError) as err:
        raise _locate_error(_full(data)[offset:], source, delim, header, wanted, int_columns,
                            lines_skipped, str(err), decimal) from None
    finally:
        stream.close()
    first_data_line = lines_skipped + (header + 2 if header is not None else 1)
    if table.num_rows == 0:
        raise InputError("the file has a header but no data rows", where=source)
    columns: dict[str, np.ndarray] = {}
    missing: dict[str, np.ndarray] = {}
    for pa_name in table.column_names:
        col = table.column(pa_name)
        name = rename[pa_name]
        columns[name], missing[name] = _values(col, 0 if name in int_columns else np.nan)
    return Table(source, [n for n in names if n in want], columns, missing,
                 first_data_line, delim)


#: longest header line read (a table with more columns than fit is refused)
MAX_HEAD_BYTES = 1 << 26


def _wide_head(data: bytes | Path, head: bytes, size: int, lines: int) -> bytes:
    """``head`` extended until it holds ``lines`` line ends (a header wider than 64 KiB) or
    the whole file, at most ``MAX_HEAD_BYTES``."""
    n = len(head)
    while head.count(b"\n") < lines and n < size and n < MAX_HEAD_BYTES:
        n = min(2 * n, MAX_HEAD_BYTES)
        head = strip_bom(read_head(data, n) if isinstance(data, Path) else data[:n])
    return head


def peek_names(data: bytes | Path, source: str, *, comment: str | None = "#") -> list[str]:
    """The header names of a table (first non-comment line), as ``read_table`` will see them."""
    head = strip_bom(read_head(data, HEAD_BYTES) if isinstance(data, Path) else data[:HEAD_BYTES])
    if b"\n" not in head and b"\r" in head:
        head = head.replace(b"\r", b"\n")
    size = data.stat().st_size if isinstance(data, Path) else len(data)
    head = _wide_head(data, head, size, 3)
    if is_blank(head):
        return []
    _, offset = _leading_lines(head, comment, 0, source)
    head = head[offset:]
    return _header_names(head, sniff_delimiter(head), 0)


#: cells read as "no value": empty, or only blanks (``1, , 2`` of a file padded after commas)
_NULLS = ["", " ", "  ", "   ", "    ", "\t", " \t"]

_NUMPY_TYPES = {pa.float64(): np.float64, pa.int64(): np.int64}


def _bits(buf: pa.Buffer, offset: int, n: int) -> np.ndarray:
    """n bits of an arrow bitmap from bit ``offset`` as a bool array."""
    bits = np.frombuffer(buf, dtype=np.uint8)
    return np.unpackbits(bits, bitorder="little")[offset:offset + n].astype(bool)


def _values(col: pa.ChunkedArray, fill: float) -> tuple[np.ndarray, np.ndarray]:
    """(values with ``fill`` where missing, missing mask) of a column, as numpy arrays.

    ``to_numpy`` and ``fill_null`` import pandas (~0.4 s per run: pyarrow checks for its types
    and builds a scalar from the fill value). For a float64/int64 column in one chunk (every
    log up to ~100 k rows) the data buffer already is the numpy array (a read-only view when
    nothing is missing, else a filled copy) and the validity bitmap gives the mask. Columns of
    several chunks (large files, where 0.4 s does not matter) and other types take pyarrow's
    path: its arrays come from arrow's pool, which measured a 70 MB lower peak RSS on a
    1.44 M-row file than numpy copies.
    """
    dtype = _NUMPY_TYPES.get(col.type)
    n = len(col)
    if dtype is None or col.num_chunks != 1:
        if col.null_count:
            return (col.fill_null(fill).to_numpy(),
                    col.is_null().to_numpy(zero_copy_only=False))
        return col.to_numpy(), np.zeros(n, dtype=bool)
    ch = col.chunk(0)
    bufs = ch.buffers()
    values = np.frombuffer(bufs[1], dtype=dtype, count=n,
                           offset=ch.offset * np.dtype(dtype).itemsize)
    if not ch.null_count:
        return values, np.zeros(n, dtype=bool)
    missing = ~_bits(bufs[0], ch.offset, n)
    values = values.copy()
    values[missing] = fill
    return values, missing


def _full(data: bytes | Path) -> bytes:
    return strip_bom(data.read_bytes() if isinstance(data, Path) else data)


BOM = b"\xef\xbb\xbf"


def strip_bom(data: bytes) -> bytes:
    """``data`` without a leading UTF-8 byte-order mark."""
    return data[3:] if data[:3] == BOM else data


_COMMA_NUMBER = re.compile(r"^[-+]?\d+,\d+([eE][-+]?\d+)?$")
_POINT_NUMBER = re.compile(r"^[-+]?\d*\.\d+([eE][-+]?\d+)?$")


def _decimal_comma(head: bytes, delim: str, header: int | None) -> bool:
    """True when the first data rows write numbers with a decimal comma (``0,5;1,25``)."""
    lines = head.decode("utf-8", errors="replace").splitlines()
    start = (header + 1) if header is not None else 0
    comma = point = 0
    for line in lines[start:start + 50]:
        for cell in _split(line, delim):
            cell = cell.strip()
            comma += bool(_COMMA_NUMBER.match(cell))
            point += bool(_POINT_NUMBER.match(cell))
    return comma > 0 and point == 0


def _leading_lines(head: bytes, comment: str | None, skip_rows: int, source: str
                   ) -> tuple[int, int]:
    """Count the ``skip_rows`` lines and the comment/blank lines before the table.

    Returns (lines skipped, byte offset of the first kept line) within ``head``.
    """
    pos, skipped = 0, 0
    for _ in range(skip_rows):
        nl = head.find(b"\n", pos)
        if nl < 0:
            raise InputError(f"fewer than {skip_rows} lines to skip", where=source)
        pos, skipped = nl + 1, skipped + 1
    c = comment.encode() if comment else None
    while True:
        nl = head.find(b"\n", pos)
        if nl < 0:
            break
        line = head[pos:nl]
        if not line.strip() or (c is not None and line.lstrip().startswith(c)):
            pos, skipped = nl + 1, skipped + 1
            continue
        break
    return skipped, pos


def _split(text: str, delim: str) -> list[str]:
    """Split one line into cells (csv quoting rules; whitespace runs for a space delimiter)."""
    if delim == " ":
        return text.split()
    try:
        return next(csv.reader([text], delimiter=delim), [])
    except csv.Error:
        return text.split(delim)


def _header_names(data: bytes, delim: str, header: int | None) -> list[str]:
    """Column names from the header line (or "0".."k-1" for a header-less file)."""
    lines = data.split(b"\n", (header or 0) + 2)
    idx = header or 0
    if idx >= len(lines):
        raise InputError(f"no header line {idx + 1}", where=None)
    text = lines[idx].decode("utf-8", errors="replace").rstrip("\r")
    cells = _split(text, delim)
    if header is None:
        return [str(i) for i in range(len(cells))]
    return [c.strip() for c in cells]


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def shown_names(names: list[str], limit: int) -> str:
    """The first ``limit`` column names, quoted and printable, and how many more there are."""
    shown = ", ".join(repr(printable(n, 40)) for n in names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def _columns_hint(names: list[str], data: bytes, delim: str) -> str:
    hint = f"columns in the file: {shown_names(names, 30)}"
    other = sniff_delimiter(data)
    if len(names) == 1 and other != delim:
        hint += f"; the file seems to use {other!r} as delimiter"
    elif len(names) == 1:
        hint += "; is the delimiter right? set 'delimiter:' in the mapping"
    return hint


def _locate_error(data: bytes, source: str, delim: str, header: int | None, wanted: list[str],
                  int_columns: tuple[str, ...], lines_skipped: int, arrow_msg: str,
                  decimal: str = ".") -> InputError:
    """Find the first offending line with a slow pass; return an InputError naming it."""
    text = data.decode("utf-8", errors="replace").splitlines()
    start = header + 1 if header is not None else 0
    names = _header_names(data, delim, header)
    index = {n: i for i, n in enumerate(names)}
    for offset, raw in enumerate(text[start:]):
        if not raw.strip():
            continue
        lineno = lines_skipped + start + offset + 1
        cells = _split(raw, delim)
        if len(cells) != len(names):
            return InputError(
                f"expected {len(names)} fields but found {len(cells)}",
                where=f"{source}:{lineno}",
                hint="check the delimiter and that every row has all columns",
            )
        for name in wanted:
            cell = cells[index[name]].strip()
            if cell == "":
                continue
            try:
                if not cell.isascii():  # Python's float() reads '１.５', arrow does not
                    raise ValueError(cell)
                int(cell) if name in int_columns else float(
                    cell.replace(",", ".") if decimal == "," else cell)
            except ValueError:
                hint = "fix or remove that row"
                if name in int_columns and _is_float(cell):
                    hint = f"{name!r} holds whole numbers (integer nanoseconds)"
                elif _COMMA_NUMBER.match(cell):
                    hint = "decimal commas need a ';' or tab delimiter (or export with '.')"
                elif not cell.isascii():
                    hint = ("it holds non-ASCII characters (full-width digits, a unicode "
                            "minus …): write plain ASCII numbers")
                return InputError(
                    f"column {printable(name, 40)!r}: {printable(cell, 40)!r} is not a number",
                    where=f"{source}:{lineno}",
                    hint=hint,
                )
    return _arrow_error(text, start, lines_skipped, source, delim, names, arrow_msg)


_ARROW_CELL = re.compile(r"column #(\d+):.*?invalid value '(.*)'")


def _arrow_error(text: list[str], start: int, lines_skipped: int, source: str, delim: str,
                 names: list[str], arrow_msg: str) -> InputError:
    """An InputError for a parse failure the slow pass did not pin down: the column, the value
    and (when found) the line that pyarrow's message names."""
    first = arrow_msg.splitlines()[0] if arrow_msg else "unknown error"
    m = _ARROW_CELL.search(first)
    if m is None:
        return InputError(f"cannot parse the table ({printable(first, 200)})", where=source,
                          hint="check the delimiter, the header and that cells are numbers")
    col, value = int(m.group(1)), m.group(2)
    name = names[col] if col < len(names) else f"#{col + 1}"
    where = source
    for offset, raw in enumerate(text[start:]):
        cells = _split(raw, delim)
        if col < len(cells) and cells[col].strip() == value.strip():
            where = f"{source}:{lines_skipped + start + offset + 1}"
            break
    return InputError(f"column {printable(name, 40)!r}: {printable(value, 40)!r} is not a number",
                      where=where, hint="fix or remove that row")
