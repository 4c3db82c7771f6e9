"""Stand-still detector: simulated rates/jitter, false-alarm rate, and the real logs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from fusecli.calibration.standstill import (
    RestNoise,
    detect_standstill,
    estimate_rest_noise,
    in_intervals,
    merge_gaps,
)
from tests.calibration._data import DATA, G, data_path, load_csv_imu, load_sfapp

SG, SA = 0.002, 0.02  # simulated white-noise σ (rad/s, m/s²)


def simulate(rate_hz: float, jitter: float, segments: list[tuple[float, bool]], seed: int = 0):
    """Gyro/acc pairs for a sequence of (duration, at_rest) segments; returns truth intervals."""
    rng = np.random.default_rng(seed)
    total = sum(d for d, _ in segments)
    n = int(total * rate_hz)
    dt = (1.0 / rate_hz) * (1.0 + jitter * rng.uniform(-1, 1, n))
    t = np.cumsum(dt)
    t = t[t < total]
    rest = np.zeros(t.shape, dtype=bool)
    truth, t0 = [], 0.0
    for d, r in segments:
        if r:
            rest |= (t >= t0) & (t < t0 + d)
            truth.append((t0, t0 + d))
        t0 += d
    w = np.where(rest[:, None], 0.0, 0.6 * np.sin(2 * np.pi * 0.7 * t)[:, None] * [1, 0.5, -0.3])
    bias = np.array([0.01, -0.02, 0.005])
    gyr = bias + w + SG * rng.standard_normal((len(t), 3))
    a = np.where(rest[:, None], 0.0, 2.0 * np.cos(2 * np.pi * 1.3 * t)[:, None] * [0.3, 1, 0.2])
    acc = np.array([0.0, 0.0, G]) + a + SA * rng.standard_normal((len(t), 3))
    tn = np.round(t * 1e9).astype(np.int64)
    return (tn, gyr), (tn, acc), np.array(truth), bias


@pytest.mark.parametrize(("rate", "jitter"), [(10.0, 0.0), (100.0, 0.5), (1000.0, 0.3)])
def test_simulated_rests_found_at_any_rate(rate: float, jitter: float) -> None:
    segs = [(5.0, True), (4.0, False), (3.0, True), (2.0, False), (6.0, True)]
    gyr, acc, truth, bias = simulate(rate, jitter, segs)
    window = max(0.25, 5.0 / rate)
    r = detect_standstill(gyr, acc, window_s=window)
    assert len(r.intervals_s) == len(truth)
    # each found rest lies within the true one, and covers it up to ~one window at the edges
    for (a, b), (ta, tb) in zip(r.intervals_s, truth, strict=True):
        assert ta - 1.5 / rate <= a <= ta + window + 2.0 / rate
        assert tb - window - 2.0 / rate <= b <= tb + 1.5 / rate
    # the noise estimated from the quietest part is the simulated one
    rtol = 3.0 / np.sqrt(2 * 1.0 * rate)  # 3σ of a σ estimate from one 1 s quiet window
    assert np.allclose(r.noise.sigma_gyr, SG, rtol=rtol)
    assert np.allclose(r.noise.sigma_acc, SA, rtol=rtol)
    assert np.allclose(r.noise.gyro_bias, bias, atol=4 * SG / np.sqrt(rate))


def test_false_alarm_rate_matches_chi2() -> None:
    """On pure white-noise rest, independent windows exceed the threshold at rate ≈ P_fa."""
    rate, window, pfa = 200.0, 0.25, 0.02
    gyr, acc, _, bias = simulate(rate, 0.0, [(300.0, True)], seed=3)
    noise = RestNoise(np.full(3, SG), np.full(3, SA), bias, G)
    r = detect_standstill(gyr, acc, noise=noise, window_s=window, false_alarm=pfa)
    step = int(window * rate) + 2  # non-overlapping windows → independent tests
    exceed = (r.statistic > r.threshold)[step:-step:step]
    lo, hi = binom.ppf([0.0005, 0.9995], exceed.size, pfa)
    assert lo <= exceed.sum() <= hi


def test_gyro_only_and_acc_only() -> None:
    gyr, acc, _, _ = simulate(100.0, 0.2, [(4.0, True), (3.0, False), (4.0, True)])
    for g, a in ((gyr, None), (None, acc)):
        r = detect_standstill(g, a)
        assert len(r.intervals_s) == 2


def test_helpers() -> None:
    iv = np.array([[0, 10], [12, 20], [40, 50]])
    assert merge_gaps(iv, 2).tolist() == [[0, 20], [40, 50]]
    assert merge_gaps(iv, 1).tolist() == iv.tolist()
    assert in_intervals(np.array([-1, 0, 11, 20, 30, 45]), iv).tolist() == [
        False,
        True,
        False,
        True,
        False,
        True,
    ]
    gyr, acc, _, _ = simulate(100.0, 0.0, [(3.0, True), (3.0, False)])
    est = estimate_rest_noise(gyr, acc)
    assert est.g_ref == pytest.approx(G, abs=0.01)


# --- real logs -----------------------------------------------------------------------------


def _rel(r, t0_ns: int) -> np.ndarray:
    return (r.intervals_ns - t0_ns) * 1e-9


def test_xio_rest_at_start_and_none_while_handled() -> None:
    d = load_csv_imu(data_path("xio_fusion", "sensor_data.csv"), slice(1, 4), slice(4, 7))
    r = detect_standstill(d["gyr"], d["acc"])
    iv = _rel(r, d["gyr"][0][0])
    start = iv[iv[:, 1] < 14.0]
    # the initial rest: from the first sample to ~13 s (a ~1 s touch near 10 s may split it)
    assert start[0, 0] < 0.5 and 12.0 < start[-1, 1] < 13.5
    assert (start[:, 1] - start[:, 0]).sum() > 0.8 * 13.0
    # no rest while the sensor is being handled (13.5 s to 60 s)
    assert not ((iv[:, 1] > 13.5) & (iv[:, 0] < 60.0)).any()
    # later rests do exist (the sensor is put down) and are genuinely quiet: gyro σ at the noise
    gt, gv = d["gyr"]
    for a, b in r.intervals_ns:
        seg = gv[(gt >= a) & (gt <= b)]
        assert np.all(seg.std(axis=0) < 3 * r.noise.sigma_gyr)


def test_sfapp_calibration_at_rest_throughout() -> None:
    d = load_sfapp(data_path("sfapp", "calibration.txt"))
    r = detect_standstill(d["gyr"], d["acc"])
    t = d["gyr"][0]
    assert len(r.intervals_ns) == 1
    assert (r.intervals_ns[0, 1] - r.intervals_ns[0, 0]) > 0.95 * (t[-1] - t[0])


def test_sfapp_rotation_not_at_rest_while_turning() -> None:
    d = load_sfapp(data_path("sfapp", "rotation.txt"))
    r = detect_standstill(d["gyr"], d["acc"])
    t, g = d["gyr"]
    fast = np.linalg.norm(g - r.noise.gyro_bias, axis=1) > 0.2
    assert fast.sum() > 100
    assert not r.mask(t)[fast].any()


BY_EYE_STEPS = 16  # swings counted once on a plot of ‖gyro‖ of short_walk.csv (15.7 … 33.3 s)


def test_gait_one_stance_per_step() -> None:
    d = load_csv_imu(data_path("gait_ngimu", "short_walk.csv"), slice(1, 4), slice(4, 7))
    # foot-mounted: the foot rolls during stance, so σ describe tolerated micro-motion
    noise = RestNoise(sigma_gyr=0.3, sigma_acc=0.5, gyro_bias=np.zeros(3), g_ref=G)
    r = detect_standstill(
        d["gyr"], d["acc"], noise=noise, window_s=0.1, min_duration_s=0.1, acc_norm_tol=0.5
    )
    iv = _rel(r, d["gyr"][0][0])
    # 16 swings → 15 stances between them, plus standing before the first and after the last
    assert abs(len(iv) - (BY_EYE_STEPS + 1)) <= 1
    assert iv[0, 1] > 14.0 and iv[-1, 0] < 35.0  # long initial and final standing
    stance = iv[1:-1, 1] - iv[1:-1, 0]
    assert np.all((stance > 0.1) & (stance < 1.0))


def test_data_dir_constant() -> None:
    assert DATA.name == "data"
