"""Readers and writers of sensor logs.

``read_log(paths, mapping)`` is the one entry point: it picks the reader from the mapping's
``format`` (``auto`` by default: by file content and extension) and merges the streams of all
given files into one SensorLog. ``-`` reads stdin (canonical CSV, mapped CSV and the Sensor
Fusion app format).
"""

from __future__ import annotations

import io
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
from fusecli.io.table import (
    HEAD_BYTES,
    _header_names,
    is_blank,
    read_bytes,
    read_head,
    sniff_delimiter,
)
from fusecli.log import SensorLog
from fusecli.yamlio import YDict, load_yaml, where

FORMATS = ("auto", "canonical", "csv", "sfapp", "mcap")
MCAP_MAGIC = b"\x89MCAP"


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
    """Read one or more log files (or ``-``) into one SensorLog, choosing the reader."""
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
    all_mcap = all(str(p) != "-" and _is_mcap(Path(p)) for p in paths)
    if section is not None and (fmt == "csv" or (fmt == "auto" and not all_mcap
                                                 and _has_csv_streams(section))):
        return _read_mapped(paths, section, stdin)
    log = SensorLog()
    for p in paths:
        log.merge(_read_one(p, fmt, section, stdin))
    return log


def _has_csv_streams(section: YDict) -> bool:
    return "files" in section or ("streams" in section and "time" in section
                                  and section.get("format", "csv") != "mcap")


def _read_mapped(paths: list[str | Path], section: YDict, stdin: Any) -> SensorLog:
    entries = file_entries(section)
    log = SensorLog()
    if [str(p) for p in paths] == ["-"]:
        if len(entries) != 1:
            raise ConfigError("stdin carries one file, but the mapping has several 'files'",
                              where=where(section, "files"))
        data, source = read_bytes("-", stdin=stdin)
        log.merge(read_mapped_csv(data, source, entries[0], section))
        return log
    real = [Path(p) for p in paths]
    for p in real:
        if not p.exists():
            raise InputError("file not found", where=str(p), hint="check the path")
    for path, entry in match_files(real, entries):
        log.merge(read_mapped_csv(path, str(path), entry, section))
    return log


def _read_one(path: str | Path, fmt: str, section: YDict | None, stdin: Any) -> SensorLog:
    p = Path(path)
    if str(path) != "-" and p.is_dir():
        raise InputError("is a folder; a mapping with 'files:' entries is needed to read it",
                         where=str(p), hint="see configs/inputs/mag_sphere.yaml")
    if fmt == "mcap" or (fmt == "auto" and str(path) != "-" and _is_mcap(p)):
        from fusecli.io.mcap_reader import read_mcap

        return read_mcap(p, section)
    if str(path) == "-":
        data, source = read_bytes(path, stdin=stdin)
        head: bytes = data[:HEAD_BYTES]
        body: bytes | Path = data
    else:
        head, source = read_head(p), str(p)
        body = p
    if fmt == "sfapp" or (fmt == "auto" and looks_like_sfapp(head)):
        return read_sfapp(body if isinstance(body, bytes) else read_bytes(p)[0], source)
    if head.startswith(MCAP_MAGIC):
        raise InputError("MCAP data on stdin is not supported", where=source,
                         hint="pass the .mcap file by name")
    if fmt == "canonical":
        return read_canonical_csv(body, source)
    if is_blank(head):
        raise InputError("the file is empty", where=source, hint="record some data first")
    header = _peek_header(head)
    if is_canonical_header(header):
        return read_canonical_csv(body, source)
    raise InputError(
        "unknown log layout",
        where=source,
        hint=f"columns found: {', '.join(repr(h) for h in header[:12])}; describe them in a "
             "mapping file (see configs/inputs/) and pass it with --input MAPPING.yaml",
    )


def _is_mcap(p: Path) -> bool:
    if p.suffix.lower() == ".mcap":
        return True
    try:
        with p.open("rb") as fh:
            return fh.read(5) == MCAP_MAGIC
    except OSError:
        return False


def _peek_header(data: bytes) -> list[str]:
    """Names in the first line of a text table (empty when there is none)."""
    if not data.strip():
        return []
    first = data.lstrip()
    return [n for n in _header_names(first, sniff_delimiter(first), 0) if n]
