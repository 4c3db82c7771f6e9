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

    def describe(self) -> str:
        """As the base, but absent scale factors count as 1, not 0."""
        return super().describe().replace("kl, kr (0 if absent)", "kl, kr (1 if absent)")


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
    kernels = SensorKernels(yaw_gyro_h, yaw_gyro_H)
    equations = """
y = ω + b_gz + e;   ∂y/∂ω = 1,  ∂y/∂b_gz = 1
"""

    def _param_vector(self) -> Array:
        return np.array([self.params.bias], dtype=np.float64)
