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
from fusecli.io.table import Table, read_table
from fusecli.io.units import time_factor, to_si, wheel_factor
from fusecli.log import STREAM_DEFAULTS, SensorLog, make_stream
from fusecli.yamlio import YDict, check_keys, require_mapping, where

_FILE_KEYS = {"match", "path", "delimiter", "header", "skip_rows", "comment", "time", "streams"}
_INPUT_KEYS = {"format", "files", *_FILE_KEYS} - {"match", "path"} | {"mcap"}
_STREAM_KEYS = {"columns", "unit", "axes", "scale", "radius", "drop_repeats", "frame"}
_VECTOR_KINDS = {"acc", "gyr", "mag"}


# --------------------------------------------------------------------------- canonical CSV


def is_canonical_header(names: list[str]) -> bool:
    """True when the columns follow the canonical layout (time ``t``/``t_ns`` + sensor columns)."""
    return bool(names) and names[0] in ("t", "t_ns") and len(names) > 1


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


def read_canonical_csv(data: bytes | Path, source: str) -> SensorLog:
    """Parse a canonical wide CSV (SI units, empty cells = no sample) into a SensorLog."""
    table = read_table(data, source, delimiter=",", int_columns=("t_ns",))
    if not is_canonical_header(table.names):
        raise InputError(
            "not a canonical fuse CSV (first column must be 't' or 't_ns')",
            where=source,
            hint="describe the layout in a mapping file and pass it with --input",
        )
    t_ns = _time_ns(table, table.names[0], 1.0 if table.names[0] == "t_ns" else 1e9, source)
    table.uses = {c: 1 for c in table.names}
    log = SensorLog(sources=[source])
    for stream, cols in canonical_stream_columns(table.names).items():
        unit = STREAM_DEFAULTS.get(stream, ("1", None))[0]
        if stream == "gnss" and cols[0][0] == "x":
            unit = "m"
        _add_stream(log, table, t_ns, stream, [c for c, _ in cols], [c for _, c in cols],
                    np.ones(len(cols)), unit, "body" if stream in _VECTOR_KINDS else "world",
                    drop_repeats=False)
    return log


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
    time_col = _column_name(time_node.get("column"), header, where(time_node, "column"))
    factor_ns = time_factor(time_node.get("unit", "s"), where=where(time_node, "unit"))
    delimiter = opt("delimiter")
    if delimiter == "\\t":
        delimiter = "\t"
    specs = []
    needed = [time_col]
    for name, spec in streams.items():
        node = require_mapping(spec, f"stream {name!r}", streams, name)
        check_keys(node, _STREAM_KEYS, f"streams.{name}")
        comps, cols = _stream_columns(str(name), node, header)
        specs.append((str(name), node, comps, cols))
        needed.extend(c for c in cols if c not in needed)
    try:
        table = read_table(data, source, delimiter=delimiter, header=header,
                           skip_rows=int(opt("skip_rows", 0) or 0),
                           comment=opt("comment", "#"), include=needed)
    except InputError as err:
        if "not found" in err.message:
            err.message += f" (named in the mapping at {opt_where('streams')})"
            err.args = (err.one_line(),)
        raise
    t_ns = _time_ns(table, time_col, factor_ns, source)
    table.uses = {}
    for _, _, _, cols in specs:
        for c in cols:
            table.uses[c] = table.uses.get(c, 0) + 1
    log = SensorLog(sources=[source])
    for name, node, comps, cols in specs:
        factors, unit = _stream_factors(name, node, len(comps))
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
    if isinstance(cols, dict):
        comps = [str(k) for k in cols]
        names = [_column_name(v, header, where(node, "columns")) for v in cols.values()]
    elif isinstance(cols, list):
        names = [_column_name(v, header, where(node, "columns")) for v in cols]
        default = STREAM_DEFAULTS.get(name, (None, None))[1]
        if default is not None and len(default) >= len(names):
            comps = list(default[: len(names)])
        elif len(names) == 1:
            comps = ["v"]
        else:
            comps = [f"c{i}" for i in range(len(names))]
    else:
        names = [_column_name(cols, header, where(node, "columns"))]
        comps = ["v"]
    return comps, names


def _stream_factors(name: str, node: YDict, k: int) -> tuple[np.ndarray, str]:
    unit = node.get("unit")
    if name == "wheels":
        factor = wheel_factor(unit or "rad/s", node.get("radius"), where=where(node, "unit"))
        si = "rad/s"
    else:
        if "radius" in node:
            raise ConfigError("'radius' only applies to the wheels stream",
                              where=where(node, "radius"))
        factor, si = to_si(name, unit, where=where(node, "unit"))
    factors = np.full(k, factor)
    scale = node.get("scale")
    if scale is not None:
        s = np.atleast_1d(np.asarray(scale, dtype=float))
        if s.size not in (1, k):
            raise ConfigError(f"'scale' needs 1 or {k} numbers", where=where(node, "scale"))
        factors = factors * s
    return factors, si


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


def _time_ns(table: Table, col: str, factor_ns: float, source: str) -> np.ndarray:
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
        return np.round(t * factor_ns).astype(np.int64)
    return t.astype(np.int64) * int(factor_ns) if factor_ns >= 1 else (t * factor_ns).astype(
        np.int64)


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


def _release(table: Table, cols: list[str]) -> None:
    """Drop columns no later stream needs, so their parse buffers are freed as we go (peak
    memory ≈ the table plus one stream instead of the table plus every stream)."""
    for c in cols:
        table.uses[c] = table.uses.get(c, 1) - 1
        if table.uses[c] <= 0:
            table.columns.pop(c, None)
            table.missing.pop(c, None)
