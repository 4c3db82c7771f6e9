"""Write a SensorLog as a ROS 2 MCAP file (profile ros2, CDR messages, ros2msg schemas).

=========  ==============================  ==========================================
stream     message type                    default topic
=========  ==============================  ==========================================
acc, gyr,  sensor_msgs/msg/Imu             /imu/data: one message per stamp; parts a
ori                                        stamp lacks get covariance[0] = -1
mag        sensor_msgs/msg/MagneticField   /imu/mag (uT -> T)
wheels     sensor_msgs/msg/JointState      /joint_states (name = components, velocity)
gnss       sensor_msgs/msg/NavSatFix       /fix (lat lon [alt], status FIX)
odom       nav_msgs/msg/Odometry           /odom
speed      geometry_msgs/msg/TwistStamped  /speed (twist.linear.x)
twist      geometry_msgs/msg/TwistStamped  /twist
=========  ==============================  ==========================================

``compression`` of the 1 MiB chunks: zstd (default), lz4 or none. ``topics`` maps stream names
(or ``imu`` for the merged Imu) to other topics. A stream named ``acc@/imu2/data`` goes to that
topic. Messages are built column-wise: one template message per
channel is serialised, then copied N times and filled at the leaf offsets. The file is written to
a temporary name beside the target and renamed at the end.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from fusecli.errors import InputError
from fusecli.io.atomic import atomic_path
from fusecli.io.cdr import encode, parse_msgdef, walk
from fusecli.io.mcap_plan import base_name
from fusecli.io.ros2_msgs import schema_text
from fusecli.log import SensorLog, Stream

_LOG = logging.getLogger(__name__)
_TOPICS = {"imu": "/imu/data", "mag": "/imu/mag", "wheels": "/joint_states", "gnss": "/fix",
           "odom": "/odom", "speed": "/speed", "twist": "/twist"}
_IMU = {"ori": ("orientation", "wxyz"), "gyr": ("angular_velocity", "xyz"),
        "acc": ("linear_acceleration", "xyz")}


class _Msgs:
    """N messages of one type built from a template: (N, L) bytes filled column-wise."""

    def __init__(self, msgtype: str, n: int, template: dict):
        self.msgtype = msgtype
        self.text = schema_text(msgtype)
        defs = parse_msgdef(msgtype, self.text)
        data = encode(defs, msgtype, template)
        self.layout = walk(data, defs, msgtype)
        self.rows = np.tile(np.frombuffer(data, np.uint8), (n, 1))

    def set(self, path: str, values: np.ndarray, index: int = 0) -> None:
        """Fill one leaf (element ``index`` of an array leaf) in every message."""
        leaf = self.layout.leaves[path]
        size = int(leaf.kind[1])
        off = leaf.offset + index * size
        self.rows[:, off : off + size].view("<" + leaf.kind)[:, 0] = values

    def stamps(self, t_ns: np.ndarray) -> None:
        """Fill header.stamp from int64 ns."""
        sec, nsec = np.divmod(np.asarray(t_ns, np.int64), 1_000_000_000)
        self.set("header.stamp.sec", sec)
        self.set("header.stamp.nanosec", nsec)


def _header(frame: str) -> dict:
    return {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame}


def _imu(parts: dict[str, Stream]) -> tuple[np.ndarray, _Msgs]:
    t = np.unique(np.concatenate([s.t_ns for s in parts.values()]))
    frame = next(iter(parts.values())).frame
    m = _Msgs("sensor_msgs/msg/Imu", len(t), {"header": _header(frame),
                                              "orientation": {"w": 1.0}})
    m.stamps(t)
    for name, (field, comps) in _IMU.items():
        cov = np.full(len(t), -1.0)
        s = parts.get(name)
        if s is not None:
            idx = np.searchsorted(t, s.t_ns)
            have = np.zeros(len(t), bool)
            have[idx] = True
            cov[have] = 0.0
            for i, c in enumerate(comps):
                col = np.zeros(len(t)) if c != "w" else np.ones(len(t))
                col[idx] = s.values[:, i]
                m.set(f"{field}.{c}", col)
        m.set(f"{field}_covariance", cov)
    return t, m


def _simple(name: str, s: Stream) -> _Msgs:
    base = base_name(name)
    n = len(s)
    v = s.values
    if base == "mag":
        m = _Msgs("sensor_msgs/msg/MagneticField", n, {"header": _header(s.frame)})
        for i, c in enumerate("xyz"):
            m.set(f"magnetic_field.{c}", v[:, i] * 1e-6)
    elif base == "wheels":
        k = v.shape[1]
        m = _Msgs("sensor_msgs/msg/JointState", n, {"header": _header(s.frame),
                                                    "name": list(s.components),
                                                    "velocity": [0.0] * k})
        for i in range(k):
            m.set("velocity", v[:, i], i)
    elif base == "gnss":
        if s.components[:2] != ("lat", "lon"):
            raise InputError(f"stream {name!r} has components {s.components}; NavSatFix needs "
                             "lat lon [alt]", hint="convert local positions to lat/lon first")
        m = _Msgs("sensor_msgs/msg/NavSatFix", n, {"header": _header(s.frame),
                                                   "status": {"status": 0, "service": 1}})
        for i, f in enumerate(("latitude", "longitude", "altitude")[: v.shape[1]]):
            m.set(f, v[:, i])
    elif base == "odom":
        m = _Msgs("nav_msgs/msg/Odometry", n, {"header": _header("odom"),
                                               "child_frame_id": "base_link"})
        paths = {"x": "pose.pose.position.x", "y": "pose.pose.position.y",
                 "z": "pose.pose.position.z", "qw": "pose.pose.orientation.w",
                 "qx": "pose.pose.orientation.x", "qy": "pose.pose.orientation.y",
                 "qz": "pose.pose.orientation.z", "vx": "twist.twist.linear.x",
                 "vy": "twist.twist.linear.y", "vz": "twist.twist.linear.z",
                 "wx": "twist.twist.angular.x", "wy": "twist.twist.angular.y",
                 "wz": "twist.twist.angular.z"}
        m.set("pose.pose.orientation.w", np.ones(n))
        for i, c in enumerate(s.components):
            if c in paths:
                m.set(paths[c], v[:, i])
    elif base in ("speed", "twist"):
        m = _Msgs("geometry_msgs/msg/TwistStamped", n, {"header": _header(s.frame)})
        paths = {"v": "twist.linear.x", "vx": "twist.linear.x", "vy": "twist.linear.y",
                 "vz": "twist.linear.z", "wx": "twist.angular.x", "wy": "twist.angular.y",
                 "wz": "twist.angular.z"}
        for i, c in enumerate(s.components):
            if c in paths:
                m.set(paths[c], v[:, i])
    else:
        raise KeyError(base)
    m.stamps(s.t_ns)
    return m


def _topic(name: str, key: str, topics: dict) -> str:
    if name in topics:
        return str(topics[name])
    if "@" in name:
        return name.split("@", 1)[1]
    return str(topics.get(key, _TOPICS[key]))


def channels(log: SensorLog, topics: dict, *, lenient: bool = False,
             skipped_out: list[str] | None = None) -> list[tuple[str, np.ndarray, _Msgs]]:
    """(topic, stamps, messages) of every stream with a ROS 2 type; others skipped (warned).

    ``lenient``: a stream whose values do not fit its type (local x/y GNSS for NavSatFix) is
    skipped with a warning instead of raising. ``skipped_out`` receives the skipped names.
    """
    out: list[tuple[str, np.ndarray, _Msgs]] = []
    imu: dict[str, dict[str, Stream]] = {}
    skipped = []
    for name, s in log.items():
        base = base_name(name)
        if len(s) == 0:
            continue
        if base in _IMU:
            topic = topics.get(name) or (name.split("@", 1)[1] if "@" in name
                                         else topics.get("imu", _TOPICS["imu"]))
            imu.setdefault(str(topic), {})[base] = s
        elif base in _TOPICS:
            try:
                out.append((_topic(name, base, topics), s.t_ns, _simple(name, s)))
            except InputError:
                if not lenient:
                    raise
                skipped.append(name)
        else:
            skipped.append(name)
    for topic, parts in imu.items():
        t, m = _imu(parts)
        out.insert(0, (topic, t, m))
    if skipped_out is not None:
        skipped_out.extend(skipped)
    if skipped:
        _LOG.warning("write_mcap: streams without a ROS 2 message type skipped: %s",
                     ", ".join(skipped))
    return out


def write_mcap(log: SensorLog, path: str | Path, *, topics: dict | None = None,
               compression: str = "zstd") -> None:
    """Write the log's streams as ROS 2 messages to an MCAP file (atomically)."""
    path = Path(path)
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
             "none": CompressionType.NONE}
    if compression not in kinds:
        raise ValueError(f"compression must be one of {', '.join(kinds)}, not {compression!r}")
    try:
        chans = channels(log, dict(topics or {}))
    except InputError as e:
        raise InputError(e.message, where=str(path), hint=e.hint) from None
    if not chans:
        raise InputError("nothing to write: no stream has a ROS 2 message type",
                         where=str(path), hint="streams written: acc gyr ori mag wheels gnss "
                                               "odom speed twist")
    with atomic_path(path) as tmp:
        write_channels(tmp, chans, compression=compression)


