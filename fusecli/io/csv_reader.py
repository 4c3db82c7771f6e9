"""CSV readers: the canonical wide layout, and any other layout described by a YAML mapping.

**Canonical CSV** — one wide file, SI units: a time column ``t`` (float seconds) or ``t_ns``
(int nanoseconds), then ``<stream>_<component>`` columns: ``acc_x acc_y acc_z``, ``gyr_*``,
``mag_*``, ``wheel_<name>`` (rad/s, one per wheel → stream ``wheels``), ``speed``,
``gnss_lat gnss_lon [gnss_alt]`` or ``gnss_x gnss_y gnss_z``, ``ori_w ori_x ori_y ori_z``; any
other ``<name>_<component>`` columns become stream ``<name>``. Empty cells mean "no sample of that
sensor at this time", which is how multi-rate data sits in one file.

**Mapped CSV** — the ``input:`` section of a config (or a mapping file, see ``configs/inputs/``)::

    input:
      format: csv
      delimiter: ","          # default: sniffed from the file
      header: 0               # index of the header line; null = no header (columns "0", "1", …)
      skip_rows: 0            # lines to skip before the header
      time: {column: "Time (s)", unit: s}      # unit: s | ms | us | ns
      streams:
        gyr: {columns: ["Gyroscope X (deg/s)", "Gyroscope Y (deg/s)", "Gyroscope Z (deg/s)"],
              unit: deg/s}
        acc: {columns: [ax, ay, az], unit: g, axes: [y, -x, z]}   # remap: new x = old y, …
        wheels: {columns: {rl: w_RL_kmh, rr: w_RR_kmh}, unit: km/h, radius: 0.31}
        gnss: {columns: {lat: lat_deg, lon: lon_deg}, unit: deg, drop_repeats: true}
      files:                  # instead of top-level streams: one entry per file of a folder
        - match: "*compass*.csv"              # glob on the file name
          time: {column: t_s, unit: s}
          streams: {mag: {columns: [mx, my, mz], unit: gauss}}

Stream options: ``columns`` (list, or mapping component → column), ``unit`` (converted to SI),
``axes`` (remap/sign flip of a 3-vector), ``scale`` (extra factor, scalar or per component),
``radius`` (wheel speeds given as linear speed → rad/s), ``drop_repeats`` (keep only samples that
differ from the previous one: a sensor held at a lower rate than the file's rows), ``frame``.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path
from typing import Any

import numpy as np

from fusecli.errors import ConfigError, InputError
from fusecli.io.table import Table, peek_names, read_table
from fusecli.io.units import (
    TIME_UNITS,
    header_unit_factor,
    split_unit_suffix,
    time_factor,
    to_si,
    wheel_factor,
)
from fusecli.log import STREAM_DEFAULTS, SensorLog, make_stream
from fusecli.yamlio import YDict, check_keys, require_mapping, where

_FILE_KEYS = {"match", "path", "delimiter", "header", "skip_rows", "comment", "time", "streams"}
_INPUT_KEYS = {"format", "files", *_FILE_KEYS} - {"match", "path"} | {"mcap"}
_STREAM_KEYS = {"columns", "unit", "axes", "scale", "radius", "drop_repeats", "frame"}
_VECTOR_KINDS = {"acc", "gyr", "mag"}


# --------------------------------------------------------------------------- canonical CSV


def is_canonical_header(names: list[str]) -> bool:
    """True when the columns follow the canonical layout (time ``t``/``t_ns`` + sensor columns).

    Unit suffixes (``t [ms]``, ``gyr_x (deg/s)``) are allowed and read by the canonical reader.
    """
    return bool(names) and split_unit_suffix(names[0])[0] in ("t", "t_ns") and len(names) > 1


def canonical_stream_columns(names: list[str]) -> dict[str, list[tuple[str, str]]]:
    """Group canonical column names into streams: name → [(component, column), …]."""
    groups: dict[str, list[tuple[str, str]]] = {}
    for col in names:
        if col in ("t", "t_ns"):
            continue
        if col.startswith("wheel_"):
            stream, comp = "wheels", col[len("wheel_"):]
        elif "_" in col:
            stream, comp = col.split("_", 1)
        else:
            stream, comp = col, "v" if col == "speed" else col
        groups.setdefault(stream, []).append((comp, col))
    return groups


_CANONICAL_TIME_FIX = ("write the unit in the time column's header, e.g. 't [UNIT]', or "
                       "store integer nanoseconds in a column 't_ns'")


def read_canonical_csv(data: bytes | Path, source: str) -> SensorLog:
    """Parse a canonical wide CSV (empty cells = no sample) into a SensorLog.

    The delimiter (``,``, ``;``, tab) is detected; a unit suffix in a header (``t [ms]``,
    ``gyr_x (deg/s)``, ``acc_x [g]``) is converted to SI, an unknown one refused; columns
    without one are SI.
    """
    names = peek_names(data, source)
    first, first_unit = split_unit_suffix(names[0]) if names else ("", None)
    if first == "t_ns" and first_unit not in (None, "ns"):
        raise InputError(f"column {names[0]!r}: t_ns holds nanoseconds, its header says "
                         f"{first_unit!r}", where=source,
                         hint="name it 't [UNIT]' for other time units")
    int_cols = tuple(n for n in names if split_unit_suffix(n)[0] == "t_ns")
    table = read_table(data, source, delimiter=None, int_columns=int_cols)
    if not is_canonical_header(table.names):
        raise InputError(
            "not a canonical fuse CSV (first column must be 't' or 't_ns')",
            where=source,
            hint="describe the layout in a mapping file and pass it with --input",
        )
    split = {c: split_unit_suffix(c) for c in table.names}
    bases = [split[c][0] for c in table.names]
    if len(set(bases)) != len(bases):
        dup = next(b for b in bases if bases.count(b) > 1)
        raise InputError(f"column {dup!r} appears twice in the header (with different unit "
                         "suffixes)", where=source)
    original = {split[c][0]: c for c in table.names}
    time_col = table.names[0]
    if bases[0] == "t" and len(bases) > 1 and bases[1] == "t_ns":
        time_col = table.names[1]  # fuse's trajectory.csv of epoch stamps: t_ns is exact
    t_base, t_unit = split[time_col]
    if t_base == "t_ns":
        factor = 1.0
    else:
        factor = time_factor(t_unit or "s", where=f"{source}: column {time_col!r}")
    groups = canonical_stream_columns(bases[1:])
    log = SensorLog(sources=[source])
    t_ns = _time_ns(table, time_col, factor, source, fix=_CANONICAL_TIME_FIX,
                    inertial=bool(_VECTOR_KINDS & set(groups)), warnings=log.warnings)
    table.uses = {c: 1 for c in table.names}
    for stream, cols in groups.items():
        columns = [original[b] for _, b in cols]
        unit, factors = _header_units(stream, columns, split, source)
        _add_stream(log, table, t_ns, stream, [c for c, _ in cols], columns, factors, unit,
                    "body" if stream in _VECTOR_KINDS else "world", drop_repeats=False)
    return log


def _header_units(stream: str, columns: list[str], split: dict[str, tuple[str, str | None]],
                  source: str) -> tuple[str, np.ndarray]:
    """(SI unit, per-column factors) of a canonical stream from its columns' unit suffixes."""
    units = {split[c][1] for c in columns}
    if len(units) > 1:
        listed = ", ".join(repr(c) for c in columns)
        raise InputError(f"the columns of stream {stream!r} carry different units ({listed})",
                         where=source, hint="give every component the same unit")
    unit = units.pop()
    if unit is None:
        si = STREAM_DEFAULTS.get(stream, ("1", None))[0]
        if stream == "gnss" and split[columns[0]][0] == "gnss_x":
            si = "m"
        return si, np.ones(len(columns))
    try:
        factor, si = header_unit_factor(stream, unit, where=f"{source}: column {columns[0]!r}")
    except ConfigError as err:
        raise InputError(err.message, where=err.where, hint=err.hint) from None
    return si, np.full(len(columns), factor)


