"""trajectory.mcap: the estimate as ROS 2 Odometry, /tf and NavSatFix, read back by the real
tools (mcap + mcap_ros2's decoder, and rosbags' AnyReader), written by ``fuse run`` through the
staged outputs and by ``fuse convert trajectory.csv -o x.mcap``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fusecli.config import SCHEMA
from fusecli.io.staging import read_manifest
from fusecli.io.trajectory_mcap import decimate, write_trajectory_mcap
from fusecli.log import SensorLog, Stream
from fusecli.models.sensors.gnss import LocalENU
from fusecli.results import RunResult
from tests.conftest import REPO
from tests.helpers import run_cli

REF = {"lat_deg": 58.4, "lon_deg": 15.6, "alt_m": 77.0}
N = 60


def _planar(n: int = N) -> RunResult:
    """A vehicle-like result: px py v h omega (+ std), the yaw quaternion, a 2-D position."""
    t = 1_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    i = np.arange(n)
    h = 0.02 * i
    x = np.column_stack([3.0 + i, -2.0 * i, np.full(n, 1.5), h, np.full(n, 0.2)])
    std = np.column_stack([0.5 + 0.01 * i, np.full(n, 0.6), np.full(n, 0.05),
                           np.full(n, 0.01), np.full(n, 0.003)])
    q = np.column_stack([np.cos(h / 2), 0 * h, 0 * h, np.sin(h / 2)])
    raw = SensorLog()
    raw.add("gyr", Stream(t, np.tile([0.0, 0.0, 0.2], (n, 1)), ("x", "y", "z"), "rad/s", "body"))
    raw.add("gnss", Stream(t[::10], np.column_stack([np.full(n // 10, 58.4),
                                                       np.full(n // 10, 15.6)]),
                           ("lat", "lon"), "deg", "world"))
    raw.add("odd", Stream(t, np.zeros((n, 1)), ("v",), "1", "body"))  # no ROS type: skipped
    return RunResult(t_ns=t, state_names=("px", "py", "v", "h", "omega"), x=x, std=std,
                     quaternion=q, position=np.column_stack([x[:, :2], np.zeros(n)]), raw=raw,
                     report={"enu_reference": REF, "timings": {}})


def _mcap_messages(path: Path) -> dict[str, list]:
    """Decoded messages per topic, through mcap's reader and mcap_ros2's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, msg, dec in reader.iter_decoded_messages():
            out.setdefault(ch.topic, []).append((msg.log_time, dec))
    return out


