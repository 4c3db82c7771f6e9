"""Ellipsoid fit: simulated recovery, coverage handling, outliers, and the real mag/acc logs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusecli.calibration.ellipsoid import (
    NotCalibratableError,
    coverage,
    fit_ellipsoid,
    li_griffiths,
    norm_spread,
    with_nonlinearity,
)
from fusecli.calibration.standstill import detect_standstill
from fusecli.io import read_log
from tests.calibration._data import DATA, G, data_path

B_TRUE = 50.0
W_TRUE = np.array([[1.08, 0.03, -0.02], [0.03, 0.93, 0.05], [-0.02, 0.05, 1.01]])
B_OFF = np.array([12.0, -30.0, 7.5])


def _sim(n: int, sigma: float, seed: int, dirs: np.ndarray | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if dirs is None:
        dirs = rng.standard_normal((n, 3))
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    true_cal = B_TRUE * dirs
    return true_cal @ np.linalg.inv(W_TRUE).T + B_OFF + sigma * rng.standard_normal(dirs.shape)


def test_li_griffiths_exact_on_noiseless_ellipsoid() -> None:
    y = _sim(500, 0.0, 0)
    c, M = li_griffiths(y)
    assert np.allclose(c, B_OFF, atol=1e-8)
    assert np.allclose(M, W_TRUE.T @ W_TRUE / B_TRUE**2, rtol=1e-8)


def test_recovery_within_reported_uncertainty() -> None:
    """Monte Carlo: offset/W errors are consistent with the reported standard deviations."""
    z_b, z_w = [], []
    for seed in range(15):
        fit = fit_ellipsoid(_sim(1500, 0.4, seed), magnitude=B_TRUE)
        assert fit.model == "full" and not fit.unobservable
        z_b.append((fit.offset - B_OFF) / fit.offset_std)
        z_w.append((fit.W - W_TRUE) / fit.W_std)
        assert np.all(np.linalg.eigvalsh(fit.W) > 0) and np.allclose(fit.W, fit.W.T)
    rms_b, rms_w = np.sqrt(np.mean(np.square(z_b))), np.sqrt(np.mean(np.square(z_w)))
    assert 0.6 < rms_b < 1.5 and 0.6 < rms_w < 1.5
    # theory: offset σ ≈ σ_noise·√(3/N)·‖W⁻¹‖-ish for uniform directions
    fit = fit_ellipsoid(_sim(1500, 0.4, 99), magnitude=B_TRUE)
    assert np.allclose(fit.offset_std, 0.4 * np.sqrt(3 / 1500), rtol=0.35)
    assert fit.spread_before > 0.05 and fit.spread_after < 2 * 0.4 / B_TRUE


def test_magnitude_estimated_keeps_mean_scale() -> None:
    fit = fit_ellipsoid(_sim(2000, 0.2, 4))
    assert fit.magnitude_estimated
    assert np.linalg.det(fit.W) == pytest.approx(1.0, rel=1e-6)
    assert fit.magnitude == pytest.approx(B_TRUE / np.linalg.det(W_TRUE) ** (1 / 3), rel=0.01)


def test_robust_to_disturbed_samples() -> None:
    y = _sim(2000, 0.3, 5)
    rng = np.random.default_rng(6)
    bad = rng.choice(len(y), 100, replace=False)  # 5 % near a disturbance: +8 µT on one axis
    y[bad] += np.array([8.0, 0.0, 0.0]) + rng.standard_normal((100, 3))
    fit = fit_ellipsoid(y, magnitude=B_TRUE)
    assert np.all(np.abs(fit.offset - B_OFF) < 0.15)
    assert fit.n_outliers >= 60
    plain = fit_ellipsoid(y, magnitude=B_TRUE, loss="linear")
    assert np.abs(plain.offset - B_OFF).max() > 2 * np.abs(fit.offset - B_OFF).max()


def test_flat_rotation_gives_planar_fit_not_a_3d_one() -> None:
    """Phone turned flat on a table: mag traces a circle; only the in-plane ellipse is fitted."""
    ang = np.linspace(0, 2 * np.pi, 800)
    field = np.array([20.0, 0.0, -45.0])  # world field, dip ~66°
    rots = Rotation.from_euler("z", ang[:, None])
    y_true = rots.inv().apply(field)  # body-frame field while yawing
    rng = np.random.default_rng(7)
    y = (y_true / np.linalg.norm(field)) * B_TRUE  # unit sphere scaled
    raw = y @ np.linalg.inv(W_TRUE).T + B_OFF + 0.2 * rng.standard_normal(y.shape)
    assert coverage(raw).planar
    fit = fit_ellipsoid(raw)
    assert fit.model == "planar" and fit.unobservable
    assert "plane" in fit.unobservable[0]
    assert fit.spread_after < 0.1 * fit.spread_before
    # the observable centre is that of the traced circle (a planar section of the ellipsoid,
    # not the projection of its centre): the mean of the noiseless samples over a full turn
    centre = (y @ np.linalg.inv(W_TRUE).T + B_OFF)[:-1].mean(axis=0)
    assert np.allclose(fit.offset, centre, atol=0.3)


def test_narrow_cone_is_refused() -> None:
    rng = np.random.default_rng(8)
    d = rng.standard_normal((1000, 3)) * [0.15, 0.15, 0.0] + [0, 0, 1]  # ~10° cap
    with pytest.raises(NotCalibratableError):
        fit_ellipsoid(_sim(1000, 0.3, 8, dirs=d))


def test_static_samples_refused() -> None:
    rng = np.random.default_rng(9)
    with pytest.raises(NotCalibratableError, match="not rotated"):
        fit_ellipsoid(B_OFF + 0.3 * rng.standard_normal((500, 3)))


# --- real logs -----------------------------------------------------------------------------


def _mag_sphere(folder: str):
    return read_log([str(data_path("mag_sphere", folder))], "configs/inputs/mag_sphere.yaml")


def test_full_sphere_magnetometer() -> None:
    m = _mag_sphere("full_sphere")["mag"].values
    fit = fit_ellipsoid(m)
    assert fit.spread_before == pytest.approx(0.136, abs=0.002)
    assert fit.model == "full" and fit.coverage.sphere_fraction > 0.95
    # all samples: the ellipsoid model's optimum (a plain LS quadric gives 0.46 %)
    assert fit.spread_after < 0.0047
    # without the ≤ 3 % samples the robust fit flags (disturbances), the spread is ≤ 0.45 %
    assert fit.n_outliers < 0.03 * len(m)
    assert fit.spread_inliers <= 0.0045


def test_full_sphere_nonlinear_extension_reaches_target() -> None:
    # beyond the ellipsoid: a per-axis quadratic+cubic term, kept only when it lowers the
    # held-out spread in block cross-validation; it brings all samples below 0.45 %
    m = _mag_sphere("full_sphere")["mag"].values
    lin = fit_ellipsoid(m)
    nl = with_nonlinearity(lin, m)
    assert nl is not lin and nl.nonlinear_k3 is not None
    assert nl.spread_after <= 0.0045
    assert nl.spread_after < 0.9 * lin.spread_after
    # fitted on alternate ~5 s blocks, the extension also does better on the other blocks
    blocks = (np.arange(len(m)) // 400) % 2 == 0
    lin_b = fit_ellipsoid(m[blocks])
    nl_b = with_nonlinearity(lin_b, m[blocks], min_gain=0.0)
    assert norm_spread(nl_b.apply(m[~blocks])) < norm_spread(lin_b.apply(m[~blocks]))


def test_nonlinear_extension_not_taken_for_a_linear_sensor() -> None:
    rng = np.random.default_rng(7)
    d = rng.normal(size=(4000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    W_inv = np.array([[1.1, 0.05, 0.0], [0.05, 0.95, 0.02], [0.0, 0.02, 1.02]])
    y = 50 * d @ W_inv.T + [5.0, -3.0, 10.0] + rng.normal(scale=0.2, size=(4000, 3))
    lin = fit_ellipsoid(y)
    assert with_nonlinearity(lin, y) is lin


def test_full_sphere_generalises_to_held_out_half() -> None:
    m = _mag_sphere("full_sphere")["mag"].values
    h = len(m) // 2
    for fit_part, test_part in ((m[:h], m[h:]), (m[h:], m[:h])):
        fit = fit_ellipsoid(fit_part)
        assert fit.spread_after < 0.005
        assert norm_spread(fit.apply(test_part)) < 0.01  # raw: 13.6 %
    blocks = (np.arange(len(m)) // 400) % 2 == 0  # alternate ~5 s blocks
    fit = fit_ellipsoid(m[blocks])
    assert norm_spread(fit.apply(m[~blocks])) < 0.007


def test_full_sphere_accelerometer_from_rests_reports_coverage() -> None:
    log = _mag_sphere("full_sphere")
    g, a = log["gyr"], log["acc"]
    r = detect_standstill((g.t_ns, g.values), (a.t_ns, a.values), window_s=0.1, min_duration_s=0.1)
    still = a.values[r.mask(a.t_ns)]
    assert len(still) > 100
    fit = fit_ellipsoid(still, magnitude=G)
    # the quasi-static attitudes of this log turn about one axis only: a plane, said so
    assert fit.model == "planar" and fit.unobservable
    assert fit.spread_after < fit.spread_before


def test_sfapp_rotation_mag_and_static_logs() -> None:
    rot = read_log([str(data_path("sfapp", "rotation.txt"))])
    fit = fit_ellipsoid(rot["mag"].values)
    assert fit.spread_after < fit.spread_before
    assert fit.coverage.sphere_fraction < 1.0
    cal = read_log([str(DATA / "sfapp" / "calibration.txt")])
    with pytest.raises(NotCalibratableError):
        fit_ellipsoid(cal["mag"].values)