# --------------------------------------------------------------------------- mapped CSV


def normalize_input_section(mapping: Any) -> YDict:
    """Accept a whole config (with ``input:``) or a bare input section; validate top-level keys."""
    node = require_mapping(mapping, "the input mapping")
    if "input" in node:
        node = require_mapping(node["input"], "input", node, "input")
    check_keys(node, _INPUT_KEYS, "input")
    return node


def file_entries(section: YDict) -> list[YDict]:
    """The per-file entries of an input section (a single implicit entry when no ``files:``)."""
    if "files" not in section:
        if "streams" not in section:
            raise ConfigError("the input mapping has neither 'streams' nor 'files'",
                              where=where(section), hint="see configs/inputs/ for examples")
        return [section]
    files = section["files"]
    if not isinstance(files, list) or not files:
        raise ConfigError("'files' must be a non-empty list", where=where(section, "files"))
    entries = []
    for i, entry in enumerate(files):
        e = require_mapping(entry, f"files[{i}]", files, i)
        check_keys(e, _FILE_KEYS, f"input.files[{i}]")
        entries.append(e)
    return entries


def match_files(paths: list[Path], entries: list[YDict]) -> list[tuple[Path, YDict]]:
    """Pair each log file with its mapping entry by the entries' ``match`` globs.

    Folders stand for their files; files in a folder that no entry matches are skipped, while a
    file named explicitly that no entry matches is an error.
    """
    pairs: list[tuple[Path, YDict]] = []
    for p in paths:
        candidates = sorted(q for q in p.iterdir() if q.is_file()) if p.is_dir() else [p]
        for q in candidates:
            entry = _entry_for(q, entries)
            if entry is None:
                if p.is_dir():
                    continue
                globs = [str(e.get("match")) for e in entries]
                raise ConfigError(f"no mapping entry matches file {q.name!r}",
                                  where=where(entries[0]), hint=f"'match' globs: {globs}")
            pairs.append((q, entry))
    if not pairs:
        raise InputError("no file in the given folder matches the mapping",
                         where=", ".join(map(str, paths)),
                         hint=f"'match' globs: {[str(e.get('match')) for e in entries]}")
    return pairs


