"""The 22-state rigid-body kinematics model (p, v, a, q, ω, b_acc, b_gyro).

Lecture 5, "Rigid body kinematics". *Misprint*: the slide's quaternion row is
``q̇ = −½ S(ω) q``; with the lecture's own ``q̇ = ½ S(ω) q`` (and fuse's body-to-world q with
body rates) the sign is ``+``: verified by integration against scipy's rotation composition
``R(t+T) = R(t) exp([ω]× T)``. (The slide's A also lacks the two bias block columns.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.motion.kinematics import kin_jac
from fusecli.models.motion.quaternion import (
    _DISC,
    NORM_CHOICES,
    _QuatNorm,
    att_Fe_into,
    att_Qe_add,
    qdi_A,
    qdi_a,
    qdi_f,
    qdi_jac,
)
from fusecli.models.rotation import _g, _sinc_half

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


# ------------------------------------------------------------------ in-place (allocation-free)


@njit(cache=True)
def _zero_w(w: Array) -> bool:
    for i in range(w.shape[0]):  # noqa: SIM110 - a plain loop compiles best
        if w[i] != 0.0:
            return False
    return True


@njit(cache=True)
def rb_f_into(x: Array, u: Array, w: Array, T: float, p: Array, out: Array) -> None:
    """``out = rb_f(x, u, w, T, p)`` without allocating (fast path: zoh/rk4 excluded, w = 0).

    Other cases (non-zero w, euler or rk4 quaternion step) fall back to ``rb_f``.
    """
    if p[0] > 0.5 or not _zero_w(w):
        r = rb_f(x, u, w, T, p)
        for i in range(22):
            out[i] = r[i]
        return
    T2 = 0.5 * T * T
    for k in range(3):
        out[k] = x[k] + T * x[3 + k] + T2 * x[6 + k]
        out[3 + k] = x[3 + k] + T * x[6 + k]
        out[6 + k] = x[6 + k]
    r0, r1, r2 = x[13] * T, x[14] * T, x[15] * T
    a = 0.5 * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    sig = 0.5 * _sinc_half(a)
    ew, ex, ey, ez = math.cos(a), sig * r0, sig * r1, sig * r2
    qw, qx, qy, qz = x[9], x[10], x[11], x[12]
    out[9] = qw * ew - qx * ex - qy * ey - qz * ez
    out[10] = qw * ex + qx * ew + qy * ez - qz * ey
    out[11] = qw * ey - qx * ez + qy * ew + qz * ex
    out[12] = qw * ez + qx * ey - qy * ex + qz * ew
    for i in range(13, 22):
        out[i] = x[i]


@njit(cache=True)
def _eye_kinematic_into(F: Array, T: float) -> None:
    """``F ← I`` with the exact triple-integrator blocks of (p, v, a) (rows 0–8)."""
    n = F.shape[0]
    for i in range(n):
        for j in range(n):
            F[i, j] = 0.0
        F[i, i] = 1.0
    T2 = 0.5 * T * T
    for k in range(3):
        F[k, 3 + k] = T
        F[k, 6 + k] = T2
        F[3 + k, 6 + k] = T


@njit(cache=True)
def rb_jac_F_into(x: Array, u: Array, T: float, p: Array, F: Array) -> None:
    """``F = rb_jac(x, u, T, p)[0]`` written into F (22×22) without allocating."""
    if 0.5 < p[0] < 1.5:
        Fr, _ = rb_jac(x, u, T, p)
        for i in range(22):
            for j in range(22):
                F[i, j] = Fr[i, j]
        return
    _eye_kinematic_into(F, T)
    r0, r1, r2 = x[13] * T, x[14] * T, x[15] * T
    a = 0.5 * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    sig = 0.5 * _sinc_half(a)
    g8 = _g(a) / 8.0
    ew, ex, ey, ez = math.cos(a), sig * r0, sig * r1, sig * r2
    # quat_right(e)
    F[9, 9], F[9, 10], F[9, 11], F[9, 12] = ew, -ex, -ey, -ez
    F[10, 9], F[10, 10], F[10, 11], F[10, 12] = ex, ew, ez, -ey
    F[11, 9], F[11, 10], F[11, 11], F[11, 12] = ey, -ez, ew, ex
    F[12, 9], F[12, 10], F[12, 11], F[12, 12] = ez, ey, -ex, ew
    # quat_left(q) @ quat_exp_jac(r) * T
    qw, qx, qy, qz = x[9], x[10], x[11], x[12]
    r = (r0, r1, r2)
    for j in range(3):
        rj = r[j]
        j0 = -0.5 * sig * rj
        j1 = g8 * r0 * rj
        j2 = g8 * r1 * rj
        j3 = g8 * r2 * rj
        if j == 0:
            j1 += sig
        elif j == 1:
            j2 += sig
        else:
            j3 += sig
        F[9, 13 + j] = T * (qw * j0 - qx * j1 - qy * j2 - qz * j3)
        F[10, 13 + j] = T * (qx * j0 + qw * j1 - qz * j2 + qy * j3)
        F[11, 13 + j] = T * (qy * j0 + qz * j1 + qw * j2 - qx * j3)
        F[12, 13 + j] = T * (qz * j0 - qy * j1 + qx * j2 + qw * j3)


@njit(cache=True)
def rb_A_into(x: Array, u: Array, p: Array, A: Array) -> None:
    """``A = rb_A(x, u, p)`` written into A (22×22)."""
    for i in range(22):
        for j in range(22):
            A[i, j] = 0.0
    for i in range(6):
        A[i, i + 3] = 1.0
    wx, wy, wz = 0.5 * x[13], 0.5 * x[14], 0.5 * x[15]
    A[9, 10], A[9, 11], A[9, 12] = -wx, -wy, -wz
    A[10, 9], A[10, 11], A[10, 12] = wx, wz, -wy
    A[11, 9], A[11, 10], A[11, 12] = wy, -wz, wx
    A[12, 9], A[12, 10], A[12, 11] = wz, wy, -wx
    qw, qx, qy, qz = 0.5 * x[9], 0.5 * x[10], 0.5 * x[11], 0.5 * x[12]
    A[9, 13], A[9, 14], A[9, 15] = -qx, -qy, -qz
    A[10, 13], A[10, 14], A[10, 15] = qw, -qz, qy
    A[11, 13], A[11, 14], A[11, 15] = qz, qw, -qx
    A[12, 13], A[12, 14], A[12, 15] = -qy, qx, qw


@njit(cache=True)
def rb_Bw_into(x: Array, u: Array, p: Array, B: Array) -> None:
    """``B = rb_Bw(x, u, p)`` written into B (22×12)."""
    for i in range(22):
        for j in range(12):
            B[i, j] = 0.0
    for i in range(3):
        B[6 + i, i] = 1.0
    for i in range(9):
        B[13 + i, 3 + i] = 1.0


# ------------------------------------------------------------- error-state kernels (EKF)
# Error state (21): δp, δv, δa, δθ (body, right perturbation q = q̂ ⊗ Exp(δθ)), δω, δb_acc,
# δb_gyro. Linearised error dynamics: kinematic chain per axis, δθ̇ = −[ω]× δθ + δω,
# δω̇ = w_α, δḃ = w_b. Exact discretisation over T with φ = ωT, θ = |φ|:
#   F_θθ = Exp(φ)ᵀ = I − a[φ]× + b[φ]×²,  F_θω = T J_r(φ) = T (I − b[φ]× + c[φ]×²),
#   a = sin θ/θ, b = (1 − cos θ)/θ², c = (θ − sin θ)/θ³,
# and Q_e = ∫₀ᵀ Φ(τ) G Q_w Gᵀ Φ(τ)ᵀ dτ: per kinematic axis q_j [[T⁵/20, T⁴/8, T³/6],
# [T⁴/8, T³/3, T²/2], [T³/6, T²/2, T]]; Q_ωω = T Q_α, Q_θω = ∫ Γ Q_α, Q_θθ = ∫ Γ Q_α Γᵀ with
# Γ(τ) = τ J_r(ωτ) (6-point Gauss–Legendre, exact to degree 11 in τ); biases T q_b. The
# attitude block is shared with quaternion_double_integrated (quaternion.att_Fe_into/Qe_add).


@njit(cache=True)
def rb_jac_Fe_into(x: Array, u: Array, T: float, p: Array, Fe: Array) -> bool:
    """Error-state transition F_e (21×21) in closed form; False (not written) unless the
    quaternion step is the exact (zoh) one, whose Jacobian this is."""
    if p[0] != 0.0:
        return False
    _eye_kinematic_into(Fe, T)
    att_Fe_into(x[13], x[14], x[15], T, Fe, 9)
    return True


@njit(cache=True)
def rb_Bw_Qe_into(x: Array, u: Array, T: float, p: Array, qw: Array, Qe: Array) -> bool:
    """Error-state process noise Q_e (21×21) of the linearised error dynamics, exactly
    integrated (closed form; Gauss–Legendre for the attitude block, see above)."""
    for i in range(21):
        for j in range(21):
            Qe[i, j] = 0.0
    T2, T3 = T * T, T * T * T
    for k in range(3):
        q = qw[k]
        i0, i1, i2 = k, 3 + k, 6 + k
        Qe[i0, i0] = q * T3 * T2 / 20.0
        Qe[i0, i1] = Qe[i1, i0] = q * T2 * T2 / 8.0
        Qe[i0, i2] = Qe[i2, i0] = q * T3 / 6.0
        Qe[i1, i1] = q * T3 / 3.0
        Qe[i1, i2] = Qe[i2, i1] = q * T2 / 2.0
        Qe[i2, i2] = q * T
        Qe[15 + k, 15 + k] = T * qw[6 + k]
        Qe[18 + k, 18 + k] = T * qw[9 + k]
    att_Qe_add(x[13], x[14], x[15], T, qw[3], qw[4], qw[5], Qe, 9)
    return True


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
