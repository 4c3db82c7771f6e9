"""Wheel-speed sensor (teeth counting), wheel virtual sensors, and the curvature sensor.

Lecture 5, "Automotive example: wheel speed sensor / virtual sensors / odometry".

Teeth counting: in each sample interval the sensor counts the m teeth that passed and the n
clock cycles (period T_c) between the last tooth of the previous interval and the last tooth
of this one: ``ω(t_k) = 2π m / (N_cog T_c n)``. Errors: angle quantisation (m is an integer,
m = 0 gives no measurement → NaN), time quantisation (n is an integer: relative error up to
1/n), tooth-angle offsets δ (uneven teeth).

Wheel numbering (lecture's formulas taken as printed, yaw positive counter-clockwise, z up):
1 front right, 2 front left, 3 rear right, 4 rear left; rear wheels undriven, speed and
curvature referred to the rear-axle centre; track width B, wheel base L; radius r_i.

    v_x  = (ω₃r₃ + ω₄r₄)/2,              ψ̇ = (ω₃r₃ − ω₄r₄)/B,           R⁻¹ = ψ̇/v_x
    v₁ = v_x √((1 + ½R⁻¹B)² + (R⁻¹L)²),  v₂ = v_x √((1 − ½R⁻¹B)² + (R⁻¹L)²)
    s₁ = ω₁r₁/v₁ − 1,                    s₂ = ω₂r₂/v₂ − 1

*Misprint*: the odometry slide prints ``ψ̇ᵐ = v_xᵐ (2/B)(ω₃r₃ − ω₄r₄)/(ω₃r₃ + ω₄r₄ + 1)``.
Geometry (rear wheels at ±B/2 of a rigid body turning at ψ̇: ``v₃,₄ = v_x ± ψ̇B/2``) gives
``ψ̇ᵐ = v_xᵐ (2/B)(ω₃r₃ − ω₄r₄)/(ω₃r₃ + ω₄r₄) = (ω₃r₃ − ω₄r₄)/B`` — the "+1" does not belong
(it comes from the ratio form ``(ρ − 1)/(ρ + 1)``, ``ρ = ω₃r₃/(ω₄r₄)``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import SensorKernels, SensorModel, SensorParams, param

Array = np.ndarray


# ------------------------------------------------------------------------ teeth counting


def wheel_speed_from_counts(m: Array, n: Array, n_cog: int, clock_period: float) -> Array:
    """``ω = 2π m / (N_cog T_c n)`` [rad/s]; NaN where m or n is 0."""
    m = np.asarray(m, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = 2 * np.pi * m / (n_cog * clock_period * n)
    return np.where((m > 0) & (n > 0), out, np.nan)


def simulate_pulse_train(
    t: Array, omega: Array, n_cog: int, offsets: Array | None = None, angle0: float = 0.0
) -> Array:
    """Times at which teeth pass the sensor for wheel speed ω(t) ≥ 0 sampled at t.

    The wheel angle is the trapezoidal integral of ω (linear between samples of the angle);
    tooth k (of N_cog, cyclic) sits at ``2πk/N_cog + δ_k`` with optional offsets δ [rad].
    """
    t = np.asarray(t, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    if np.any(omega < 0):
        raise ValueError("simulate_pulse_train needs ω ≥ 0 (forward rotation)")
    angle = angle0 + np.concatenate([[0.0], np.cumsum(np.diff(t) * (omega[1:] + omega[:-1]) / 2)])
    pitch = 2 * np.pi / n_cog
    k0 = int(np.floor(angle[0] / pitch)) - 1
    k1 = int(np.ceil(angle[-1] / pitch)) + 1
    k = np.arange(k0, k1 + 1)
    tooth = k * pitch
    if offsets is not None:
        tooth = tooth + np.asarray(offsets, dtype=np.float64)[k % n_cog]
    tooth = tooth[(tooth > angle[0]) & (tooth <= angle[-1])]
    tooth.sort()
    # angle is non-decreasing; invert by interpolation on its strictly increasing part
    keep = np.concatenate([[True], np.diff(angle) > 0])
    return np.interp(tooth, angle[keep], t[keep])


def teeth_counting(
    pulse_times: Array, sample_times: Array, n_cog: int, clock_period: float
) -> tuple[Array, Array, Array]:
    """Sample a pulse train like the ABS unit: returns ``(ω_k, m_k, n_k)`` per sample time.

    Pulse times are quantised to the clock (``floor(t/T_c)``); m_k counts pulses in
    ``(t_{k−1}, t_k]``; n_k is the number of clock cycles between the last pulse before
    ``t_{k−1}`` and the last pulse before ``t_k``. ω_k is NaN when no tooth passed (m = 0) or
    no earlier pulse exists.
    """
    ticks = np.floor(np.asarray(pulse_times, dtype=np.float64) / clock_period).astype(np.int64)
    s = np.asarray(sample_times, dtype=np.float64)
    last = np.searchsorted(pulse_times, s, side="right") - 1  # index of last pulse ≤ t_k
    m = np.zeros(len(s), dtype=np.int64)
    n = np.zeros(len(s), dtype=np.int64)
    for k in range(1, len(s)):
        m[k] = last[k] - last[k - 1]
        if m[k] > 0 and last[k - 1] >= 0:
            n[k] = ticks[last[k]] - ticks[last[k - 1]]
        else:
            m[k] = 0
    return wheel_speed_from_counts(m, n, n_cog, clock_period), m, n


def wheel_speed_sensor(
    t: Array, omega: Array, sample_times: Array, n_cog: int = 48, clock_period: float = 1e-6,
    offsets: Array | None = None,
) -> Array:
    """Simulated wheel-speed measurements ω_k [rad/s] of a true speed ω(t) (for `fuse simulate`)."""
    pulses = simulate_pulse_train(t, omega, n_cog, offsets)
    return teeth_counting(pulses, sample_times, n_cog, clock_period)[0]


# ------------------------------------------------------------------------ virtual sensors


def _w4(omega: Array, radii: Array) -> Array:
    omega = np.asarray(omega, dtype=np.float64)
    if omega.shape[-1] != 4:
        raise ValueError("wheel speeds must have 4 columns (ω₁, ω₂, ω₃, ω₄)")
    return omega * np.asarray(radii, dtype=np.float64)


def virtual_speed(omega: Array, radii: Array) -> Array:
    """``v_x = (ω₃r₃ + ω₄r₄)/2`` from (…, 4) wheel speeds [rad/s] and radii [m]."""
    v = _w4(omega, radii)
    return (v[..., 2] + v[..., 3]) / 2


def virtual_yaw_rate(omega: Array, radii: Array, track: float) -> Array:
    """``ψ̇ = (ω₃r₃ − ω₄r₄)/B`` (counter-clockwise positive, wheels 3 right, 4 left)."""
    v = _w4(omega, radii)
    return (v[..., 2] - v[..., 3]) / track


def odometry_inputs(omega: Array, radii: Array, track: float) -> tuple[Array, Array]:
    """The odometry virtual sensors ``(v_xᵐ, ψ̇ᵐ)`` (ψ̇ᵐ without the slide's "+1")."""
    v = _w4(omega, radii)
    s = v[..., 2] + v[..., 3]
    vx = s / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s != 0, (v[..., 2] - v[..., 3]) / s, 0.0)
    return vx, vx * 2 / track * ratio