def _entry_for(path: Path, entries: list[YDict]) -> YDict | None:
    if len(entries) == 1 and "match" not in entries[0]:
        return entries[0]
    for e in entries:
        if "match" in e and fnmatch.fnmatch(path.name, str(e["match"])):
            return e
    return None


def read_mapped_csv(data: bytes | Path, source: str, entry: YDict, defaults: YDict) -> SensorLog:
    """Parse one CSV file with one mapping entry (its own keys override the input defaults)."""

    def opt(key: str, default: Any = None) -> Any:
        if key in entry:
            return entry[key]
        return defaults.get(key, default)

    def opt_where(key: str) -> str:
        return where(entry, key) if key in entry else where(defaults, key)

    streams = opt("streams")
    streams = require_mapping(streams, "streams", entry if "streams" in entry else defaults,
                              "streams")
    time_spec = opt("time")
    if time_spec is None:
        raise ConfigError("the mapping does not say which column holds the time",
                          where=where(entry), hint="add time: {column: NAME, unit: s}")
    if not isinstance(time_spec, dict):
        time_spec = {"column": time_spec}
    time_node = require_mapping(time_spec, "time", entry, "time")
    check_keys(time_node, {"column", "unit"}, "time")
    header = opt("header", 0)
    if header is not None and (isinstance(header, bool) or not isinstance(header, int)
                               or header < 0):
        raise ConfigError(f"'header' must be a line index ≥ 0 or null, not {header!r}",
                          where=opt_where("header"))
    time_col = _column_name(time_node.get("column"), header, where(time_node, "column"))
    suffix_unit = split_unit_suffix(time_col)[1] if header is not None else None
    time_unit = time_node.get("unit")
    notes: list[str] = []
    if time_unit is None and suffix_unit in TIME_UNITS:
        time_unit = suffix_unit  # "Time (ms)" without a unit in the mapping: the header's
    elif time_unit is not None and suffix_unit in TIME_UNITS and suffix_unit != str(time_unit):
        notes.append(f"{source}: the header says time column {time_col!r} is in "
                     f"{suffix_unit}, the mapping says {time_unit} ({where(time_node, 'unit')});"
                     f" the mapping's {time_unit} is used")
    factor_ns = time_factor(time_unit or "s", where=where(time_node, "unit"))
    time_fix = (f"set the unit in the mapping: time: {{column: {time_col!r}, unit: UNIT}} "
                f"({where(time_node)})")
    delimiter = opt("delimiter")
    if delimiter == "\\t":
        delimiter = "\t"
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1
                                  or delimiter in "\r\n\""):
        raise ConfigError(f"'delimiter' must be one character, not {delimiter!r}",
                          where=opt_where("delimiter"), hint="e.g. delimiter: ';' or '\\t'")
    skip_rows = opt("skip_rows", 0) or 0
    if isinstance(skip_rows, bool) or not isinstance(skip_rows, int) or skip_rows < 0:
        raise ConfigError(f"'skip_rows' must be a whole number ≥ 0, not {skip_rows!r}",
                          where=opt_where("skip_rows"))
    specs = []
    needed = [time_col]
    for name, spec in streams.items():
        node = require_mapping(spec, f"stream {name!r}", streams, name)
        check_keys(node, _STREAM_KEYS, f"streams.{name}")
        comps, cols = _stream_columns(str(name), node, header)
        if time_col in cols:
            raise ConfigError(f"stream {name!r} reads the time column {time_col!r} as a value",
                              where=where(node, "columns"),
                              hint="name the stream's own columns; the time column is "
                                   "input.time.column")
        specs.append((str(name), node, comps, cols))
        needed.extend(c for c in cols if c not in needed)
    try:
        table = read_table(data, source, delimiter=delimiter, header=header,
                           skip_rows=skip_rows, comment=opt("comment", "#"), include=needed)
    except InputError as err:
        if "not found" in err.message:
            err.message += f" (named in the mapping at {opt_where('streams')})"
            numeric = [c for c in needed if c.lstrip("-").isdigit()]
            if header is not None and numeric:
                err.hint = (f"the file has a header (header: {header}), so columns are named "
                            f"by their header text, not by index ({numeric[0]!r}); "
                            "set header: null to address them by index — "
                            + (err.hint or ""))
            err.args = (err.one_line(),)
        raise
    log = SensorLog(sources=[source])
    log.warnings.extend(notes)
    inertial = any(name in _VECTOR_KINDS for name, *_ in specs)
    t_ns = _time_ns(table, time_col, factor_ns, source, fix=time_fix, inertial=inertial,
                    warnings=log.warnings)
    table.uses = {}
    for _, _, _, cols in specs:
        for c in cols:
            table.uses[c] = table.uses.get(c, 0) + 1
    for name, node, comps, cols in specs:
        factors, unit = _stream_factors(name, node, len(comps),
                                        cols if header is not None else [], log.warnings, source)
        frame = str(node.get("frame", "body" if name in _VECTOR_KINDS else "world"))
        axes = node.get("axes")
        _add_stream(log, table, t_ns, name, comps, cols, factors, unit, frame,
                    drop_repeats=bool(node.get("drop_repeats", False)),
                    axes=axes, axes_where=where(node, "axes"))
    return log


