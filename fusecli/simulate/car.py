"""Car simulator: planar drive with wheel-speed pulses, a yaw-rate gyro and GNSS with an outage.

Truth: rear-axle centre (X, Y) in a local ENU frame, heading ψ (counter-clockwise from east),
speed v, yaw rate ψ̇, from a piecewise speed and curvature profile (accelerate, cruise, turns,
a stop) integrated at 1 kHz. Sensors (lecture 5, automotive example):

* wheels — rear wheels ω₃,₄ = (v ± ψ̇B/2)/r₃,₄ (3 = rear right, 4 = rear left), front wheels
  from the steering geometry; each measured by **teeth counting** (N_cog teeth, clock period
  T_c, so with angle and time quantisation) at ``wheel_rate`` Hz; the true radii differ from the
  nominal one (unequal tyre wear/pressure), which is what radius calibration must find;
* gyro — body rates (yaw rate on z) with bias and white noise at ``imu_rate`` Hz, plus an
  accelerometer (longitudinal/lateral acceleration + gravity);
* GNSS — latitude/longitude/altitude of the rear-axle centre at 1 Hz with 1.5 m noise, with an
  outage from 60 % to 85 % of the drive.

Stream names follow fuse's conventions: ``wheels`` with components ``fl fr rl rr`` (rad/s),
``gyr``, ``acc``, ``gnss`` (lat lon alt).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fusecli.models.sensors.gnss import LocalENU
from fusecli.models.sensors.wheels import wheel_speed_sensor


@dataclass
class CarSim:
    """A simulated drive: sensor arrays and truth."""

    t_imu_ns: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    t_wheel_ns: np.ndarray
    wheels: np.ndarray  # (N, 4) fl fr rl rr [rad/s], NaN where no tooth passed
    t_gnss_ns: np.ndarray
    gnss: np.ndarray  # (M, 3) lat lon alt
    t_truth_ns: np.ndarray
    truth: np.ndarray  # (K, 5) x y psi v yaw_rate
    radii: dict[str, float]
    reference: LocalENU
    params: dict[str, float] = field(default_factory=dict)


def hold_or_zero(omega: np.ndarray, max_hold: int) -> np.ndarray:
    """ABS-unit output: a sample with no tooth (NaN) repeats the last speed for up to
    ``max_hold`` samples, then reads 0 (the wheel stands still)."""
    out = omega.copy()
    last, run = 0.0, 0
    for k in range(out.size):
        if np.isnan(out[k]):
            run += 1
            out[k] = last if run <= max_hold else 0.0
        else:
            last, run = out[k], 0
    return out


def _profile(duration: float, rng: np.random.Generator, t: np.ndarray) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
    """Speed v(t) [m/s] and curvature κ(t) [1/m]: smooth random segments with a stop."""
    n_seg = max(int(duration / 12), 3)
    knots = np.linspace(0, duration, n_seg + 1)
    v_knots = rng.uniform(6.0, 16.0, n_seg + 1)
    v_knots[0] = 0.0
    v_knots[n_seg // 2] = 0.0  # a stop in the middle
    v_knots[-1] = 3.0
    k_knots = rng.choice([0.0, 0.0, 1 / 40, -1 / 40, 1 / 80, -1 / 120], n_seg + 1)
    # smooth interpolation (cosine ramps between knots)
    idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n_seg - 1)
    s = (t - knots[idx]) / (knots[idx + 1] - knots[idx])
    w = 0.5 - 0.5 * np.cos(np.pi * s)
    v = v_knots[idx] * (1 - w) + v_knots[idx + 1] * w
    kappa = k_knots[idx] * (1 - w) + k_knots[idx + 1] * w
    # real stops: standing still for the first 4 s and for 5 s at the middle knot
    v[t < 4.0] = 0.0
    mid = knots[n_seg // 2]
    late = t >= mid
    v_late = np.interp(t[late] - 5.0, t, v)
    v[late] = np.where(t[late] < mid + 5.0, 0.0, v_late)
    return v, kappa


def simulate_car(duration_s: float = 120.0, seed: int = 0, *, imu_rate: float = 100.0,
                 wheel_rate: float = 50.0, gnss_rate: float = 1.0, n_cog: int = 48,
                 clock_period: float = 1e-6, nominal_radius: float = 0.31,
                 radius_error: tuple[float, float, float, float] = (0.004, -0.003, 0.006, 0.002),
                 track: float = 1.62, wheelbase: float = 2.84, gyro_bias: float = 0.004,
                 gyro_noise: float = 0.002, gnss_noise: float = 1.5,
                 track_front: float = 1.51, gnss_latency: float = 0.0,
                 outage: tuple[float, float] | None = (0.60, 0.85),
                 reference: LocalENU | None = None) -> CarSim:
    """Simulate a drive; ``radius_error`` are the relative radius errors of fl fr rl rr.

    Geometry of the Audi A6 of ``../shared/data/audi_odometry``: rear track ``track``, front
    track ``track_front``, wheel base ``wheelbase``. ``gnss_latency`` [s]: each fix is the
    position that long before its stamp (a logger that records fixes when they arrive).
    (``sample_logs/car.csv`` was made before the front track had its own value: its front
    wheels sit at the rear track, 1.62 m, and its fixes have no latency.)"""
    rng = np.random.default_rng(seed)
    ref = reference or LocalENU(58.40511823, 15.59196162, 80.0)
    dt = 1e-3
    t = np.arange(0.0, duration_s + dt / 2, dt)
    v, kappa = _profile(duration_s, rng, t)
    yaw_rate = v * kappa
    psi = np.concatenate([[0.3], 0.3 + np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] * np.cos(psi[1:]) + v[:-1]
                                                 * np.cos(psi[:-1])) * dt)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] * np.sin(psi[1:]) + v[:-1]
                                                 * np.sin(psi[:-1])) * dt)])
    radii = {name: nominal_radius * (1 + e) for name, e in zip(("fl", "fr", "rl", "rr"),
                                                                radius_error, strict=True)}
    # ground speeds of the wheels: rear at ±B/2; front along the steered wheel directions
    v_rr = v + yaw_rate * track / 2
    v_rl = v - yaw_rate * track / 2
    v_fr = np.hypot(v + yaw_rate * track_front / 2, yaw_rate * wheelbase)
    v_fl = np.hypot(v - yaw_rate * track_front / 2, yaw_rate * wheelbase)
    t0_ns = 1_000_000_000
    ts_wheel = np.arange(0.0, duration_s, 1.0 / wheel_rate)
    wheels = np.column_stack([
        hold_or_zero(wheel_speed_sensor(t, np.maximum(vw, 0) / radii[name], ts_wheel, n_cog,
                                        clock_period), int(0.3 * wheel_rate))
        for name, vw in (("fl", v_fl), ("fr", v_fr), ("rl", v_rl), ("rr", v_rr))])
    ts_imu = np.arange(0.0, duration_s, 1.0 / imu_rate)
    wz = np.interp(ts_imu, t, yaw_rate)
    gyr = np.column_stack([np.zeros_like(wz), np.zeros_like(wz), wz])
    gyr += np.array([0.001, -0.002, gyro_bias]) + gyro_noise * rng.standard_normal(gyr.shape)
    a_lon = np.gradient(v, dt)
    acc = np.column_stack([np.interp(ts_imu, t, a_lon), np.interp(ts_imu, t, v * yaw_rate),
                           np.full(ts_imu.size, 9.81)]) + 0.05 * rng.standard_normal(
        (ts_imu.size, 3))
    ts_gnss = np.arange(0.0, duration_s, 1.0 / gnss_rate)
    if outage is not None:
        ts_gnss = ts_gnss[(ts_gnss < outage[0] * duration_s) | (ts_gnss > outage[1] * duration_s)]
    t_fix = ts_gnss - gnss_latency  # the instant each fix describes
    enu = np.column_stack([np.interp(t_fix, t, x), np.interp(t_fix, t, y),
                           np.zeros(ts_gnss.size)])
    enu += gnss_noise * rng.standard_normal(enu.shape) * np.array([1.0, 1.0, 1.5])
    lat, lon, alt = ref.to_lla(enu)
    tt = np.arange(0, t.size, 10)  # truth at 100 Hz
    return CarSim(
        t_imu_ns=t0_ns + np.round(ts_imu * 1e9).astype(np.int64), gyr=gyr, acc=acc,
        t_wheel_ns=t0_ns + np.round(ts_wheel * 1e9).astype(np.int64), wheels=wheels,
        t_gnss_ns=t0_ns + np.round(ts_gnss * 1e9).astype(np.int64),
        gnss=np.column_stack([lat, lon, alt]),
        t_truth_ns=t0_ns + np.round(t[tt] * 1e9).astype(np.int64),
        truth=np.column_stack([x[tt], y[tt], psi[tt], v[tt], yaw_rate[tt]]),
        radii=radii, reference=ref,
        params={"track": track, "track_front": track_front, "gnss_latency": gnss_latency,
                "wheelbase": wheelbase, "nominal_radius": nominal_radius,
                "n_cog": n_cog, "gyro_bias_z": gyro_bias},
    )
