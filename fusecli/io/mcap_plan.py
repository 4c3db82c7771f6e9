"""What to read from which MCAP topic: default streams per ROS 2 type, mappings, field paths, units.

A ``StreamPlan`` names one output stream, its topic, the field paths of its columns, the unit the
file holds and the filters that drop rows (e.g. Imu parts whose covariance[0] is -1, NavSatFix
messages without a fix). Field paths are dotted names into the message, optionally ending in an
index ``[3]`` or a selector ``[name=wheel_rl]`` that picks the element whose sibling ``name``
sequence holds that string (sensor_msgs/JointState), so reordered names are handled per message.
A path that names a message (``linear_acceleration``) stands for all its numeric leaves.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from fusecli.errors import ConfigError
from fusecli.log import STREAM_DEFAULTS

_SEL_RE = re.compile(r"^(.*?)(?:\[(\d+)\]|\[(\w+)=([^\]]*)\])?$")


@dataclass(frozen=True)
class Column:
    """One value column: a leaf path, an optional index, or a (names field, name) selector."""

    path: str
    index: int | None = None
    select: tuple[str, str] | None = None

    @classmethod
    def parse(cls, text: str) -> Column:
        """Parse ``a.b``, ``a.b[2]`` or ``a.b[name=x]``."""
        m = _SEL_RE.match(text.strip())
        assert m is not None
        base, idx, key, val = m.groups()
        if key is not None:
            parent = base.rsplit(".", 1)[0] + "." if "." in base else ""
            return cls(base, None, (parent + key, val))
        return cls(base, int(idx) if idx is not None else None)


@dataclass(frozen=True)
class Filter:
    """Keep rows where ``column op value``; ``warn`` names dropped rows in a warning (or None)."""

    column: Column
    op: str
    value: float
    warn: str | None = None


@dataclass
class StreamPlan:
    """One output stream read from one topic."""

    name: str
    topic: str
    columns: list[Column]
    components: list[str]
    unit: str
    scale: float = 1.0
    filters: list[Filter] = field(default_factory=list)
    joint_names: bool = False  # wheels from JointState: one column per joint name seen first
    #: the mapping's ``axes:`` remap ([y, -x, z]) and where it stands (None: as read)
    axes: object = None
    axes_key: str = ""
    _axes: tuple[tuple[int, float], ...] | None = None

    def remap(self, values: np.ndarray) -> np.ndarray:
        """The values with the ``axes:`` remap applied (unchanged without one).

        Resolved against the final component names on first use (a message-valued field and
        JointState names are expanded only once the schema or the first message is known).
        """
        if self.axes is None:
            return values
        if self._axes is None:
            self._axes = parse_axes(self.axes, self.components, self.axes_key)
        idx = [i for i, _ in self._axes]
        return values[:, idx] * np.array([s for _, s in self._axes])


def _cols(*paths: str) -> list[Column]:
    return [Column.parse(p) for p in paths]


def _xyz(prefix: str) -> list[Column]:
    return _cols(f"{prefix}.x", f"{prefix}.y", f"{prefix}.z")


def _cov(path: str) -> Filter:
    return Filter(Column(path, 0), "!=", -1.0)


_NO_FIX = Filter(Column("status.status"), ">=", 0.0, "fixes with status < 0 (no fix) skipped")

#: (type, stream) -> (columns, components, unit held by the file, filters)
DEFAULTS: dict[str, dict[str, tuple[list[Column], list[str], str, list[Filter]]]] = {
    "sensor_msgs/Imu": {
        "acc": (_xyz("linear_acceleration"), ["x", "y", "z"], "m/s^2",
                [_cov("linear_acceleration_covariance")]),
        "gyr": (_xyz("angular_velocity"), ["x", "y", "z"], "rad/s",
                [_cov("angular_velocity_covariance")]),
        "ori": (_cols("orientation.w", "orientation.x", "orientation.y", "orientation.z"),
                ["w", "x", "y", "z"], "1", [_cov("orientation_covariance")]),
    },
    "sensor_msgs/MagneticField": {
        "mag": (_xyz("magnetic_field"), ["x", "y", "z"], "T", []),
    },
    "sensor_msgs/JointState": {"wheels": ([], [], "rad/s", [])},
    "nav_msgs/Odometry": {
        "odom": (
            _xyz("pose.pose.position")
            + _cols(*(f"pose.pose.orientation.{c}" for c in "wxyz"))
            + _xyz("twist.twist.linear") + _xyz("twist.twist.angular"),
            ["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz"],
            "mixed", []),
    },
    "geometry_msgs/TwistStamped": {
        "twist": (_xyz("twist.linear") + _xyz("twist.angular"),
                  ["vx", "vy", "vz", "wx", "wy", "wz"], "mixed", []),
    },
    "sensor_msgs/NavSatFix": {
        "gnss": (_cols("latitude", "longitude", "altitude"), ["lat", "lon", "alt"], "deg",
                 [_NO_FIX]),
    },
}
#: streams a mapping may ask for by name without fields, beyond the defaults above
EXTRA: dict[str, dict[str, tuple[list[Column], list[str], str, list[Filter]]]] = {
    "nav_msgs/Odometry": {"speed": (_cols("twist.twist.linear.x"), ["v"], "m/s", [])},
    "geometry_msgs/TwistStamped": {"speed": (_cols("twist.linear.x"), ["v"], "m/s", [])},
    "sensor_msgs/NavSatFix": {},
}
#: filters that always apply to a type, whatever fields are picked
ALWAYS: dict[str, list[Filter]] = {"sensor_msgs/NavSatFix": [_NO_FIX]}

#: unit -> (dimension, factor to the dimension's base unit)
UNITS: dict[str, tuple[str, float]] = {
    "T": ("magnetic", 1e6), "mT": ("magnetic", 1e3), "uT": ("magnetic", 1.0),
    "µT": ("magnetic", 1.0), "nT": ("magnetic", 1e-3), "G": ("magnetic", 100.0),
    "gauss": ("magnetic", 100.0), "mG": ("magnetic", 0.1),
    "m/s^2": ("accel", 1.0), "m/s2": ("accel", 1.0), "g": ("accel", 9.80665),
    "mg": ("accel", 9.80665e-3),
    "rad/s": ("angvel", 1.0), "deg/s": ("angvel", math.pi / 180), "rpm": ("angvel", math.pi / 30),
    "rev/s": ("angvel", 2 * math.pi),
    "m/s": ("speed", 1.0), "km/h": ("speed", 1 / 3.6), "mph": ("speed", 0.44704),
    "mm/s": ("speed", 1e-3),
    "deg": ("angle", math.pi / 180), "rad": ("angle", 1.0),
    "m": ("length", 1.0), "mm": ("length", 1e-3), "cm": ("length", 1e-2),
    "1": ("none", 1.0),
}
_BASE_UNIT = {"magnetic": "uT", "accel": "m/s^2", "angvel": "rad/s", "speed": "m/s",
              "angle": "rad", "length": "m", "none": "1"}
_STREAM_KEYS = {"topic", "fields", "unit", "components", "axes"}


def component_name(col: Column) -> str:
    """Default component name of a column: the selected name, or the last path part (+ _index)."""
    if col.select is not None:
        return col.select[1]
    return col.path.rsplit(".", 1)[-1] + (f"_{col.index}" if col.index is not None else "")


def base_name(stream: str) -> str:
    """The conventional name a stream name starts with (``acc@/imu2/data`` -> ``acc``)."""
    return stream.split("@", 1)[0]


def convert(unit: str, stream: str, key: str) -> tuple[float, str]:
    """Factor from the unit a file holds to the stream's SI unit, and that unit."""
    if unit not in UNITS:
        raise ConfigError(f"unknown unit {unit!r}", where=key,
                          hint=f"use one of: {', '.join(UNITS)}")
    dim, f = UNITS[unit]
    target = STREAM_DEFAULTS.get(base_name(stream), ("", None))[0]
    if target not in UNITS or UNITS[target][0] != dim:
        if target in UNITS:
            raise ConfigError(
                f"unit {unit!r} does not fit stream {stream!r}, which is in {target}", where=key,
                hint="give the unit the file holds for this quantity")
        target = _BASE_UNIT[dim]
    return f / UNITS[target][1], target


