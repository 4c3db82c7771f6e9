"""MCAP fixtures for the MCAP tests, written with rosbags' and mcap's writers (not fuse's).

Each builder writes a file into a directory and returns its path together with the values it
wrote, so tests compare what fuse reads with what the independent writer put in.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as BagWriter
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000_000_000_000
T = TS.types


@dataclass
class Written:
    """What a fixture wrote: per topic the stamps and values, plus message counts."""

    path: Path
    stamps: dict[str, np.ndarray] = field(default_factory=dict)
    values: dict[str, np.ndarray] = field(default_factory=dict)
    log_times: dict[str, np.ndarray] = field(default_factory=dict)
    extra: dict[str, object] = field(default_factory=dict)


def _header(t: int, frame: str = "imu_link"):
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
        frame_id=frame)


def _vec(v) -> object:
    return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def imu_msg(t: int, acc, gyr, quat=None, frame: str = "imu_link"):
    """An Imu message; quat None marks orientation as absent (covariance[0] = -1)."""
    cov0 = np.zeros(9)
    ocov = cov0.copy()
    q = (1.0, 0.0, 0.0, 0.0) if quat is None else quat
    if quat is None:
        ocov[0] = -1.0
    return T["sensor_msgs/msg/Imu"](
        header=_header(t, frame),
        orientation=T["geometry_msgs/msg/Quaternion"](w=q[0], x=q[1], y=q[2], z=q[3]),
        orientation_covariance=ocov, angular_velocity=_vec(gyr),
        angular_velocity_covariance=cov0.copy(), linear_acceleration=_vec(acc),
        linear_acceleration_covariance=cov0.copy())


def _bag(dirpath: Path, compression: bool):
    w = BagWriter(dirpath, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return w


def write_all_types(dirpath: Path, *, n: int = 200, compression: bool = False,
                    log_offset_ns: int = 1_000_000) -> Written:
    """A bag with every type fuse reads by default (rosbags writer, MCAP storage).

    Imu with orientation on /imu/data (100 Hz), Imu without orientation on /imu2/data, mag,
    JointState whose joint names are reordered every other message, Odometry, TwistStamped and
    NavSatFix with every 5th fix status -1. log_time = stamp + log_offset_ns.
    """
    rng = np.random.default_rng(1)
    out = Written(dirpath / f"{dirpath.name}.mcap")
    t = T0 + np.arange(n, dtype=np.int64) * 10_000_000
    acc = rng.normal(size=(n, 3)) + np.array([0, 0, 9.81])
    gyr = rng.normal(size=(n, 3)) * 0.1
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mag = rng.normal(size=(n, 3)) * 20e-6
    wheel = rng.normal(size=(n, 4)) * 10
    odom = rng.normal(size=(n, 13))
    twist = rng.normal(size=(n, 6))
    fix = np.c_[58 + rng.random(n), 15 + rng.random(n), 100 * rng.random(n)]
    status = np.where(np.arange(n) % 5 == 4, -1, 0)
    names = ["wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr"]
    with _bag(dirpath, compression) as w:
        c = {
            "/imu/data": w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=TS),
            "/imu2/data": w.add_connection("/imu2/data", "sensor_msgs/msg/Imu", typestore=TS),
            "/mag": w.add_connection("/mag", "sensor_msgs/msg/MagneticField", typestore=TS),
            "/joint_states": w.add_connection("/joint_states", "sensor_msgs/msg/JointState",
                                              typestore=TS),
            "/odom": w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=TS),
            "/cmd": w.add_connection("/cmd", "geometry_msgs/msg/TwistStamped", typestore=TS),
            "/fix": w.add_connection("/fix", "sensor_msgs/msg/NavSatFix", typestore=TS),
        }
        for i in range(n):
            ti = int(t[i])
            lt = ti + log_offset_ns

            def put(topic: str, msg, lt: int = lt) -> None:
                w.write(c[topic], lt, TS.serialize_cdr(msg, msg.__msgtype__))

            put("/imu/data", imu_msg(ti, acc[i], gyr[i], q[i]))
            put("/imu2/data", imu_msg(ti + 1, -acc[i], -gyr[i], None, "imu2"))
            put("/mag", T["sensor_msgs/msg/MagneticField"](
                header=_header(ti), magnetic_field=_vec(mag[i]),
                magnetic_field_covariance=np.zeros(9)))
            order = [0, 1, 2, 3] if i % 2 == 0 else [3, 1, 0, 2]
            put("/joint_states", T["sensor_msgs/msg/JointState"](
                header=_header(ti, "base"), name=[names[k] for k in order],
                position=np.zeros(4), velocity=wheel[i, order], effort=np.array([], float)))
            o = odom[i]
            put("/odom", T["nav_msgs/msg/Odometry"](
                header=_header(ti, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=o[0], y=o[1], z=o[2]),
                        orientation=T["geometry_msgs/msg/Quaternion"](
                            w=o[3], x=o[4], y=o[5], z=o[6])),
                    covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=_vec(o[7:10]),
                                                       angular=_vec(o[10:13])),
                    covariance=np.zeros(36))))
            put("/cmd", T["geometry_msgs/msg/TwistStamped"](
                header=_header(ti, "base"), twist=T["geometry_msgs/msg/Twist"](
                    linear=_vec(twist[i, :3]), angular=_vec(twist[i, 3:]))))
            put("/fix", T["sensor_msgs/msg/NavSatFix"](
                header=_header(ti, "gps"),
                status=T["sensor_msgs/msg/NavSatStatus"](status=int(status[i]), service=1),
                latitude=fix[i, 0], longitude=fix[i, 1], altitude=fix[i, 2],
                position_covariance=np.zeros(9), position_covariance_type=0))
    out.stamps.update({"t": t, "imu2": t + 1})
    out.values.update(acc=acc, gyr=gyr, ori=q, acc2=-acc, gyr2=-gyr, mag=mag, wheels=wheel,
                      odom=odom, twist=twist, gnss=fix[status >= 0], gnss_t=t[status >= 0])
    out.log_times["t"] = t + log_offset_ns
    out.extra.update(names=names, n=n, no_fix=int((status < 0).sum()))
    return out


def write_imu_only(dirpath: Path, n: int, *, compression: bool = False) -> Written:
    """A bag with n Imu messages on /imu/data (rosbags writer)."""
    rng = np.random.default_rng(2)
    out = Written(dirpath / f"{dirpath.name}.mcap")
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    acc = rng.normal(size=(n, 3))
    with _bag(dirpath, compression) as w:
        c = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=TS)
        for i in range(n):
            msg = imu_msg(int(t[i]), acc[i], acc[i] * 0.1, None)
            w.write(c, int(t[i]), TS.serialize_cdr(msg, msg.__msgtype__))
    out.stamps["t"], out.values["acc"] = t, acc
    return out


def write_mcap_lib(path: Path, n: int, *, compression: str = "none", chunked: bool = True,
                   json_topic: bool = True) -> Written:
    """A file written with the mcap library: a JSON channel and a raw CDR Imu channel."""
    from fusecli.io.ros2_msgs import schema_text

    rng = np.random.default_rng(3)
    out = Written(path)
    t = T0 + np.arange(n, dtype=np.int64) * 20_000_000
    speed = rng.normal(size=n)
    acc = rng.normal(size=(n, 3))
    kind = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4}[compression]
    with path.open("wb") as f:
        w = Writer(f, compression=kind, use_chunking=chunked, chunk_size=4096)
        w.start(profile="ros2", library="test")
        sj = w.register_schema("demo/Speed", "jsonschema", json.dumps(
            {"type": "object", "properties": {"v": {"type": "number"}}}).encode())
        cj = w.register_channel("/speed_json", "json", sj)
        si = w.register_schema("sensor_msgs/msg/Imu", "ros2msg",
                               schema_text("sensor_msgs/msg/Imu").encode())
        ci = w.register_channel("/imu/data", "cdr", si)
        for i in range(n):
            ti = int(t[i])
            if json_topic:
                body = {"header": {"stamp": {"sec": ti // 10**9, "nanosec": ti % 10**9}},
                        "v": float(speed[i]), "wheels": {"names": ["a", "b"],
                                                         "vel": [speed[i], -speed[i]]}}
                w.add_message(cj, ti, json.dumps(body).encode(), ti, i)
            msg = imu_msg(ti, acc[i], -acc[i], None)
            w.add_message(ci, ti, TS.serialize_cdr(msg, msg.__msgtype__), ti, i)
        w.finish()
    out.stamps["t"] = t
    out.values.update(speed=speed, acc=acc)
    return out


def message_ends(path: Path) -> list[int]:
    """File offsets where each top-level or chunked message record ends, in file order.

    For chunked files the offset is the end of the chunk record that holds the message (a cut
    chunk's messages may or may not be recovered, depending on compression).
    """
    import struct

    data = path.read_bytes()
    p = 8
    ends: list[int] = []
    while p + 9 <= len(data):
        op = data[p]
        (n,) = struct.unpack_from("<Q", data, p + 1)
        end = p + 9 + n
        if op == 5:
            ends.append(end)
        elif op == 6:
            body = data[p + 9 : end]
            (clen,) = struct.unpack_from("<I", body, 28)
            (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
            comp = body[32 : 32 + clen].decode()
            recs = body[40 + clen : 40 + clen + rlen]
            if comp == "zstd":
                import zstandard

                recs = zstandard.ZstdDecompressor().decompress(recs, max_output_size=1 << 26)
            elif comp == "lz4":
                import lz4.frame

                recs = lz4.frame.decompress(recs)
            q = 0
            while q + 9 <= len(recs):
                (m,) = struct.unpack_from("<Q", recs, q + 1)
                if recs[q] == 5:
                    # uncompressed: a message is complete once its bytes are in the file
                    ends.append(p + 9 + 40 + clen + q + 9 + m if comp == "" else end)
                q += 9 + m
        elif op in (2, 0x0F):
            break
        p = end
    return ends
