"""write_mcap: read back by fuse, by rosbags and by mcap-ros2-support with equal values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from fusecli.errors import InputError
from fusecli.io import mcap_writer
from fusecli.io.mcap_reader import read_mcap
from fusecli.io.mcap_writer import write_mcap
from fusecli.log import SensorLog, Stream

from ._mcap_fixtures import TS

T0 = 1_650_000_000_123_456_789
ODOM = ("x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz")


def _log() -> SensorLog:
    rng = np.random.default_rng(7)
    n = 300
    t = T0 + np.arange(n, dtype=np.int64) * 10_000_000
    q = rng.normal(size=(n // 2, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t_gyr_only = t[::10] + 3_000_000  # gyro samples between the acc stamps
    gyr_t = np.sort(np.r_[t, t_gyr_only])
    s = {
        "acc": Stream(t, rng.normal(size=(n, 3)), ("x", "y", "z"), "m/s^2", "imu_link"),
        "gyr": Stream(gyr_t, rng.normal(size=(len(gyr_t), 3)), ("x", "y", "z"), "rad/s",
                      "imu_link"),
        "ori": Stream(t[::2], q, ("w", "x", "y", "z"), "1", "imu_link"),
        "mag": Stream(t[::5], rng.normal(size=(n // 5, 3)) * 30, ("x", "y", "z"), "uT"),
        "wheels": Stream(t[::3], rng.normal(size=(n // 3, 2)), ("left", "right"), "rad/s"),
        "gnss": Stream(t[::50], np.c_[58 + rng.random(6), 15 + rng.random(6),
                                      rng.random(6)], ("lat", "lon", "alt"), "deg"),
        "odom": Stream(t[::4], rng.normal(size=(n // 4, 13)),
                       ODOM, "mixed"),
        "speed": Stream(t[::6], rng.normal(size=(n // 6, 1)), ("v",), "m/s"),
    }
    return SensorLog(streams=s)


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[SensorLog, Path]:
    log = _log()
    path = tmp_path_factory.mktemp("w") / "out.mcap"
    write_mcap(log, path)
    return log, path


def test_fuse_reads_back_equal(written):
    log, path = written
    back = read_mcap(path, {"streams": {
        "acc": {"topic": "/imu/data"}, "gyr": {"topic": "/imu/data"},
        "ori": {"topic": "/imu/data"}, "mag": {"topic": "/imu/mag"},
        "wheels": {"topic": "/joint_states"}, "gnss": {"topic": "/fix"},
        "odom": {"topic": "/odom"}, "speed": {"topic": "/speed"}}})
    for name, s in log.items():
        b = back[name]
        np.testing.assert_array_equal(b.t_ns, s.t_ns, err_msg=name)
        np.testing.assert_allclose(b.values, s.values, rtol=1e-14, atol=0, err_msg=name)
        assert b.components == s.components, name
    assert not back.warnings


def _rosbags_messages(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TS) as r:
        for c, ts, raw in r.messages():
            out.setdefault(c.topic, []).append((ts, r.deserialize(raw, c.msgtype)))
    return out


def _mcap_ros2_messages(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _s, c, m, msg in reader.iter_decoded_messages():
            out.setdefault(c.topic, []).append((m.log_time, msg))
    return out


@pytest.mark.parametrize("reader", [_rosbags_messages, _mcap_ros2_messages],
                         ids=["rosbags", "mcap_ros2"])
def test_peer_readers_get_equal_values(written, reader):
    log, path = written
    msgs = reader(path)
    assert set(msgs) == {"/imu/data", "/imu/mag", "/joint_states", "/fix", "/odom", "/speed"}

    def stamp(m) -> int:
        return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec

    imu = msgs["/imu/data"]
    assert [ts for ts, _ in imu] == sorted(ts for ts, _ in imu)
    has_acc = [m for _, m in imu if m.linear_acceleration_covariance[0] != -1]
    has_gyr = [m for _, m in imu if m.angular_velocity_covariance[0] != -1]
    has_ori = [m for _, m in imu if m.orientation_covariance[0] != -1]
    assert len(imu) == len(log["gyr"])  # the gyro stamps are a superset of the others
    np.testing.assert_array_equal([stamp(m) for m in has_acc], log["acc"].t_ns)
    np.testing.assert_array_equal(
        [[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]
         for m in has_acc], log["acc"].values)
    np.testing.assert_array_equal(
        [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in has_gyr],
        log["gyr"].values)
    np.testing.assert_array_equal(
        [[m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z] for m in has_ori],
        log["ori"].values)
    np.testing.assert_allclose(
        [[m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z]
         for _, m in msgs["/imu/mag"]], log["mag"].values * 1e-6, rtol=1e-15)
    js = [m for _, m in msgs["/joint_states"]]
    assert all(list(m.name) == ["left", "right"] for m in js)
    np.testing.assert_array_equal([list(m.velocity) for m in js], log["wheels"].values)
    np.testing.assert_array_equal([stamp(m) for m in js], log["wheels"].t_ns)
    fix = [m for _, m in msgs["/fix"]]
    assert all(m.status.status == 0 for m in fix)
    np.testing.assert_array_equal([[m.latitude, m.longitude, m.altitude] for m in fix],
                                  log["gnss"].values)
    od = [m for _, m in msgs["/odom"]]
    got = [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z,
            m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
            m.pose.pose.orientation.z, m.twist.twist.linear.x, m.twist.twist.linear.y,
            m.twist.twist.linear.z, m.twist.twist.angular.x, m.twist.twist.angular.y,
            m.twist.twist.angular.z] for m in od]
    np.testing.assert_array_equal(got, log["odom"].values)
    sp = [m for _, m in msgs["/speed"]]
    np.testing.assert_array_equal([[m.twist.linear.x] for m in sp], log["speed"].values)
    assert all(m.header.frame_id == "imu_link" for _, m in imu)


def test_schemas_carry_full_dependency_text(written):
    _, path = written
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    imu = schemas["sensor_msgs/msg/Imu"]
    assert imu.encoding == "ros2msg"
    text = imu.data.decode()
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Quaternion",
                "geometry_msgs/Vector3"):
        assert f"\nMSG: {dep}\n" in text
    assert text.count("=" * 80) == 4
    odom = schemas["nav_msgs/msg/Odometry"].data.decode()
    assert "MSG: geometry_msgs/TwistWithCovariance" in odom
    assert all(c.message_encoding == "cdr" for c in summary.channels.values())


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_other_compressions_and_topic_override(tmp_path, compression):
    log = _log()
    path = tmp_path / "o.mcap"
    write_mcap(log, path, topics={"imu": "/sensors/imu", "speed": "/v"},
               compression=compression)
    back = read_mcap(path)
    assert set(back.meta["topics"]) >= {"/sensors/imu", "/v"}
    np.testing.assert_array_equal(back["acc"].values, log["acc"].values)


def test_crash_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "out.mcap"
    path.write_bytes(b"old")
    calls = {"n": 0}
    real = mcap_writer.Writer.add_message

    def boom(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 50:
            raise RuntimeError("disk on fire")
        return real(self, *a, **k)

    monkeypatch.setattr(mcap_writer.Writer, "add_message", boom)
    with pytest.raises(RuntimeError):
        write_mcap(_log(), path)
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mcap"]


def test_unwritable_streams(tmp_path):
    t = np.arange(3, dtype=np.int64)
    local = SensorLog(streams={"gnss": Stream(t, np.zeros((3, 3)), ("x", "y", "z"), "m")})
    with pytest.raises(InputError, match="lat lon"):
        write_mcap(local, tmp_path / "a.mcap")
    other = SensorLog(streams={"baro": Stream(t, np.zeros((3, 1)), ("p",), "Pa")})
    with pytest.raises(InputError, match="nothing to write"):
        write_mcap(other, tmp_path / "b.mcap")
    assert not list(tmp_path.iterdir())
