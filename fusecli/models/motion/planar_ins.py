"""Planar inertial navigation: a ground vehicle dead-reckoned from its forward accelerometer and
its gyros (inputs), with the pitch and the gyro biases as states — IMU + GNSS fusion in a car.

Lecture 5: the translational kinematics with the sensed acceleration as the *input* (``w`` of
the n-integrator table is the motion input when "sensed motion is used as an input rather
than as a measurement") combined with the 2-D rotational kinematics ``ψ̇ = ω`` driven by the
gyro, and the polar-velocity coordinated turn's position equations ``Ẋ = v cos h,
Ẏ = v sin h`` (the car's velocity points along its heading: no lateral slip). Bias states as
in the rigid-body model (``ḃ = w_b``). The pitch is a state because gravity's share along the
forward axis, ``g sin θ``, changes with the road grade: on the highway log a 2 % ramp is
0.2 m/s², 90 m of position error in a 30 s outage; the pitch gyro follows the grade.
The process noise is the sensors' own white noise (density from a recording at rest or the
data sheet) plus slow bias random walks, so nothing has to be tuned to the manoeuvres.
"""

from __future__ import annotations

import cmath
import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.sampling import phi012

Array = np.ndarray

_N = 7
_NW = 5
G0 = 9.81  # gravity [m/s²]


@njit(cache=True)
def _rates(x: Array, u: Array, w: Array) -> tuple[float, float]:
    """Speed rate ``a = a_x + g sin θ + w_a`` and yaw rate about the world's up axis
    ``ω = cos θ (ω_z − b_gz) − sin θ ω_x + w_g``, at the start-of-step pitch θ."""
    th = x[4]
    return (u[0] + G0 * np.sin(th) + w[0],
            np.cos(th) * (u[4] - x[6]) - np.sin(th) * u[2] + w[1])


@njit(cache=True)
def _pitch_rate(x: Array, u: Array, p: Array) -> float:
    """``q = ω_y − b_gy − (r a_y − v (r² − σ_r²))/g`` with ``r = ω_z − b_gz``: the pitch rate
    less ``r sin φ``, the roll from the lateral accelerometer ``sin φ = (a_y − v r)/g``, with
    the noise variance σ_r² = p[1] taken out of r² (p[0] = 1; p[0] = 0: no roll term)."""
    r = u[4] - x[6]
    return u[3] - x[5] - p[0] * (r * u[1] - x[2] * (r * r - p[1])) / G0


@njit(cache=True)
def planar_ins_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``Ẋ = v cos h, Ẏ = v sin h, v̇ = a, ḣ = ω, θ̇ = q + w_p, ḃ = w_b``."""
    a, om = _rates(x, u, w)
    return np.array([x[2] * np.cos(x[3]), x[2] * np.sin(x[3]), a, om,
                     _pitch_rate(x, u, p) + w[2], w[3], w[4]])


@njit(cache=True)
def _moments(om: float, T: float) -> tuple[complex, complex, complex]:
    """``E_k = ∫₀ᵀ t^k e^{iωt} dt = T^{k+1} φ_k(iωT)`` for k = 0, 1, 2 (smooth at ω = 0)."""
    p0, p1, p2 = phi012(complex(0.0, om * T))
    return T * p0, T * T * p1, T * T * T * p2


@njit(cache=True)
def planar_ins_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Step with a, ω, q held over T: ``P⁺ = P + e^{ih}(v E₀ + a E₁)``, ``θ⁺ = θ + qT``."""
    a, om = _rates(x, u, w)
    E0, E1, _ = _moments(om, T)
    d = cmath.exp(1j * x[3]) * (x[2] * E0 + a * E1)
    return np.array([x[0] + d.real, x[1] + d.imag, x[2] + a * T, x[3] + om * T,
                     x[4] + (_pitch_rate(x, u, p) + w[2]) * T, x[5] + T * w[3],
                     x[6] + T * w[4]])


