"""Inertial sensor models: accelerometer, magnetometer, gyroscope, quaternion-norm pseudo-sensor.

Lecture 5, "Sensor model for kinematic model". The slide writes ``y_acc = R(q)(a − g) + b``
and ``y_mag = R(q) m + b`` with R(q) mapping world to body. fuse's state quaternion is
body-to-world (``R(q)`` maps body to world, = the lecture's printed Q(q) matrix), so here

    y_acc  = R(q)ᵀ (a − g) + b_acc + e,    g = (0, 0, −g₀) world ENU, a = world acceleration
    y_mag  = R(q)ᵀ m + b_mag + e,          m = the world (ENU) magnetic field [µT]
    y_gyro = ω + b_gyro + e                ω = body rate

(an accelerometer at rest reads +g₀ on its up axis). R(q) is the homogeneous quadratic form,
so h is defined (and differentiated) for non-unit q too. States a and the biases are optional:
when the motion model lacks them, a = 0 (static) and the bias is the parameter ``bias``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.models.base import SensorKernels, SensorModel, SensorParams, param
from fusecli.models.rotation import dR_dq, quat_to_rotmat

Array = np.ndarray

_AX = ("x", "y", "z")
Q_STATES = ("qw", "qx", "qy", "qz")


@njit(cache=True)
def _get3(x: Array, idx: Array, off: int, default: Array) -> Array:
    """Three states at idx[off:off+3], or ``default`` entries where the index is −1."""
    out = default.copy()
    for i in range(3):
        if idx[off + i] >= 0:
            out[i] = x[idx[off + i]]
    return out


@njit(cache=True)
def _get_q(x: Array, idx: Array) -> Array:
    return np.array([x[idx[0]], x[idx[1]], x[idx[2]], x[idx[3]]])


@njit(cache=True)
def _dq_block(H: Array, q: Array, v: Array, idx: Array) -> None:
    """Add ``∂(R(q)ᵀ v)/∂q`` to the q columns of H."""
    dR = dR_dq(q)
    for j in range(4):
        H[:, idx[j]] += dR[j].T @ v


@njit(cache=True)
def acc_h(x: Array, idx: Array, p: Array) -> Array:
    """``R(q)ᵀ (a − g) + b`` with idx = (q, a, b_acc), p = (g₀, bias₃)."""
    q = _get_q(x, idx)
    a = _get3(x, idx, 4, np.zeros(3))
    b = _get3(x, idx, 7, p[1:4].copy())
    v = a.copy()
    v[2] += p[0]
    return quat_to_rotmat(q).T @ v + b


@njit(cache=True)
def acc_H(x: Array, idx: Array, p: Array) -> Array:
    """Jacobian w.r.t. q, a and b_acc (zero elsewhere)."""
    q = _get_q(x, idx)
    a = _get3(x, idx, 4, np.zeros(3))
    v = a.copy()
    v[2] += p[0]
    H = np.zeros((3, x.shape[0]))
    _dq_block(H, q, v, idx)
    Rt = quat_to_rotmat(q).T
    for i in range(3):
        if idx[4 + i] >= 0:
            H[:, idx[4 + i]] += Rt[:, i]
        if idx[7 + i] >= 0:
            H[i, idx[7 + i]] += 1.0
    return H


@njit(cache=True)
def mag_h(x: Array, idx: Array, p: Array) -> Array:
    """``R(q)ᵀ m + b`` with idx = (q, b_mag), p = (m₃, bias₃)."""
    q = _get_q(x, idx)
    b = _get3(x, idx, 4, p[3:6].copy())
    return quat_to_rotmat(q).T @ p[0:3] + b


@njit(cache=True)
def mag_H(x: Array, idx: Array, p: Array) -> Array:
    """Jacobian w.r.t. q and b_mag."""
    q = _get_q(x, idx)
    H = np.zeros((3, x.shape[0]))
    _dq_block(H, q, p[0:3].copy(), idx)
    for i in range(3):
        if idx[4 + i] >= 0:
            H[i, idx[4 + i]] += 1.0
    return H


@njit(cache=True)
def gyro_h(x: Array, idx: Array, p: Array) -> Array:
    """``ω + b`` with idx = (ω, b_gyro), p = (bias₃)."""
    return _get3(x, idx, 0, np.zeros(3)) + _get3(x, idx, 3, p[0:3].copy())


@njit(cache=True)
def gyro_H(x: Array, idx: Array, p: Array) -> Array:
    """Jacobian w.r.t. ω and b_gyro."""
    H = np.zeros((3, x.shape[0]))
    for i in range(3):
        H[i, idx[i]] = 1.0
        if idx[3 + i] >= 0:
            H[i, idx[3 + i]] += 1.0
    return H


@njit(cache=True)
def qnorm_h(x: Array, idx: Array, p: Array) -> Array:
    """``qᵀq`` (measured as 1)."""
    q = _get_q(x, idx)
    return np.array([q @ q])


@njit(cache=True)
def qnorm_H(x: Array, idx: Array, p: Array) -> Array:
    """``2 qᵀ`` in the q columns."""
    H = np.zeros((1, x.shape[0]))
    for j in range(4):
        H[0, idx[j]] = 2.0 * x[idx[j]]
    return H


# ------------------------------------------------------------------ in-place (allocation-free)


@njit(cache=True)
def _dRt_v_into(q0: float, q1: float, q2: float, q3: float, v0: float, v1: float,
                v2: float, H: Array, idx: Array) -> None:
    """Add ``(∂R/∂q_j)ᵀ v`` to column idx[j] of H (j = 0..3), as ``_dq_block``."""
    w, x, y, z = q0, q1, q2, q3
    c = idx[0]
    H[0, c] += 2.0 * (w * v0 + z * v1 - y * v2)
    H[1, c] += 2.0 * (-z * v0 + w * v1 + x * v2)
    H[2, c] += 2.0 * (y * v0 - x * v1 + w * v2)
    c = idx[1]
    H[0, c] += 2.0 * (x * v0 + y * v1 + z * v2)
    H[1, c] += 2.0 * (y * v0 - x * v1 + w * v2)
    H[2, c] += 2.0 * (z * v0 - w * v1 - x * v2)
    c = idx[2]
    H[0, c] += 2.0 * (-y * v0 + x * v1 - w * v2)
    H[1, c] += 2.0 * (x * v0 + y * v1 + z * v2)
    H[2, c] += 2.0 * (w * v0 + z * v1 - y * v2)
    c = idx[3]
    H[0, c] += 2.0 * (-z * v0 + w * v1 + x * v2)
    H[1, c] += 2.0 * (-w * v0 - z * v1 + y * v2)
    H[2, c] += 2.0 * (x * v0 + y * v1 + z * v2)


@njit(cache=True)
def _rt_v_into(w: float, x: float, y: float, z: float, v0: float, v1: float, v2: float,
               out: Array) -> None:
    """``out = R(q)ᵀ v`` (homogeneous R)."""
    out[0] = (w * w + x * x - y * y - z * z) * v0 + 2 * (x * y + w * z) * v1 \
        + 2 * (x * z - w * y) * v2
    out[1] = 2 * (x * y - w * z) * v0 + (w * w - x * x + y * y - z * z) * v1 \
        + 2 * (y * z + w * x) * v2
    out[2] = 2 * (x * z + w * y) * v0 + 2 * (y * z - w * x) * v1 \
        + (w * w - x * x - y * y + z * z) * v2


@njit(cache=True)
def acc_h_into(x: Array, idx: Array, p: Array, out: Array) -> None:
    """``out = acc_h(x, idx, p)`` without allocating."""
    w, qx, qy, qz = x[idx[0]], x[idx[1]], x[idx[2]], x[idx[3]]
    v0 = x[idx[4]] if idx[4] >= 0 else 0.0
    v1 = x[idx[5]] if idx[5] >= 0 else 0.0
    v2 = (x[idx[6]] if idx[6] >= 0 else 0.0) + p[0]
    _rt_v_into(w, qx, qy, qz, v0, v1, v2, out)
    for i in range(3):
        out[i] += x[idx[7 + i]] if idx[7 + i] >= 0 else p[1 + i]


@njit(cache=True)
def acc_H_into(x: Array, idx: Array, p: Array, H: Array) -> None:
    """``H = acc_H(x, idx, p)`` written into H (3×n)."""
    n = x.shape[0]
    for i in range(3):
        for j in range(n):
            H[i, j] = 0.0
    w, qx, qy, qz = x[idx[0]], x[idx[1]], x[idx[2]], x[idx[3]]
    v0 = x[idx[4]] if idx[4] >= 0 else 0.0
    v1 = x[idx[5]] if idx[5] >= 0 else 0.0
    v2 = (x[idx[6]] if idx[6] >= 0 else 0.0) + p[0]
    _dRt_v_into(w, qx, qy, qz, v0, v1, v2, H, idx)
    # ∂(Rᵀ a)/∂a_i = column i of Rᵀ = row i of R
    R00, R01, R02 = w * w + qx * qx - qy * qy - qz * qz, 2 * (qx * qy - w * qz), \
        2 * (qx * qz + w * qy)
    R10, R11, R12 = 2 * (qx * qy + w * qz), w * w - qx * qx + qy * qy - qz * qz, \
        2 * (qy * qz - w * qx)
    R20, R21, R22 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), \
        w * w - qx * qx - qy * qy + qz * qz
    if idx[4] >= 0:
        c = idx[4]
        H[0, c] += R00
        H[1, c] += R01
        H[2, c] += R02
    if idx[5] >= 0:
        c = idx[5]
        H[0, c] += R10
        H[1, c] += R11
        H[2, c] += R12
    if idx[6] >= 0:
        c = idx[6]
        H[0, c] += R20
        H[1, c] += R21
        H[2, c] += R22
    for i in range(3):
        if idx[7 + i] >= 0:
            H[i, idx[7 + i]] += 1.0


@njit(cache=True)
def mag_h_into(x: Array, idx: Array, p: Array, out: Array) -> None:
    """``out = mag_h(x, idx, p)`` without allocating."""
    _rt_v_into(x[idx[0]], x[idx[1]], x[idx[2]], x[idx[3]], p[0], p[1], p[2], out)
    for i in range(3):
        out[i] += x[idx[4 + i]] if idx[4 + i] >= 0 else p[3 + i]


@njit(cache=True)
def mag_H_into(x: Array, idx: Array, p: Array, H: Array) -> None:
    """``H = mag_H(x, idx, p)`` written into H (3×n)."""
    n = x.shape[0]
    for i in range(3):
        for j in range(n):
            H[i, j] = 0.0
    _dRt_v_into(x[idx[0]], x[idx[1]], x[idx[2]], x[idx[3]], p[0], p[1], p[2], H, idx)
    for i in range(3):
        if idx[4 + i] >= 0:
            H[i, idx[4 + i]] += 1.0


@njit(cache=True)
def gyro_h_into(x: Array, idx: Array, p: Array, out: Array) -> None:
    """``out = gyro_h(x, idx, p)`` without allocating."""
    for i in range(3):
        a = x[idx[i]] if idx[i] >= 0 else 0.0
        b = x[idx[3 + i]] if idx[3 + i] >= 0 else p[i]
        out[i] = a + b


@njit(cache=True)
def gyro_H_into(x: Array, idx: Array, p: Array, H: Array) -> None:
    """``H = gyro_H(x, idx, p)`` written into H (3×n)."""
    n = x.shape[0]
    for i in range(3):
        for j in range(n):
            H[i, j] = 0.0
        H[i, idx[i]] = 1.0
        if idx[3 + i] >= 0:
            H[i, idx[3 + i]] += 1.0


@dataclasses.dataclass(frozen=True)
class AccParams(SensorParams):
    """Parameters of ``accelerometer``."""

    std: float | tuple[float, ...] = param(0.05, "noise std per axis", unit="m/s^2")
    gravity: float = param(9.81, "magnitude g₀ of g = (0, 0, −g₀) in ENU", unit="m/s^2")
    bias: tuple[float, float, float] = param((0.0, 0.0, 0.0),
                                             "fixed bias when the state has no bacc_*",
                                             unit="m/s^2")


class Accelerometer(SensorModel):
    """Accelerometer: specific force in body axes, ``y = R(q)ᵀ (a − g) + b_acc + e``.

    Measures ``acc_x, acc_y, acc_z`` [m/s²] (body). Needs ``qw qx qy qz`` (body-to-world);
    uses ``ax ay az`` (world acceleration, else 0 = static) and ``bacc_*`` (else param bias).
    ``g = (0, 0, −g₀)`` ENU, so at rest and level it reads ``(0, 0, +g₀)``. Lecture writes
    ``R(q)(a − g)`` with R world-to-body; with fuse's body-to-world q that matrix is R(q)ᵀ.
    """

    name = "accelerometer"
    Params = AccParams
    meas_names = ("acc_x", "acc_y", "acc_z")
    meas_units = ("m/s^2",) * 3
    required_states = Q_STATES
    optional_states = ("ax", "ay", "az", "bacc_x", "bacc_y", "bacc_z")
    kernels = SensorKernels(acc_h, acc_H)
    equations = """
