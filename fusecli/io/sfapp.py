"""Reader of the LiU "Sensor Fusion" Android app's log format.

Each line is ``t_ms TAG v1 v2 v3 [v4 …]`` separated by tabs (or spaces): milliseconds since the
app started, a tag and its values. Known tags: ACC (m/s²) → ``acc``, GYR (rad/s) → ``gyr``,
MAG (µT) → ``mag``, ORI (the phone's own orientation quaternion, w first) → ``ori``. Every other
tag (GPS, LIGHT, PROX, …) becomes a stream named after the tag in lower case, never dropped.
Lines of different tags are not in time order; each stream is sorted on its own.
"""

from __future__ import annotations

import re

import numpy as np

from fusecli.errors import InputError
from fusecli.io.table import _is_float
from fusecli.log import SensorLog, make_stream

#: tag → (stream name, components, unit, frame)
KNOWN_TAGS: dict[str, tuple[str, tuple[str, ...], str, str]] = {
    "ACC": ("acc", ("x", "y", "z"), "m/s^2", "body"),
    "GYR": ("gyr", ("x", "y", "z"), "rad/s", "body"),
    "MAG": ("mag", ("x", "y", "z"), "uT", "body"),
    "ORI": ("ori", ("w", "x", "y", "z"), "1", "world"),
    "GPS": ("gnss", ("lat", "lon", "alt"), "deg", "world"),
}

_LINE = re.compile(rb"^\s*[-+]?\d+(\.\d*)?([eE][-+]?\d+)?[ \t]+[A-Za-z][A-Za-z0-9_]*([ \t]|$)")


_COMMENT = (b"#", b"%")


def looks_like_sfapp(data: bytes) -> bool:
    """True when the first non-empty lines look like ``t_ms TAG values``."""
    lines = [ln for ln in data[:4096].split(b"\n")
             if ln.strip() and not ln.lstrip().startswith(_COMMENT)][:5]
    return bool(lines) and all(_LINE.match(ln) for ln in lines[:-1] or lines)


def read_sfapp(data: bytes, source: str) -> SensorLog:
    """Parse a Sensor Fusion app log into a SensorLog (one stream per tag)."""
    if not data.strip():
        raise InputError("the file is empty", where=source, hint="record some data first")
    try:
        text = data.decode("utf-8-sig")  # a byte-order mark is not part of the first line
    except UnicodeDecodeError as err:
        raise InputError(f"not a text file (byte {err.start} is not UTF-8)", where=source) from None
    times: dict[str, list[float]] = {}
    rows: dict[str, list[list[float]]] = {}
    first_line: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        parts = raw.split()
        if not parts or parts[0].startswith(("#", "%")):  # blank, or a comment a user added
            continue
        if len(parts) < 2:
            raise InputError("expected 't_ms TAG values…'", where=f"{source}:{lineno}",
                             hint="is this a Sensor Fusion app log?")
        tag = parts[1]
        try:
            t = float(parts[0])
            vals = [float(p) for p in parts[2:]]
        except ValueError:
            bad = next(p for p in [parts[0], *parts[2:]] if not _is_float(p))
            raise InputError(f"{bad[:40]!r} is not a number", where=f"{source}:{lineno}",
                             hint="fix or remove that line") from None
        if not tag[:1].isalpha():
            raise InputError(f"{tag[:40]!r} is not a sensor tag", where=f"{source}:{lineno}",
                             hint="is this a Sensor Fusion app log?")
        if tag not in rows:
            rows[tag], times[tag], first_line[tag] = [], [], lineno
        elif len(vals) != len(rows[tag][0]):
            raise InputError(
                f"tag {tag} has {len(vals)} values here but {len(rows[tag][0])} at line "
                f"{first_line[tag]}", where=f"{source}:{lineno}")
        if not np.isfinite(t):
            raise InputError(f"time {parts[0]!r} is not finite", where=f"{source}:{lineno}")
        times[tag].append(t)
        rows[tag].append(vals)
    if not rows:
        raise InputError("no samples in the file", where=source)
    log = SensorLog(sources=[source])
    for tag, vals in rows.items():
        k = len(vals[0])
        known = KNOWN_TAGS.get(tag.upper())
        if known is not None and len(known[1]) != k and not (tag.upper() == "GPS" and k >= 2):
            # never read a quaternion from 3 numbers or a vector from 2: keep them aside
            raw = f"{tag.lower()}_raw"
            log.warnings.append(
                f"{source}:{first_line[tag]}: tag {tag} has {k} values, not the "
                f"{len(known[1])} ({' '.join(known[1])}) fuse reads as stream {known[0]!r}; "
                f"kept as stream {raw!r} and not used as {known[0]!r}")
            known = (raw, tuple(f"c{i}" for i in range(k)), "1", known[3])
        name, comps, unit, frame = known or (
            tag.lower(), tuple(f"c{i}" for i in range(k)), "1", "body")
        if k == 0:
            log.warnings.append(f"{source}: tag {tag} carries no values; kept as stamps only")
            comps = ()
        elif len(comps) != k:
            comps = tuple(comps[:k]) if len(comps) > k else (
                *comps, *(f"c{i}" for i in range(len(comps), k)))
        t_ms = np.asarray(times[tag])
        if np.abs(t_ms).max() * 1e6 >= 9.2e18:
            raise InputError(f"tag {tag}: time {np.abs(t_ms).max():.4g} is too large for "
                             "milliseconds (the app writes ms since it started)",
                             where=f"{source}:{first_line[tag]}",
                             hint="convert the stamps to milliseconds")
        t_ns = np.round(t_ms * 1e6).astype(np.int64)
        values = np.asarray(vals, dtype=np.float64).reshape(len(vals), k)
        if name in log:
            name = tag.lower()
        log.add(name, make_stream(name, t_ns, values, comps, unit, frame=frame, source=source,
                                  warnings=log.warnings), source=source)
    unknown = [t for t in rows if t.upper() not in KNOWN_TAGS]
    if unknown:
        log.warnings.append(f"{source}: tags {', '.join(unknown)} kept as their own streams "
                            f"(unit unknown)")
    return log
