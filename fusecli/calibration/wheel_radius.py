"""Rear-wheel radii from wheel speeds against a GNSS track, or their ratio from a gyro.

Odometry (lecture 5, virtual sensors of the rear axle, left l / right r, track width B):

    v = (ω_l r_l + ω_r r_r) / 2,     ψ̇ = (ω_r r_r − ω_l r_l) / B   (ENU, yaw counter-clockwise)

(the printed slide divides by ``ω_3 r_3 + ω_4 r_4 + 1``: the ``+ 1`` is a stray term, and its
sign convention has left minus right; integration of a known circle confirms the form above).
Position is dead-reckoned by trapezoidal cumulative sums (ψ, then x = ∫ v cos ψ, y = ∫ v sin ψ).

* **With GNSS**: fit the scale factors s_l, s_r (r = s·r_nominal) together with the unknown
  start heading ψ0 and start position by nonlinear least squares of the dead-reckoned track
  against the changed GNSS fixes (lat/lon → local ENU metres, robust ``soft_l1`` loss against
  GNSS jumps). A 0.1 % left/right difference turns the heading by v·t·0.001/B rad — tens of
  degrees over minutes — so the fit sees it clearly. The reported standard deviations come from
  the Jacobian with the residual variance; GNSS errors are correlated, so they are optimistic.
  Drift is reported with the start pose fitted (nominal and fitted radii alike) and, for the
  nominal radius, anchored at the first fix with the GNSS course as start heading.
* **With a gyro, no GNSS**: ψ̇_gyro = a (ω_r − ω_l) + c (ω_r + ω_l) + b_g is linear in
  a = s̄ r/B, c = Δs r/(2B) and the gyro bias b_g; the ratio s_r/s_l = (a + c)/(a − c) is
  observable, the absolute scale is not (it is confounded with the effective track width).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from fusecli.errors import InputError


def latlon_to_enu(lat_deg: np.ndarray, lon_deg: np.ndarray, lat0: float, lon0: float) -> np.ndarray:
    """Local east/north metres about (lat0, lon0): WGS-84 → ECEF → ENU (the models' LocalENU)."""
    from fusecli.models.sensors.gnss import LocalENU

    lat = np.asarray(lat_deg, dtype=np.float64)
    return LocalENU(float(lat0), float(lon0)).to_enu(lat, np.asarray(lon_deg, dtype=np.float64),
                                                     np.zeros_like(lat))[:, :2]


def changed_fixes(t_ns: np.ndarray, latlon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep only rows whose position differs from the previous row (repeats between fixes)."""
    v = np.asarray(latlon, dtype=np.float64)
    keep = np.concatenate(([True], np.any(np.diff(v, axis=0) != 0, axis=1)))
    return np.asarray(t_ns)[keep], v[keep]


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))


def dead_reckon(
    t_s: np.ndarray,
    w_left: np.ndarray,
    w_right: np.ndarray,
    r_left: float,
    r_right: float,
    track: float,
    psi0: float = 0.0,
    x0: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rear-axle odometry: (x, y, ψ) from wheel angular speeds (rad/s) and radii."""
    vl, vr = w_left * r_left, w_right * r_right
    v = 0.5 * (vl + vr)
    psi = psi0 + _cumtrapz((vr - vl) / track, t_s)
    x = x0[0] + _cumtrapz(v * np.cos(psi), t_s)
    y = x0[1] + _cumtrapz(v * np.sin(psi), t_s)
    return x, y, psi


@dataclass(frozen=True)
class WheelRadiusFit:
    """Fitted rear radii (m), their std, scale factors, and the drift before/after."""

    radius_left: float
    radius_right: float
    radius_left_std: float
    radius_right_std: float
    ratio: float  # r_right / r_left
    ratio_std: float
    nominal_radius: float
    drift_nominal_m: float  # max distance DR ↔ GNSS with the nominal radius (start fitted)
    drift_fitted_m: float
    rms_fitted_m: float
    drift_nominal_anchored_m: float  # nominal radius, start at the first fix, GNSS course
    n_fixes: int

    @property
    def scale_left(self) -> float:
        """r_left / nominal."""
        return self.radius_left / self.nominal_radius

    @property
    def scale_right(self) -> float:
        """r_right / nominal."""
        return self.radius_right / self.nominal_radius


def fit_wheel_radii_gnss(
    t_wheel_ns: np.ndarray,
    w_left: np.ndarray,
    w_right: np.ndarray,
    t_gnss_ns: np.ndarray,
    gnss: np.ndarray,
    *,
    nominal_radius: float,
    track: float,
    latlon: bool = True,
) -> WheelRadiusFit:
    """Fit rear-wheel radii so that wheel odometry follows the GNSS track (see module doc)."""
    tg, g = changed_fixes(t_gnss_ns, gnss[:, :2])
    enu = latlon_to_enu(g[:, 0], g[:, 1], g[0, 0], g[0, 1]) if latlon else g - g[0]
    t0 = int(max(t_wheel_ns[0], tg[0]))
    sel = (tg >= t0) & (tg <= t_wheel_ns[-1])
    tg, enu = tg[sel], enu[sel]
    if len(tg) < 10:
        raise InputError(f"only {len(tg)} GNSS fixes overlap the wheel speeds: need ≥ 10")
    tw = (np.asarray(t_wheel_ns) - t0) * 1e-9
    tq = (tg - t0) * 1e-9
    span = np.ptp(enu, axis=0).max()
    if span < 20.0:
        raise InputError(f"the GNSS track spans only {span:.1f} m: wheel radii not observable")

    def track_at(p: np.ndarray) -> np.ndarray:
        sl, sr, psi0, ex, ny = p
        x, y, _ = dead_reckon(
            tw, w_left, w_right, sl * nominal_radius, sr * nominal_radius, track, psi0, (ex, ny)
        )
        return np.stack([np.interp(tq, tw, x), np.interp(tq, tw, y)], 1)

    def res_full(p):
        return (track_at(p) - enu).ravel()

    def res_nom(q):
        return res_full(np.array([1.0, 1.0, *q]))

    starts = [np.array([a, enu[0, 0], enu[0, 1]]) for a in np.linspace(-np.pi, np.pi, 8, False)]
    nom = min(
        (least_squares(res_nom, s, loss="soft_l1", f_scale=3.0) for s in starts),
        key=lambda s: s.cost,
    )
    d_nom = np.linalg.norm(track_at(np.array([1.0, 1.0, *nom.x])) - enu, axis=1)
    full = least_squares(
        res_full,
        np.array([1.0, 1.0, *nom.x]),
        loss="soft_l1",
        f_scale=3.0,
        x_scale=np.array([1e-3, 1e-3, 0.01, 1.0, 1.0]),
    )
    k = int(np.argmax(np.linalg.norm(enu - enu[0], axis=1) > 10.0))
    course = float(np.arctan2(enu[k, 1] - enu[0, 1], enu[k, 0] - enu[0, 0]))
    d_anch = np.linalg.norm(track_at(np.array([1.0, 1.0, course, *enu[0]])) - enu, axis=1)
    r = full.fun
    d_fit = np.linalg.norm(r.reshape(-1, 2), axis=1)
    J = full.jac
    s2 = float(r @ r) / max(len(r) - 5, 1)
    cov = s2 * np.linalg.pinv(J.T @ J)
    sl, sr = full.x[:2]
    ratio = sr / sl
    gr = np.array([-sr / sl**2, 1 / sl])
    ratio_std = float(np.sqrt(gr @ cov[:2, :2] @ gr))
    return WheelRadiusFit(
        radius_left=float(sl * nominal_radius),
        radius_right=float(sr * nominal_radius),
        radius_left_std=float(np.sqrt(cov[0, 0]) * nominal_radius),
        radius_right_std=float(np.sqrt(cov[1, 1]) * nominal_radius),
        ratio=float(ratio),
        ratio_std=ratio_std,
        nominal_radius=nominal_radius,
        drift_nominal_m=float(d_nom.max()),
        drift_fitted_m=float(d_fit.max()),
        rms_fitted_m=float(np.sqrt(np.mean(d_fit**2))),
        drift_nominal_anchored_m=float(d_anch.max()),
        n_fixes=len(tg),
    )


@dataclass(frozen=True)
class WheelRatioFit:
    """Right/left radius ratio from gyro yaw rate, with the nuisance terms of the regression."""

    ratio: float
    ratio_std: float
    effective_track: float  # B·(mean scale): the absolute scale is not observable
    gyro_bias: float
    residual_std: float
    n: int


def fit_wheel_ratio_gyro(
    t_wheel_ns: np.ndarray,
    w_left: np.ndarray,
    w_right: np.ndarray,
    t_gyro_ns: np.ndarray,
    yaw_rate: np.ndarray,
    *,
    nominal_radius: float,
    track: float,
) -> WheelRatioFit:
    """Ratio r_right/r_left from ψ̇_gyro = a(ω_r − ω_l) + c(ω_r + ω_l) + b (linear LS)."""
    tw = np.asarray(t_wheel_ns, dtype=np.float64)
    yr = np.interp(tw, np.asarray(t_gyro_ns, dtype=np.float64), yaw_rate)
    ok = (tw >= t_gyro_ns[0]) & (tw <= t_gyro_ns[-1])
    A = np.stack([w_right - w_left, w_right + w_left, np.ones_like(tw)], 1)[ok]
    y = yr[ok]
    if len(y) < 10 or np.ptp(A[:, 0]) == 0:
        raise InputError(
            "no turning while gyro and wheels overlap: the wheel ratio is unobservable"
        )
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    s2 = float(res @ res) / max(len(y) - 3, 1)
    cov = s2 * np.linalg.inv(A.T @ A)
    a, c, b = coef
    ratio = (a + c) / (a - c)
    # d/da (a+c)/(a−c) = −2c/(a−c)², d/dc = 2a/(a−c)²
    g = np.array([-2 * c / (a - c) ** 2, 2 * a / (a - c) ** 2, 0.0])
    return WheelRatioFit(
        ratio=float(ratio),
        ratio_std=float(np.sqrt(g @ cov @ g)),
        effective_track=float(nominal_radius / a) if a != 0 else float("nan"),
        gyro_bias=float(b),
        residual_std=float(np.sqrt(s2)),
        n=len(y),
    )
