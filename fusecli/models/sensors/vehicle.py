"""Vehicle sensors: the rear wheels' raw angular speeds and the yaw-rate gyro.

Lecture 5, "Automotive example". Wheel numbering as in ``wheels``: 3 rear right, 4 rear left;
yaw positive counter-clockwise (z up), so in a left turn (ω > 0) the right wheel is the outer
one and turns faster. With the rear wheels at ±B/2 of the rear-axle centre of a rigid car
that moves at speed v along its heading (no lateral slip):

    ground speeds     v_rl = v − ωB/2,                v_rr = v + ωB/2
    angular speeds    ω_rl = (v − ωB/2)/(r₀ k_l),     ω_rr = (v + ωB/2)/(r₀ k_r)

with r₀ the nominal radius and k_l, k_r the radius scale factors (true radius r₀k).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import SensorKernels, SensorModel, SensorParams, param

Array = np.ndarray


@njit(cache=True)
def _scale(x: Array, j: int) -> float:
    """Scale factor state x[j], or 1 when the state is absent (j = −1)."""
    return x[j] if j >= 0 else 1.0


@njit(cache=True)
def rear_wheels_h(x: Array, idx: Array, p: Array) -> Array:
    """``(ω_rl, ω_rr)`` with idx = (v, omega, kl, kr), p = (B, r₀)."""
    v, om = x[idx[0]], x[idx[1]]
    kl, kr = _scale(x, idx[2]), _scale(x, idx[3])
    half = 0.5 * p[0] * om
    return np.array([(v - half) / (p[1] * kl), (v + half) / (p[1] * kr)])


@njit(cache=True)
def rear_wheels_H(x: Array, idx: Array, p: Array) -> Array:
    """Analytic Jacobian of rear_wheels_h w.r.t. v, omega and (when present) kl, kr."""
    v, om = x[idx[0]], x[idx[1]]
    kl, kr = _scale(x, idx[2]), _scale(x, idx[3])
    B, r0 = p[0], p[1]
    H = np.zeros((2, x.shape[0]))
    H[0, idx[0]] = 1.0 / (r0 * kl)
    H[0, idx[1]] = -0.5 * B / (r0 * kl)
    H[1, idx[0]] = 1.0 / (r0 * kr)
    H[1, idx[1]] = 0.5 * B / (r0 * kr)
    if idx[2] >= 0:
        H[0, idx[2]] = -(v - 0.5 * B * om) / (r0 * kl * kl)
    if idx[3] >= 0:
        H[1, idx[3]] = -(v + 0.5 * B * om) / (r0 * kr * kr)
    return H


@njit(cache=True)
def _front_speed(a: float, b: float) -> tuple[float, float, float]:
    """``s = sign(a)·√(a² + b²)`` and its partials ``∂s/∂a``, ``∂s/∂b`` (limit 1, 0 at 0)."""
    n = np.hypot(a, b)
    if n < 1e-9:
        return 0.0, 1.0, 0.0
    sg = 1.0 if a >= 0.0 else -1.0
    return sg * n, abs(a) / n, sg * b / n


@njit(cache=True)
def four_wheels_h(x: Array, idx: Array, p: Array) -> Array:
    """``(ω_fl, ω_fr, ω_rl, ω_rr)`` with idx = (v, omega, kfl, kfr, krl, krr), p = (B_f, B_r,
    L, r₀)."""
    v, om = x[idx[0]], x[idx[1]]
    Bf, Br, L, r0 = p[0], p[1], p[2], p[3]
    sfl = _front_speed(v - 0.5 * Bf * om, L * om)[0]
    sfr = _front_speed(v + 0.5 * Bf * om, L * om)[0]
    return np.array([sfl / (r0 * _scale(x, idx[2])), sfr / (r0 * _scale(x, idx[3])),
                     (v - 0.5 * Br * om) / (r0 * _scale(x, idx[4])),
                     (v + 0.5 * Br * om) / (r0 * _scale(x, idx[5]))])


@njit(cache=True)
def four_wheels_H(x: Array, idx: Array, p: Array) -> Array:
    """Analytic Jacobian of four_wheels_h w.r.t. v, omega and (when present) the scales."""
    v, om = x[idx[0]], x[idx[1]]
    Bf, Br, L, r0 = p[0], p[1], p[2], p[3]
    H = np.zeros((4, x.shape[0]))
    for i in range(4):
        sign = -1.0 if i % 2 == 0 else 1.0  # left wheels inner in a left turn (ω > 0)
        k = _scale(x, idx[2 + i])
        if i < 2:
            s, da, db = _front_speed(v + sign * 0.5 * Bf * om, L * om)
            dv, dom = da, sign * 0.5 * Bf * da + L * db
        else:
            s, dv, dom = v + sign * 0.5 * Br * om, 1.0, sign * 0.5 * Br
        H[i, idx[0]] += dv / (r0 * k)
        H[i, idx[1]] += dom / (r0 * k)
        if idx[2 + i] >= 0:
            H[i, idx[2 + i]] = -s / (r0 * k * k)
    return H


@njit(cache=True)
def yaw_gyro_h(x: Array, idx: Array, p: Array) -> Array:
    """``ω + b`` with idx = (omega, bgz), p = (fixed bias used when bgz is absent,)."""
    b = x[idx[1]] if idx[1] >= 0 else p[0]
    return np.array([x[idx[0]] + b])


@njit(cache=True)
def yaw_gyro_H(x: Array, idx: Array, p: Array) -> Array:
    """``∂y/∂ω = 1``, ``∂y/∂bgz = 1``."""
    H = np.zeros((1, x.shape[0]))
    H[0, idx[0]] = 1.0
    if idx[1] >= 0:
        H[0, idx[1]] = 1.0
    return H


@dataclasses.dataclass(frozen=True)
class RearWheelSpeedsParams(SensorParams):
    """Parameters of ``rear_wheel_speeds``."""

    std: float | tuple[float, ...] = param(
        0.05, "noise std of each wheel's angular speed (rl, rr), one value or two",
        unit="rad/s")
    track: float = param(1.62, "rear track width B", unit="m")
    nominal_radius: float = param(0.31, "nominal rear wheel radius r₀ (true = r₀·k)", unit="m")


class RearWheelSpeeds(SensorModel):
    """Rear wheel angular speeds ``(ω_rl, ω_rr)`` from speed, yaw rate and radius scales.

    Measures ``rl, rr`` [rad/s] (teeth-counting wheel speeds of the undriven rear wheels, 4
    rear left and 3 rear right). Needs ``v, omega`` (``ct_polar``, ``vehicle_ct``); uses the
    radius scale factors ``kl, kr`` when the state has them (1 otherwise)::

        ω_rl = (v − ω B/2)/(r₀ k_l),   ω_rr = (v + ω B/2)/(r₀ k_r)

    ``∂ω_rl/∂v = 1/(r₀k_l)``, ``∂ω_rl/∂ω = −B/(2r₀k_l)``, ``∂ω_rl/∂k_l = −ω_rl/k_l`` (and
    the mirror for rr, with +B/2). Assumes a rigid car without lateral slip at the rear axle
    and rear wheels rolling without longitudinal slip (undriven, no hard braking).

    The default std 0.05 rad/s covers the teeth-counting error at 50 Hz and 48 teeth
    (dominated by the ~13 ms averaging lag times the wheel acceleration, ≈ 0.03 rad/s above
    3 m/s in ``fuse simulate car``); below ~2 m/s, where intervals without a tooth are held
    or read 0, errors reach tenths of rad/s — raise std or gate there.

    Why raw wheel speeds rather than the virtual sensors ``v_x = r₀(k_r ω_rr + k_l ω_rl)/2``
    and ``ψ̇ = r₀(k_r ω_rr − k_l ω_rl)/B``: both virtual values are made of the same two
    readings and the same two radii, so their errors are correlated — a radius error
    δk_l, δk_r moves them together, by ``≈ −v(δk_l + δk_r)/2`` and ``≈ v(δk_l − δk_r)/B``
    (state-dependent, not white), and with unequal wheel noise their measurement noise is
    correlated too (``cov = r₀²(k_r²σ_rr² − k_l²σ_rl²)/(2B)``). Fed as two independent
    measurements with fixed radii that correlation is ignored and the radii cannot be
    estimated without putting the measured ω into h. Measured raw, each wheel's noise is its
    own teeth-counting error, the radii enter h as states, and the filter sees the exact
    coupling — this is what makes ``kl``, ``kr`` observable (common scale against GNSS
    distance, difference against the gyro's yaw rate). Caveat: the averaging-lag part of the
    error is common to both wheels when they accelerate together (correlation ≈ 0.99 in the
    simulator), so it mostly enters v, not the yaw rate; it is treated as white here.
    """

    name = "rear_wheel_speeds"
    Params = RearWheelSpeedsParams
    meas_names = ("rl", "rr")
    meas_units = ("rad/s", "rad/s")
    required_states = ("v", "omega")
    optional_states = ("kl", "kr")
    absent_value = "1"  # scale factors
    kernels = SensorKernels(rear_wheels_h, rear_wheels_H)
    equations = """
ω_rl = (v − ω B/2)/(r₀ k_l),   ω_rr = (v + ω B/2)/(r₀ k_r)      (k = 1 when not a state)
"""

    def _setup(self) -> None:
        if not self.params.track > 0 or not self.params.nominal_radius > 0:
            raise ModelError(
                f"sensor '{self.name}' needs positive 'track' and 'nominal_radius', got "
                f"{self.params.track!r}, {self.params.nominal_radius!r}", where=self.where)

    def _param_vector(self) -> Array:
        return np.array([self.params.track, self.params.nominal_radius], dtype=np.float64)



@dataclasses.dataclass(frozen=True)
class FourWheelSpeedsParams(SensorParams):
    """Parameters of ``four_wheel_speeds``."""

    std: float | tuple[float, ...] = param(
        0.05, "noise std of each wheel's angular speed (fl, fr, rl, rr), one value or four",
        unit="rad/s")
    track_front: float = param(1.51, "front track width B_f", unit="m")
    track_rear: float = param(1.62, "rear track width B_r", unit="m")
    wheelbase: float = param(2.84, "wheel base L (rear axle to front axle)", unit="m")
    nominal_radius: float = param(0.31, "nominal wheel radius r₀ (true = r₀·k)", unit="m")


class FourWheelSpeeds(SensorModel):
    """All four wheels' angular speeds from speed, yaw rate and radius scales.

    Measures ``fl, fr, rl, rr`` [rad/s]. Needs ``v, omega`` (``vehicle_4w``, ``ct_polar``);
    uses the scale factors ``kfl, kfr, krl, krr`` when present (1 otherwise). A rigid car
    whose rear-axle centre moves at v along its heading and turns at ω has, at a wheel at
    (x, y) in the body frame (x forward, y left), the ground velocity ``(v − ωy, ωx)``. A
    wheel rolls along its ground velocity without lateral slip whatever its steering angle,
    so its speed is that velocity's norm — the front wheels (x = L, y = ±B_f/2) say
    ``√((v ∓ ωB_f/2)² + (ωL)²)`` without the steering angle being known (lecture 5's
    virtual-sensor relation ``v₁,₂ = v_x√((1 ± ½R⁻¹B)² + (R⁻¹L)²)`` with R⁻¹ = ω/v)::

        ω_fl = √((v − ωB_f/2)² + (ωL)²)/(r₀k_fl),   ω_fr = √((v + ωB_f/2)² + (ωL)²)/(r₀k_fr)
        ω_rl = (v − ωB_r/2)/(r₀k_rl),              ω_rr = (v + ωB_r/2)/(r₀k_rr)

    (the front norms carry the sign of ``v ∓ ωB_f/2``, so reversing is signed like the rear
    wheels). The front pair's difference gives the yaw rate a second time, with its own
    radius errors, so four wheels halve the heading drift of a scale-difference error
    compared with the rear pair alone. Driven wheels slip by ~0.1–1 % under traction: that
    enters the noise (raise std for a hard-driven car).
    """

    name = "four_wheel_speeds"
    Params = FourWheelSpeedsParams
    meas_names = ("fl", "fr", "rl", "rr")
    meas_units = ("rad/s",) * 4
    required_states = ("v", "omega")
    optional_states = ("kfl", "kfr", "krl", "krr")
    absent_value = "1"  # scale factors
    kernels = SensorKernels(four_wheels_h, four_wheels_H)
    equations = """
ω_fl = √((v − ωB_f/2)² + (ωL)²)/(r₀k_fl),  ω_fr = √((v + ωB_f/2)² + (ωL)²)/(r₀k_fr)
ω_rl = (v − ωB_r/2)/(r₀k_rl),             ω_rr = (v + ωB_r/2)/(r₀k_rr)     (k = 1 if absent)
"""

    def _setup(self) -> None:
        pr = self.params
        vals = (pr.track_front, pr.track_rear, pr.wheelbase, pr.nominal_radius)
        if not all(np.isfinite(v) and v > 0 for v in vals):
            raise ModelError(
                f"sensor '{self.name}' needs positive track_front, track_rear, wheelbase and "
                f"nominal_radius, got {vals}", where=self.where)

    def _param_vector(self) -> Array:
        pr = self.params
        return np.array([pr.track_front, pr.track_rear, pr.wheelbase, pr.nominal_radius],
                        dtype=np.float64)



@dataclasses.dataclass(frozen=True)
class YawRateGyroParams(SensorParams):
    """Parameters of ``yaw_rate_gyro``."""

    std: float | tuple[float, ...] = param(0.005, "noise std", unit="rad/s")
    bias: float = param(0.0, "fixed bias when the state has no bgz", unit="rad/s")


class YawRateGyro(SensorModel):
    """Yaw-rate gyro (z axis, up): ``y = ω + b_gz + e``.

    Measures ``yaw_rate`` [rad/s] (the gyro's z component, counter-clockwise positive).
    Needs ``omega`` (``ct_polar``, ``ct_cartesian``, ``vehicle_ct``); uses the bias state
    ``bgz`` when present, else the fixed parameter ``bias``. Assumes the gyro z axis is
    vertical (level mounting, flat road).
    """

    name = "yaw_rate_gyro"
    Params = YawRateGyroParams
    meas_names = ("yaw_rate",)
    meas_units = ("rad/s",)
    required_states = ("omega",)
    optional_states = ("bgz",)
    absent_value = "the bias parameter"  # y = ω + bias without a bgz state
    kernels = SensorKernels(yaw_gyro_h, yaw_gyro_H)
    equations = """
y = ω + b_gz + e;   ∂y/∂ω = 1,  ∂y/∂b_gz = 1
"""

    def _param_vector(self) -> Array:
        return np.array([self.params.bias], dtype=np.float64)