def front_wheel_speeds(vx: Array, curv: Array, track: float, wheelbase: float) -> tuple[Array,
                                                                                       Array]:
    """Ground speeds ``(v₁, v₂)`` of the front wheels from v_x and curvature R⁻¹."""
    vx = np.asarray(vx, dtype=np.float64)
    curv = np.asarray(curv, dtype=np.float64)
    v1 = vx * np.sqrt((1 + 0.5 * curv * track) ** 2 + (curv * wheelbase) ** 2)
    v2 = vx * np.sqrt((1 - 0.5 * curv * track) ** 2 + (curv * wheelbase) ** 2)
    return v1, v2


def wheel_slips(omega: Array, radii: Array, track: float, wheelbase: float) -> tuple[Array,
                                                                                    Array]:
    """Front (driven) wheel slips ``s₁ = ω₁r₁/v₁ − 1``, ``s₂ = ω₂r₂/v₂ − 1``."""
    v = _w4(omega, radii)
    vx = virtual_speed(omega, radii)
    with np.errstate(divide="ignore", invalid="ignore"):
        curv = virtual_yaw_rate(omega, radii, track) / vx
    v1, v2 = front_wheel_speeds(vx, curv, track, wheelbase)
    return v[..., 0] / v1 - 1, v[..., 1] / v2 - 1


