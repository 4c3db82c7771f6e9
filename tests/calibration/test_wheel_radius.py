"""Wheel radii: simulated recovery, gyro ratio, and the Audi drive against GPS."""

from __future__ import annotations

import numpy as np

from fusecli.calibration.wheel_radius import (
    dead_reckon,
    fit_wheel_radii_gnss,
    fit_wheel_ratio_gyro,
    latlon_to_enu,
)
from fusecli.io import read_log
from tests.calibration._data import data_path

R0, TRACK = 0.31, 1.62


def _drive(seed: int = 0, total: float = 200.0, rate: float = 10.0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(total * rate)) / rate
    v = 8.0 + 3.0 * np.sin(2 * np.pi * t / 60.0)
    yaw = 0.25 * np.sin(2 * np.pi * t / 35.0) + 0.1 * np.sin(2 * np.pi * t / 13.0)
    rl, rr = 0.3115, 0.3112  # true radii: 0.1 % apart
    wl = (v - yaw * TRACK / 2) / rl
    wr = (v + yaw * TRACK / 2) / rr
    return t, wl, wr, yaw, (rl, rr), rng


def test_dead_reckon_circle() -> None:
    t = np.linspace(0, 20, 2001)
    v, yaw = 5.0, 0.2
    x, y, psi = dead_reckon(
        t,
        np.full_like(t, (v - yaw * TRACK / 2) / R0),
        np.full_like(t, (v + yaw * TRACK / 2) / R0),
        R0,
        R0,
        TRACK,
    )
    assert np.allclose(psi[-1], yaw * 20)
    assert np.allclose(np.hypot(x, y - v / yaw), v / yaw, atol=1e-3)  # circle of radius v/ψ̇


def test_gnss_fit_recovers_radii_within_uncertainty() -> None:
    t, wl, wr, _, (rl, rr), rng = _drive()
    x, y, _ = dead_reckon(t, wl, wr, rl, rr, TRACK, 0.3, (5.0, -2.0))
    fix = np.arange(0, len(t), 10)  # 1 Hz fixes
    sig = 1.5
    enu = np.stack([x[fix], y[fix]], 1) + sig * rng.standard_normal((len(fix), 2))
    tn = np.round(t * 1e9).astype(np.int64)
    f = fit_wheel_radii_gnss(tn, wl, wr, tn[fix], enu, nominal_radius=R0, track=TRACK, latlon=False)
    assert abs(f.radius_left - rl) < 4 * f.radius_left_std
    assert abs(f.radius_right - rr) < 4 * f.radius_right_std
    assert abs(f.ratio - rr / rl) < 4 * f.ratio_std
    assert f.ratio_std < 2e-4  # precise enough to see a 0.1 % left/right difference
    assert f.rms_fitted_m < 2 * sig


def test_gyro_ratio_without_gnss() -> None:
    t, wl, wr, yaw, (rl, rr), rng = _drive(1)
    gyro = yaw + 0.004 + 0.01 * rng.standard_normal(len(t))
    tn = np.round(t * 1e9).astype(np.int64)
    f = fit_wheel_ratio_gyro(tn, wl, wr, tn, gyro, nominal_radius=R0, track=TRACK)
    assert abs(f.ratio - rr / rl) < 4 * f.ratio_std
    assert abs(f.gyro_bias - 0.004) < 0.002


def test_latlon_to_enu_metres() -> None:
    en = latlon_to_enu(np.array([58.0, 58.001]), np.array([15.0, 15.001]), 58.0, 15.0)
    assert np.allclose(en[1], [58.9, 111.3], atol=0.5)  # 0.001° lon at 58° N, 0.001° lat


def test_audi_drive_radii_against_gps() -> None:
    log = read_log(
        [str(data_path("audi_odometry", "drive1.csv"))], "configs/inputs/audi_odometry.yaml"
    )
    w, g = log["wheels"], log["gnss"]
    f = fit_wheel_radii_gnss(
        w.t_ns, w.column("rl"), w.column("rr"), g.t_ns, g.values, nominal_radius=R0, track=TRACK
    )
    # nominal radius: ~150 m off GPS when anchored at the first fix (README: "up to ~170 m")
    assert f.drift_nominal_anchored_m > 100.0
    assert f.drift_fitted_m < 60.0
    assert f.drift_fitted_m < 0.6 * f.drift_nominal_m  # same (fitted) start pose for both
    assert 0.28 < f.radius_left < 0.34 and 0.28 < f.radius_right < 0.34
    assert f.ratio_std < 1e-3
