"""read_mcap on fixtures written by rosbags and the mcap library, and on the real Husky bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fusecli.errors import ConfigError, InputError
from fusecli.io.mcap_reader import read_mcap

from ._mcap_fixtures import (
    TS,
    imu_msg,
    write_all_types,
    write_imu_only,
    write_mcap_lib,
)

HUSKY = (Path(__file__).parents[2] / ".." / "shared" / "data" / "husky_mcap").resolve()


@pytest.fixture(scope="module", params=[False, True], ids=["plain", "zstd"])
def bag(request, tmp_path_factory):
    """Every default type, in an uncompressed and a zstd-chunked bag."""
    d = tmp_path_factory.mktemp("bag") / ("zbag" if request.param else "bag")
    return write_all_types(d, compression=request.param)


def test_default_streams_and_values(bag):
    log = read_mcap(bag.path)
    v, t = bag.values, bag.stamps["t"]
    assert set(log) == {"acc", "gyr", "ori", "acc@/imu2/data", "gyr@/imu2/data", "mag",
                        "wheels", "odom", "twist", "gnss"}
    np.testing.assert_array_equal(log["acc"].t_ns, t)
    np.testing.assert_array_equal(log["acc"].values, v["acc"])
    np.testing.assert_array_equal(log["gyr"].values, v["gyr"])
    np.testing.assert_array_equal(log["ori"].values, v["ori"])
    assert log["ori"].components == ("w", "x", "y", "z")
    np.testing.assert_array_equal(log["acc@/imu2/data"].values, v["acc2"])
    np.testing.assert_array_equal(log["acc@/imu2/data"].t_ns, bag.stamps["imu2"])
    np.testing.assert_allclose(log["mag"].values, v["mag"] * 1e6, rtol=1e-15)
    assert log["mag"].unit == "uT"
    odom = log["odom"]
    assert " ".join(odom.components) == "x y z qw qx qy qz vx vy vz wx wy wz"
    np.testing.assert_array_equal(odom.values, v["odom"])
    np.testing.assert_array_equal(log["twist"].values, v["twist"])
    np.testing.assert_array_equal(log["gnss"].values, v["gnss"])
    np.testing.assert_array_equal(log["gnss"].t_ns, v["gnss_t"])


def test_imu_without_orientation_gives_no_ori(bag):
    log = read_mcap(bag.path)
    assert "ori@/imu2/data" not in log
    assert any("2 topics of type sensor_msgs/Imu" in w for w in log.warnings)


def test_joint_state_velocity_by_name_despite_reordering(bag):
    wheels = read_mcap(bag.path)["wheels"]
    assert wheels.components == tuple(bag.extra["names"])
    np.testing.assert_array_equal(wheels.values, bag.values["wheels"])
    assert wheels.unit == "rad/s"


def test_no_fix_skipped_and_counted(bag):
    log = read_mcap(bag.path)
    n = bag.extra["no_fix"]
    assert len(log["gnss"]) == bag.extra["n"] - n
    assert any(f"{n} fixes with status < 0" in w for w in log.warnings)


def test_log_time_source(bag):
    log = read_mcap(bag.path, time_source="log")
    np.testing.assert_array_equal(log["acc"].t_ns, bag.log_times["t"])
    log2 = read_mcap(bag.path, {"time": "log", "streams": {"acc": {"topic": "/imu/data"}}})
    np.testing.assert_array_equal(log2["acc"].t_ns, bag.log_times["t"])


MAPPING = """
input:
  format: mcap
  time: header
  streams:
    speed: {topic: /odom, fields: [twist.twist.linear.x]}
    wheels:
      topic: /joint_states
      fields: {rl: "velocity[name=wheel_rl]", rr: "velocity[name=wheel_rr]"}
    acc: {topic: /imu/data}
    mag: {topic: /mag, unit: T}
    front: {topic: /imu2/data, fields: [linear_acceleration, "angular_velocity_covariance[0]"]}
    yaw_rate: {topic: /cmd, fields: [twist.angular.z], unit: deg/s}