def wheel_ground_speeds(vx: Array, yaw_rate: Array, track: float, wheelbase: float) -> Array:
    """Ground speeds (…, 4) of the four contact points of a rigid car (no lateral slip at the
    rear axle), from rigid-body geometry: the truth the virtual sensors are checked against."""
    vx = np.asarray(vx, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    out = []
    for lon, lat in ((wheelbase, -track / 2), (wheelbase, track / 2), (0.0, -track / 2),
                     (0.0, track / 2)):
        out.append(np.hypot(vx - r * lat, r * lon))
    return np.stack(out, axis=-1)


# ------------------------------------------------------------------------ sensor models


@njit(cache=True)
def speed_h(x: Array, idx: Array, p: Array) -> Array:
    """Speed: state v, else ‖(vx, vy)‖."""
    if idx[0] >= 0:
        return np.array([x[idx[0]]])
    return np.array([np.hypot(x[idx[1]], x[idx[2]])])


@njit(cache=True)
def speed_H(x: Array, idx: Array, p: Array) -> Array:
    """Jacobian of speed_h."""
    H = np.zeros((1, x.shape[0]))
    if idx[0] >= 0:
        H[0, idx[0]] = 1.0
    else:
        s = np.hypot(x[idx[1]], x[idx[2]])
        if s > 0:
            H[0, idx[1]] = x[idx[1]] / s
            H[0, idx[2]] = x[idx[2]] / s
    return H


@njit(cache=True)
def pick_h(x: Array, idx: Array, p: Array) -> Array:
    """The first present state among idx (a one-component direct measurement)."""
    for j in idx:
        if j >= 0:
            return np.array([x[j]])
    return np.array([np.nan])


@njit(cache=True)
def pick_H(x: Array, idx: Array, p: Array) -> Array:
    """Jacobian of pick_h."""
    H = np.zeros((1, x.shape[0]))
    for j in idx:
        if j >= 0:
            H[0, j] = 1.0
            break
    return H


@dataclasses.dataclass(frozen=True)
class WheelParams(SensorParams):
    """Parameters shared by the wheel virtual sensors."""

    radii: tuple[float, float, float, float] = param(
        (0.3, 0.3, 0.3, 0.3), "wheel radii r₁…r₄ (1 FR, 2 FL, 3 RR, 4 RL)", unit="m")
    track: float = param(1.5, "track width B", unit="m")
    wheelbase: float = param(2.7, "wheel base L", unit="m")


@dataclasses.dataclass(frozen=True)
class WheelSpeedParams(WheelParams):
    """Parameters of ``wheel_virtual_speed``."""

    std: float | tuple[float, ...] = param(0.1, "noise std", unit="m/s")


@dataclasses.dataclass(frozen=True)
class WheelYawRateParams(WheelParams):
    """Parameters of ``wheel_virtual_yaw_rate``."""

    std: float | tuple[float, ...] = param(0.01, "noise std", unit="rad/s")


class _AnyOf(SensorModel):
    """Binds to the first present state group (no required states)."""

    groups: tuple[tuple[str, ...], ...] = ()

    def indices(self, state_names: tuple[str, ...] | list[str]) -> Array:
        """Index array; at least one group must be fully present."""
        names = set(state_names)
        if not any(all(s in names for s in g) for g in self.groups):
            raise ModelError(
                f"sensor '{self.name}' needs one of the state groups "
                f"{' / '.join('(' + ', '.join(g) + ')' for g in self.groups)}; the motion "
                f"model has {', '.join(state_names)}", where=self.where)
        idx = super().indices(state_names)
        # a group that is only partly present must not be used
        pos = 0
        for g in self.groups:
            if not all(s in names for s in g):
                idx[pos : pos + len(g)] = -1
            pos += len(g)
        return idx


class WheelVirtualSpeed(_AnyOf):
    """Virtual speed sensor ``v_x = (ω₃r₃ + ω₄r₄)/2`` from the undriven rear wheels.

    Measures ``speed`` [m/s]; binds to state ``v`` (ct_polar) or to ``‖(vx, vy)‖``
    (ct_cartesian, 2-D kinematics). Convert raw wheel speeds with ``from_wheels(ω)``.
    """

    name = "wheel_virtual_speed"
    Params = WheelSpeedParams
    meas_names = ("speed",)
    meas_units = ("m/s",)
    optional_states = ("v", "vx", "vy")
    groups = (("v",), ("vx", "vy"))
    kernels = SensorKernels(speed_h, speed_H)
    equations = """
y = v (or ‖(vX, vY)‖),   measured as v_x = (ω₃r₃ + ω₄r₄)/2
"""

    def from_wheels(self, omega: Array) -> Array:
        """Measurement from (N, 4) wheel angular speeds [rad/s]."""
        return virtual_speed(omega, self.params.radii)


class WheelVirtualYawRate(_AnyOf):
    """Virtual yaw-rate sensor ``ψ̇ = (ω₃r₃ − ω₄r₄)/B`` from the rear wheels.

    Measures ``yaw_rate`` [rad/s]; binds to state ``omega`` (coordinated turn) or ``psi_dot``
    (yaw, order ≥ 2). Convert raw wheel speeds with ``from_wheels(ω)``.
    """

    name = "wheel_virtual_yaw_rate"
    Params = WheelYawRateParams
    meas_names = ("yaw_rate",)
    meas_units = ("rad/s",)
    optional_states = ("omega", "psi_dot")
    groups = (("omega",), ("psi_dot",))
    kernels = SensorKernels(pick_h, pick_H)
    equations = """
y = ω (turn rate),   measured as ψ̇ = (ω₃r₃ − ω₄r₄)/B
"""

    def from_wheels(self, omega: Array) -> Array:
        """Measurement from (N, 4) wheel angular speeds [rad/s]."""
        return virtual_yaw_rate(omega, self.params.radii, self.params.track)


@dataclasses.dataclass(frozen=True)
class CurvatureParams(SensorParams):
    """Parameters of ``curvature``."""

    std: float | tuple[float, ...] = param(1e-3, "noise std", unit="1/m")


class Curvature(SensorModel):
    """Curvature (inverse turn radius) measurement ``y = R⁻¹ + e``, e.g. from a lane camera.

    Measures ``curv`` [1/m]; needs state ``curv`` (``ct_body``).
    """

    name = "curvature"
    Params = CurvatureParams
    meas_names = ("curv",)
    meas_units = ("1/m",)
    required_states = ("curv",)
    kernels = SensorKernels(pick_h, pick_H)
    equations = """
y = R⁻¹ + e
"""
