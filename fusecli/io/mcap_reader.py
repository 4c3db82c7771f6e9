"""Read ROS 2 MCAP files (CDR, ros2msg schemas) and JSON channels into a SensorLog.

Default streams per message type (topics fuse understands without a mapping):

=============================  =========================================================
sensor_msgs/msg/Imu            acc, gyr, ori (each only from messages whose covariance[0]
                               of that part is not -1, the ROS "not provided" marker)
sensor_msgs/msg/MagneticField  mag (T -> uT)
sensor_msgs/msg/JointState     wheels: velocity by joint *name* (components = joint names
                               of the first message; reordered names are handled)
nav_msgs/msg/Odometry          odom: x y z qw qx qy qz vx vy vz wx wy wz
geometry_msgs/msg/TwistStamped twist: vx vy vz wx wy wz
sensor_msgs/msg/NavSatFix      gnss: lat lon alt (fixes with status < 0 skipped, counted)
=============================  =========================================================

When several topics have the same type, the first (in file order) gets the plain names and the
others get ``@topic`` appended (``acc@/imu2/data``), with a warning; a mapping chooses names.

A mapping (the ``input:`` section of a config) lists the streams to read; it replaces the
defaults::

    time: header            # or log (the MCAP log_time); overrides time_source
    streams:
      speed: {topic: /odom, fields: [twist.twist.linear.x]}
      wheels: {topic: /joint_states, fields: {rl: "velocity[name=wheel_rl]"}}
      acc: {topic: /imu/data}          # default fields of the type for that stream name
      mag: {topic: /mag, unit: T}      # the unit the file holds; converted to the SI unit

Stamps are ``header.stamp`` by default; messages without a header use log_time (warned).
A file cut short (no footer, what a crashed recorder leaves) is read up to the last complete
message, with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fusecli.errors import ConfigError, InputError
from fusecli.io.cdr import CdrError, field_paths, field_type, normalise, parse_msgdef
from fusecli.io.mcap_decode import NSEC, SEC, cdr_groups, json_get, json_rows, layout_maker
from fusecli.io.mcap_plan import (
    DEFAULTS,
    Column,
    StreamPlan,
    base_name,
    component_name,
    default_plans,
    plan_from_mapping,
)
from fusecli.io.mcap_scan import (
    Batch,
    Channel,
    McapCorruptError,
    McapFormatError,
    McapJoinedError,
    Scanner,
    Schema,
)
from fusecli.log import SensorLog, make_stream

#: topics of fuse's own estimate in trajectory.mcap (fusecli.io.trajectory_mcap.TOPICS)
ESTIMATE_PREFIX = "/fuse/"
_NUMERIC = ("bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
            "int64", "uint64", "float32", "float64")


@dataclass
class _Acc:
    """Collected rows of one plan."""

    t: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)


@dataclass
class _Chan:
    """A channel fuse reads: its type, decoder state and plans."""

    channel: Channel
    msgtype: str
    encoding: str
    plans: list[StreamPlan]
    defs: dict | None = None
    layouts: dict = field(default_factory=dict)
    use_header: bool = True
    #: protobuf channels: (decode, Descriptor, stamp field paths or None) (fusecli.io.mcap_protobuf)
    proto: tuple | None = None


def _expand(defs: dict, msgtype: str, col: Column, key: str) -> list[Column]:
    """Check a column against the schema; a message-valued path becomes its numeric leaves."""
    parts = [p.split("[")[0] for p in col.path.split(".")]
    try:
        f = field_type(defs, msgtype, parts)
        if col.select is not None:
            sel = field_type(defs, msgtype, [p.split("[")[0] for p in col.select[0].split(".")])
            if sel.type != "string" or sel.array is None:
                raise KeyError(col.select[0])
    except (KeyError, CdrError) as e:
        have = field_paths(defs, msgtype)
        raise ConfigError(
            f"message type {msgtype} has no field {e.args[0] if e.args else col.path!r} "
            f"(asked for {col.path!r})", where=key,
            hint=f"fields of {msgtype}: {', '.join(have[:60])}") from None
    if f.type in _NUMERIC:
        if f.array and col.index is None and col.select is None and f.length != 1:
            raise ConfigError(f"field {col.path!r} of {msgtype} is an array", where=key,
                              hint=f"pick an element, e.g. {col.path}[0]")
        return [col]
    if f.type in ("string", "wstring"):
        raise ConfigError(f"field {col.path!r} of {msgtype} is text, not a number", where=key,
                          hint="pick a numeric field")
    prefix = col.path + (f"[{col.index}]" if col.index is not None else "")
    leaves = [p for p in field_paths(defs, f.type, prefix + ".") if "[]" not in p]
    return [Column(p) for p in leaves if field_type(defs, msgtype, [
        q.split("[")[0] for q in p.split(".")]).type in _NUMERIC]


class _Reader:
    def __init__(self, path: Path, mapping: dict | None, time_source: str):
        self.path = path
        self.src = path.name
        self.mapping = mapping
        if mapping is not None and not isinstance(mapping, dict):
            raise ConfigError("the input mapping must be a mapping", where="input",
                              hint="e.g. input: {streams: {acc: {topic: /imu/data}}}")
        streams = mapping.get("streams") if mapping is not None else None
        if mapping is not None and not isinstance(streams, dict):
            raise ConfigError("input mapping has no streams", where="input.streams",
                              hint="e.g. streams: {acc: {topic: /imu/data}}")
        self.streams: dict | None = streams
        raw_time = (mapping or {}).get("time", time_source)
        self.time = str(raw_time)
        if self.time not in ("header", "log"):
            csv_style = isinstance(raw_time, dict)
            raise ConfigError(
                f"{self.src} is read as MCAP, whose mapping takes time: header or log, not "
                f"{raw_time!r}" + (" (a CSV mapping's time column)" if csv_style else ""),
                where="input.time",
                hint=("this mapping is for a CSV log: use it with the CSV file (format: csv), "
                      "or write an MCAP mapping (topics, fields)" if csv_style
                      else "time: header (message stamps) or log (log time)"))
        self.schemas: dict[int, Schema] = {}
        self.chans: dict[int, _Chan | None] = {}
        self.topics: dict[str, str] = {}
        self.acc: dict[str, _Acc] = {}
        self.plans: dict[str, StreamPlan] = {}
        self.taken: set[str] = set()
        self.same_type: dict[str, list[str]] = {}
        self.warnings: list[str] = []
        self.unknown_channel = 0

    # -- channels ------------------------------------------------------------------------
    def add_channel(self, ch: Channel) -> None:
        """Register a channel and decide which streams it feeds."""
        if ch.id in self.chans:
            return
        schema = self.schemas.get(ch.schema_id)
        msgtype = schema.name if schema else ""
        self.topics.setdefault(ch.topic, msgtype or "(no schema)")
        enc = ch.message_encoding
        defs = None
        proto: tuple | None = None
        # "ros1": packed ROS 1 payloads from a .bag, walked as CDR (fusecli.io.bag_reader)
        if enc in ("cdr", "ros1") and schema is not None and schema.encoding in ("ros2msg", ""):
            try:
                defs = parse_msgdef(msgtype, schema.data.decode("utf-8", "replace"))
            except CdrError as e:
                self.warnings.append(f"{self.src}: topic {ch.topic}: {e}; topic skipped")
                self.chans[ch.id] = None
                return
        elif enc == "protobuf" and schema is not None and schema.encoding == "protobuf":
            proto = self._proto(ch, schema)
            if proto is None:
                return
        elif enc != "json":
            self.chans[ch.id] = None
            return
        norm = normalise(msgtype)
        if self.streams is None and ch.topic.startswith(ESTIMATE_PREFIX):
            plans = []  # fuse's own estimate (trajectory.mcap): not an input by default
            self.warnings.append(f"{self.src}: topic {ch.topic} is an estimate written by fuse,"
                                 " not read as an input (map it in input.streams to read it)")
        elif self.streams is None:
            plans = default_plans(norm, ch.topic, self.taken)
            if plans:
                self.same_type.setdefault(norm, []).append(ch.topic)
        else:
            plans = []
            for name, spec in self.streams.items():
                if isinstance(spec, dict) and spec.get("topic") == ch.topic:
                    key = f"input.streams.{name}"
                    plan = plan_from_mapping(str(name), spec, norm, key)
                    if defs is not None:
                        plan.columns = [c for col in plan.columns
                                        for c in _expand(defs, msgtype, col, f"{key}.fields")]
                        if len(plan.columns) != len(plan.components):
                            plan.components = [component_name(c) for c in plan.columns]
                    elif proto is not None:
                        from fusecli.io.mcap_protobuf import expand

                        plan.columns = [c for col in plan.columns for c in expand(
                            proto[1], msgtype, col, f"{key}.fields")]
                        if len(plan.columns) != len(plan.components):
                            plan.components = [component_name(c) for c in plan.columns]
                    plans.append(plan)
        plans = [p for p in plans if p.name not in self.plans]
        for p in plans:
            self.plans[p.name] = p
            self.acc[p.name] = _Acc()
            self.taken.add(base_name(p.name) if "@" not in p.name else p.name)
        if not plans:
            self.chans[ch.id] = None
            return
        use_header = self.time == "header"
        if use_header and defs is not None:
            try:
                field_type(defs, msgtype, ["header", "stamp", "sec"])
            except KeyError:
                use_header = False
                self.warnings.append(f"{self.src}: topic {ch.topic} ({msgtype}) has no "
                                     "header stamp; using the MCAP log time")
        if use_header and proto is not None and proto[2] is None:
            use_header = False
            self.warnings.append(f"{self.src}: topic {ch.topic} ({msgtype}) has no timestamp "
                                 "or header stamp; using the MCAP log time")
        self.chans[ch.id] = _Chan(ch, norm, enc, plans, defs, {}, use_header, proto)

    def _proto(self, ch: Channel, schema: Schema) -> tuple | None:
        """The protobuf decoder of a channel (None, channel skipped with a warning, if none)."""
        from fusecli.io.mcap_protobuf import decoder, stamp_fields

        try:
            decode, desc = decoder(schema)
        except Exception as e:  # a FileDescriptorSet protobuf or mcap cannot use
            self.warnings.append(f"{self.src}: topic {ch.topic}: protobuf schema "
                                 f"{schema.name!r} unusable ({e}); topic skipped")
            self.chans[ch.id] = None
            return None
        return decode, desc, stamp_fields(desc)

    # -- messages ------------------------------------------------------------------------
    def add_batch(self, b: Batch) -> None:
        """Decode the messages of one buffer into the streams of their channels."""
        ids = np.unique(b.channels)
        for cid in ids.tolist():
            ch = self.chans.get(cid)
            if ch is None:
                if cid not in self.chans:
                    self.unknown_channel += int((b.channels == cid).sum())
                continue
            sel = np.flatnonzero(b.channels == cid) if len(ids) > 1 else slice(None)
            offs, lens, logt = b.offsets[sel], b.lengths[sel], b.log_time[sel]
            if ch.encoding == "json":
                self._json(ch, b.buf, offs, lens, logt)
            elif ch.proto is not None:
                self._protobuf(ch, b.buf, offs, lens, logt)
            else:
                self._cdr(ch, b.buf, offs, lens, logt)

    def _cdr(self, ch: _Chan, buf, offs, lens, logt) -> None:
        make = layout_maker(ch.defs, ch.msgtype)
        parts: dict[str, list] = {p.name: [] for p in ch.plans}
        try:
            for idx, g in cdr_groups(buf, offs, lens, ch.layouts, make):
                use_header = ch.use_header and g.has(SEC)
                t = g.stamps() if use_header else logt[idx]
                for p in ch.plans:
                    if p.joint_names and not p.columns:
                        names = g.names(g.rows[0], "name")
                        p.columns = [Column("velocity", None, ("name", n)) for n in names]
                        p.components = names
                    vals = np.stack([g.values(c) for c in p.columns], axis=1) \
                        if p.columns else np.empty((len(idx), 0))
                    fvals = [g.values(f.column) for f in p.filters]
                    parts[p.name].append((idx, t, vals, fvals))
        except CdrError as e:
            raise InputError(f"topic {ch.channel.topic} ({ch.msgtype}): malformed CDR message: "
                             f"{e}", where=str(self.path),
                             hint="the file is damaged; re-record or re-convert it") from None
        for p in ch.plans:
            self._collect(p, parts[p.name])

    def _json(self, ch: _Chan, buf, offs, lens, logt) -> None:
        objs = json_rows(buf, offs, lens)
        idx = np.arange(len(objs))
        t = logt.copy()
        if ch.use_header:
            try:
                t = np.array([int(json_get(o, SEC)) * 1_000_000_000 + int(json_get(o, NSEC))
                              for o in objs], np.int64)
            except (KeyError, IndexError, TypeError, ValueError):
                ch.use_header = False
                self.warnings.append(f"{self.src}: topic {ch.channel.topic} has no "
                                     "header.stamp; using the MCAP log time")
        for p in ch.plans:
            try:
                vals = np.array([[json_get(o, c) for c in p.columns] for o in objs], float)
                fvals = [np.array([json_get(o, f.column) for o in objs], float)
                         for f in p.filters]
            except (KeyError, IndexError, TypeError) as e:
                top = ", ".join(objs[0]) if objs and isinstance(objs[0], dict) else "none"
                raise ConfigError(
                    f"JSON messages of {ch.channel.topic} have no field {e.args[0]!r}",
                    where=f"input.streams.{p.name}.fields",
                    hint=f"top-level fields: {top}") from None
            self._collect(p, [(idx, t, vals.reshape(len(objs), -1), fvals)])

    def _protobuf(self, ch: _Chan, buf, offs, lens, logt) -> None:
        from fusecli.io import mcap_protobuf as pb

        assert ch.proto is not None
        decode, _, stamp = ch.proto
        try:
            objs = pb.decode_rows(decode, buf, offs, lens)
        except Exception as e:  # google.protobuf.message.DecodeError
            raise InputError(f"topic {ch.channel.topic} ({ch.msgtype}): malformed protobuf "
                             f"message: {e}", where=str(self.path),
                             hint="the file is damaged; re-record or re-convert it") from None
        idx = np.arange(len(objs))
        t = pb.stamps(objs, stamp) if ch.use_header and stamp is not None else logt.copy()
        for p in ch.plans:
            vals = np.array([[pb.get(o, c) for c in p.columns] for o in objs], float)
            fvals = [np.array([pb.get(o, f.column) for o in objs], float) for f in p.filters]
            self._collect(p, [(idx, t, vals.reshape(len(objs), -1), fvals)])

    def _collect(self, p: StreamPlan, parts: list) -> None:
        if not parts:
            return
        if len(parts) == 1:
            idx, t, v, fv = parts[0]
        else:
            idx = np.concatenate([x[0] for x in parts])
            order = np.argsort(idx, kind="stable")
            t = np.concatenate([x[1] for x in parts])[order]
            v = np.concatenate([x[2] for x in parts])[order]
            fv = [np.concatenate([x[3][i] for x in parts])[order] for i in range(len(p.filters))]
        keep = np.ones(len(t), bool)
        a = self.acc[p.name]
        for f, vals in zip(p.filters, fv, strict=True):
            ok = vals != f.value if f.op == "!=" else vals >= f.value
            if f.warn and not ok.all():
                a.dropped[f.warn] = a.dropped.get(f.warn, 0) + int((~ok).sum())
            keep &= ok
        if not keep.all():
            t, v = t[keep], v[keep]
        if p.scale != 1.0:
            v = v * p.scale
        v = p.remap(v)
        a.t.append(np.asarray(t, np.int64))
        a.v.append(v)

    # -- result ----------------------------------------------------------------------------
    def result(self, scan: Scanner) -> SensorLog:
        """Assemble the SensorLog with its warnings (errors for unknown topics, empty logs)."""
        st = scan.state
        log = SensorLog(sources=[str(self.path)], meta={
            "format": "mcap", "profile": st.profile, "topics": dict(self.topics),
            "messages": st.messages, "truncated": not st.complete})
        if self.streams is not None:
            missing = [n for n, s in self.streams.items()
                       if not isinstance(s, dict) or s.get("topic") not in self.topics]
            if missing:
                name = missing[0]
                spec = self.streams[name]
                topic = spec.get("topic") if isinstance(spec, dict) else None
                raise ConfigError(
                    f"topic {topic!r} of stream {name!r} is not in {self.src}"
                    + (" (the file is truncated)" if not st.complete else ""),
                    where=f"input.streams.{name}.topic",
                    hint=f"topics found: {self._topic_list()}")
        if st.damaged and not self.plans:
            raise InputError(f"the MCAP file is damaged: {'; '.join(st.notes)}; nothing "
                             "readable is left", where=str(self.path),
                             hint="re-record or re-convert it")
        if not self.plans and not st.complete and not self.topics:
            raise InputError(f"the file is truncated after {st.messages} messages, before any "
                             "topic was declared", where=str(self.path),
                             hint="the recorder crashed early; nothing can be recovered")
        if not self.plans:
            raise InputError(f"no topic fuse understands (topics: {self._topic_list()})",
                             where=str(self.path),
                             hint="map topics and fields in the config's input.streams "
                                  f"(types read by default: {', '.join(DEFAULTS)})")
        warnings = log.warnings
        if not st.complete:
            warnings.append(
                f"{self.src}: the file is truncated (no MCAP footer: the recorder did not "
                f"finish it); {st.messages} complete messages recovered"
                + (f", {st.lost_chunks} cut chunk(s) lost" if st.lost_chunks else "")
                + "; re-run `mcap recover` for a clean copy")
        warnings.extend(f"{self.src}: {n}" for n in st.notes)
        if self.unknown_channel:
            warnings.append(f"{self.src}: {self.unknown_channel} messages on undeclared "
                            "channels skipped")
        for msgtype, topics in self.same_type.items():
            if len(topics) > 1:
                warnings.append(
                    f"{self.src}: {len(topics)} topics of type {msgtype} ({', '.join(topics)}): "
                    f"streams of {topics[0]} keep the plain names, the others get @topic "
                    "appended; map them in input.streams to choose names")
        warnings.extend(self.warnings)
        for name, p in self.plans.items():
            a = self.acc[name]
            for what, n in a.dropped.items():
                warnings.append(f"{self.src}: stream {name!r} ({p.topic}): {n} {what}")
            if not a.t or sum(len(t) for t in a.t) == 0:
                if self.streams is not None:
                    warnings.append(f"{self.src}: stream {name!r} ({p.topic}) has no samples")
                continue
            t = np.concatenate(a.t) if len(a.t) > 1 else a.t[0]
            v = np.concatenate(a.v) if len(a.v) > 1 else a.v[0]
            a.t, a.v = [], []
            log.add(name, make_stream(name, t, v, p.components, p.unit, source=self.src,
                                      warnings=warnings), source=self.src)
        if not log.streams:
            cut = " (the file is truncated)" if not st.complete else ""
            raise InputError(f"no complete message on the topics read{cut}; topics: "
                             f"{self._topic_list()}", where=str(self.path),
                             hint="check the mapping's topics, or record longer")
        return log

    def _topic_list(self) -> str:
        return ", ".join(f"{t} ({ty})" for t, ty in self.topics.items()) or "none"


def read_mcap(path: str | Path, mapping: dict | None = None, *,
              time_source: str = "header", data: bytes | None = None) -> SensorLog:
    """Read an MCAP file into a SensorLog (defaults per ROS 2 type, or as a mapping says).

    ``data`` holds the bytes of an MCAP read from a stream (stdin, a pipe); ``path`` then only
    names it in messages.
    """
    path = Path(path)
    if data is None and not path.is_file():
        raise InputError("file not found", where=str(path), hint="check the path")
    reader = _Reader(path, mapping, time_source)
    scan = Scanner(path, data=data)
    try:
        for item in scan:
            if isinstance(item, Batch):
                reader.add_batch(item)
            elif isinstance(item, Schema):
                reader.schemas.setdefault(item.id, item)
            elif isinstance(item, Channel):
                reader.add_channel(item)
    except McapJoinedError as e:
        raise InputError(f"two MCAP files joined into one: {e}", where=str(path),
                         hint=f"split it (tail -c +{e.begins_at + 1} gives the second) and pass "
                              "each file as its own LOG argument") from None
    except McapCorruptError as e:
        raise InputError(f"the MCAP file is damaged: {e}", where=str(path),
                         hint="re-record or re-convert it; `mcap recover` may rescue the "
                              "messages before the damage") from None
    except McapFormatError as e:
        raise InputError(f"not a readable MCAP file: {e}", where=str(path),
                         hint="pass an .mcap file (ros2 bag record -s mcap, or the mcap library)"
                         ) from None
    except OSError as e:
        raise InputError(f"cannot read the file: {e.strerror or e}", where=str(path),
                         hint="check permissions and the disk") from None
    return reader.result(scan)