"""


def test_mapping_selects_renames_and_converts(bag):
    mapping = yaml.safe_load(MAPPING)["input"]
    log = read_mcap(bag.path, mapping)
    v = bag.values
    assert set(log) == {"speed", "wheels", "acc", "mag", "front", "yaw_rate"}
    np.testing.assert_array_equal(log["speed"].values[:, 0], v["odom"][:, 7])
    assert log["speed"].components == ("v",) and log["speed"].unit == "m/s"
    assert log["wheels"].components == ("rl", "rr")
    np.testing.assert_array_equal(log["wheels"].values, v["wheels"][:, 2:4])
    np.testing.assert_allclose(log["mag"].values, v["mag"] * 1e6, rtol=1e-15)
    assert log["front"].components == ("x", "y", "z", "angular_velocity_covariance_0")
    np.testing.assert_array_equal(log["front"].values[:, :3], v["acc2"])
    np.testing.assert_allclose(log["yaw_rate"].values[:, 0], v["twist"][:, 5] * np.pi / 180)


@pytest.mark.parametrize(
    ("streams", "words"),
    [
        ({"acc": {"topic": "/nope"}}, ["/nope", "/imu/data (sensor_msgs/msg/Imu)", "/fix"]),
        ({"speed": {"topic": "/odom", "fields": ["twist.linear.x"]}},
         ["no field", "'linear'", "twist.twist.linear.x"]),
        ({"w": {"topic": "/joint_states", "fields": ["velocity[nam=wheel_rl]"]}},
         ["nam", "velocity[]"]),
        ({"pos": {"topic": "/odom"}}, ["needs fields", "odom, speed"]),
        ({"mag": {"topic": "/mag", "unit": "furlong"}}, ["furlong", "uT"]),
        ({"acc": {"topic": "/imu/data", "unit": "T"}}, ["does not fit", "m/s^2"]),
        ({"acc": {"topic": "/imu/data", "feilds": []}}, ["feilds", "fields"]),
        ({"s": {"topic": "/fix", "fields": ["header.frame_id"]}}, ["text"]),
        ({"s": {"topic": "/fix", "fields": ["position_covariance"]}}, ["array", "[0]"]),
    ],
)
def test_mapping_errors_name_the_problem(bag, streams, words):
    with pytest.raises(ConfigError) as e:
        read_mcap(bag.path, {"streams": streams})
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_speed_has_default_fields_on_odometry_and_twist(bag):
    log = read_mcap(bag.path, {"streams": {"speed": {"topic": "/odom"},
                                           "speed@cmd": {"topic": "/cmd"}}})
    np.testing.assert_array_equal(log["speed"].values[:, 0], bag.values["odom"][:, 7])
    np.testing.assert_array_equal(log["speed@cmd"].values[:, 0], bag.values["twist"][:, 0])
    assert log["speed@cmd"].unit == "m/s"


def test_bad_time_source(bag):
    with pytest.raises(ConfigError, match="header or log"):
        read_mcap(bag.path, time_source="gps")


@pytest.mark.parametrize(("compression", "chunked"),
                         [("none", True), ("zstd", True), ("lz4", True), ("none", False)])
def test_mcap_library_files_and_json(tmp_path, compression, chunked):
    w = write_mcap_lib(tmp_path / "x.mcap", 300, compression=compression, chunked=chunked)
    log = read_mcap(w.path)
    assert set(log) == {"acc", "gyr"}  # the JSON channel needs a mapping
    np.testing.assert_array_equal(log["acc"].values, w.values["acc"])
    np.testing.assert_array_equal(log["gyr"].values, -w.values["acc"])
    mapping = {"streams": {
        "speed": {"topic": "/speed_json", "fields": ["v"]},
        "wheels": {"topic": "/speed_json", "fields": {"b": "wheels.vel[names=b]"}},
        "acc": {"topic": "/imu/data"}}}
    log = read_mcap(w.path, mapping)
    np.testing.assert_array_equal(log["speed"].t_ns, w.stamps["t"])
    np.testing.assert_array_equal(log["speed"].values[:, 0], w.values["speed"])
    np.testing.assert_array_equal(log["wheels"].values[:, 0], -w.values["speed"])


def test_json_unknown_field(tmp_path):
    w = write_mcap_lib(tmp_path / "x.mcap", 10)
    with pytest.raises(ConfigError, match=r"'vv'.*top-level fields: header, v, wheels"):
        read_mcap(w.path, {"streams": {"speed": {"topic": "/speed_json", "fields": ["vv"]}}})


def test_varying_frame_id_lengths_decode_per_layout(tmp_path):
    """Messages of one channel with different lengths and string sizes decode correctly."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    rng = np.random.default_rng(5)
    n = 120
    acc = rng.normal(size=(n, 3))
    frames = ["", "a", "ab", "abc", "abcd", "abcdefghijk"]
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=TS)
        for i in range(n):
            msg = imu_msg(10**9 + i * 10**7, acc[i], acc[i] * 2, None, frames[i % len(frames)])
            w.write(c, 10**9 + i, TS.serialize_cdr(msg, msg.__msgtype__))
    log = read_mcap(tmp_path / "b" / "b.mcap")
    np.testing.assert_array_equal(log["acc"].values, acc)
    np.testing.assert_array_equal(log["gyr"].values, acc * 2)


