"""Ground robot: coordinated turn (polar velocity) with the gyro z bias and the wheel
odometry's speed and turn-rate scale factors as states — for IMU + wheel odometry + GNSS.

The states ``px py v h omega`` are exactly ``ct_polar`` (``coordinated_turn``, lecture 5,
"Coordinated turns in 2D world coordinates", polar velocity): this module calls that
module's kernels on ``x[:5]`` and appends an identity (random-walk) block for ``bgz, kv, kw``,
so the CT maths lives in one place. numba's disk cache only watches a kernel's own file: after
editing ``coordinated_turn.py`` delete this module's ``__pycache__/robot.*.nb[ic]`` entries.

Why scale states: a skid-steer robot (Clearpath Husky) turns by slipping its wheels, so the
controller's reported yaw rate ``ω_odom = (v_r − v_l)/B`` is off by a factor (the effective
track differs from the geometric one and depends on the ground), and its speed by the wheel
radius error. With the gyro's yaw rate and GNSS both factors are observable.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.motion.coordinated_turn import (
    ct_polar_A,
    ct_polar_a,
    ct_polar_Bw,
    ct_polar_f,
    ct_polar_jac,
)

Array = np.ndarray

_NCT = 5
_NPAR = 3


@njit(cache=True)
def robot_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ct_polar`` dynamics for ``px py v h omega``; ``ḃgz = w_bgz, k̇v = w_kv, k̇w = w_kw``."""
    out = np.empty(_NCT + _NPAR)
    out[:_NCT] = ct_polar_a(x[:_NCT], u, w[:2], p)
    for i in range(_NPAR):
        out[_NCT + i] = w[2 + i]
    return out


@njit(cache=True)
def robot_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact CT-polar step (ω → 0 included) plus ``θ⁺ = θ + T w_θ`` for bgz, kv, kw."""
    out = np.empty(_NCT + _NPAR)
    out[:_NCT] = ct_polar_f(x[:_NCT], u, w[:2], T, p)
    for i in range(_NPAR):
        out[_NCT + i] = x[_NCT + i] + T * w[2 + i]
    return out


@njit(cache=True)
def robot_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = diag(F_ct, I₃)``, ``G = diag(G_ct, T I₃)``."""
    Fc, Gc = ct_polar_jac(x[:_NCT], u, T, p)
    F = np.eye(_NCT + _NPAR)
    F[:_NCT, :_NCT] = Fc
    G = np.zeros((_NCT + _NPAR, 2 + _NPAR))
    G[:_NCT, :2] = Gc
    for i in range(_NPAR):
        G[_NCT + i, 2 + i] = T
    return F, G


@njit(cache=True)
def robot_A(x: Array, u: Array, p: Array) -> Array:
    """``A = diag(A_ct, 0₃)``."""
    A = np.zeros((_NCT + _NPAR, _NCT + _NPAR))
    A[:_NCT, :_NCT] = ct_polar_A(x[:_NCT], u, p)
    return A


@njit(cache=True)
def robot_Bw(x: Array, u: Array, p: Array) -> Array:
    """``B_w = diag(B_ct, I₃)``."""
    B = np.zeros((_NCT + _NPAR, 2 + _NPAR))
    B[:_NCT, :2] = ct_polar_Bw(x[:_NCT], u, p)
    for i in range(_NPAR):
        B[_NCT + i, 2 + i] = 1.0
    return B


@dataclasses.dataclass(frozen=True)
class RobotCtParams(MotionParams):
    """Parameters of ``robot_ct`` (noise densities; ``noise`` overrides them as PSDs)."""

    noise: float | tuple[float, ...] | None = param(
        None, "process-noise PSDs (w_a, w_alpha, w_bgz, w_kv, w_kw), one value or five; "
        "unset (default): the squares of the densities below", unit="[w]²·s")
    accel_noise: float = param(0.5, "acceleration noise density on v̇", unit="m/s²/√Hz")
    yaw_accel_noise: float = param(0.5, "yaw acceleration noise density on ω̇",
                                   unit="rad/s²/√Hz")
    gyro_bias_rw: float = param(1e-4, "gyro z bias random walk", unit="rad/s/√s")
    speed_scale_rw: float = param(1e-4, "random walk of the odometry speed scale kv",
                                  unit="1/√s")
    turn_scale_rw: float = param(1e-3, "random walk of the odometry turn-rate scale kw "
                                 "(skid steering: changes with the ground)", unit="1/√s")