def _fields(spec: object, key: str, stream: str) -> tuple[list[Column], list[str]]:
    if isinstance(spec, str):
        spec = [spec]
    if isinstance(spec, dict):
        return [Column.parse(str(v)) for v in spec.values()], [str(k) for k in spec]
    if isinstance(spec, list) and spec:
        cols = [Column.parse(str(v)) for v in spec]
        comps = STREAM_DEFAULTS.get(base_name(stream), ("", None))[1]
        if comps is None or len(comps) != len(cols):
            comps = tuple(component_name(c) for c in cols)
        return cols, list(comps)
    raise ConfigError("fields must be a list of field paths or a mapping name: path", where=key,
                      hint="e.g. fields: [twist.twist.linear.x] or "
                      'fields: {rl: "velocity[name=wheel_rl]"}')


def plan_from_mapping(name: str, spec: object, msgtype: str, key: str) -> StreamPlan:
    """Plan one mapped stream of a topic of type ``msgtype`` (ConfigError on bad entries)."""
    if not isinstance(spec, dict) or "topic" not in spec:
        raise ConfigError("a stream entry needs at least a topic", where=key,
                          hint="e.g. acc: {topic: /imu/data}")
    unknown = set(spec) - _STREAM_KEYS
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(sorted(unknown))}", where=key,
                          hint=f"allowed: {', '.join(sorted(_STREAM_KEYS))}")
    base = base_name(name)
    known = {**DEFAULTS.get(msgtype, {}), **EXTRA.get(msgtype, {})}
    if "fields" in spec:
        cols, comps = _fields(spec["fields"], f"{key}.fields", name)
        unit, filters, joints = spec.get("unit", ""), list(ALWAYS.get(msgtype, [])), False
        if msgtype == "sensor_msgs/JointState" and base == "wheels" and "unit" not in spec:
            unit = "rad/s"
    elif base in known:
        cols, comps, unit, filters = known[base]
        unit = spec.get("unit", unit)
        joints = msgtype == "sensor_msgs/JointState"
    else:
        offers = ", ".join(known) or "none"
        raise ConfigError(
            f"stream {name!r} from {spec['topic']} ({msgtype}) needs fields", where=key,
            hint=f"add fields: [...]; streams with default fields for this type: {offers}")
    if "components" in spec:
        comps = [str(c) for c in spec["components"]]
        if len(comps) != len(cols):
            raise ConfigError(f"{len(comps)} components for {len(cols)} fields",
                              where=f"{key}.components", hint="give one name per field")
    scale, out_unit = 1.0, STREAM_DEFAULTS.get(base, ("", None))[0] or (unit or "1")
    if unit and unit not in ("mixed",):
        scale, out_unit = convert(str(unit), name, f"{key}.unit")
    return StreamPlan(name, str(spec["topic"]), list(cols), list(comps), out_unit, scale,
                      list(filters), joints, spec.get("axes"), f"{key}.axes")