y_acc = R(q)ᵀ (a − g) + b_acc + e,   g = (0, 0, −g₀) (ENU), R(q) body→world
∂y/∂q_j = (∂R/∂q_j)ᵀ (a − g),  ∂y/∂a = R(q)ᵀ,  ∂y/∂b_acc = I
"""

    def _param_vector(self) -> Array:
        return np.array([self.params.gravity, *self.params.bias], dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class MagParams(SensorParams):
    """Parameters of ``magnetometer``."""

    std: float | tuple[float, ...] = param(0.5, "noise std per axis", unit="uT")
    field: tuple[float, float, float] = param(
        (0.0, 15.6, -48.0), "world (ENU) magnetic field m; default ≈ southern Sweden",
        unit="uT")
    bias: tuple[float, float, float] = param((0.0, 0.0, 0.0),
                                             "fixed (hard-iron) bias when no bmag_* state",
                                             unit="uT")


class Magnetometer(SensorModel):
    """Magnetometer: ``y = R(q)ᵀ m + b_mag + e`` with the world field m (ENU, µT).

    Measures ``mag_x, mag_y, mag_z`` [µT] (body). Needs ``qw qx qy qz``; uses ``bmag_*``
    states when present, else the parameter ``bias``.
    """

    name = "magnetometer"
    Params = MagParams
    meas_names = ("mag_x", "mag_y", "mag_z")
    meas_units = ("uT",) * 3
    required_states = Q_STATES
    optional_states = ("bmag_x", "bmag_y", "bmag_z")
    kernels = SensorKernels(mag_h, mag_H)
    equations = """
