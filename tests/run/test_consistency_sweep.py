"""Regression tests from a sweep for silent inconsistencies between the files of one run (and
between option settings): output.frame NED against ENU, convert, evaluate, calibrate → run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fusecli.heading import yaw_quaternion
from fusecli.io.trajectory import write_trajectory_csv, write_tum
from fusecli.pipeline import to_ned
from fusecli.results import RunResult
from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[2]


def _planar(names: tuple[str, ...] = ("px", "py", "v", "h", "omega"), n: int = 40) -> RunResult:
    """A coordinated-turn-like planar estimate in ENU (quaternion = yaw of h, as engines do)."""
    t = np.arange(n, dtype=np.int64) * 100_000_000 + 1_000_000_000
    ts = (t - t[0]) * 1e-9
    h = 0.3 + 0.05 * ts
    cols = {"px": 10 * np.cos(h), "py": 10 * np.sin(h), "v": np.full(n, 5.0), "h": h,
            "omega": np.full(n, 0.05), "vx": -5 * np.sin(h), "vy": 5 * np.cos(h)}
    x = np.column_stack([cols[c] for c in names])
    quat = yaw_quaternion(h if "h" in names else np.arctan2(cols["vy"], cols["vx"]))
    pos = np.column_stack([cols["px"], cols["py"], np.zeros(n)])
    return RunResult(t_ns=t, state_names=names, x=x, std=np.full_like(x, 0.1) + 0.01 * x ** 2,
                     quaternion=quat, position=pos)


def _write_run(result: RunResult, out: Path, frame: str) -> None:
    """trajectory.csv, trajectory.tum and a report.json naming the frame, as fuse run does."""
    out.mkdir(parents=True)
    r = to_ned(result) if frame == "NED" else result
    write_trajectory_csv(r, out / "trajectory.csv")
    write_tum(r, out / "trajectory.tum")
    (out / "report.json").write_text(json.dumps({"frame": frame} if frame == "NED" else {}))


def _odom(path: Path) -> np.ndarray:
    """(N, 10) position, orientation w x y z, twist linear x y, angular z of /fuse/odom."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rows = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in reader.iter_decoded_messages():
            if ch.topic == "/fuse/odom":
                p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
                rows.append([p.x, p.y, p.z, q.w, q.x, q.y, q.z, tw.linear.x, tw.linear.y,
                             tw.angular.z])
    return np.array(rows)


@pytest.mark.parametrize("names", [("px", "py", "v", "h", "omega"), ("px", "py", "vx", "vy")])
def test_convert_of_a_ned_planar_trajectory_writes_the_enu_heading(
        tmp_path: Path, names: tuple[str, ...]) -> None:
    # before: the NED run's heading column (ψ = π/2 − h since ea09247) was taken as an ENU
    # yaw: orientation off by up to 180°, body-frame twist rotated with it (vx vy: 28 m/s)
    res = _planar(names)
    odom = {}
    for frame in ("ENU", "NED"):
        _write_run(res, tmp_path / frame, frame)
        r = run_cli(["convert", str(tmp_path / frame / "trajectory.csv"), "-o",
                     str(tmp_path / f"{frame}.mcap"), "-q"])
        assert r.code == 0, r.err
        odom[frame] = _odom(tmp_path / f"{frame}.mcap")
    enu, ned = odom["ENU"], odom["NED"]
    np.testing.assert_allclose(enu[:, :3], res.position, atol=1e-9)
    q = enu[:, 3:7] * np.sign(enu[:, [3]])
    np.testing.assert_allclose(q, res.quaternion, atol=1e-9)
    ned[:, 3:7] *= np.sign(np.sum(ned[:, 3:7] * enu[:, 3:7], axis=1, keepdims=True))
    np.testing.assert_allclose(ned, enu, atol=1e-9)


def test_evaluate_scores_a_ned_planar_tum_like_the_enu_one(tmp_path: Path) -> None:
    # before: exit 2 "the trajectory holds 3-D attitude quaternions …" for the NED TUM file
    res = _planar()
    truth = tmp_path / "truth.csv"
    t = res.t_ns * 1e-9
    truth.write_text("t,pos_x,pos_y,psi_v\n" + "".join(
        f"{a},{px + 0.1},{py},{h + 0.01}\n"
        for a, px, py, h in zip(t, res.x[:, 0], res.x[:, 1], res.x[:, 3], strict=True)))
    scores = {}
    for frame in ("ENU", "NED"):
        _write_run(res, tmp_path / frame, frame)
        for f in ("trajectory.csv", "trajectory.tum"):
            r = run_cli(["evaluate", str(tmp_path / frame / f), str(truth), "--json"])
            assert r.code == 0, (frame, f, r.err)
            scores[frame, f] = json.loads(r.out)
    ref = scores["ENU", "trajectory.csv"]
    assert ref["attitude_heading_deg"] == pytest.approx(np.degrees(0.01), rel=1e-6)
    for key, s in scores.items():
        for k in ("attitude_heading_deg", "position_rmse_m", "samples"):
            assert s[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), (key, k)