def parse_axes(axes: object, comps: list[str], key: str) -> tuple[tuple[int, float], ...]:
    """``axes: [y, -x, z]`` → ((index, sign), …) over the stream's components (as in CSV)."""
    if not isinstance(axes, list) or len(axes) != len(comps):
        raise ConfigError(f"'axes' must list {len(comps)} entries like [y, -x, z] (the "
                          f"components are {', '.join(comps) or 'not known yet'})", where=key,
                          hint="name each output axis by an input component, '-' to flip it")
    out = []
    for spec in axes:
        s = str(spec).strip()
        src = s.lstrip("+-")
        if src not in comps:
            raise ConfigError(f"'axes' entry {spec!r} is not one of {', '.join(comps)}",
                              where=key, hint="e.g. axes: [y, -x, z]")
        out.append((comps.index(src), -1.0 if s.startswith("-") else 1.0))
    return tuple(out)


def default_plans(msgtype: str, topic: str, taken: set[str]) -> list[StreamPlan]:
    """Default streams of a topic; a name already taken gets ``@topic`` appended."""
    plans = []
    for base, (cols, comps, unit, filters) in DEFAULTS.get(msgtype, {}).items():
        name = base if base not in taken else f"{base}@{topic}"
        scale, out_unit = (1.0, unit) if unit == "mixed" else convert(unit, base, base)
        plans.append(StreamPlan(name, topic, list(cols), list(comps), out_unit, scale,
                                list(filters), msgtype == "sensor_msgs/JointState"))
    return plans
