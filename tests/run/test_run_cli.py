"""``fuse run`` end to end on the shipped sample log: outputs, accuracy, pipelines, failures."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.helpers import run_cli

FUSE = [sys.executable, "-m", "fusecli"]


@pytest.fixture(scope="module")
def ahrs_out(tmp_path_factory, ):
    from tests.conftest import REPO

    out = tmp_path_factory.mktemp("ahrs")
    r = run_cli(["run", str(REPO / "configs/ahrs.yaml"), str(REPO / "sample_logs/phone.csv"),
                 "-o", str(out), "--no-rerun", "--quiet"])
    assert r.code == 0, r.err
    return out


def test_outputs_written(ahrs_out):
    assert {p.name for p in ahrs_out.iterdir()} == {"trajectory.csv", "trajectory.tum",
                                                     "report.json", "manifest.json",
                                                     "trajectory.mcap"}
    report = json.loads((ahrs_out / "report.json").read_text())
    assert report["model"] == "attitude" and report["filter"]["smoother"] == "rts"
    assert report["sensors"]["acc"]["updates"] == 6000
    assert report["sensors"]["mag"]["rejected"] > 0  # the simulated disturbance is gated out
    assert len(report["rest_intervals_s"]) >= 1


def test_accuracy_on_simulated_sample(ahrs_out, repo):
    r = run_cli(["evaluate", str(ahrs_out / "trajectory.csv"),
                 str(repo / "sample_logs/phone.truth.csv"), "--json"])
    assert r.code == 0, r.err
    s = json.loads(r.out)
    # bounds as tests/run/test_configs.py (attitude defaults chosen on real data, issue 10)
    assert s["attitude_total_deg"] < 2.7 and s["attitude_inclination_deg"] < 2.3


def test_quaternion_std_columns_are_consistent(ahrs_out):
    data = np.genfromtxt(ahrs_out / "trajectory.csv", delimiter=",", names=True)
    q = np.column_stack([data[c] for c in ("qw", "qx", "qy", "qz")])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert np.all(data["std_heading"] > 0) and np.all(np.isfinite(data["std_qx"]))


def test_stdin_to_stdout_pipeline(repo):
    cmd = (f"cat {repo / 'sample_logs/phone.csv'} | {' '.join(FUSE)} run "
           f"{repo / 'configs/imu.yaml'} - -o - --quiet | head -3")
    proc = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 3 and lines[0].startswith("t,qw,qx,qy,qz,bgx")


def test_print_config_resolves_overrides(repo):
    r = run_cli(["run", str(repo / "configs/ahrs.yaml"), "--print-config",
                 "--set", "filter.smoother=none", "--set", "output.rate=10"])
    assert r.code == 0
    assert "smoother: none" in r.out and "rate: 10" in r.out


def test_failed_run_keeps_previous_outputs(tmp_path, repo):
    out = tmp_path / "out"
    r = run_cli(["run", str(repo / "configs/imu.yaml"), str(repo / "sample_logs/phone.csv"),
                 "-o", str(out), "--no-rerun", "-q"])
    assert r.code == 0, r.err
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = tmp_path / "bad.csv"
    bad.write_text("t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n0,0,0,9.8,0,0,0\n0.01,0,0,x,0,0,0\n")
    r = run_cli(["run", str(repo / "configs/imu.yaml"), str(bad), "-o", str(out), "--no-rerun"])
    assert r.code == 2 and "bad.csv:3" in r.err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_output_rate_decimates(tmp_path, repo):
    out = tmp_path / "o"
    r = run_cli(["run", str(repo / "configs/imu.yaml"), str(repo / "sample_logs/phone.csv"),
                 "-o", str(out), "--no-rerun", "-q", "--set", "output.rate=10"])
    assert r.code == 0, r.err
    t = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)["t"]
    assert 590 <= t.size <= 601
    assert np.median(np.diff(t)) == pytest.approx(0.1, abs=1e-6)


@pytest.mark.parametrize(("override", "match"), [
    ("sensors.speed.role=input", "input 'speed' reads stream 'speed'"),
    ("model.params.gyro_nosie=0.1", "did you mean 'gyro_noise'"),
    ("filter.type=particle", "valid choices: ekf, ukf, pf"),
])
def test_config_errors(override, match, repo):
    r = run_cli(["run", str(repo / "configs/imu.yaml"), str(repo / "sample_logs/phone.csv"),
                 "-o", "-", "--set", override])
    assert r.code == 2 and match in r.err, r.err


def test_missing_measurement_stream_is_skipped_with_a_warning(tmp_path, repo):
    # vehicle.yaml names a gyro; a log without one runs on wheels + GNSS and says so
    from fusecli.io import read_log
    from fusecli.io.csv_writer import write_canonical_csv

    log = read_log([repo / "sample_logs/car.csv"])
    del log.streams["gyr"]
    path = tmp_path / "nogyro.csv"
    write_canonical_csv(log, path)
    out = tmp_path / "o"
    r = run_cli(["run", str(repo / "configs/vehicle.yaml"), str(path), "-o", str(out),
                 "--no-rerun", "--set", "filter.smoother=none"])
    assert r.code == 0, r.err
    report = json.loads((out / "report.json").read_text())
    assert set(report["sensors"]) == {"wheels", "gnss"}
    assert any("no stream 'gyr'" in w for w in report["warnings"])


def test_ned_output_frame(tmp_path, repo):
    from scipy.spatial.transform import Rotation

    outs = {}
    for frame in ("ENU", "NED"):
        out = tmp_path / frame
        r = run_cli(["run", str(repo / "configs/imu.yaml"), str(repo / "sample_logs/phone.csv"),
                     "-o", str(out), "--no-rerun", "-q", "--set", f"output.frame={frame}"])
        assert r.code == 0, r.err
        outs[frame] = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    q = {f: np.column_stack([d[c] for c in ("qw", "qx", "qy", "qz")]) for f, d in outs.items()}
    r_enu = Rotation.from_quat(q["ENU"][:, [1, 2, 3, 0]])
    r_ned = Rotation.from_quat(q["NED"][:, [1, 2, 3, 0]])
    # the body's up axis is ENU +z and NED −z; its forward axis swaps east/north
    up_enu = r_enu.apply([0, 0, 1.0])
    up_ned = r_ned.apply([0, 0, 1.0])
    np.testing.assert_allclose(up_ned, up_enu[:, [1, 0, 2]] * [1, 1, -1], atol=1e-9)


def test_calibrate_pipe_into_run(tmp_path, repo, shared_data):
    log = shared_data / "sfapp/rotation.txt"
    out = tmp_path / "o"
    cmd = (f"{' '.join(FUSE)} calibrate {log} -o - | {' '.join(FUSE)} run "
           f"{repo / 'configs/ahrs.yaml'} {log} --calibration - -o {out} --no-rerun -q")
    proc = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["calibration"]["gyr"]["offset"] != [0.0, 0.0, 0.0]
    assert "mag" in report["calibration"]


def test_inline_calibration(tmp_path, repo):
    # a gyro offset given inline in the config is subtracted before the filter runs
    cfg = tmp_path / "c.yaml"
    cfg.write_text((repo / "configs/imu.yaml").read_text()
                   + "calibration:\n  gyr: {offset: [0.01, -0.02, 0.03]}\n")
    out = tmp_path / "o"
    r = run_cli(["run", str(cfg), str(repo / "sample_logs/phone.csv"), "-o", str(out), "-q"])
    assert r.code == 0, r.err
    report = json.loads((out / "report.json").read_text())
    np.testing.assert_allclose(report["calibration"]["gyr"]["offset"], [0.01, -0.02, 0.03])
    bad = tmp_path / "bad.yaml"
    bad.write_text((repo / "configs/imu.yaml").read_text()
                   + "calibration:\n  mag: {hard_iron: [1, 2]}\n")
    r = run_cli(["run", str(bad), str(repo / "sample_logs/phone.csv"), "-o", str(out), "-q"])
    assert r.code == 2 and "hard_iron" in r.err
