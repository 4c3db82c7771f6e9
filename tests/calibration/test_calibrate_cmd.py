"""`fuse calibrate` end to end, the YAML document round trip and apply_calibration."""

from __future__ import annotations

import io

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fusecli.calibration.result import (
    Calibration,
    InertialCalibration,
    MagCalibration,
    WheelCalibration,
    apply_calibration,
    dump_calibration,
    from_ellipsoid,
    load_calibration,
)
from fusecli.cli.calibrate_cmd import command
from fusecli.errors import ConfigError
from fusecli.log import SensorLog, make_stream
from tests.calibration._data import data_path


def test_yaml_round_trip_and_apply() -> None:
    W = np.array([[1.1, 0.02, 0.0], [0.02, 0.9, 0.01], [0.0, 0.01, 1.0]])
    off, s, mis = from_ellipsoid(np.array([0.1, -0.2, 0.3]), W)
    assert np.allclose(mis * s[None, :], W) and np.allclose(np.diag(mis), 1)
    c = Calibration(
        gyr=InertialCalibration(
            offset=np.array([0.01, 0.0, -0.01]),
            bias_track_t_s=np.array([0.0, 10.0]),
            bias_track=np.array([[0.0, 0, 0], [0.1, 0, 0]]),
        ),
        acc=InertialCalibration(off, s, mis),
        mag=MagCalibration(np.array([5.0, 0, 0]), 2 * np.eye(3), 50.0),
        wheels=WheelCalibration(0.31, {"rl": 0.32, "rr": 0.31}),
        not_calibrated={"x": "why"},
    )
    back = load_calibration(io.StringIO(dump_calibration(c)))
    assert np.allclose(back.acc.misalignment, mis) and back.not_calibrated == {"x": "why"}
    t = np.arange(0, 11) * 1_000_000_000
    log = SensorLog()
    log.add("gyr", make_stream("gyr", t, np.zeros((11, 3)), "xyz", "rad/s"))
    log.add("acc", make_stream("acc", t, np.tile([0.1, -0.2, 10.3], (11, 1)), "xyz", "m/s^2"))
    log.add("mag", make_stream("mag", t, np.tile([6.0, 0, 0], (11, 1)), "xyz", "uT"))
    log.add("wheels", make_stream("wheels", t, np.ones((11, 2)), ("rl", "rr"), "rad/s"))
    out = apply_calibration(log, back)
    assert np.allclose(out["gyr"].values[:, 0], -0.01 * np.arange(11))  # track: 0 → 0.1 at 10 s
    assert np.allclose(out["acc"].values[0], W @ np.array([0.0, 0.0, 10.0]))
    assert np.allclose(out["mag"].values[0], [2.0, 0, 0])
    assert np.allclose(out["wheels"].values[0], [0.32 / 0.31, 1.0])
    assert log["gyr"].values[0, 0] == 0.0  # input untouched


def test_load_errors_name_the_key(tmp_path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("fuse_calibration: 1\nmag: {hard_iron: [1, 2]}\n")
    with pytest.raises(ConfigError, match=r"mag\.hard_iron"):
        load_calibration(p)
    p.write_text("a: [1\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_calibration(p)
    with pytest.raises(ConfigError, match="not a fuse calibration"):
        load_calibration(io.StringIO("x: 1\n"))


def test_cli_sfapp_rotation_to_stdout() -> None:
    log = data_path("sfapp", "rotation.txt")
    r = CliRunner().invoke(command, [str(log), "-o", "-"])
    assert r.exit_code == 0, r.output
    doc = yaml.safe_load(r.stdout)
    assert doc["fuse_calibration"] == 1 and len(doc["gyr"]["offset"]) == 3
    assert "single rest" in doc["not_calibrated"]["acc"]
    assert doc["mag"]["quality"]["spread_after"] < doc["mag"]["quality"]["spread_before"]


def test_cli_audi_writes_file_atomically(tmp_path) -> None:
    log = data_path("audi_odometry", "drive1.csv")
    cfg = tmp_path / "car.yaml"
    cfg.write_text("calibrate:\n  vehicle: {track: 1.62, nominal_radius: 0.31}\n")
    out = tmp_path / "calib.yaml"
    r = CliRunner().invoke(
        command,
        [str(log), "-i", "configs/inputs/audi_odometry.yaml", "--config", str(cfg), "-o", str(out)],
    )
    assert r.exit_code == 0, r.output
    c = load_calibration(out)
    assert c.wheels is not None and set(c.wheels.radius) == {"rl", "rr"}
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []


def test_cli_mag_sphere_and_stdin(tmp_path) -> None:
    folder = data_path("mag_sphere", "full_sphere")
    r = CliRunner().invoke(command, [str(folder), "-i", "configs/inputs/mag_sphere.yaml"])
    assert r.exit_code == 0, r.output
    doc = yaml.safe_load(r.stdout)
    assert doc["mag"]["quality"]["spread_after"] < 0.0047
    sf = data_path("sfapp", "calibration.txt").read_bytes()
    r = CliRunner().invoke(command, ["-"], input=sf)
    assert r.exit_code == 0, r.output
    doc = yaml.safe_load(r.stdout)
    assert "mag" in doc["not_calibrated"] and "gyr" in doc