@njit(cache=True)
def planar_ins_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Analytic ``F = ∂f/∂x`` and ``G = ∂f/∂w`` at w = 0 (see the class docstring)."""
    w0 = np.zeros(_NW)
    a, om = _rates(x, u, w0)
    v, th = x[2], x[4]
    c, s = np.cos(th), np.sin(th)
    da_dth = G0 * c
    dom_dth = -s * (u[4] - x[6]) - c * u[2]
    r = u[4] - x[6]
    dq_dv = p[0] * (r * r - p[1]) / G0
    dq_dbg = p[0] * (u[1] - 2.0 * v * r) / G0
    dom_dbg = -c
    E0, E1, E2 = _moments(om, T)
    eh = cmath.exp(1j * x[3])
    d = eh * (v * E0 + a * E1)
    dh = 1j * d                         # ∂Δ/∂h
    dv = eh * E0                        # ∂Δ/∂v
    da = eh * E1                        # ∂Δ/∂a
    dom = 1j * eh * (v * E1 + a * E2)   # ∂Δ/∂ω
    dth = da * da_dth + dom * dom_dth
    dbg = dom * dom_dbg
    F = np.eye(_N)
    F[0, 2], F[1, 2] = dv.real, dv.imag
    F[0, 3], F[1, 3] = dh.real, dh.imag
    F[0, 4], F[1, 4] = dth.real, dth.imag
    F[0, 6], F[1, 6] = dbg.real, dbg.imag
    F[2, 4] = T * da_dth
    F[3, 4] = T * dom_dth
    F[3, 6] = T * dom_dbg
    F[4, 2] = T * dq_dv
    F[4, 5] = -T
    F[4, 6] = T * dq_dbg
    G = np.zeros((_N, _NW))
    G[0, 0], G[1, 0] = da.real, da.imag
    G[0, 1], G[1, 1] = dom.real, dom.imag
    G[2, 0] = T
    G[3, 1] = T
    G[4, 2] = T
    G[5, 3] = T
    G[6, 4] = T
    return F, G


@njit(cache=True)
def planar_ins_A(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂x``: ct_polar's position rows, the pitch in v̇ and ḣ, −1 from each bias."""
    A = np.zeros((_N, _N))
    c, s = np.cos(x[3]), np.sin(x[3])
    ct, st = np.cos(x[4]), np.sin(x[4])
    A[0, 2], A[0, 3] = c, -x[2] * s
    A[1, 2], A[1, 3] = s, x[2] * c
    A[2, 4] = G0 * ct
    A[3, 4] = -st * (u[4] - x[6]) - ct * u[2]
    A[3, 6] = -ct
    r = u[4] - x[6]
    A[4, 2] = p[0] * (r * r - p[1]) / G0
    A[4, 5] = -1.0
    A[4, 6] = p[0] * (u[1] - 2.0 * x[2] * r) / G0
    return A


@njit(cache=True)
def planar_ins_Bw(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂w``: w_a on v̇, w_g on ḣ, w_p on θ̇, one random walk per gyro bias."""
    B = np.zeros((_N, _NW))
    for i in range(_NW):
        B[2 + i, i] = 1.0
    return B


@dataclasses.dataclass(frozen=True)
class PlanarInsParams(MotionParams):
    """Parameters of ``planar_ins`` (noise densities; ``noise`` overrides them as PSDs)."""

    noise: float | tuple[float, ...] | None = param(
        None, "process-noise PSDs (w_a, w_g, w_p, w_bgy, w_bgz), one value or five; unset "
        "(default): the squares of the densities below", unit="[w]²·s")
    acc_noise: float = param(
        0.05, "white noise density of the forward accelerometer (vibration included)",
        unit="m/s²/√Hz")
    gyro_noise: float = param(0.002, "white noise density of the yaw-rate (z) gyro",
                              unit="rad/s/√Hz")
    pitch_gyro_noise: float = param(0.002, "white noise density of the pitch-rate (y) gyro",
                                    unit="rad/s/√Hz")
    gyro_bias_rw: float = param(1e-4, "random walk of the two gyro biases", unit="rad/s/√s")
    lateral_roll: bool = param(
        False, "correct the pitch rate for the roll seen by the lateral accelerometer "
        "(sin φ = (a_y − v·ω)/g; the y gyro reads ω·sin φ of a turn as pitch)")
    yaw_rate_var: float = param(
        0.0, "variance of one yaw-rate sample's noise σ_r² (the roll term's v·r² would "
        "rectify it into a pitch-rate bias v·σ_r²/g: it is subtracted)", unit="(rad/s)²")


class PlanarIns(MotionModel):
    """Planar INS: position, speed, heading and pitch from the IMU (inputs), gyro biases.

    State order ``px, py`` [m] (world ENU), ``v`` [m/s] (speed along the heading), ``h``
    [rad] (heading from the x/east axis, counter-clockwise, not wrapped), ``theta`` [rad]
    (pitch of the IMU's forward axis about its y/left axis, positive nose *down*: mounting
    pitch plus road grade), ``b_gy``, ``b_gz`` [rad/s] (pitch- and yaw-gyro biases). Inputs
    ``a_x, a_y`` [m/s²] (forward and lateral specific force), ``omega_x, omega_y, omega_z``
    [rad/s] (the three gyro axes: x forward, y left, z up). Noise
    ``w = (w_a, w_g, w_p, w_bgy, w_bgz)``: the sensors' white noise on the speed, heading and
    pitch rates, and the bias random walks.

    Continuous (specific force ``a_x = v̇ − g sin θ``; the world's up axis is
    ``(−sin θ, sin φ cos θ, cos φ cos θ)`` in the IMU frame, so the yaw rate is the gyro's rate
    about it, at φ = 0; the Euler pitch rate is ``θ̇ = ω_y cos φ − ω_z sin φ`` (lecture 5,
    Euler rotation), with the roll φ from the lateral specific force
    ``a_y = v ψ̇ + g sin φ``)::

        Ẋ = v cos h,  Ẏ = v sin h,  v̇ = a_x + g sin θ + w_a,
        ḣ = cos θ (ω_z − b_gz) − sin θ ω_x + w_g,  θ̇ = q + w_p,  ḃ = w_b,
        q = ω_y − b_gy − (r a_y − v (r² − σ_r²))/g,  r = ω_z − b_gz      (cos φ ≈ 1)

    (``lateral_roll``; without it ``q = ω_y − b_gy``). ``r² − σ_r²`` is the unbiased square of
    the noisy sample rate: ``v r²/g`` alone would turn the yaw gyro's white noise into a pitch
    rate bias ``v σ_r²/g`` (0.002 rad/s at 20 m/s with σ_r = 0.031 rad/s).

    Discrete (inputs held over T, ZOH; a and ω evaluated at the start-of-step θ)::

        P⁺ = P + e^{ih} (v E₀ + a E₁),  E_k = ∫₀ᵀ t^k e^{iωt} dt = T^{k+1} φ_k(iωT)
        v⁺ = v + aT,  h⁺ = h + ωT,  θ⁺ = θ + qT,  b⁺ = b + T w_b

    with ``P = X + iY``: the exact integral of ``(v + at) e^{i(h + ωt)}`` (smooth at ω = 0,
    no division by ω) for a, ω constant over the step; holding θ's effect on a and ω (and v's
    on q) over the step is the only approximation (first order in T·θ̇: at 100 Hz and pitch rates of
    0.05 rad/s, 5e-4 rad). Exact in w_a, w_g, w_p (they add to the held rates). Jacobians,
    with Δ the position increment: ``∂Δ/∂h = iΔ``, ``∂Δ/∂v = e^{ih}E₀``, ``∂Δ/∂a = e^{ih}E₁``,
    ``∂Δ/∂ω = i e^{ih}(v E₁ + a E₂)``, ``∂a/∂θ = g cos θ``,
    ``∂ω/∂θ = −sin θ (ω_z − b_gz) − cos θ ω_x``, ``∂ω/∂b_gz = −cos θ``, chained;
    ``∂q/∂v = (r² − σ_r²)/g``, ``∂q/∂b_gy = −1``, ``∂q/∂b_gz = (a_y − 2vr)/g``.

    Observability with horizontal position fixes: p and v directly, h once the car moves,
    θ from the speed's drift (g sin θ against the accelerometer); b_gz from the heading drift,
    b_gy from θ's drift. An accelerometer bias is indistinguishable from a pitch offset
    (b = g sin δθ) and is taken up by θ. Assumptions: planar motion (the speed along the road
    is the horizontal speed: cos(grade) ≈ 1), velocity along the heading (no side slip), small
    roll (cos φ ≈ 1; φ only in the pitch rate, ``lateral_roll``), the x gyro's bias
    neglected (it enters ḣ times sin θ), the lateral accelerometer's bias neglected (it
    enters q times ψ̇/g).
    """

    name = "planar_ins"
    Params = PlanarInsParams
    state_names = ("px", "py", "v", "h", "theta", "b_gy", "b_gz")
    state_units = ("m", "m", "m/s", "rad", "rad", "rad/s", "rad/s")
    input_names = ("a_x", "a_y", "omega_x", "omega_y", "omega_z")
    noise_names = ("w_a", "w_g", "w_p", "w_bgy", "w_bgz")
    kernels = MotionKernels(planar_ins_a, planar_ins_f, planar_ins_jac, planar_ins_A,
                            planar_ins_Bw)
    equations = """
