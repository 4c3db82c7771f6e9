"""Ground robot: coordinated turn (polar velocity) with the gyro z bias and the wheel
odometry's speed and turn-rate scale factors as states — for IMU + wheel odometry + GNSS.

The states ``px py v h omega`` are exactly ``ct_polar`` (``coordinated_turn``, lecture 5,
"Coordinated turns in 2D world coordinates", polar velocity): this module calls that
module's kernels on ``x[:5]`` and appends an identity (random-walk) block for ``bgz, kv, kw``
— the block structure of ``vehicle_ct`` (bgz, kl, kr), whose kernels it uses, so the CT maths
lives in one place.

Why scale states: a skid-steer robot (Clearpath Husky) turns by slipping its wheels, so the
controller's reported yaw rate ``ω_odom = (v_r − v_l)/B`` is off by a factor (the effective
track differs from the geometric one and depends on the ground), and its speed by the wheel
radius error. With the gyro's yaw rate and GNSS both factors are observable.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.motion.vehicle import (  # the same block structure: CT + 3 random walks
    vehicle_A,
    vehicle_a,
    vehicle_Bw,
    vehicle_f,
    vehicle_jac,
)

Array = np.ndarray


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
    # ct_polar on px py v h omega and random walks for bgz kv kw: vehicle_ct's kernels exactly
    kernels = MotionKernels(vehicle_a, vehicle_f, vehicle_jac, vehicle_A, vehicle_Bw)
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
