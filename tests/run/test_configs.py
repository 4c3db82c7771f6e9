"""Every shipped config runs on a sample log, and its result is scored against the truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO
from tests.helpers import run_cli

# configs for a shared real log (no simulated sample): tested below on that log
SHARED_CONFIGS = ("robot.yaml", "car_ins.yaml")
CONFIGS = sorted(p.name for p in (REPO / "configs").glob("*.yaml")
                 if not p.name.startswith("calibrate_") and p.name not in SHARED_CONFIGS)
# config → (sample log, evaluate options, bounds on the score)
CASES = {
    # The attitude defaults are chosen on real recordings with optical truth (issue 10); this
    # simulated phone has a gyro without scale errors whose samples are held over the interval
    # before them, so it now scores 2.41° / 2.05° (1.37° / 1.10° with the defaults tuned on it).
    "ahrs.yaml": ("phone.csv", [], {"attitude_total_deg": 2.7}),
    # 6-D (no magnetometer): the heading is arbitrary (170.5° off) until --align-heading
    "imu.yaml": ("phone.csv", ["--align-heading"], {"attitude_inclination_deg": 2.3,
                                                     "attitude_heading_deg": 1.0}),
    "rigid_body.yaml": ("phone.csv", [], {"attitude_inclination_deg": 12.0}),
    # planar models: heading RMS against the truth's (measured 26.9°, 0.20°, 1.53°, 7.71°)
    "odometry.yaml": ("car.csv", ["--align"], {"position_rmse_m": 60.0,
                                               "attitude_heading_deg": 35.0}),
    # the simulated car has no GNSS latency and front track = rear track (1.62 m): measured
    # 0.19 m, 0.07° (rear wheels only, vehicle_ct: 0.66 m, 0.20°)
    "vehicle.yaml": ("car.csv", [], {"position_rmse_m": 0.4,  # in the truth's ENU frame
                                     "attitude_heading_deg": 0.2},
                     ["--set", "sensors.gnss.params.latency=0",
                      "--set", "sensors.wheels.params.track_front=1.62"]),
    "tracking_cv.yaml": ("target.csv", [], {"position_rmse_m": 1.5,  # course of vx vy
                                            "attitude_heading_deg": 3.0}),
    "tracking_ct.yaml": ("target.csv", [], {"position_rmse_m": 1.5,
                                            "attitude_heading_deg": 10.0}),
    "sfapp_ahrs.yaml": ("phone_sfapp.txt", [], {"attitude_total_deg": 3.0}),
}


def test_every_config_has_a_case():
    assert set(CONFIGS) <= set(CASES), set(CONFIGS) - set(CASES)
    shipped = {p.name for p in (REPO / "configs").glob("*.yaml")}
    assert set(SHARED_CONFIGS) <= shipped


def _sfapp_copy(tmp: Path) -> Path:
    """The phone sample rewritten in the Sensor Fusion app's format (t_ms TAG values)."""
    from fusecli.io import read_log

    log = read_log([REPO / "sample_logs" / "phone.csv"])
    lines = []
    for name, tag in (("acc", "ACC"), ("gyr", "GYR"), ("mag", "MAG")):
        s = log[name]
        for t, v in zip(s.t_ns, s.values, strict=True):
            lines.append((int(t), f"{t / 1e6:.3f}\t{tag}\t" + "\t".join(f"{x:.6f}" for x in v)))
    lines.sort(key=lambda item: (item[0] // 7_000_000, item[1]))  # app order: roughly by time
    out = tmp / "phone_sfapp.txt"
    out.write_text("\n".join(text for _, text in lines) + "\n")
    return out


@pytest.mark.parametrize("config", CONFIGS)
def test_config_runs_on_sample(config, tmp_path):
    sample, eval_opts, bounds, *run_opts = CASES[config]
    log = _sfapp_copy(tmp_path) if sample.endswith(".txt") else REPO / "sample_logs" / sample
    truth = REPO / "sample_logs" / sample.replace("_sfapp.txt", ".csv").replace(
        ".csv", ".truth.csv")
    out = tmp_path / "out"
    r = run_cli(["run", str(REPO / "configs" / config), str(log), "-o", str(out), "--no-rerun",
                 "-q", *(run_opts[0] if run_opts else [])])
    assert r.code == 0, r.err
    report = json.loads((out / "report.json").read_text())
    assert report["samples"] > 100
    data = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert np.all(np.isfinite([data[n] for n in data.dtype.names if not n.startswith("std_")]))
    r = run_cli(["evaluate", str(out / "trajectory.csv"), str(truth), "--json", *eval_opts])
    assert r.code == 0, r.err
    score = json.loads(r.out)
    for key, bound in bounds.items():
        assert score[key] is not None and score[key] < bound, (config, key, score[key])


# ---------------------------------------------------------------- configs on shared real logs


def test_robot_on_the_husky_log(shared_data, tmp_path):
    """robot.yaml on the Husky MCAP (no truth): the GNSS residuals with the fixes' own
    covariance as R are χ²-like (measured NIS mean 2.90, 27 of 989 rejected), the odometry's
    turn-rate scale is learnt (kw 0.75: skid steering) and the fused drive's end-to-start
    vector agrees with the GNSS's (13.5 m apart) to 4.5 m; without the mapping's axes the
    gyro z axis is refused as horizontal."""
    from fusecli.config import load_config
    from fusecli.io import read_log
    from fusecli.pipeline import run

    mapping = REPO / "configs" / "inputs" / "husky.yaml"
    log = read_log([shared_data / "husky_mcap"], mapping)
    res = run(load_config(REPO / "configs" / "robot.yaml"), log)
    g = res.report["sensors"]["gnss"]
    assert 1.5 < g["nis_mean_accepted"] < 3.5 and g["rejected_fraction"] < 0.05, g
    assert res.report["message_covariance"]["gnss"]["fixes"] == 989
    assert 0.6 < res.column("kw")[-1] < 0.9 and 0.95 < res.column("kv")[-1] < 1.1
    tg, pg = res.gnss_enu
    closure_gnss = pg[-5:, :2].mean(axis=0) - pg[:5, :2].mean(axis=0)
    est = np.column_stack([np.interp(tg, res.t_ns, res.position[:, j]) for j in (0, 1)])
    closure = est[-5:].mean(axis=0) - est[:5].mean(axis=0)
    assert np.linalg.norm(closure - closure_gnss) < 6.0
    bad = run_cli(["run", str(REPO / "configs" / "robot.yaml"), str(shared_data / "husky_mcap"),
                   "-o", str(tmp_path / "bad"), "--no-rerun", "-q"])
    assert bad.code == 2 and "gyr z is horizontal in this log" in bad.err, bad.err
    assert "gravity on +y" in bad.err


@pytest.mark.parametrize(("start", "driven_m", "bound"), [(240.0, 498.4, 0.02),
                                                      (300.0, 755.4, 0.04)])
def test_car_ins_outage_on_the_highway_log(shared_data, start, driven_m, bound):
    """car_ins.yaml with GNSS withheld for 30 s: the forward filter ends the outage within
    `bound` of the distance driven (measured 1.8 m = 0.4 % from 240 s, 20.5 m = 2.7 % from
    300 s; constant velocity from the last two fixes: 385 m, 298 m); the mounting is reported
    (acc x tilted, gyr z off vertical) and the pitch state finds the 6.4° nose-up mounting."""
    from fusecli.config import load_config
    from fusecli.io import read_log
    from fusecli.log import Stream
    from fusecli.pipeline import run

    log = read_log([shared_data / "car_imu_gps"], REPO / "configs" / "inputs" /
                   "car_imu_gps.yaml")
    g = log["gnss"]
    a, b = round(start * 1e9), round((start + 30.0) * 1e9)
    keep = (g.t_ns <= a) | (g.t_ns > b)
    log.streams["gnss"] = Stream(g.t_ns[keep], g.values[keep], g.components, g.unit, g.frame)
    res = run(load_config(REPO / "configs" / "car_ins.yaml", ["filter.smoother=none"]), log)
    notes = " ".join(res.warnings)
    assert "acc x is tilted" in notes and "gyr z is" in notes and "from vertical" in notes
    k = int(np.argmin(np.abs(res.t_ns - b)))
    end = g.values[np.flatnonzero(g.t_ns == b)[0], :2]
    err = float(np.linalg.norm(res.position[k, :2] - end))
    inside = g.values[(g.t_ns >= a) & (g.t_ns <= b), :2]
    driven = float(np.sum(np.linalg.norm(np.diff(inside, axis=0), axis=1)))
    assert driven == pytest.approx(driven_m, abs=1.0)
    assert err < bound * driven, err
    with_fixes = (res.t_ns > 215e9) & ((res.t_ns < a) | (res.t_ns > b + 10e9))
    assert np.degrees(np.median(res.column("theta")[with_fixes])) == pytest.approx(-6.4,
                                                                                  abs=1.0)