continuous  Ẋ = v cos h,  Ẏ = v sin h,  v̇ = a_x + g sin θ + w_a,
            ḣ = cos θ (ω_z − b_gz) − sin θ ω_x + w_g,  θ̇ = q + w_p,  ḃ_gy,gz = w_b
            q = ω_y − b_gy [− (r a_y − v (r² − σ_r²))/g],  r = ω_z − b_gz   (lateral_roll)
discrete    P⁺ = P + e^{ih}(v E₀ + a E₁),  E_k = ∫₀ᵀ t^k e^{iωt} dt  (P = X + iY; a, ω of the
            line above at the start-of-step θ),  v⁺ = v + aT,  h⁺ = h + ωT,  θ⁺ = θ + qT,  b⁺ = b
noise PSD   (acc_noise², gyro_noise², pitch_gyro_noise², gyro_bias_rw², gyro_bias_rw²)
"""

    def _noise_psd(self) -> Array:
        if self.params.noise is not None:
            return super()._noise_psd()
        pr = self.params
        dens = np.array([pr.acc_noise, pr.gyro_noise, pr.pitch_gyro_noise, pr.gyro_bias_rw,
                         pr.gyro_bias_rw], dtype=np.float64)
        if np.any(dens < 0) or not np.all(np.isfinite(dens)):
            raise ModelError(
                f"noise densities of model '{self.name}' must be finite and non-negative, got "
                f"acc_noise={pr.acc_noise}, gyro_noise={pr.gyro_noise}, pitch_gyro_noise="
                f"{pr.pitch_gyro_noise}, gyro_bias_rw={pr.gyro_bias_rw}", where=self.where)
        return dens**2

    def _param_vector(self) -> Array:
        return np.array([1.0 if self.params.lateral_roll else 0.0,
                         float(self.params.yaw_rate_var)])

    def default_state(self) -> Array:
        """Standing at the origin facing east, level, no biases."""
        return np.zeros(_N)
