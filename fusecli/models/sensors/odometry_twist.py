"""Wheel odometry twist as a measurement: the forward speed and yaw rate a robot's drive
controller reports (ROS nav_msgs/Odometry ``twist.twist.linear.x`` and ``angular.z``).

The controller computes them from the wheel encoders as the lecture's virtual sensors
(lecture 5, "Automotive example: virtual sensors"): ``v_x = (ω_r r + ω_l r)/2`` and
``ψ̇ = (ω_r r − ω_l r)/B``, with nominal radius r and track B. A radius error scales v_x by a
common factor; for a skid-steer robot the turn needs wheel slip, so ψ̇ is off by a factor too
(the effective track differs from the geometric one). Both factors are states (``kv``, ``kw``
of ``robot_ct``) when the motion model has them, 1 otherwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.models.base import SensorKernels, SensorModel, SensorParams, param
from fusecli.models.sensors.vehicle import _scale  # scale state, or 1 when absent

Array = np.ndarray


@njit(cache=True)
def odometry_twist_h(x: Array, idx: Array, p: Array) -> Array:
    """``(kv·v, kw·ω)`` with idx = (v, omega, kv, kw)."""
    return np.array([_scale(x, idx[2]) * x[idx[0]], _scale(x, idx[3]) * x[idx[1]]])


@njit(cache=True)
def odometry_twist_H(x: Array, idx: Array, p: Array) -> Array:
    """``∂/∂v = kv``, ``∂/∂ω = kw``, ``∂/∂kv = v``, ``∂/∂kw = ω`` (the last two if present)."""
    H = np.zeros((2, x.shape[0]))
    H[0, idx[0]] = _scale(x, idx[2])
    H[1, idx[1]] = _scale(x, idx[3])
    if idx[2] >= 0:
        H[0, idx[2]] = x[idx[0]]
    if idx[3] >= 0:
        H[1, idx[3]] = x[idx[1]]
    return H


@dataclasses.dataclass(frozen=True)
class OdometryTwistParams(SensorParams):
    """Parameters of ``odometry_twist``."""

    std: float | tuple[float, ...] = param(
        (0.05, 0.05), "noise std of the reported speed and yaw rate, one value or two",
        unit="m/s, rad/s")


class OdometryTwist(SensorModel):
    """Wheel odometry twist ``(v_x, ψ̇)``: ``y = (kv·v, kw·ω) + e``.

    Measures ``vx`` [m/s] and ``wz`` [rad/s] (a nav_msgs/Odometry stream's components of the
    same names, body frame). Needs ``v, omega`` (``ct_polar``, ``vehicle_ct``, ``robot_ct``);
    uses the scale factors ``kv, kw`` when the state has them (1 otherwise).
    ``H = [[kv, 0, v, 0], [0, kw, 0, ω]]`` over (v, ω, kv, kw). Assumes the speed is along
    the heading (no side slip) and the reported twist is in the robot's base frame.
    """

    name = "odometry_twist"
    Params = OdometryTwistParams
    meas_names = ("vx", "wz")
    meas_units = ("m/s", "rad/s")
    required_states = ("v", "omega")
    optional_states = ("kv", "kw")
    absent_value = "1"  # scale factors
    kernels = SensorKernels(odometry_twist_h, odometry_twist_H)
    equations = """
vx = kv·v + e_v,   wz = kw·ω + e_w      (kv = kw = 1 when not states)
"""