def test_many_chunks_large_file(tmp_path):
    """Several 1 MiB chunks (rosbags) and file order kept across chunk boundaries."""
    w = write_imu_only(tmp_path / "big", 12_000, compression=True)
    log = read_mcap(w.path)
    np.testing.assert_array_equal(log["acc"].t_ns, w.stamps["t"])
    np.testing.assert_array_equal(log["acc"].values, w.values["acc"])
    assert not log.warnings


def _husky() -> Path:
    p = HUSKY / "test1_husky_ros2mcap.mcap"
    if not p.is_file():
        pytest.skip(f"shared Husky bag not found at {p} (tests use ../shared/data)")
    return p


def test_husky_real_bag():
    path = _husky()
    meta = yaml.safe_load((path.parent / "metadata.yaml").read_text())
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    log = read_mcap(path)
    assert set(log) == {"acc", "gyr", "ori", "odom", "gnss"}
    assert len(log["acc"]) == counts["/imu/data"]
    assert len(log["odom"]) == counts["/husky_velocity_controller/odom"]
    assert len(log["gnss"]) == counts["/fix"]
    assert log.meta["messages"] == meta["rosbag2_bagfile_information"]["message_count"]
    assert not log.meta["truncated"]
    for name, hz in (("acc", 30), ("odom", 10), ("gnss", 2.5)):
        assert abs(1 / log[name].median_dt_s - hz) < 0.05 * hz, name
    g = np.median(log["acc"].values, axis=0)
    assert 9.5 < g[1] < 10.1 and abs(g[0]) < 1.0 and abs(g[2]) < 1.0  # gravity on +y
    assert np.allclose(np.linalg.norm(log["ori"].values, axis=1), 1, atol=1e-3)
    lat, lon = np.median(log["gnss"].values[:, :2], axis=0)
    assert 42 < lat < 43 and -72 < lon < -71  # Boston area
    assert log["odom"].duration_s == pytest.approx(395, abs=2)
    start = meta["rosbag2_bagfile_information"]["starting_time"]["nanoseconds_since_epoch"]
    assert abs(log.t_start_ns - start) < 10**9


def test_husky_matches_mcap_ros2_decoder():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = _husky()
    log = read_mcap(path)
    want = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, _c, _m, msg in reader.iter_decoded_messages(topics=["/imu/data"]):
            want.append([msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                         *(getattr(msg.angular_velocity, c) for c in "xyz")])
            if len(want) == 500:
                break
    np.testing.assert_array_equal(log["gyr"].t_ns[:500], [int(w[0]) for w in want])
    np.testing.assert_array_equal(log["gyr"].values[:500], np.array(want)[:, 1:])


def test_not_understood_topics_listed(tmp_path):
    w = write_mcap_lib(tmp_path / "x.mcap", 5, json_topic=True)
    # only a JSON channel and an Imu; hide the Imu by mapping nothing fuse reads by default
    with pytest.raises(ConfigError, match="/speed_json"):
        read_mcap(w.path, {"streams": {"a": {"topic": "/other", "fields": ["v"]}}})
    with pytest.raises(InputError) as e:
        read_mcap(_json_only(tmp_path / "j.mcap"))
    assert "no topic fuse understands" in str(e.value) and "/speed_json (demo/Speed)" in str(
        e.value)


def _json_only(path: Path) -> Path:
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        s = w.register_schema("demo/Speed", "jsonschema", b"{}")
        c = w.register_channel("/speed_json", "json", s)
        for i in range(3):
            w.add_message(c, i, b'{"v": 1}', i)
        w.finish()
    return path