@dataclass
class RawChannel:
    """A channel copied verbatim from another file: its schema and channel records."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    metadata: dict[str, str]


#: messages of copied channels in log-time order: (log_time, publish_time, channel index, data)
RawMessages = Iterator[tuple[int, int, int, bytes]]


def write_channels(path: str | Path, chans: list[tuple[str, np.ndarray, _Msgs]], *,
                   compression: str = "zstd", metadata: dict[str, dict[str, str]] | None = None,
                   raw: list[tuple[list[RawChannel], RawMessages]] = ()) -> None:
    """Write (topic, stamps, messages) channels in time order to ``path`` (not atomically).

    ``metadata``: MCAP metadata records (name → string map) written after the messages.
    ``raw``: channels copied verbatim from other files (their messages in log-time order),
    merged into the time order.
    """
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
             "none": CompressionType.NONE}
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=kinds[compression])
        w.start(profile="ros2", library="fuse")
        schema_ids: dict[tuple[str, str, bytes], int] = {}

        def schema(name: str, encoding: str, data: bytes) -> int:
            key = (name, encoding, data)
            if key not in schema_ids:
                schema_ids[key] = w.register_schema(name, encoding, data)
            return schema_ids[key]

        # copied channels first: a reader naming streams by type in file order gives them the
        # plain names (the inputs of a run read back as its inputs)
        raw_cids = [[w.register_channel(c.topic, c.message_encoding,
                                        schema(c.schema_name, c.schema_encoding, c.schema_data)
                                        if c.schema_name or c.schema_data else 0, c.metadata)
                     for c in rc] for rc, _ in raw]
        cids = [w.register_channel(topic, "cdr", schema(m.msgtype, "ros2msg", m.text.encode()),
                                   {"offered_qos_profiles": ""}) for topic, _, m in chans]
        add = w.add_message
        ours = _ours(chans)
        if raw:
            copied = [((lt, 1, raw_cids[k][i], d, pt) for lt, pt, i, d in msgs)
                      for k, (_, msgs) in enumerate(raw)]
            ours = heapq.merge(ours, *copied, key=lambda m: m[0])
        seq: dict[int, int] = {}
        for item in ours:
            if item[1] == 0:
                t, _, c, data = item
                cid, pt = cids[c], t
            else:
                t, _, cid, data, pt = item
            n = seq.get(cid, 0)
            add(cid, t, data, pt, n)
            seq[cid] = n + 1
        for name, data in (metadata or {}).items():
            w.add_metadata(name, data)
        w.finish()


def _ours(chans: list[tuple[str, np.ndarray, _Msgs]]) -> Iterator[tuple]:
    """(stamp, 0, channel index, bytes) of the built messages in time order."""
    if not chans:
        return
    t_all = np.concatenate([t for _, t, _ in chans])
    ch_all = np.concatenate([np.full(len(t), i) for i, (_, t, _) in enumerate(chans)])
    row_all = np.concatenate([np.arange(len(t)) for _, t, _ in chans])
    order = np.argsort(t_all, kind="stable")
    # each channel's messages as one bytes object, sliced per message (no per-row numpy)
    blobs = [m.rows.tobytes() for _, _, m in chans]
    widths = [m.rows.shape[1] for _, _, m in chans]
    for t, c, r in zip(t_all[order].tolist(), ch_all[order].tolist(), row_all[order].tolist(),
                       strict=True):
        k = widths[c]
        yield t, 0, c, blobs[c][r * k : (r + 1) * k]