class RobotCt(MotionModel):
    """Ground robot: coordinated turn + gyro z bias + wheel-odometry speed / turn scales.

    State order ``px, py`` [m] (world ENU), ``v`` [m/s] (speed along the heading), ``h``
    [rad] (heading from the x/east axis, counter-clockwise, not wrapped), ``omega`` [rad/s]
    (yaw rate), ``bgz`` [rad/s] (gyro z bias), ``kv`` [1] (odometry speed = kv·v), ``kw``
    [1] (odometry yaw rate = kw·ω).

    Continuous: ``Ẋ = v cos h, Ẏ = v sin h, v̇ = w_a, ḣ = ω, ω̇ = w_alpha`` (``ct_polar``)
    and ``ḃgz = w_bgz, k̇v = w_kv, k̇w = w_kw``. Discrete: the exact ``ct_polar`` step
    (``P⁺ = P + vT e^{ih} φ₀(iωT)``, ``h⁺ = h + ωT``, smooth at ω = 0) and ``θ⁺ = θ + T w_θ``;
    Jacobians block-diagonal (``ct_polar``'s and the identity).

    Assumptions: planar motion, velocity along the heading (no side slip), speed and yaw rate
    random walks (the robot's accelerations are white noise), the scale factors and the bias
    constant up to slow random walks. Measured by ``odometry_twist`` (v, ω through kv, kw),
    ``yaw_rate_gyro`` (ω + bgz) and ``gnss_position`` (px, py).
    """

    name = "robot_ct"
    Params = RobotCtParams
    state_names = ("px", "py", "v", "h", "omega", "bgz", "kv", "kw")
    state_units = ("m", "m", "m/s", "rad", "rad/s", "rad/s", "1", "1")
    noise_names = ("w_a", "w_alpha", "w_bgz", "w_kv", "w_kw")
    kernels = MotionKernels(robot_a, robot_f, robot_jac, robot_A, robot_Bw)
    equations = """
continuous  Ẋ = v cos h,  Ẏ = v sin h,  v̇ = w_a,  ḣ = ω,  ω̇ = w_alpha      (ct_polar)
            ḃgz = w_bgz,  k̇v = w_kv,  k̇w = w_kw                          (random walks)
discrete    P⁺ = P + v T e^{ih} φ₀(iωT)  (P = X + iY),  v⁺ = v,  h⁺ = h + ωT,  ω⁺ = ω
            bgz⁺ = bgz,  kv⁺ = kv,  kw⁺ = kw
noise PSD   (accel_noise², yaw_accel_noise², gyro_bias_rw², speed_scale_rw², turn_scale_rw²)
"""

    def _noise_psd(self) -> Array:
        if self.params.noise is not None:
            return super()._noise_psd()
        pr = self.params
        dens = np.array([pr.accel_noise, pr.yaw_accel_noise, pr.gyro_bias_rw,
                         pr.speed_scale_rw, pr.turn_scale_rw], dtype=np.float64)
        if np.any(dens < 0) or not np.all(np.isfinite(dens)):
            raise ModelError(f"noise densities of model '{self.name}' must be finite and "
                             f"non-negative, got {dens.tolist()}", where=self.where)
        return dens**2

    def default_state(self) -> Array:
        """1 m/s, heading 0.3 rad, turning at 0.1 rad/s, no bias, unit scales."""
        return np.array([0.0, 0.0, 1.0, 0.3, 0.1, 0.0, 1.0, 1.0])
