"""Readers and writers of sensor logs.

``read_log(paths, mapping)`` is the one entry point: it picks the reader from the mapping's
``format`` (``auto`` by default: by file content and extension) and merges the streams of all
given files into one SensorLog. ``-`` reads stdin (any of the formats); pipes and process
substitutions are read once into a buffer (``fusecli.io.sniff``). A ROS 2 bag folder in mcap
storage stands for its .mcap files (read by the MCAP reader); sqlite3 bag folders, bare .db3
files and ROS 1 .bag files are read through rosbags (``fusecli.io.bag_reader``), with the
MCAP reader's defaults and mapping syntax; compressed and other binary inputs are refused with
what to do.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fusecli.errors import ConfigError, InputError
from fusecli.io.csv_reader import (
    file_entries,
    is_canonical_header,
    match_files,
    normalize_input_section,
    read_canonical_csv,
    read_mapped_csv,
)
from fusecli.io.sfapp import looks_like_sfapp, read_sfapp
from fusecli.io.sniff import (
    MCAP_MAGIC,
    Source,
    bag_folder,
    check_binary,
    open_source,
)
from fusecli.io.table import _header_names, is_blank, shown_names, sniff_delimiter
from fusecli.log import SensorLog
from fusecli.yamlio import YDict, load_yaml, where

FORMATS = ("auto", "canonical", "csv", "sfapp", "mcap")


def load_mapping(mapping: dict | str | Path | None) -> YDict | None:
    """Load a mapping (a path to YAML, a parsed dict, or None) as a validated input section."""
    if mapping is None:
        return None
    node = load_yaml(mapping) if isinstance(mapping, str | Path) else mapping
    if isinstance(node, dict) and not node:
        return None
    return normalize_input_section(node)


def read_log(
    paths: list[str | Path] | str | Path,
    mapping: dict | str | Path | None = None,
    fmt: str | None = None,
    *,
    stdin: io.BufferedIOBase | None = None,
) -> SensorLog:
    """Read one or more log files (or ``-``) into one SensorLog, choosing the reader.

    Each input is opened once (``fusecli.io.sniff``): pipes, process substitutions and stdin
    are buffered, so format detection never consumes their bytes. Reports the bytes read to
    ``fusecli.progress``; the parser's freed buffers go back to the system afterwards.
    """
    from fusecli import progress

    names = [paths] if isinstance(paths, str | Path) else list(paths)
    sizes = [_file_size(p) for p in names]
    total = None if None in sizes else sum(s for s in sizes if s is not None)
    what = Path(str(names[0])).name if len(names) == 1 else f"{len(names)} logs"
    with progress.task(f"reading {what}", total=total, unit="B") as bar:
        try:
            return _read_log(paths, mapping, fmt, stdin=stdin,
                             done=lambda p: bar.update(_file_size(p) or 0))
        finally:
            bar.set(total or 0)
            _release_arrow_memory()


def _file_size(path: str | Path) -> int | None:
    """Size of a regular file (a folder: its files' total); None for stdin or a pipe."""
    p = Path(path)
    try:
        if str(path) != "-" and p.is_file():
            return p.stat().st_size
        if str(path) != "-" and p.is_dir():
            return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    except OSError:
        return None
    return None


def _release_arrow_memory() -> None:
    """Hand pyarrow's freed parse buffers back to the system (its mimalloc pool keeps them:
    ~370 MB after a 220 MB CSV, the largest share of a long run's peak memory, issue 13)."""
    import sys

    pa = sys.modules.get("pyarrow")
    if pa is not None:
        pa.default_memory_pool().release_unused()


def _read_log(
    paths: list[str | Path] | str | Path,
    mapping: dict | str | Path | None = None,
    fmt: str | None = None,
    *,
    stdin: io.BufferedIOBase | None = None,
    done: Callable[[str | Path], None] = lambda _p: None,
) -> SensorLog:
    """``read_log``'s work; ``done(path)`` after each file is read."""
    if isinstance(paths, str | Path):
        paths = [paths]
    if not paths:
        raise InputError("no log file given", hint="name a log file, a folder or - for stdin")
    section = load_mapping(mapping)
    fmt = fmt or (str(section.get("format", "auto")) if section is not None else "auto")
    if fmt not in FORMATS:
        at = where(section, "format") if section is not None else None
        raise ConfigError(f"unknown input format {fmt!r}", where=at,
                          hint=f"valid formats: {', '.join(FORMATS)}")
    if [str(p) for p in paths].count("-") > 1:
        raise InputError("stdin named more than once", where="-",
                         hint="stdin carries one log; name the other files")
    paths = _expand_bags(paths)
    sources = _Sources(stdin)
    all_mcap = all(_is_mcap(p, sources) or _bag(p, sources) is not None for p in paths)
    if section is not None and (fmt == "csv" or (fmt == "auto" and not all_mcap
                                                 and _has_csv_streams(section))):
        return _not_empty(_read_mapped(paths, section, sources, done), paths)
    log = SensorLog()
    for p in paths:
        log.merge(_read_one(p, fmt, section, sources))
        done(p)
    return _not_empty(log, paths)


def _not_empty(log: SensorLog, paths: list[str | Path]) -> SensorLog:
    """Refuse a log in which no stream has a sample (every sensor column empty)."""
    if not log.streams:
        raise InputError("no stream has a single sample (every sensor column is empty)",
                         where=", ".join(str(p) for p in paths[:3]),
                         hint="check the file, or the mapping's columns")
    return log


class _Sources:
    """Each input opened once: its Source, shared by detection and parsing."""

    def __init__(self, stdin: Any) -> None:
        self.stdin = stdin
        self._open: dict[str, Source] = {}

    def get(self, path: str | Path) -> Source:
        """The Source of ``path``, opened (and for a stream, read) the first time only."""
        key = str(path)
        if key not in self._open:
            self._open[key] = open_source(path, stdin=self.stdin)
        return self._open[key]


def _expand_bags(paths: list[str | Path]) -> list[str | Path]:
    """ROS 2 bag folders in mcap storage stand for their .mcap files (others stay folders)."""
    out: list[str | Path] = []
    for p in paths:
        bag = bag_folder(Path(p)) if str(p) != "-" and Path(p).is_dir() else None
        mcaps = [f for f in bag[1] if f.suffix == ".mcap"] if bag is not None else []
        out.extend(mcaps if bag is not None and bag[0] == "mcap" and mcaps else [p])
    return out


def _bag(path: str | Path, sources: _Sources) -> str | None:
    """``ros1``/``ros2`` when the input is a bag rosbags reads (folder, .db3, .bag), else None."""
    from fusecli.io.bag_reader import bag_kind

    p = Path(path)
    if str(path) != "-" and p.is_dir():
        return bag_kind(p)
    if str(path) != "-" and not p.exists():
        return None
    src = sources.get(path)
    if src.path is None and src.head.startswith(b"SQLite format 3\x00"):
        return "ros2"  # a stream: its tables are looked at once it is in a file
    return bag_kind(Path(src.name), src.head)


def _read_bag(path: str | Path, src: Source | None, section: YDict | None) -> SensorLog:
    """Read a bag; one given as a stream (stdin, a pipe) goes through a temporary file."""
    from fusecli.io.bag_reader import read_bag

    if src is None or src.path is not None:
        return read_bag(Path(path), section)
    import tempfile

    kind = _bag_suffix(src)
    with tempfile.TemporaryDirectory(prefix="fuse-bag-") as tmp:
        f = Path(tmp) / f"stdin{kind}"
        f.write_bytes(src.read_all())
        return read_bag(f, section, name=src.name)


def _bag_suffix(src: Source) -> str:
    from fusecli.io.bag_reader import ROS1_MAGIC

    return ".bag" if src.head.startswith(ROS1_MAGIC) else ".db3"


def _has_csv_streams(section: YDict) -> bool:
    return "files" in section or ("streams" in section and "time" in section
                                  and section.get("format", "csv") != "mcap")


def _read_mapped(paths: list[str | Path], section: YDict, sources: _Sources,
                 done: Callable[[str | Path], None] = lambda _p: None) -> SensorLog:
    entries = file_entries(section)
    log = SensorLog()
    if [str(p) for p in paths] == ["-"]:
        if len(entries) != 1:
            raise ConfigError("stdin carries one file, but the mapping has several 'files'",
                              where=where(section, "files"))
        src = sources.get("-")
        check_binary(src)
        log.merge(read_mapped_csv(src.body, src.name, entries[0], section))
        return log
    real = [Path(p) for p in paths]
    for p in real:
        if not p.exists():
            raise InputError("file not found", where=str(p), hint="check the path")
    for path, entry in match_files(real, entries):
        src = sources.get(path)
        check_binary(src)
        log.merge(read_mapped_csv(src.body, src.name, entry, section))
        done(path)
    return log


def _read_one(path: str | Path, fmt: str, section: YDict | None, sources: _Sources
              ) -> SensorLog:
    p = Path(path)
    if fmt in ("auto", "mcap") and _bag(path, sources) is not None:
        return _read_bag(path, None if p.is_dir() else sources.get(path), section)
    if str(path) != "-" and p.is_dir():
        raise InputError("is a folder, not a ROS bag (no metadata.yaml); a mapping with "
                         "'files:' entries is needed to read it", where=str(p),
                         hint="see configs/inputs/mag_sphere.yaml")
    src = sources.get(path)
    if fmt == "mcap" or (fmt == "auto" and _is_mcap(path, sources)):
        from fusecli.io.mcap_reader import read_mcap

        if src.path is not None:
            return read_mcap(src.path, section)
        return read_mcap(Path(src.name), section, data=src.data)
    check_binary(src)
    head, body = src.head, src.body
    if fmt == "sfapp" or (fmt == "auto" and looks_like_sfapp(head)):
        return read_sfapp(src.read_all(), src.name)
    if fmt == "canonical":
        return read_canonical_csv(body, src.name)
    if is_blank(head):
        raise InputError("the file is empty", where=src.name, hint="record some data first")
    header = _peek_header(head)
    if is_canonical_header(header):
        return read_canonical_csv(body, src.name)
    no_time = _missing_time_column(header)
    if no_time is not None:
        raise InputError(no_time, where=src.name,
                         hint="a canonical log starts with a time column 't' (seconds) or 't_ns' "
                              "(integer nanoseconds); add it, or describe the layout in a "
                              "mapping file (see configs/inputs/) and pass --input MAPPING.yaml")
    raise InputError(
        "unknown log layout",
        where=src.name,
        hint=f"columns found: {shown_names(header, 12)}; describe them in a mapping file (see "
             "configs/inputs/) and pass it with --input MAPPING.yaml",
    )


_SENSOR_PREFIXES = ("acc_", "gyr_", "mag_", "wheel_", "gnss_", "ori_")


def _missing_time_column(header: list[str]) -> str | None:
    """What is wrong with a sensor-column header that is not canonical only for its time
    column (missing, or not first), else None."""
    from fusecli.io.units import split_unit_suffix

    bases = [split_unit_suffix(n)[0] for n in header]
    if len(bases) == 1 and bases[0] in ("t", "t_ns"):
        return f"the file has only a time column ({header[0]!r}) and no sensor columns"
    if not any(b.startswith(_SENSOR_PREFIXES) or b == "speed" for b in bases):
        return None
    for name, base in zip(header, bases, strict=True):
        if base in ("t", "t_ns"):
            return (f"the time column {name!r} must be the first column (it is column "
                    f"{header.index(name) + 1} of {len(header)})")
    return (f"no time column: the columns are sensor columns ({shown_names(header, 12)}) "
            "without a 't' or 't_ns' column")


def _is_mcap(path: str | Path, sources: _Sources) -> bool:
    p = Path(path)
    if str(path) != "-" and p.suffix.lower() == ".mcap":
        return True
    if str(path) != "-" and p.is_dir():
        return False
    return sources.get(path).head.startswith(MCAP_MAGIC)


def _peek_header(data: bytes) -> list[str]:
    """Names in the first line of a text table (empty when there is none)."""
    if not data.strip():
        return []
    first = data.lstrip()
    return [n for n in _header_names(first, sniff_delimiter(first), 0) if n]
