"""``fuse run`` on the shared real logs: the vehicle through a GNSS outage, phone attitude
against the phone's own estimate, and the x-io and Husky logs through the attitude filter."""

from __future__ import annotations

import json
import sys

import numpy as np

from tests.helpers import run_cli


def test_vehicle_audi_gnss_outage(shared_data, repo):
    sys.path.insert(0, str(repo / "benchmarks"))
    try:
        from bench_vehicle_audi import outage_errors
    finally:
        sys.path.pop(0)
    r = outage_errors(0.6)
    # dead reckoning with the nominal radius drifts up to ~170 m on this drive; with the four
    # wheels' radius scales learnt while GNSS is there, the 77 s (436 m) outage ends 9.1 m
    # from the held-back GPS (measured; 2.1 % of the distance) and stays within 30 m of it
    assert r["outage_s"] > 60 and r["distance_m"] > 400
    assert r["final_m"] < 14.0 and r["max_m"] < 40.0, r
    assert 0 < r["gnss_rejected"] < 20  # gated: the lagging fixes after the start are not used
    sc = r["scales"]
    assert set(sc) == {"kfl", "kfr", "krl", "krr"}
    assert abs(sc["krl"] / sc["krr"] - 1.0) < 2e-3 and abs(sc["kfl"] / sc["kfr"] - 1.0) < 3e-3
    assert r["nis_mean"]["wheels"][0] < 4.0  # dof 4: the wheel noise is not too small


def test_sfapp_attitude_close_to_the_phone(shared_data, repo, tmp_path):
    out = tmp_path / "o"
    r = run_cli(["run", str(repo / "configs/sfapp_ahrs.yaml"),
                 str(shared_data / "sfapp/rotation.txt"), "-o", str(out), "--no-rerun", "-q"])
    assert r.code == 0, r.err
    ref = json.loads((out / "report.json").read_text())["reference_orientation"]
    # the app's ORI is a loose reference; the two estimates agree within a few degrees, the
    # smoothed one and the online one (reported beside it)
    assert ref["rms_inclination_deg"] < 5.0 and ref["rms_total_deg"] < 10.0, ref
    assert ref["online"]["rms_inclination_deg"] < 5.0 and ref["online"]["rms_total_deg"] < 10.0
    assert ref["online"]["rms_total_deg"] != ref["rms_total_deg"]  # not the same estimate


def test_xio_ahrs_sane(shared_data, repo, tmp_path):
    out = tmp_path / "o"
    r = run_cli(["run", str(repo / "configs/ahrs.yaml"),
                 str(shared_data / "xio_fusion/sensor_data.csv"), "-i",
                 str(repo / "configs/inputs/xio_fusion.yaml"), "-o", str(out), "-q"])
    assert r.code == 0, r.err
    report = json.loads((out / "report.json").read_text())
    assert report["sensors"]["acc"]["rejected_fraction"] < 0.2
    assert report["sensors"]["mag"]["rejected_fraction"] < 0.5
    assert (out / "recording.rrd").stat().st_size > 10_000
    data = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    q = np.column_stack([data[c] for c in ("qw", "qx", "qy", "qz")])
    assert np.all(np.isfinite(q))
    # at rest for the first seconds: the attitude hardly moves
    rest = data["t"] < 8.0
    assert np.max(np.abs(q[rest] - q[0])) < 0.01


def test_husky_mcap_imu(shared_data, repo, tmp_path):
    out = tmp_path / "o"
    r = run_cli(["run", str(repo / "configs/imu.yaml"),
                 str(shared_data / "husky_mcap/test1_husky_ros2mcap.mcap"), "-o", str(out),
                 "--no-rerun", "-q"])
    assert r.code == 0, r.err
    ref = json.loads((out / "report.json").read_text())["reference_orientation"]
    assert ref["rms_inclination_deg"] < 3.0, ref