def test_report_columns_of_a_ned_run_describe_the_ned_heading() -> None:
    # before: h, std_h said "counter-clockwise from x (east), ENU" while holding π/2 − h
    from fusecli.io.describe import column_descriptions

    res = _planar()
    enu = column_descriptions(res, model="ct_polar", world="ENU")
    ned = column_descriptions(to_ned(res), model="ct_polar", world="NED")
    for c in ("h", "std_h"):
        assert "ENU" in enu[c]["frame"] and "NED" not in enu[c]["frame"]
        assert "NED" in ned[c]["frame"] and "ENU" not in ned[c]["frame"]
        assert "clockwise from x (north)" in ned[c]["frame"]
    assert "down" in ned["omega"]["frame"] and "up" in enu["omega"]["frame"]
    for frame, cols in (("ENU", enu), ("NED", ned)):  # no column names the other frame
        other = "NED" if frame == "ENU" else "ENU"
        assert not [c for c, d in cols.items() if other in d["frame"]], frame
    # planar_ins: its pitch theta is the IMU's (sensor axes), which NED does not turn
    ins = RunResult(t_ns=res.t_ns, state_names=("px", "py", "v", "h", "theta"),
                    x=np.zeros((res.n, 5)), std=np.zeros((res.n, 5)))
    theta = column_descriptions(to_ned(ins), model="planar_ins", world="NED")["theta"]
    assert "NED" not in theta["frame"] and "sensor" in theta["frame"]
    # attitude engine: the heading σ is about world z, which points down in NED
    att = RunResult(t_ns=res.t_ns, state_names=("qw", "qx", "qy", "qz"), x=res.quaternion,
                    std=np.zeros((res.n, 4)), quaternion=res.quaternion,
                    extra={"std_tilt_x": np.ones(res.n), "std_tilt_y": np.ones(res.n),
                           "std_heading": np.ones(res.n)})
    assert "down" in column_descriptions(att, model="attitude", world="NED")[
        "std_heading"]["description"]


@pytest.mark.parametrize("names", [("px", "py", "vx", "vy"), ("px", "py", "v", "h", "omega")])
def test_recording_and_plots_show_a_ned_planar_run_as_heading_alone(
        names: tuple[str, ...]) -> None:
    # before: in NED the recording/report.html showed roll 180°, pitch 0°, yaw (ENU: yaw only;
    # a heading state: no extra series at all)
    from fusecli.io.series import attitude_names, attitude_series

    res = _planar(names)
    ned = to_ned(res)
    assert attitude_names(ned) == attitude_names(res)
    if attitude_names(res) is not None:
        course = np.arctan2(res.x[:, 3], res.x[:, 2])
        got = attitude_series(ned)
        assert got is not None
        np.testing.assert_allclose(got[1][:, 0], np.degrees(np.pi / 2 - course), atol=1e-9)


