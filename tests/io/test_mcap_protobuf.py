"""Protobuf channels of MCAP files (written by mcap-protobuf-support's own writer) are read for
the fields a mapping names, stamped by their ``timestamp``, with ``axes:`` and selectors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import ConfigError, InputError
from fusecli.io import read_log

N = 50
T0 = 1_700_000_000_000_000_000


def _imu_class() -> type:
    """A protobuf message type made at run time: Imu {timestamp, accel, gyro, names, speeds}."""
    from google.protobuf import descriptor_pb2, descriptor_pool, timestamp_pb2
    from google.protobuf.message_factory import GetMessageClass

    pool = descriptor_pool.Default()
    try:
        return GetMessageClass(pool.FindMessageTypeByName("fuse_test.Imu"))
    except KeyError:
        pass
    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    f = descriptor_pb2.FileDescriptorProto(name="fuse_test/imu.proto", package="fuse_test",
                                           syntax="proto3", dependency=[ts.name])
    F = descriptor_pb2.FieldDescriptorProto
    vec = f.message_type.add(name="Vec3")
    for i, c in enumerate("xyz", 1):
        vec.field.add(name=c, number=i, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    imu = f.message_type.add(name="Imu")
    imu.field.add(name="timestamp", number=1, type=F.TYPE_MESSAGE, label=F.LABEL_OPTIONAL,
                  type_name=".google.protobuf.Timestamp")
    imu.field.add(name="accel", number=2, type=F.TYPE_MESSAGE, label=F.LABEL_OPTIONAL,
                  type_name=".fuse_test.Vec3")
    imu.field.add(name="gyro", number=3, type=F.TYPE_MESSAGE, label=F.LABEL_OPTIONAL,
                  type_name=".fuse_test.Vec3")
    imu.field.add(name="name", number=4, type=F.TYPE_STRING, label=F.LABEL_REPEATED)
    imu.field.add(name="speed", number=5, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    imu.field.add(name="label", number=6, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    pool.Add(f)
    return GetMessageClass(pool.FindMessageTypeByName("fuse_test.Imu"))


@pytest.fixture(scope="module")
def pb_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mcap_protobuf.writer import Writer

    Imu = _imu_class()
    p = tmp_path_factory.mktemp("pb") / "pb.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        for i in range(N):
            t = T0 + i * 20_000_000 + 7
            m = Imu()
            m.timestamp.seconds, m.timestamp.nanos = divmod(t, 10**9)
            m.accel.x, m.accel.y, m.accel.z = 0.1 * i, 0.0, 9.81
            m.gyro.x, m.gyro.y, m.gyro.z = 0.01, 0.02 * i, -0.03
            names, speeds = (["rl", "rr"], [1.0 + i, 2.0]) if i % 2 else (["rr", "rl"],
                                                                          [2.0, 1.0 + i])
            m.name.extend(names)
            m.speed.extend(speeds)
            w.write_message("/pb/imu", m, log_time=t + 1_000_000, publish_time=t)
        w.finish()
    return p


MAPPING = {"streams": {
    "acc": {"topic": "/pb/imu", "fields": ["accel"]},
    "gyr": {"topic": "/pb/imu", "fields": ["gyro.x", "gyro.y", "gyro.z"],
            "axes": ["y", "-x", "z"]},
    "rl": {"topic": "/pb/imu", "fields": {"v": "speed[name=rl]"}},
    "first": {"topic": "/pb/imu", "fields": ["speed[0]"], "unit": "m/s"},
}}


def test_mapped_protobuf_fields(pb_mcap):
    log = read_log(pb_mcap, MAPPING)
    i = np.arange(N)
    t = T0 + i * 20_000_000 + 7
    np.testing.assert_array_equal(log["acc"].t_ns, t)  # the message's timestamp, not log time
    assert log["acc"].components == ("x", "y", "z")
    np.testing.assert_allclose(log["acc"].values, np.column_stack([0.1 * i, 0 * i, 9.81 + 0 * i]))
    np.testing.assert_allclose(log["gyr"].values,
                               np.column_stack([0.02 * i, np.full(N, -0.01), np.full(N, -0.03)]))
    np.testing.assert_allclose(log["rl"].values[:, 0], 1.0 + i)
    np.testing.assert_allclose(log["first"].values[:, 0], np.where(i % 2, 1.0 + i, 2.0))
    logt = read_log(pb_mcap, {"time": "log", "streams": {"acc": MAPPING["streams"]["acc"]}})
    np.testing.assert_array_equal(logt["acc"].t_ns, t + 1_000_000)


def test_protobuf_mapping_errors(pb_mcap):
    bad = {"streams": {"acc": {"topic": "/pb/imu", "fields": ["accel.w"]}}}
    with pytest.raises(ConfigError, match=r"no field 'w'.*fields of fuse_test.Imu: "
                                          r"timestamp.seconds, timestamp.nanos, accel.x"):
        read_log(pb_mcap, bad)
    with pytest.raises(ConfigError, match=r"'speed' of fuse_test.Imu is repeated"):
        read_log(pb_mcap, {"streams": {"s": {"topic": "/pb/imu", "fields": ["speed"]}}})
    with pytest.raises(ConfigError, match=r"'label' of fuse_test.Imu is not a number"):
        read_log(pb_mcap, {"streams": {"s": {"topic": "/pb/imu", "fields": ["label"]}}})
    with pytest.raises(InputError, match=r"no topic fuse understands \(topics: /pb/imu "
                                         r"\(fuse_test.Imu\)\)"):
        read_log(pb_mcap)  # no default streams for protobuf types