y_mag = R(q)ᵀ m + b_mag + e,   m = world field (ENU) [µT]
∂y/∂q_j = (∂R/∂q_j)ᵀ m,  ∂y/∂b_mag = I
"""

    def _param_vector(self) -> Array:
        return np.array([*self.params.field, *self.params.bias], dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class GyroParams(SensorParams):
    """Parameters of ``gyroscope``."""

    std: float | tuple[float, ...] = param(0.005, "noise std per axis", unit="rad/s")
    bias: tuple[float, float, float] = param((0.0, 0.0, 0.0),
                                             "fixed bias when the state has no bgyro_*",
                                             unit="rad/s")


class Gyroscope(SensorModel):
    """Gyroscope as a measurement: ``y = ω + b_gyro + e`` (body rates).

    Measures ``gyr_x, gyr_y, gyr_z`` [rad/s]. Needs ``omega_x omega_y omega_z`` (e.g.
    ``quaternion_double_integrated``, ``rigid_body``); uses ``bgyro_*`` when present. With the
    ``quaternion`` model the gyro is the input instead.
    """

    name = "gyroscope"
    Params = GyroParams
    meas_names = ("gyr_x", "gyr_y", "gyr_z")
    meas_units = ("rad/s",) * 3
    required_states = ("omega_x", "omega_y", "omega_z")
    optional_states = ("bgyro_x", "bgyro_y", "bgyro_z")
    kernels = SensorKernels(gyro_h, gyro_H)
    equations = """
y_gyro = ω + b_gyro + e;   ∂y/∂ω = I,  ∂y/∂b_gyro = I
"""

    def _param_vector(self) -> Array:
        return np.array(self.params.bias, dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class QuaternionNormParams(SensorParams):
    """Parameters of ``quaternion_norm``."""

    std: float | tuple[float, ...] = param(1e-3, "std of the virtual measurement qᵀq = 1")


class QuaternionNorm(SensorModel):
    """Virtual measurement ``y = qᵀq = 1`` that keeps the quaternion norm (lecture: "small noise").

    Measures ``q_norm2`` [1]; always fed the value 1. Needs ``qw qx qy qz``.
    """

    name = "quaternion_norm"
    Params = QuaternionNormParams
    meas_names = ("q_norm2",)
    meas_units = ("1",)
    required_states = Q_STATES
    kernels = SensorKernels(qnorm_h, qnorm_H)
    equations = """
y = qᵀq (measured value 1, small R);   ∂y/∂q = 2qᵀ
"""