def _column_name(col: Any, header: int | None, at: str) -> str:
    if col is None:
        raise ConfigError("missing 'column'", where=at)
    if header is None:
        if not isinstance(col, int):
            raise ConfigError("without a header, columns are given by index (0, 1, …)", where=at)
        return str(col)
    return str(col)


def _stream_columns(name: str, node: YDict, header: int | None) -> tuple[list[str], list[str]]:
    cols = node.get("columns")
    if cols is None:
        raise ConfigError(f"stream {name!r} has no 'columns'", where=where(node))
    if isinstance(cols, list | dict) and not cols:
        raise ConfigError(f"stream {name!r}: 'columns' is empty", where=where(node, "columns"),
                          hint="name the stream's columns, e.g. columns: [ax, ay, az]")
    at = where(node, "columns")
    if isinstance(cols, dict):
        comps = [str(k) for k in cols]
        names = [_column_name(v, header, at) for v in cols.values()]
        if name in _VECTOR_KINDS and not set(comps) <= {"x", "y", "z"}:
            raise ConfigError(f"stream {name!r}: components {comps} are not axes x, y, z",
                              where=at, hint=f"e.g. columns: {{x: {name}_x, y: {name}_y, "
                                             f"z: {name}_z}}")
    elif isinstance(cols, list):
        names = [_column_name(v, header, at) for v in cols]
        if name == "wheels" and len(names) > 1:
            raise ConfigError("stream 'wheels' needs each column's wheel name, not a list",
                              where=at, hint="e.g. columns: {rl: " + names[0] + ", rr: "
                                             + names[1] + "} (fl, fr, rl, rr)")
        default = STREAM_DEFAULTS.get(name, (None, None))[1]
        if name in _VECTOR_KINDS and len(names) != 3:
            raise ConfigError(
                f"stream {name!r} is a 3-axis sensor, but its 'columns' list has "
                f"{len(names)} entr{'y' if len(names) == 1 else 'ies'} ({', '.join(names)})",
                where=at, hint="list the x, y, z columns, or name the axes you have: "
                               f"columns: {_axes_example(names)}")
        if default is not None and len(default) >= len(names):
            comps = list(default[: len(names)])
        elif len(names) == 1:
            comps = ["v"]
        else:
            comps = [f"c{i}" for i in range(len(names))]
    else:
        names = [_column_name(cols, header, at)]
        comps = ["v"]
        if name in _VECTOR_KINDS:
            raise ConfigError(f"stream {name!r} is a 3-axis sensor, but 'columns' names one "
                              f"column ({names[0]})", where=at,
                              hint="list the x, y, z columns, or name the axes you have: "
                                   f"columns: {_axes_example(names)}")
    repeated = sorted({c for c in names if names.count(c) > 1})
    if repeated:
        which = [comp for comp, c in zip(comps, names, strict=True) if c == repeated[0]]
        raise ConfigError(f"stream {name!r} reads column {repeated[0]!r} for components "
                          f"{', '.join(which)}", where=at,
                          hint="each component needs its own column")
    return comps, names


