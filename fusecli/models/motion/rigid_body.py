"""The 22-state rigid-body kinematics model (p, v, a, q, ω, b_acc, b_gyro).

Lecture 5, "Rigid body kinematics". *Misprint*: the slide's quaternion row is
``q̇ = −½ S(ω) q``; with the lecture's own ``q̇ = ½ S(ω) q`` (and fuse's body-to-world q with
body rates) the sign is ``+``: verified by integration against scipy's rotation composition
``R(t+T) = R(t) exp([ω]× T)``. (The slide's A also lacks the two bias block columns.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.motion.kinematics import kin_jac
from fusecli.models.motion.quaternion import (
    _DISC,
    NORM_CHOICES,
    _QuatNorm,
    qdi_A,
    qdi_a,
    qdi_f,
    qdi_jac,
)

Array = np.ndarray

@njit(cache=True)
def rb_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ṗ = v, v̇ = a, ȧ = w_j, q̇ = ½S(ω)q, ω̇ = w_α, ḃ_acc = w_ba, ḃ_gyro = w_bg``."""
    out = np.zeros(22)
    out[0:3] = x[3:6]
    out[3:6] = x[6:9]
    out[6:9] = w[0:3]
    out[9:16] = qdi_a(x[9:16], u, w[3:6], p)
    out[16:19] = w[6:9]
    out[19:22] = w[9:12]
    return out


@njit(cache=True)
def rb_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact triple integrator for (p, v, a), the (q, ω) step of the chosen discretisation."""
    F, G = kin_jac(x[0:9], u, T, np.array([3.0, 3.0, 0.0]))
    out = np.empty(22)
    out[0:9] = F @ x[0:9] + G @ w[0:3]
    out[9:16] = qdi_f(x[9:16], u, w[3:6], T, p)
    out[16:19] = x[16:19] + T * w[6:9]
    out[19:22] = x[19:22] + T * w[9:12]
    return out


@njit(cache=True)
def rb_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Block-diagonal assembly of the kinematic and (q, ω) Jacobians."""
    F = np.eye(22)
    G = np.zeros((22, 12))
    Fk, Gk = kin_jac(x[0:9], u, T, np.array([3.0, 3.0, 0.0]))
    F[0:9, 0:9] = Fk
    G[0:9, 0:3] = Gk
    Fq, Gq = qdi_jac(x[9:16], u, T, p)
    F[9:16, 9:16] = Fq
    G[9:16, 3:6] = Gq
    for i in range(6):
        G[16 + i, 6 + i] = T
    return F, G


@njit(cache=True)
def rb_A(x: Array, u: Array, p: Array) -> Array:
    """Continuous Jacobian (block diagonal)."""
    A = np.zeros((22, 22))
    for i in range(6):
        A[i, i + 3] = 1.0
    A[9:16, 9:16] = qdi_A(x[9:16], u, p)
    return A


@njit(cache=True)
def rb_Bw(x: Array, u: Array, p: Array) -> Array:
    """Noise gain: w_j → ȧ, w_α → ω̇, w_ba → ḃ_acc, w_bg → ḃ_gyro."""
    B = np.zeros((22, 12))
    for i in range(3):
        B[6 + i, i] = 1.0
    for i in range(9):
        B[13 + i, 3 + i] = 1.0
    return B


@dataclasses.dataclass(frozen=True)
class RigidBodyParams(MotionParams):
    """Parameters of ``rigid_body``."""

    discretization: str = param("zoh", "quaternion part: zoh, euler or rk4 (see "
                                "quaternion_double_integrated)", ("zoh", "euler", "rk4"))
    substeps: int = param(4, "RK4 steps per sample (discretization: rk4)")
    norm: str = param("projection", "projection or virtual_measurement", NORM_CHOICES)
    norm_std: float = param(1e-3, "std of the virtual norm measurement")


_AX = ("x", "y", "z")


class RigidBody(_QuatNorm, MotionModel):
    """Rigid-body kinematics, 22 states: p, v, a (world), q, ω (body), accelerometer and gyro bias.

    State order (22): ``px py pz`` [m], ``vx vy vz`` [m/s], ``ax ay az`` [m/s²] (world ENU,
    a excludes gravity), ``qw qx qy qz`` [1] (body-to-world), ``omega_x omega_y omega_z``
    [rad/s] (body), ``bacc_x … bacc_z`` [m/s²], ``bgyro_x … bgyro_z`` [rad/s]. Noise (12):
    jerk ``w_jx…`` [m/s³], angular acceleration ``w_alpha_x…`` [rad/s²], bias random walks.
    Continuous: ``ṗ = v, v̇ = a, ȧ = w_j, q̇ = +½ S(ω) q, ω̇ = w_α, ḃ = w_b`` (slide: −½,
    misprint). Discrete: (p, v, a) exact triple integrator; (q, ω) as
    ``quaternion_double_integrated``; biases ``b⁺ = b + T w``. With zero extra states the
    model reduces exactly to ``kinematic`` (dim 3, order 3) and
    ``quaternion_double_integrated``.
    """

    name = "rigid_body"
    Params = RigidBodyParams
    quaternion_slice = slice(9, 13)
    state_names = (
        *(f"p{a}" for a in _AX), *(f"v{a}" for a in _AX), *(f"a{a}" for a in _AX),
        "qw", "qx", "qy", "qz", *(f"omega_{a}" for a in _AX),
        *(f"bacc_{a}" for a in _AX), *(f"bgyro_{a}" for a in _AX),
    )
    state_units = ("m",) * 3 + ("m/s",) * 3 + ("m/s^2",) * 3 + ("1",) * 4 + ("rad/s",) * 3 + (
        "m/s^2",) * 3 + ("rad/s",) * 3
    noise_names = (*(f"w_j{a}" for a in _AX), *(f"w_alpha_{a}" for a in _AX),
                   *(f"w_bacc_{a}" for a in _AX), *(f"w_bgyro_{a}" for a in _AX))
    kernels = MotionKernels(rb_a, rb_f, rb_jac, rb_A, rb_Bw)
    equations = """
continuous  ṗ = v,  v̇ = a,  ȧ = w_j,  q̇ = ½ S(ω) q (slide: −½, misprint),  ω̇ = w_α,
            ḃ_acc = w_bacc,  ḃ_gyro = w_bgyro
discrete    (p, v, a)⁺ = e^{AT}(p, v, a) + (T³/6, T²/2, T)ᵀ w_j
            (q, ω)⁺ as quaternion_double_integrated;  b⁺ = b + T w_b
"""

    def _param_vector(self) -> Array:
        return np.array([_DISC[self.params.discretization], float(self.params.substeps)])