def _rosbags_messages(path: Path) -> dict[str, list]:
    """Deserialised messages per topic through rosbags (its mcap storage, own type store)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    return out


@pytest.fixture(scope="module")
def planar_mcap(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Path, dict]:
    res = _planar()
    p = tmp_path_factory.mktemp("tm") / "t.mcap"
    counts = write_trajectory_mcap(res, p, rate_hz=None, inputs=True, enu_reference=REF,
                                   frame_id="odom", child_frame_id="car")
    return res, p, counts


@pytest.mark.parametrize("reader", [_mcap_messages, _rosbags_messages])
def test_odometry_tf_and_fix_read_back(planar_mcap, reader):
    res, path, counts = planar_mcap
    msgs = reader(path)
    assert counts == {"/fuse/odom": N, "/tf": N, "/fuse/fix": N, "/imu/data": N, "/fix": N // 10}
    assert {k: len(v) for k, v in msgs.items()} == counts
    odom = [m for _, m in msgs["/fuse/odom"]]
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in odom])
    np.testing.assert_array_equal(stamps, res.t_ns)
    assert {m.header.frame_id for m in odom} == {"odom"}
    assert {m.child_frame_id for m in odom} == {"car"}
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                    for m in odom])
    np.testing.assert_allclose(pos, res.position)
    q = np.array([[m.pose.pose.orientation.w, m.pose.pose.orientation.x,
                   m.pose.pose.orientation.y, m.pose.pose.orientation.z] for m in odom])
    np.testing.assert_allclose(q, res.quaternion, atol=1e-15)
    cov = np.array([np.asarray(m.pose.covariance).reshape(6, 6) for m in odom])
    np.testing.assert_allclose(cov[:, 0, 0], res.std[:, 0] ** 2)
    np.testing.assert_allclose(cov[:, 1, 1], res.std[:, 1] ** 2)
    np.testing.assert_array_equal(cov[:, [2, 3, 4], [2, 3, 4]], -1.0)  # z, roll, pitch: not
    np.testing.assert_allclose(cov[:, 5, 5], res.std[:, 3] ** 2)  # heading σ
    lin = np.array([m.twist.twist.linear.x for m in odom])
    np.testing.assert_allclose(lin, 1.5)
    np.testing.assert_allclose([m.twist.twist.angular.z for m in odom], 0.2)
    tcov = np.array([np.asarray(m.twist.covariance).reshape(6, 6) for m in odom])
    np.testing.assert_allclose(tcov[:, 0, 0], 0.05 ** 2)
    np.testing.assert_allclose(tcov[:, 5, 5], 0.003 ** 2)
    tf = [m for _, m in msgs["/tf"]]
    assert all(len(m.transforms) == 1 for m in tf)
    tr = [m.transforms[0] for m in tf]
    assert {(x.header.frame_id, x.child_frame_id) for x in tr} == {("odom", "car")}
    np.testing.assert_allclose([[x.transform.translation.x, x.transform.translation.y]
                                for x in tr], res.position[:, :2])
    np.testing.assert_allclose([x.transform.rotation.z for x in tr], res.quaternion[:, 3])
    fix = [m for _, m in msgs["/fuse/fix"]]
    lat = np.array([m.latitude for m in fix])
    lon = np.array([m.longitude for m in fix])
    alt = np.array([m.altitude for m in fix])
    back = LocalENU(REF["lat_deg"], REF["lon_deg"], REF["alt_m"]).to_enu(lat, lon, alt)
    np.testing.assert_allclose(back, res.position, atol=1e-6)
    assert fix[0].position_covariance_type == 0  # "up" is not estimated: not all known
    np.testing.assert_allclose([m.position_covariance[0] for m in fix], res.std[:, 0] ** 2)


def test_world_velocity_is_rotated_into_the_body_frame(tmp_path):
    n = 4
    t = np.arange(n, dtype=np.int64) * 10**8
    yaw = np.pi / 2  # body x points north
    q = np.tile([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], (n, 1))
    x = np.column_stack([np.zeros((n, 3)), np.tile([0.0, 2.0, 0.5], (n, 1))])  # v north, up
    std = np.column_stack([np.ones((n, 3)), np.tile([0.1, 0.3, 0.2], (n, 1))])
    res = RunResult(t_ns=t, state_names=("px", "py", "pz", "vx", "vy", "vz"), x=x, std=std,
                    quaternion=q, position=x[:, :3])
    p = tmp_path / "v.mcap"
    write_trajectory_mcap(res, p, rate_hz=None)
    odom = [m for _, m in _mcap_messages(p)["/fuse/odom"]]
    v = odom[0].twist.twist.linear
    np.testing.assert_allclose([v.x, v.y, v.z], [2.0, 0.0, 0.5], atol=1e-12)  # forward, up
    c = np.asarray(odom[0].twist.covariance).reshape(6, 6)[:3, :3]
    np.testing.assert_allclose(np.diag(c), [0.3 ** 2, 0.1 ** 2, 0.2 ** 2], atol=1e-15)
    assert "/fuse/fix" not in _mcap_messages(p)  # no ENU origin: no NavSatFix


def test_attitude_covariance_and_decimation(tmp_path):
    n = 400  # 100 Hz
    t = np.arange(n, dtype=np.int64) * 10_000_000 + 5
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    res = RunResult(t_ns=t, state_names=("qw", "qx", "qy", "qz"), x=q, std=np.zeros((n, 4)),
                    quaternion=q, extra={"std_tilt_x": np.full(n, 0.01),
                                         "std_tilt_y": np.full(n, 0.02),
                                         "std_heading": np.full(n, 0.1)})
    p = tmp_path / "a.mcap"
    counts = write_trajectory_mcap(res, p, rate_hz=10.0)
    sel = decimate(t, 10.0)
    assert counts == {"/fuse/odom": 40, "/tf": 40} and len(sel) == 40
    odom = _mcap_messages(p)["/fuse/odom"]
    np.testing.assert_array_equal([lt for lt, _ in odom], t[::10])
    cov = np.asarray(odom[0][1].pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(np.diag(cov), [-1, -1, -1, 1e-4, 4e-4, 1e-2])


# --------------------------------------------------------------------------- fuse run / convert

@pytest.fixture
def fake_run(monkeypatch):
    """The estimation replaced by the planar result (the real CLI, Staging and writers run)."""
    import fusecli.pipeline

    monkeypatch.setattr(fusecli.pipeline, "run", lambda cfg, logs, **kw: _planar())


#: report.html is another output's business (and seconds of matplotlib): off where it exists
_NO_PLOTS = ["--set", "output.plots=false"] if "plots" in SCHEMA["output"] else []


def _run(tmp_path: Path, *extra: str):
    log = tmp_path / "log.csv"
    log.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n")
    out = tmp_path / "out"
    cfg = str(REPO / "configs/imu.yaml")
    return run_cli(["run", cfg, str(log), "-o", str(out), "-q", "--no-rerun", *_NO_PLOTS,
                    *extra]), out


def test_fuse_run_writes_it_staged_and_reports_it(tmp_path, fake_run):
    r, out = _run(tmp_path)  # 100 Hz estimate, 10 Hz by default: every 10th
    assert r.code == 0, r.err
    report = json.loads((out / "report.json").read_text())
    assert report["mcap"]["topics"] == {"/fuse/odom": N // 10, "/tf": N // 10,
                                        "/fuse/fix": N // 10}
    r, out = _run(tmp_path, "--set", "output.mcap_rate=null")
    assert r.code == 0, r.err
    man = read_manifest(out)
    assert man is not None and "trajectory.mcap" in man["files"]
    assert man["files"]["trajectory.mcap"]["bytes"] == (out / "trajectory.mcap").stat().st_size
    report = json.loads((out / "report.json").read_text())
    assert report["mcap"]["topics"] == {"/fuse/odom": N, "/tf": N, "/fuse/fix": N}
    assert report["outputs"]["mcap"].endswith("trajectory.mcap")
    assert report["timings"]["mcap_s"] >= 0
    # every row of trajectory.csv converts to the same Odometry stream
    conv = tmp_path / "conv.mcap"
    r = run_cli(["convert", str(out / "trajectory.csv"), "-o", str(conv)])
    assert r.code == 0, r.err
    a, b = _mcap_messages(out / "trajectory.mcap"), _mcap_messages(conv)
    assert sorted(b) == ["/fuse/fix", "/fuse/odom", "/tf"]  # the origin from report.json
    pa = [(m.pose.pose.position.x, m.pose.pose.orientation.z) for _, m in a["/fuse/odom"]]
    pb = [(m.pose.pose.position.x, m.pose.pose.orientation.z) for _, m in b["/fuse/odom"]]
    np.testing.assert_allclose(pb, pa, rtol=1e-11)
    tum = tmp_path / "tum.mcap"  # and the TUM file: the same poses (12 significant digits)
    r = run_cli(["convert", str(out / "trajectory.tum"), "-o", str(tum)])
    assert r.code == 0, r.err
    pt = [(m.pose.pose.position.x, m.pose.pose.orientation.z)
          for _, m in _mcap_messages(tum)["/fuse/odom"]]
    np.testing.assert_allclose(pt, pa, rtol=1e-10, atol=1e-12)
    # output.mcap: false -> the earlier run's trajectory.mcap is removed, not left stale
    r, out = _run(tmp_path, "--set", "output.mcap=false")
    assert r.code == 0, r.err
    assert not (out / "trajectory.mcap").exists()
    assert "trajectory.mcap" not in read_manifest(out)["files"]


def test_bag_and_mcap_inputs_are_copied_and_replay(tmp_path):
    """MCAP and rosbag2 topics verbatim, ROS 1 ones re-serialised as CDR: read back equal."""
    from fusecli.io import read_log
    from tests.io.test_bag_reader import write_bag

    for kind in ("mcap", "db3", "ros1"):
        bag = write_bag(tmp_path / (f"in_{kind}" + (".bag" if kind == "ros1" else "")), kind)
        src = next(bag.glob("*.mcap")) if kind == "mcap" else bag
        res = _planar()
        res.raw = read_log(src)
        out = tmp_path / f"replay_{kind}.mcap"
        counts = write_trajectory_mcap(res, out, rate_hz=None, inputs=True)
        assert counts["/imu/data"] == 120 and counts["/odom"] == 12 and counts["/fuse/odom"] == N
        a, b = read_log(src), read_log(out)  # the estimate's /fuse/ topics are not inputs
        assert sorted(a) == sorted(b), (sorted(a), sorted(b))
        for k in a:
            np.testing.assert_array_equal(b[k].t_ns, a[k].t_ns)
            np.testing.assert_array_equal(b[k].values, a[k].values)
        assert any("/fuse/odom is an estimate written by fuse" in w for w in b.warnings)
        frames = {m.header.frame_id for _, m in _mcap_messages(out)["/imu/data"]}
        assert frames == {"imu"}  # the input's own messages, not re-made ones