def _axes_example(names: list[str]) -> str:
    """``{z: a}`` / ``{x: a, y: b}``: the dict form naming the axes of fewer than 3 columns."""
    axes = ["z"] if len(names) == 1 else ["x", "y", "z"]
    return "{" + ", ".join(f"{a}: {c}" for a, c in zip(axes, names, strict=False)) + "}"


def _stream_factors(name: str, node: YDict, k: int, cols: list[str] | None = None,
                    warnings: list[str] | None = None, source: str = "") -> tuple[np.ndarray, str]:
    """Per-component factors to SI and the SI unit of a mapped stream.

    Without ``unit:`` in the mapping, a unit suffix shared by the stream's column headers
    (``Gyroscope X (deg/s)``) is honoured; an unknown or mixed one is refused. A ``unit:`` that
    disagrees with the headers is used, with a warning.
    """
    unit = node.get("unit")
    header_unit = _columns_unit(name, node, cols or [])
    if unit is None and header_unit is not None:
        unit = header_unit
    elif unit is not None and header_unit is not None and warnings is not None:
        mine = _factor(name, node, unit)
        theirs = _factor(name, node, header_unit, strict=False)
        if theirs is not None and not np.isclose(mine, theirs):
            warnings.append(f"{source}: stream {name!r}: the column headers say "
                            f"{header_unit!r}, the mapping says {unit!r} "
                            f"({where(node, 'unit')}); the mapping's {unit!r} is used")
    factor = _factor(name, node, unit)
    si = "rad/s" if name == "wheels" else to_si(name, unit, where=where(node, "unit"))[1]
    factors = np.full(k, factor)
    scale = node.get("scale")
    if scale is not None:
        try:
            s = np.atleast_1d(np.asarray(scale, dtype=float))
        except (TypeError, ValueError):
            raise ConfigError(f"'scale' must be a number or a list of numbers, not {scale!r}",
                              where=where(node, "scale")) from None
        if s.ndim != 1 or s.size not in (1, k):
            raise ConfigError(f"'scale' needs 1 or {k} numbers", where=where(node, "scale"))
        if not np.isfinite(s).all() or (s == 0).any():
            raise ConfigError(f"'scale' must be finite and non-zero, not {scale!r}",
                              where=where(node, "scale"))
        factors = factors * s
    return factors, si


def _factor(name: str, node: YDict, unit: Any, *, strict: bool = True) -> float | None:
    """The factor to SI of ``unit`` for stream ``name`` (None for an unknown one if not strict)."""
    try:
        if name == "wheels":
            return wheel_factor(unit or "rad/s", node.get("radius"), where=where(node, "unit"))
        if "radius" in node:
            raise ConfigError("'radius' only applies to the wheels stream",
                              where=where(node, "radius"))
        return to_si(name, unit, where=where(node, "unit"))[0]
    except ConfigError:
        if strict:
            raise
        return None


