"""Trajectory CSV/TUM writers; the TUM file is read back by evo's own reader."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusecli.evaluate import attitude_errors, score
from fusecli.io.trajectory import read_tum, write_trajectory_csv, write_tum
from fusecli.results import RunResult


def _result(n: int = 50) -> RunResult:
    rng = np.random.default_rng(3)
    q = Rotation.random(n, random_state=4).as_quat()[:, [3, 0, 1, 2]]
    pos = rng.normal(size=(n, 3))
    x = np.column_stack([q, pos])
    t = 1_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    return RunResult(t_ns=t, state_names=("qw", "qx", "qy", "qz", "x", "y", "z"), x=x,
                     std=np.abs(rng.normal(size=x.shape)), quaternion=q, position=pos)


def test_tum_read_by_evo(tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    r = _result()
    path = tmp_path / "trajectory.tum"
    write_tum(r, path)
    traj = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_allclose(traj.timestamps, r.t_ns * 1e-9, atol=1e-9)
    np.testing.assert_allclose(traj.positions_xyz, r.position, rtol=1e-8)
    # evo stores quaternions w x y z: the same body-to-world convention as fuse
    np.testing.assert_allclose(np.abs(np.sum(traj.orientations_quat_wxyz * r.quaternion, axis=1)),
                               1.0, atol=1e-9)
    t, _p, q = read_tum(path)
    np.testing.assert_array_equal(t, r.t_ns)
    np.testing.assert_allclose(q, r.quaternion, atol=1e-11)


def test_trajectory_csv_columns(tmp_path):
    r = _result()
    path = tmp_path / "trajectory.csv"
    write_trajectory_csv(r, path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:8] == ["t", "qw", "qx", "qy", "qz", "x", "y", "z"]
    assert header[8:] == [f"std_{s}" for s in r.state_names]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1:8], r.x)


def test_attitude_error_decomposition():
    # a pure heading error of 10° and a pure tilt error of 5°
    q_ref = Rotation.random(20, random_state=1)
    yaw = Rotation.from_euler("z", 10, degrees=True)
    tilt = Rotation.from_euler("x", 5, degrees=True)
    for err, (tot, head, inc) in ((yaw, (10, 10, 0)), (tilt, (5, 0, 5))):
        q_est = (err * q_ref).as_quat()[:, [3, 0, 1, 2]]
        a = attitude_errors(q_est, q_ref.as_quat()[:, [3, 0, 1, 2]])
        np.testing.assert_allclose(np.degrees(a[0]), tot, atol=1e-9)
        np.testing.assert_allclose(np.degrees(a[1]), head, atol=1e-9)
        np.testing.assert_allclose(np.degrees(a[2]), inc, atol=1e-9)


def test_score_interpolates_truth():
    t = np.arange(100, dtype=np.int64) * 10_000_000
    q = np.tile([1.0, 0, 0, 0], (100, 1))
    pos = np.column_stack([np.arange(100) * 0.1, np.zeros(100), np.zeros(100)])
    offset = np.array([0.0, 0.5, 0.0])
    s = score(t[::3], q[::3], pos[::3] + offset, t[1:], q[1:], pos[1:])
    assert s.attitude_total_deg == pytest.approx(0.0, abs=1e-6)
    assert s.position_rmse_m == pytest.approx(0.5, rel=1e-9)


def test_enu_frame_shift_takes_fuse_positions_into_the_truth_frame(tmp_path):
    """fuse's ENU origin is its first GNSS fix (report.json); a truth with enu_ref_* columns
    has its own: the shift is the first origin expressed in the truth's frame."""
    import json

    from fusecli.evaluate import enu_frame_shift
    from fusecli.models.sensors.gnss import LocalENU

    truth_ref = LocalENU(58.4, 15.6, 80.0)
    e, n, u = 3.0, -4.0, 1.5
    lat, lon, alt = truth_ref.to_lla(np.array([[e, n, u]]))
    (tmp_path / "report.json").write_text(json.dumps(
        {"enu_reference": {"lat_deg": float(lat[0]), "lon_deg": float(lon[0]),
                           "alt_m": float(alt[0])}}))
    cols = {"enu_ref_lat": np.array([58.4]), "enu_ref_lon": np.array([15.6]),
            "enu_ref_alt": np.array([80.0])}
    shift = enu_frame_shift(tmp_path / "trajectory.csv", cols)
    np.testing.assert_allclose(shift, [e, n, u], atol=1e-6)
    assert enu_frame_shift(tmp_path / "trajectory.csv", {}) is None
    (tmp_path / "report.json").write_text("{}")
    assert enu_frame_shift(tmp_path / "trajectory.csv", cols) is None