def test_calibrate_does_not_call_a_fitted_magnetometer_not_calibrated() -> None:
    # before: the nonlinearity's 2-fold check refitted half of the samples, that fit raised,
    # and `fuse calibrate sample_logs/phone.csv` wrote a full hard/soft-iron fit (applied by
    # fuse run) beside not_calibrated.mag "no ellipsoid model is observable"
    from fusecli.calibration.ellipsoid import (
        NotCalibratableError,
        fit_ellipsoid,
        with_nonlinearity,
    )

    rng = np.random.default_rng(3)
    d = rng.normal(size=(1500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    fold = (np.arange(1500) // 500) % 2 == 0  # with_nonlinearity's blocks of 500
    d[fold] = [0.6, 0.0, 0.8]  # that fold holds one direction only; the whole log a sphere
    y = 48.0 * d @ np.diag([1.05, 0.97, 1.0]) + [5.0, -3.0, 2.0] \
        + rng.normal(scale=0.2, size=(1500, 3))
    fit = fit_ellipsoid(y)
    assert fit.model == "full"
    with pytest.raises(NotCalibratableError):
        fit_ellipsoid(y[fold], models=("full",))
    assert with_nonlinearity(fit, y) is fit  # the linear fit stays, no error


def test_wheel_radii_corrected_by_calibration_and_config_are_flagged() -> None:
    # before: --calibration (radius/nominal on the wheel speeds) plus the calibrated radii in
    # sensors.wheels.params corrected twice, silently: final position error 130 m vs 0.34 m
    from fusecli.calibration.result import Calibration, WheelCalibration, apply_calibration
    from fusecli.config import load_config
    from fusecli.log import SensorLog, Stream
    from fusecli.pipeline import wheel_radius_conflicts

    log = SensorLog({"wheels": Stream(np.arange(3, dtype=np.int64), np.ones((3, 2)),
                                      ("rl", "rr"), "rad/s")})
    calib = Calibration(wheels=WheelCalibration(nominal_radius=0.31,
                                                radius={"rl": 0.3113, "rr": 0.3101}))
    cal_log = apply_calibration(log, calib)
    cfg = load_config(str(REPO / "configs/odometry.yaml"))
    assert wheel_radius_conflicts(cfg, calib, cal_log) == []  # nominal radius: once
    twice = load_config(str(REPO / "configs/odometry.yaml"), overrides=[
        "sensors.wheels.params.radius_left=0.3113", "sensors.wheels.params.radius_right=0.3101"])
    w = wheel_radius_conflicts(twice, calib, cal_log)
    assert len(w) == 1 and "applied twice" in w[0] and "radius_left 0.3113" in w[0]
    assert wheel_radius_conflicts(twice, Calibration(), apply_calibration(log, Calibration())) \
        == []


@pytest.mark.parametrize("has", ["attitude", "position"])
def test_evaluate_ignores_the_filler_of_a_tum_file(tmp_path: Path, has: str) -> None:
    # before: an attitude-only run's trajectory.tum (position 0 0 0 on every row) scored
    # "position RMSE 5.455 m" against walk.truth.csv, trajectory.csv attitude only; a
    # position-only one's identity quaternions were scored as a heading
    from scipy.spatial.transform import Rotation

    n = 30
    t = np.arange(n, dtype=np.int64) * 100_000_000
    q = Rotation.from_euler("xyz", np.column_stack([
        0.1 * np.sin(np.arange(n)), 0.05 * np.ones(n), 0.02 * np.arange(n)])).as_quat()
    q = q[:, [3, 0, 1, 2]]
    p = np.column_stack([np.arange(n), 2.0 * np.arange(n), np.ones(n)]) * 0.5
    names = ("qw", "qx", "qy", "qz") if has == "attitude" else ("px", "py", "pz")
    res = RunResult(t_ns=t, state_names=names, x=q if has == "attitude" else p,
                    std=np.full((n, len(names)), 0.1), quaternion=q if has == "attitude"
                    else None, position=p if has == "position" else None)
    out = tmp_path / "run"
    out.mkdir()
    write_trajectory_csv(res, out / "trajectory.csv")
    write_tum(res, out / "trajectory.tum")
    truth = tmp_path / "truth.csv"
    truth.write_text("t,ori_w,ori_x,ori_y,ori_z,pos_x,pos_y,pos_z\n" + "".join(
        f"{a * 1e-9},{','.join(map(str, qq))},{px + 0.2},{py},{pz}\n"
        for a, qq, (px, py, pz) in zip(t, q, p, strict=True)))
    got = {}
    for f in ("trajectory.csv", "trajectory.tum"):
        r = run_cli(["evaluate", str(out / f), str(truth), "--json"])
        assert r.code == 0, (f, r.err)
        got[f] = json.loads(r.out)
    assert got["trajectory.tum"] == got["trajectory.csv"]
    s = got["trajectory.csv"]
    if has == "attitude":
        assert s["position_rmse_m"] is None and s["attitude_total_deg"] < 1e-6
    else:
        assert s["attitude_total_deg"] is None and s["attitude_heading_deg"] is None
        assert s["position_rmse_m"] == pytest.approx(0.2, rel=1e-9)


def test_evaluate_shifts_enu_origins_into_a_ned_truth(tmp_path: Path) -> None:
    # before: the offset between fuse's ENU origin (first fix) and the truth's was added as
    # (east, north, up) to positions already turned into the NED truth's frame: the vehicle
    # sample scored RMSE 1.636 m against its NED truth, 0.265 m against the ENU one
    from fusecli.models.sensors.gnss import LocalENU

    res = _planar()
    ref = LocalENU(58.4, 15.6, 80.0)
    lat, lon, alt = ref.to_lla(np.array([[3.0, -2.0, 0.0]]))  # fuse's origin: 3 m E, -2 m N
    report = {"enu_reference": {"lat_deg": float(lat[0]), "lon_deg": float(lon[0]),
                                "alt_m": float(alt[0])}, "local_frame": {"axes": "ENU"}}
    out = tmp_path / "run"
    out.mkdir()
    write_trajectory_csv(res, out / "trajectory.csv")
    (out / "report.json").write_text(json.dumps(report))
    p = res.position + np.array([3.0, -2.0, 0.0])  # the truth's positions about its origin
    h = res.x[:, 3]
    rows = {"ENU": (p[:, 0], p[:, 1], h), "NED": (p[:, 1], p[:, 0], np.pi / 2 - h)}
    got = {}
    for frame, (a, b, hf) in rows.items():
        truth = tmp_path / f"truth_{frame}.csv"
        truth.write_text("t,pos_x,pos_y,psi_v,enu_ref_lat,enu_ref_lon,enu_ref_alt\n" + "".join(
            f"{t * 1e-9},{x},{y},{hh},58.4,15.6,80.0\n"
            for t, x, y, hh in zip(res.t_ns, a, b, hf, strict=True)))
        r = run_cli(["evaluate", str(out / "trajectory.csv"), str(truth), "--json",
                     "--truth-frame", frame])
        assert r.code == 0, r.err
        got[frame] = json.loads(r.out)
    for frame in rows:
        assert got[frame]["position_rmse_m"] < 1e-6, frame
        assert got[frame]["attitude_heading_deg"] < 1e-6, frame