def _columns_unit(name: str, node: YDict, cols: list[str]) -> str | None:
    """The unit the stream's column headers carry (``X (deg/s)``), if they carry one.

    Only consulted when the mapping gives no ``unit:`` (else it is only compared): then a
    suffix that is not a unit fuse knows for the stream, or different suffixes, are refused —
    never read silently as SI.
    """
    units = [split_unit_suffix(c)[1] for c in cols]
    if not units or all(u is None for u in units):
        return None
    explicit = "unit" in node
    if len(set(units)) > 1:
        if explicit:
            return None
        raise ConfigError(f"the columns of stream {name!r} carry different units in their "
                          f"headers ({', '.join(repr(c) for c in cols)})", where=where(node),
                          hint="give the stream's unit: in the mapping")
    unit = units[0]
    assert unit is not None
    if _factor(name, node, unit, strict=False) is None:
        if explicit:
            return None
        raise ConfigError(f"the headers of stream {name!r} give the unit {unit!r} "
                          f"({cols[0]!r}), which fuse does not know for {name!r}",
                          where=where(node), hint="say the unit in the mapping with unit: "
                          "(for a stream fuse has no unit table for, unit: '1' reads the values "
                          "as they are)")
    return unit


def _apply_axes(values: np.ndarray, comps: list[str], axes: Any, at: str) -> np.ndarray:
    """Remap axes: output component i = sign × input component named by axes[i]."""
    if not isinstance(axes, list) or len(axes) != len(comps):
        raise ConfigError(f"'axes' must list {len(comps)} entries like [y, -x, z]", where=at)
    out = np.empty_like(values)
    for i, spec in enumerate(axes):
        s = str(spec).strip()
        sign = -1.0 if s.startswith("-") else 1.0
        src = s.lstrip("+-")
        if src not in comps:
            raise ConfigError(f"'axes' entry {spec!r} is not one of {comps}", where=at)
        out[:, i] = sign * values[:, comps.index(src)]
    return out


#: a time in seconds beyond this (year ~5100) is not seconds: the stamps are ms, µs or ns
_MAX_SECONDS = 1e11
_INT64_LIMIT = 9.2e18
_UNIT_OF = {1e9: "s", 1e6: "ms", 1e3: "us", 1.0: "ns"}


def _time_ns(table: Table, col: str, factor_ns: float, source: str, *, fix: str,
             inertial: bool = False, warnings: list[str] | None = None) -> np.ndarray:
    """The time column as int64 ns, refusing stamps whose size or steps betray another unit.

    ``fix`` says how to give the right unit (canonical column names, or the mapping's
    ``time.unit``). Stamps that would overflow int64 ns or exceed ~3000 years, and steps below
    1 µs, are errors; an inertial log stepping ≥ 0.5 s is a warning (ms read as s?).
    """
    t = table.columns[col]
    if table.missing[col].any():
        row = int(np.argmax(table.missing[col]))
        raise InputError(f"time column {col!r} has an empty cell",
                         where=f"{source}:{table.first_data_line + row}")
    if t.dtype.kind == "f":
        bad = ~np.isfinite(t)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(f"time column {col!r} holds {t[row]}",
                             where=f"{source}:{table.first_data_line + row}")
    unit = _UNIT_OF.get(factor_ns, f"×{factor_ns:g} ns")
    peak = float(np.max(np.abs(t))) if t.size else 0.0
    seconds = peak * factor_ns * 1e-9
    if seconds > _MAX_SECONDS or peak * factor_ns >= _INT64_LIMIT:
        guess = next((u for u, f in (("ms", 1e6), ("us", 1e3), ("ns", 1.0))
                      if peak * f * 1e-9 <= 1e10), "ns")
        raise InputError(
            f"time column {col!r} holds values up to {peak:.4g}; read as {unit} that is "
            f"{seconds / 3.156e7:.3g} years: the stamps look like {guess}",
            where=source, hint=fix.replace("UNIT", guess))
    if t.size >= 20:
        distinct = np.unique(t).size
        if distinct < 0.1 * t.size:
            digits = (f" (values like {peak:.10g} need about {len(str(int(peak))) + 4} "
                      "significant digits for millisecond steps)" if peak >= 1e5 else "")
            raise InputError(
                f"time column {col!r} has only {distinct} distinct stamps in {t.size} rows"
                + digits, where=source,
                hint="write the stamps with full precision (or integer nanoseconds in a "
                     "column 't_ns'); every row needs its own time")
    if t.dtype.kind == "f":
        t_ns = np.round(t * factor_ns).astype(np.int64)
    else:
        t_ns = t.astype(np.int64) * int(factor_ns) if factor_ns >= 1 else (
            t * factor_ns).astype(np.int64)
    if t_ns.size > 2:
        # sorted stamps: a shuffled log is sorted later, its raw diffs are not its rate
        steps = np.diff(np.sort(t)).astype(np.float64) * factor_ns  # int diffs exact, scaled
        steps = steps[steps > 0]
        step = float(np.median(steps)) if steps.size else 0.0
        if 0 < step < 1000:
            raise InputError(
                f"time column {col!r} read as {unit} steps by {step:.3g} ns (a "
                f"{1e9 / step:.3g} Hz sensor): the stamps are not in {unit}",
                where=source, hint=fix.replace("UNIT", "s|ms|us"))
        if inertial and step >= 5e8 and warnings is not None:
            warnings.append(
                f"{source}: time column {col!r} read as {unit} steps by {step * 1e-9:.3g} s "
                f"({1e9 / step:.3g} Hz), slow for an IMU: if the stamps are milliseconds, "
                + fix.replace("UNIT", "ms"))
        if inertial and 0 < step < 1e9 / _MAX_IMU_HZ and warnings is not None:
            guess = next((u for u, f in (("us", 1e3), ("ms", 1e6), ("s", 1e9))
                          if f > factor_ns and step / factor_ns * f >= 1e9 / _MAX_IMU_HZ), "s")
            warnings.append(
                f"{source}: time column {col!r} read as {unit} steps by {step * 1e-3:.3g} µs "
                f"({1e9 / step:.3g} Hz), too fast for an IMU (> {_MAX_IMU_HZ / 1e3:g} kHz): if "
                f"the stamps are {guess}, " + fix.replace("UNIT", guess))
    return t_ns


