"""Bags in: rosbag2 (sqlite3 and mcap storage) and ROS 1 bags written by rosbags' own writers are
read with the MCAP reader's defaults and mapping syntax (``axes:`` included), values exact."""

from __future__ import annotations

import io
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import ConfigError, InputError
from fusecli.io import read_log
from tests.helpers import run_cli

T0 = 1_700_000_000_000_000_000
N = 120
KINDS = ("db3", "mcap", "ros1")


def _expected() -> dict[str, np.ndarray]:
    i = np.arange(N)
    return {
        "t": T0 + i * 10_000_000 + 3,  # odd ns: header stamps, not the bag's log time
        "acc": np.column_stack([np.full(N, 1.0), np.full(N, 2.0), 9.81 + i * 1e-3]),
        "gyr": np.column_stack([0.01 * i, np.full(N, 0.2), np.full(N, -0.3)]),
        "mag": np.tile([20.0, 0.0, -40.0], (N // 2, 1)),  # µT (written in T)
    }


def write_bag(path: Path, kind: str) -> Path:
    """A small bag by rosbags' own writer: Imu, MagneticField, NavSatFix, JointState, Odometry."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    T = ts.types
    names = ("sensor_msgs/msg/Imu", "sensor_msgs/msg/MagneticField", "sensor_msgs/msg/NavSatFix",
             "sensor_msgs/msg/JointState", "nav_msgs/msg/Odometry")
    Imu, Mag, Fix, JS, Odom = (T[n] for n in names)
    Time, V3, Q = (T["builtin_interfaces/msg/Time"], T["geometry_msgs/msg/Vector3"],
                   T["geometry_msgs/msg/Quaternion"])
    P, Pose, PWC = (T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"],
                    T["geometry_msgs/msg/PoseWithCovariance"])
    Tw, TWC = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]

    def hdr(t: int, frame: str = "imu") -> object:
        sec, ns = divmod(int(t), 10**9)
        extra = {"seq": 0} if kind == "ros1" else {}
        return T["std_msgs/msg/Header"](**extra, stamp=Time(sec=sec, nanosec=ns),
                                        frame_id=frame)

    if kind == "ros1":
        w, ser = Writer1(path), ts.serialize_ros1
    else:
        storage = StoragePlugin.SQLITE3 if kind == "db3" else StoragePlugin.MCAP
        w, ser = Writer(path, version=9, storage_plugin=storage), ts.serialize_cdr
    e = _expected()
    z9 = np.zeros(9)
    with w:
        c = {n: w.add_connection(topic, n, typestore=ts) for n, topic in zip(
            names, ("/imu/data", "/imu/mag", "/fix", "/joint_states", "/odom"), strict=True)}
        for i in range(N):
            t = int(e["t"][i])
            log_t = t - 3 + 500_000  # the recorder's clock, later than the stamp

            def put(n: str, msg: object, log_t: int = log_t) -> None:
                w.write(c[n], log_t, ser(msg, n))

            a, g = e["acc"][i], e["gyr"][i]
            put(names[0], Imu(header=hdr(t), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                              orientation_covariance=np.r_[-1.0, np.zeros(8)],
                              angular_velocity=V3(x=g[0], y=g[1], z=g[2]),
                              angular_velocity_covariance=z9,
                              linear_acceleration=V3(x=a[0], y=a[1], z=a[2]),
                              linear_acceleration_covariance=z9))
            if i % 2 == 0:
                put(names[1], Mag(header=hdr(t), magnetic_field=V3(x=2e-5, y=0.0, z=-4e-5),
                                  magnetic_field_covariance=z9))
            if i % 20 == 0:
                status = T["sensor_msgs/msg/NavSatStatus"](status=-1 if i == 40 else 0,
                                                            service=1)
                put(names[2], Fix(header=hdr(t, "gps"), status=status, latitude=58.0 + i * 1e-6,
                                  longitude=15.0, altitude=100.0, position_covariance=z9,
                                  position_covariance_type=0))
            if i % 5 == 0:  # names reordered every other message: read by name
                order = ["wheel_rl", "wheel_rr"] if i % 10 else ["wheel_rr", "wheel_rl"]
                vel = np.array([1.0, 2.0] if i % 10 else [2.0, 1.0]) * (1 + i / 100)
                put(names[3], JS(header=hdr(t, ""), name=order, position=np.zeros(2),
                                 velocity=vel, effort=np.zeros(0)))
            if i % 10 == 0:
                pose = PWC(pose=Pose(position=P(x=0.5 * i, y=-1.0, z=0.0),
                                     orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                           covariance=np.zeros(36))
                twist = TWC(twist=Tw(linear=V3(x=0.5, y=0.0, z=0.0),
                                     angular=V3(x=0.0, y=0.0, z=0.1)), covariance=np.zeros(36))
                put(names[4], Odom(header=hdr(t, "odom"), child_frame_id="base_link", pose=pose,
                                   twist=twist))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {"db3": write_bag(root / "b_db3", "db3"), "mcap": write_bag(root / "b_mcap", "mcap"),
            "ros1": write_bag(root / "b.bag", "ros1")}


def _check_defaults(log) -> None:
    e = _expected()
    np.testing.assert_array_equal(log["acc"].t_ns, e["t"])
    np.testing.assert_allclose(log["acc"].values, e["acc"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["gyr"].values, e["gyr"], rtol=0, atol=1e-12)
    assert "ori" not in log  # orientation_covariance[0] = -1: "not provided"
    np.testing.assert_allclose(log["mag"].values, e["mag"], rtol=1e-12)
    np.testing.assert_array_equal(log["mag"].t_ns, e["t"][::2])
    gnss = log["gnss"]
    assert gnss.components == ("lat", "lon", "alt") and len(gnss) == N // 20 - 1  # one no-fix
    np.testing.assert_allclose(gnss.values[:, 0], 58.0 + np.array([0, 20, 60, 80, 100]) * 1e-6)
    w = log["wheels"]
    assert w.components == ("wheel_rr", "wheel_rl")  # names of the first message
    scale = 1 + np.arange(0, N, 5) / 100
    np.testing.assert_allclose(w.values, np.column_stack([2 * scale, scale]))
    odom = log["odom"]
    np.testing.assert_allclose(odom.column("x"), 0.5 * np.arange(0, N, 10))
    np.testing.assert_allclose(odom.column("wz"), 0.1)
    assert any("1 fixes with status < 0" in w for w in log.warnings), log.warnings


@pytest.mark.parametrize("kind", KINDS)
def test_default_streams_are_read_exactly(bags, kind):
    log = read_log(bags[kind])
    _check_defaults(log)
    if kind != "mcap":  # an mcap-storage folder is read by fuse's own MCAP reader
        assert log.meta["format"] == ("rosbag1" if kind == "ros1" else "rosbag2")


def test_bare_db3_file_is_read(bags):
    _check_defaults(read_log(next(bags["db3"].glob("*.db3"))))


MAPPING = {"time": "header", "streams": {
    "acc": {"topic": "/imu/data", "axes": ["y", "-x", "z"]},
    "gyr": {"topic": "/imu/data", "fields": ["angular_velocity"], "axes": ["-z", "x", "y"]},
    "rl": {"topic": "/joint_states", "fields": {"v": "velocity[name=wheel_rl]"}},
    "mag": {"topic": "/imu/mag", "unit": "T"},
    "speed": {"topic": "/odom"},
}}


@pytest.mark.parametrize("kind", KINDS)
def test_mapping_with_axes_fields_selectors_and_units(bags, kind):
    log = read_log(bags[kind], MAPPING)
    e = _expected()
    assert sorted(log) == ["acc", "gyr", "mag", "rl", "speed"]
    a, g = e["acc"], e["gyr"]
    np.testing.assert_allclose(log["acc"].values, np.column_stack([a[:, 1], -a[:, 0], a[:, 2]]))
    assert log["gyr"].components == ("x", "y", "z")
    np.testing.assert_allclose(log["gyr"].values, np.column_stack([-g[:, 2], g[:, 0], g[:, 1]]))
    np.testing.assert_allclose(log["rl"].values[:, 0], 1 + np.arange(0, N, 5) / 100)
    np.testing.assert_allclose(log["mag"].values, e["mag"])
    np.testing.assert_allclose(log["speed"].values[:, 0], 0.5)


def test_log_time_and_bad_axes(bags):
    log = read_log(bags["ros1"], {"time": "log", "streams": {"acc": {"topic": "/imu/data"}}})
    np.testing.assert_array_equal(log["acc"].t_ns, _expected()["t"] - 3 + 500_000)
    bad = {"streams": {"acc": {"topic": "/imu/data", "axes": ["y", "q", "z"]}}}
    with pytest.raises(ConfigError, match=r"'axes' entry 'q' is not one of x, y, z"):
        read_log(bags["db3"], bad)
    with pytest.raises(ConfigError, match=r"topic '/nope' of stream 'acc' is not in"):
        read_log(bags["ros1"], {"streams": {"acc": {"topic": "/nope"}}})


def test_db3_without_message_definitions_uses_rosbags_types(bags, tmp_path):
    import shutil

    db = tmp_path / "old.db3"
    shutil.copy(next(bags["db3"].glob("*.db3")), db)
    con = sqlite3.connect(db)
    con.execute("UPDATE message_definitions SET encoded_message_definition = ''")
    con.commit()
    con.close()
    _check_defaults(read_log(db))


def test_bags_on_stdin_and_through_the_cli(bags, tmp_path):
    log = read_log("-", stdin=io.BytesIO(bags["ros1"].read_bytes()))
    assert log.sources == ["<stdin>"] or "<stdin>" in str(log.sources)
    _check_defaults(log)
    out = tmp_path / "c.csv"
    r = run_cli(["convert", str(bags["db3"]), "-o", str(out)])
    assert r.code == 0, r.err
    np.testing.assert_allclose(read_log(out)["acc"].values, _expected()["acc"])


def test_damaged_bags_are_one_line_errors(bags, tmp_path):
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bags["ros1"].read_bytes()[:3000])
    with pytest.raises(InputError, match=r"cut.bag.*cannot read the ROS 1 bag"):
        read_log(cut)
    r = run_cli(["inspect", str(cut)])
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1, r.err
    junk = tmp_path / "j.db3"
    junk.write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    r = run_cli(["inspect", str(junk)])
    assert r.code == 2 and "Traceback" not in r.err and len(r.err.strip().splitlines()) == 1
