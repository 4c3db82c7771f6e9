"""Heading everywhere (issue 12, item 1): trajectory.csv, trajectory.tum (read by evo), the
Rerun recording (read back) and ``fuse evaluate`` agree on the planar heading."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusecli.heading import (
    course,
    heading_column,
    quaternion_yaw,
    roll_pitch_yaw,
    state_orientation,
    wrap_angle,
    yaw_quaternion,
)
from tests.conftest import REPO
from tests.helpers import run_cli

CAR_TRUTH = REPO / "sample_logs" / "car.truth.csv"


def _wxyz(r: Rotation) -> np.ndarray:
    return r.as_quat()[:, [3, 0, 1, 2]]


# ------------------------------------------------------------------------------ conventions


def test_yaw_quaternion_is_scipy_rotation_about_z():
    psi = np.linspace(-7.0, 7.0, 29)
    q = yaw_quaternion(psi)
    ref = _wxyz(Rotation.from_euler("z", psi[:, None]))
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(quaternion_yaw(q), wrap_angle(psi), atol=1e-12)
    # body x axis (forward) points along the heading, counter-clockwise from east
    fwd = Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(fwd[:, :2], np.column_stack([np.cos(psi), np.sin(psi)]),
                               atol=1e-12)


def test_yaw_and_rpy_of_3d_quaternions():
    e = np.array([[0.1, -0.2, 2.5], [-0.3, 0.4, -1.0], [0.0, 0.0, 3.0]])
    q = _wxyz(Rotation.from_euler("xyz", e))
    np.testing.assert_allclose(quaternion_yaw(q), e[:, 2], atol=1e-12)
    np.testing.assert_allclose(roll_pitch_yaw(q), e, atol=1e-12)


def test_state_orientation_of_each_planar_kind():
    psi = np.array([0.0, 1.0, -2.0, 3.0])
    for name in ("h", "psi"):
        q = state_orientation({"px": psi * 0, name: psi})
        np.testing.assert_allclose(q, yaw_quaternion(psi))
    # the course of a velocity state, held while (nearly) at rest
    vx, vy = np.array([0.0, 1.0, 0.0, 0.01, -2.0]), np.array([0.0, 1.0, 3.0, 0.0, 0.0])
    np.testing.assert_allclose(course(vx, vy), [np.pi / 4, np.pi / 4, np.pi / 2, np.pi / 2,
                                                np.pi])
    # Euler states: the full attitude R_z R_y R_x
    e = np.array([[0.1, -0.2, 2.5], [0.3, 0.1, -1.0]])
    q = state_orientation({"phi": e[:, 0], "theta": e[:, 1], "psi": e[:, 2]})
    np.testing.assert_allclose(np.abs(np.sum(q * _wxyz(Rotation.from_euler("xyz", e)), 1)), 1.0)
    assert state_orientation({"px": psi, "py": psi}) is None


def test_heading_columns_of_truth_files():
    col = np.zeros(3)
    assert heading_column({"t": col, "pos_x": col, "psi_v": col, "yaw_rate_v": col})[1] == "psi_v"
    assert heading_column({"ct_v": col, "ct_h": col, "ct_omega": col})[1] == "ct_h"
    assert heading_column({"std_h": col, "h": col})[1] == "h"
    assert heading_column({"std_h": col, "psi_dot": col}) is None


# ------------------------------------------------------------------------------ vehicle run


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """configs/vehicle.yaml on the car sample (the simulated car's geometry and GNSS without
    latency, as in test_configs), with its recording."""
    out = tmp_path_factory.mktemp("vehicle") / "out"
    r = run_cli(["run", str(REPO / "configs" / "vehicle.yaml"),
                 str(REPO / "sample_logs" / "car.csv"), "-o", str(out), "-q",
                 "--set", "sensors.gnss.params.latency=0",
                 "--set", "sensors.wheels.params.track_front=1.62"])
    assert r.code == 0, r.err
    return out


def _csv(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True)


def test_tum_rows_carry_the_yaw(vehicle: Path):
    csv = _csv(vehicle / "trajectory.csv")
    tum = np.loadtxt(vehicle / "trajectory.tum", comments="#")
    np.testing.assert_allclose(tum[:, 0], csv["t"], atol=1e-9)
    np.testing.assert_array_equal(tum[:, 4:6], 0.0)  # qx qy: no tilt
    q = tum[:, [7, 4, 5, 6]]
    np.testing.assert_allclose(q, yaw_quaternion(csv["h"]), atol=1e-11)
    assert np.ptp(np.unwrap(quaternion_yaw(q))) > np.pi / 2  # the car turns


def test_recording_body_turns_with_the_heading(vehicle: Path):
    from tests.io.test_rerun_writer import Rec

    csv = _csv(vehicle / "trajectory.csv")
    rec = Rec(vehicle / "recording.rrd")
    xyzw = rec.values("/world/body", "Transform3D:quaternion")
    assert xyzw.shape == (csv.size, 4)
    np.testing.assert_allclose(xyzw, yaw_quaternion(csv["h"])[:, [1, 2, 3, 0]], atol=1e-6)
    p = rec.values("/world/body", "Transform3D:translation")
    np.testing.assert_allclose(p[:, :2], np.column_stack([csv["px"], csv["py"]]), atol=1e-4)
    # a heading state exists: no second yaw series
    assert "/estimate/attitude" not in rec.entities


def _evaluate(*args: str) -> dict:
    r = run_cli(["evaluate", *args, "--json"])
    assert r.code == 0, r.err
    return json.loads(r.out)


def test_evaluate_scores_planar_heading(vehicle: Path):
    truth = _csv(CAR_TRUTH)
    csv = _csv(vehicle / "trajectory.csv")
    ref = np.interp(csv["t"], truth["t"], truth["psi_v"])
    expected = np.degrees(np.sqrt(np.mean(wrap_angle(csv["h"] - ref) ** 2)))
    for name in ("trajectory.csv", "trajectory.tum"):
        s = _evaluate(str(vehicle / name), str(CAR_TRUTH))
        assert s["heading_only"] and s["attitude_total_deg"] is None
        assert s["attitude_heading_deg"] == pytest.approx(expected, rel=1e-6), name
        assert s["attitude_heading_deg"] < 0.2  # measured 0.07°
        assert s["position_rmse_m"] < 1.5
    text = run_cli(["evaluate", str(vehicle / "trajectory.tum"), str(CAR_TRUTH)]).out
    assert "heading RMS: " in text and "planar" in text


def test_evo_ape_angle_agrees_with_evaluate(vehicle: Path):
    """evo's APE rotation angle on trajectory.tum equals fuse evaluate's heading RMS.

    Tolerance 1e-6 (relative; measured 6e-15): the estimate's stamps are the truth's (both
    100 Hz on the same grid), so evo's nearest-stamp association and fuse's interpolation use
    the same truth rows, and both read the same 12-digit TUM file; what differs is only the
    arithmetic — evo takes arccos((tr R − 1)/2) of the relative rotation, whose precision near
    a zero angle is ~1e-8 rad for a single sample (the RMS, 3.5e-3 rad, is dominated by the
    larger errors, where arccos is accurate), fuse 2·atan(|z|/w) of the error quaternion.
    """
    file_interface = pytest.importorskip("evo.tools.file_interface")
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    truth = _csv(CAR_TRUTH)
    ref = PoseTrajectory3D(
        positions_xyz=np.column_stack([truth["pos_x"], truth["pos_y"], truth["pos_z"]]),
        orientations_quat_wxyz=yaw_quaternion(truth["psi_v"]), timestamps=truth["t"])
    est = file_interface.read_tum_trajectory_file(str(vehicle / "trajectory.tum"))
    ref, est = sync.associate_trajectories(ref, est, max_diff=1e-4)
    assert est.num_poses == _csv(vehicle / "trajectory.csv").size
    ape = metrics.APE(metrics.PoseRelation.rotation_angle_deg)
    ape.process_data((ref, est))
    evo_rmse = ape.get_statistic(metrics.StatisticsType.rmse)
    s = _evaluate(str(vehicle / "trajectory.tum"), str(CAR_TRUTH))
    assert s["attitude_samples"] == est.num_poses
    assert evo_rmse == pytest.approx(s["attitude_heading_deg"], rel=1e-6)


# ------------------------------------------------------------------------------ --align-heading


def _write_csv(path: Path, t: np.ndarray, q: np.ndarray) -> str:
    data = np.column_stack([t, q])
    np.savetxt(path, data, delimiter=",", header="t,qw,qx,qy,qz", comments="", fmt="%.12g")
    return str(path)


def test_align_heading_removes_one_constant_yaw(tmp_path: Path):
    rng = np.random.default_rng(7)
    t = np.arange(400) * 0.01
    truth = Rotation.from_euler("xyz", np.column_stack([
        0.3 * np.sin(t), 0.2 * np.cos(2 * t), 2.0 * t]))
    noise = Rotation.from_rotvec(rng.normal(scale=np.radians(0.5), size=(t.size, 3)))
    offset = Rotation.from_euler("z", 170.5, degrees=True)  # a 6-D run's arbitrary heading
    est = offset * noise * truth
    a = _write_csv(tmp_path / "est.csv", t, _wxyz(est))
    b = _write_csv(tmp_path / "truth.csv", t, _wxyz(truth))
    plain = _evaluate(a, b)
    assert plain["attitude_heading_deg"] > 150 and plain["heading_offset_deg"] is None
    s = _evaluate(a, b, "--align-heading")
    assert s["heading_offset_deg"] == pytest.approx(-170.5, abs=0.1)
    assert s["attitude_heading_deg"] < 1.0
    # the inclination does not depend on a rotation about the vertical
    assert s["attitude_inclination_deg"] == pytest.approx(plain["attitude_inclination_deg"])
    text = run_cli(["evaluate", a, b, "--align-heading"]).out
    assert "after removing a constant heading offset of -170." in text


def test_align_heading_on_a_planar_map_frame(tmp_path: Path):
    # a planar trajectory in a map frame turned by 40°: --align-heading takes the offset out
    t = np.arange(200) * 0.1
    psi = 0.5 * np.sin(0.3 * t)
    path = tmp_path / "est.csv"
    np.savetxt(path, np.column_stack([t, psi + np.radians(40.0)]), delimiter=",",
               header="t,psi", comments="", fmt="%.12g")
    ref = tmp_path / "truth.csv"
    np.savetxt(ref, np.column_stack([t, psi]), delimiter=",", header="t,psi_v", comments="",
               fmt="%.12g")
    assert _evaluate(str(path), str(ref))["attitude_heading_deg"] == pytest.approx(40.0)
    s = _evaluate(str(path), str(ref), "--align-heading")
    assert s["heading_only"] and s["attitude_heading_deg"] < 1e-6
    assert s["heading_offset_deg"] == pytest.approx(-40.0)


def test_align_turns_orientations_with_positions(tmp_path: Path):
    # dead reckoning in its own start frame, 30° off the truth's: --align fixes both
    t = np.arange(300) * 0.1
    psi = 0.2 * t
    pos = np.column_stack([np.cos(psi) * 20, np.sin(psi) * 20, np.zeros_like(t)])
    rot = Rotation.from_euler("z", -30, degrees=True)
    est = tmp_path / "est.csv"
    np.savetxt(est, np.column_stack([t, rot.apply(pos)[:, :2], psi - np.radians(30)]),
               delimiter=",", header="t,px,py,psi", comments="", fmt="%.12g")
    ref = tmp_path / "truth.csv"
    np.savetxt(ref, np.column_stack([t, pos, psi]), delimiter=",",
               header="t,pos_x,pos_y,pos_z,psi_v", comments="", fmt="%.12g")
    assert _evaluate(str(est), str(ref))["attitude_heading_deg"] == pytest.approx(30.0)
    s = _evaluate(str(est), str(ref), "--align")
    assert s["attitude_heading_deg"] < 1e-6 and s["position_rmse_m"] < 1e-6
