"""Gyro bias, bias track (cubic → linear drift), rest noise and Allan deviation."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.calibration.noise import (
    allan_deviation,
    allan_parameters,
    gyro_bias,
    gyro_bias_track,
    rest_noise_std,
)
from fusecli.calibration.standstill import detect_standstill, in_intervals
from tests.calibration._data import G, data_path, load_mag_sphere

RATE, SG, SA = 100.0, 0.002, 0.02


def test_gyro_bias_recovered_within_three_sigma() -> None:
    rng = np.random.default_rng(1)
    n = 4000
    t = np.arange(n, dtype=np.int64) * 10_000_000
    bias = np.array([0.013, -0.007, 0.002])
    gyr = bias + SG * rng.standard_normal((n, 3))
    iv = np.array([[t[100], t[1500]], [t[2500], t[3900]]])
    est = gyro_bias(t, gyr, iv)
    assert np.all(np.abs(est.bias - bias) < 3 * SG / np.sqrt(est.n))
    assert np.allclose(est.std, SG / np.sqrt(est.n), rtol=0.1)
    assert np.allclose(rest_noise_std(gyr, t, iv), SG, rtol=0.1)


def _pitch_plane_run(total_s: float, seed: int = 0):
    """2-D (x forward, z up) walk: rest 1.5 s, move 2.5 s with pitching; drifting gyro bias."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE
    t = np.arange(int(total_s * RATE)) * dt
    s = np.mod(t, 4.0) - 1.5
    moving = s > 0
    ph = 2 * np.pi * np.clip(s, 0, 2.5) / 2.5
    theta = np.where(moving, 0.2 * np.sin(ph), 0.0)
    ax = np.where(moving, 1.0 * np.sin(ph), 0.0)
    omega = np.gradient(theta, dt)
    bias = 0.01 + 2e-5 * t  # rad/s, drifting
    f_world = np.stack([ax, np.full_like(t, G)], 1)  # specific force a − g, g = (0, −G)
    c, sn = np.cos(theta), np.sin(theta)
    f_body = np.stack(
        [c * f_world[:, 0] + sn * f_world[:, 1], -sn * f_world[:, 0] + c * f_world[:, 1]], 1
    )
    gyr1 = omega + bias + SG * rng.standard_normal(t.size)
    acc2 = f_body + SA * rng.standard_normal((t.size, 2))
    return t, gyr1, acc2, ax


def _dead_reckon(t, gyr1, acc2, bias_hat, rest_mask):
    dt = 1.0 / RATE
    th = np.cumsum((gyr1 - bias_hat) * dt)
    if rest_mask is not None:  # at rest the tilt is read off the accelerometer
        idx = np.where(rest_mask, np.arange(t.size), 0)
        last = np.maximum.accumulate(idx)
        tilt = np.arctan2(acc2[:, 0], acc2[:, 1])
        th = np.where(rest_mask, tilt, tilt[last] + th - th[last])
    c, s = np.cos(th), np.sin(th)
    a = c * acc2[:, 0] - s * acc2[:, 1]  # world x of the specific force
    v = np.cumsum(a * dt)
    if rest_mask is not None:  # zero-velocity update at rest: v restarts from 0 after each rest
        v = np.where(rest_mask, 0.0, v - v[last])
    return np.cumsum(v * dt)


def test_bias_track_turns_cubic_drift_into_linear() -> None:
    t, g1, a2, ax = _pitch_plane_run(240.0)
    tn = np.round(t * 1e9).astype(np.int64)
    rng = np.random.default_rng(5)
    e = rng.standard_normal((t.size, 2))
    gyr = np.stack([SG * e[:, 0], g1, SG * e[:, 1]], 1)  # pitch about body y
    acc = np.stack([a2[:, 0], SA * rng.standard_normal(t.size), a2[:, 1]], 1)
    r = detect_standstill((tn, gyr), (tn, acc), window_s=0.2, min_duration_s=0.5)
    assert len(r.intervals_ns) >= 55  # one rest per 4 s cycle
    track = gyro_bias_track(tn, gyr, r.intervals_ns)
    rest = in_intervals(tn, r.intervals_ns)
    truth = np.cumsum(np.cumsum(ax / RATE) / RATE)
    err_raw = np.abs(_dead_reckon(t, g1, a2, 0.0, None) - truth)
    err_cal = np.abs(_dead_reckon(t, g1, a2, track.at(tn)[:, 1], rest) - truth)
    ks = np.searchsorted(t, [30.0, 60.0, 120.0, 239.0])
    slope_raw = np.polyfit(np.log(t[ks]), np.log(err_raw[ks] + 1e-12), 1)[0]
    worst = np.maximum.accumulate(err_cal)
    slope_cal = np.polyfit(np.log(t[ks]), np.log(worst[ks] + 1e-12), 1)[0]
    assert 2.5 < slope_raw < 3.5  # uncompensated bias: position error ∝ t³
    assert slope_cal < 1.3  # bias track + stand-still: at most linear growth
    assert err_cal[-1] < 1e-3 * err_raw[-1]


def test_allan_recovers_white_noise_and_random_walk() -> None:
    rng = np.random.default_rng(7)
    fs, n = 100.0, 400_000
    N, K = 0.003, 2e-4  # rad/s/√Hz, rad/s·√Hz
    x = N * np.sqrt(fs) * rng.standard_normal(n) + np.cumsum(
        K / np.sqrt(fs) * rng.standard_normal(n)
    )
    tau, ad, terms = allan_deviation(x, fs)
    assert np.all(np.diff(tau) > 0) and terms[0] == n - 1
    p = allan_parameters(tau, ad, fs)
    assert p.noise_density[0] == pytest.approx(N, rel=0.1)
    assert p.rate_random_walk[0] == pytest.approx(K, rel=0.5)
    # white noise alone: σ(τ) = N/√τ at every τ (within the estimator's scatter)
    tau, ad, terms = allan_deviation(rng.standard_normal((n, 1)) * N * np.sqrt(fs), fs)
    rel = ad[:, 0] / (N / np.sqrt(tau)) - 1
    assert np.all(np.abs(rel) < 4 / np.sqrt(terms / (tau * fs)))


def test_allan_static_10min() -> None:
    d = load_mag_sphere(data_path("mag_sphere", "static_10min"))
    t, g = d["gyr"]
    r = detect_standstill(d["gyr"], d["acc"])
    assert (r.intervals_ns[0, 1] - r.intervals_ns[0, 0]) > 0.95 * (t[-1] - t[0])  # static log
    fs = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)  # the mean rate (stamps are bursty)
    tau, ad, _ = allan_deviation(g, fs)
    p = allan_parameters(tau, ad, fs)
    # white noise dominates short τ: N √fs is the per-sample σ
    assert np.allclose(p.noise_std(), g.std(axis=0), rtol=0.2)
    assert np.all(p.bias_instability < p.noise_density)  # flicker floor below 1-s deviation
    assert np.all((p.noise_density > 1e-5) & (p.noise_density < 1e-3))  # MEMS class, rad/√s
