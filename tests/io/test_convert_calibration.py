"""``fuse convert --calibration``: calibrated signals out, every part of the calibration applied."""

from __future__ import annotations

import numpy as np
import pandas as pd
import yaml

from fusecli.io import read_log
from tests.conftest import REPO
from tests.helpers import run_cli


def _spread(m: np.ndarray) -> float:
    n = np.linalg.norm(m, axis=1)
    return float(n.std() / n.mean())


def test_calibrate_pipe_convert_gives_the_reported_mag_spread(shared_data, tmp_path):
    """``fuse calibrate | fuse convert --calibration -``: the written magnetometer's norm spread
    is the one ``fuse calibrate`` reports for the model it applies (``nonlinear`` when kept)."""
    log = str(shared_data / "mag_sphere" / "full_sphere")
    mapping = str(REPO / "configs/inputs/mag_sphere.yaml")
    cal = run_cli(["calibrate", log, "-i", mapping, "-o", "-"])
    assert cal.code == 0, cal.err
    doc = yaml.safe_load(cal.out)
    assert "nonlinear" in doc["mag"], "the full-sphere log is the nonlinear section's case"
    reported = doc["mag"]["nonlinear"]["spread_after"]
    linear = doc["mag"]["quality"]["spread_after"]
    out = tmp_path / "calibrated.csv"
    r = run_cli(["convert", log, "-i", mapping, "--calibration", "-", "-o", str(out)],
                stdin=cal.out.encode())
    assert r.code == 0, r.err
    d = pd.read_csv(out)
    mag = d[["mag_x", "mag_y", "mag_z"]].dropna().to_numpy()
    raw = read_log([log], mapping)["mag"].values
    assert len(mag) == len(raw)
    assert abs(_spread(raw) - doc["mag"]["quality"]["spread_before"]) < 1e-8
    assert abs(_spread(mag) - reported) < 1e-8 * reported + 1e-11
    assert abs(reported - linear) > 1e-4  # the nonlinear part made a difference that counts


def test_every_part_of_a_calibration_is_applied_csv_and_mcap(tmp_path):
    """Offset/sensitivity/misalignment, a gyro bias track, mag nonlinear, wheel radii: the
    converted values equal the documented formulas computed here."""
    rng = np.random.default_rng(3)
    n = 50
    t = np.arange(n) * 0.01
    acc, gyr = rng.normal(0, 3, (n, 3)), rng.normal(0, 1, (n, 3))
    mag, wheels = rng.normal(0, 40, (n, 3)), rng.uniform(5, 10, (n, 2))
    cols = {"t": t}
    for s, v in (("acc", acc), ("gyr", gyr), ("mag", mag)):
        cols.update({f"{s}_{c}": v[:, i] for i, c in enumerate("xyz")})
    cols.update({"wheel_rl": wheels[:, 0], "wheel_rr": wheels[:, 1]})
    log = tmp_path / "log.csv"
    pd.DataFrame(cols).to_csv(log, index=False)
    M = [[1.0, 0.01, -0.02], [0.0, 1.0, 0.03], [0.0, 0.0, 1.0]]
    S = [[1.1, 0.02, 0.0], [0.02, 0.9, 0.0], [0.0, 0.0, 1.0]]
    calib = {
        "fuse_calibration": 1,
        "acc": {"offset": [0.1, -0.2, 0.3], "sensitivity": [1.01, 0.99, 1.02],
                "misalignment": M},
        "gyr": {"offset": [0.0, 0.0, 0.0],
                "bias_track": {"t_s": [0.0, 0.49], "offset": [[0.01, 0, 0], [0.03, 0, -0.01]]}},
        "mag": {"hard_iron": [1.0, 2.0, 3.0], "soft_iron": np.eye(3).tolist(),
                "field_magnitude": 50.0,
                "nonlinear": {"hard_iron": [1.5, 2.5, 3.5], "soft_iron": S,
                              "k2": [0.01, 0.0, -0.01], "k3": [0.005, 0.002, 0.0],
                              "scale": 50.0}},
        "wheels": {"nominal_radius": 0.31, "radius": {"rl": 0.32, "rr": 0.30}},
    }
    cpath = tmp_path / "calib.yaml"
    cpath.write_text(yaml.safe_dump(calib))
    b = np.column_stack([np.interp(t, [0, 0.49], [0.01, 0.03]), np.zeros(n),
                         np.interp(t, [0, 0.49], [0.0, -0.01])])
    d = (mag - [1.5, 2.5, 3.5]) / 50.0
    want = {"acc": ((acc - [0.1, -0.2, 0.3]) * [1.01, 0.99, 1.02]) @ np.array(M).T,
            "gyr": gyr - b,
            "mag": (50.0 * (d + [0.01, 0.0, -0.01] * d**2 + [0.005, 0.002, 0.0] * d**3))
            @ np.array(S).T,
            "wheels": wheels * [0.32 / 0.31, 0.30 / 0.31]}
    for suffix in ("csv", "mcap"):
        out = tmp_path / f"calibrated.{suffix}"
        r = run_cli(["convert", str(log), "--calibration", str(cpath), "-o", str(out)])
        assert r.code == 0, r.err
        assert "calibrated gyr, acc, mag, wheels" in r.err
        got = read_log([str(out)])
        for name, values in want.items():
            np.testing.assert_allclose(got[name].values, values, rtol=1e-9, atol=1e-9,
                                       err_msg=f"{name} ({suffix})")


def test_a_bad_calibration_fails_before_reading_with_exit_2(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n0.01,0,0,9.8\n")
    bad = tmp_path / "calib.yaml"
    bad.write_text("fuse_calibration: 1\nacc:\n  sensitivity: [1, 0, 1]\n")
    r = run_cli(["convert", str(log), "--calibration", str(bad), "-o", str(tmp_path / "o.csv")])
    assert r.code == 2 and "sensitivity" in r.err and "Traceback" not in r.err
    assert not (tmp_path / "o.csv").exists()
    r = run_cli(["convert", "-", "--calibration", "-", "-o", str(tmp_path / "o.csv")])
    assert r.code == 2 and "stdin" in r.err