#: an inertial stream stepping faster than this has its time unit wrong (too small)
_MAX_IMU_HZ = 20_000.0


def _add_stream(log: SensorLog, table: Table, t_ns: np.ndarray, name: str, comps: list[str],
                cols: list[str], factors: np.ndarray, unit: str, frame: str, *,
                drop_repeats: bool, axes: Any = None, axes_where: str = "") -> None:
    if any(table.missing[c].any() for c in cols):
        empty = np.column_stack([table.missing[c] for c in cols])
        present = ~empty.all(axis=1)
        partial = present & empty.any(axis=1)
        if partial.any():
            log.warnings.append(f"{table.source}: stream {name!r}: {int(partial.sum())} rows "
                                f"with some components empty dropped")
            present &= ~partial
        if not present.any():
            log.warnings.append(f"{table.source}: stream {name!r} has no samples")
            return
        v = np.column_stack([table.columns[c][present] for c in cols])
        t = t_ns[present]
    else:
        v = np.column_stack([table.columns[c] for c in cols])
        t = t_ns
    if unit == "deg":
        _check_lat_lon(table, name, comps, cols, factors)
    if (factors != 1.0).any():
        v *= factors
    if axes is not None:
        v = _apply_axes(v, comps, axes, axes_where)
    if drop_repeats and v.shape[0] > 1:
        changed = np.concatenate(([True], (np.diff(v, axis=0) != 0).any(axis=1)))
        t, v = t[changed], v[changed]
    log.add(name, make_stream(name, t, v, comps, unit, frame=frame, source=table.source,
                              warnings=log.warnings), source=table.source)
    _release(table, cols)


_LAT_LON_RANGE = {"lat": 90.0, "lon": 360.0}


def _check_lat_lon(table: Table, name: str, comps: list[str], cols: list[str],
                   factors: np.ndarray) -> None:
    """Refuse latitudes beyond ±90° and longitudes beyond ±360° (not degrees, or another
    column): they would place the track nowhere on Earth without an error."""
    for j, comp in enumerate(comps):
        limit = _LAT_LON_RANGE.get(comp)
        if limit is None or cols[j] not in table.columns:
            continue
        with np.errstate(invalid="ignore"):
            bad = np.abs(table.columns[cols[j]] * factors[j]) > limit
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(
                f"stream {name!r}: {comp} {table.columns[cols[j]][row] * factors[j]:g}° in "
                f"column {cols[j]!r} is outside ±{limit:g}°",
                where=f"{table.source}:{table.first_data_line + row}",
                hint="latitude/longitude in degrees; local x/y metres go in gnss_x/gnss_y "
                     "columns (or unit: m in a mapping)")


def _release(table: Table, cols: list[str]) -> None:
    """Drop columns no later stream needs, so their parse buffers are freed as we go (peak
    memory ≈ the table plus one stream instead of the table plus every stream)."""
    for c in cols:
        table.uses[c] = table.uses.get(c, 1) - 1
        if table.uses[c] <= 0:
            table.columns.pop(c, None)
            table.missing.pop(c, None)
