"""Unit-quaternion orientation models: gyro as input, and the double-integrated quaternion.

Lecture 5, "Quaternion rotation in 3D", "Sampled form of quaternion dynamics" and "Double
integrated quaternion". Quaternions are Hamilton, scalar first, **body-to-world**, and
``q̇ = ½ S(ω) q = ½ S̄(q) ω = ½ q ⊗ (0, ω)`` with body rates ω (see ``rotation``).

ZOH closed form: ``e^{½S(ω)T} = cos(T‖ω‖/2) I₄ + (T/2) sinc(T‖ω‖/2) S(ω)``, i.e.
``q⁺ = q ⊗ exp(ωT)`` with ``exp(r) = (cos(‖r‖/2), sin(‖r‖/2) r/‖r‖)`` — evaluated with a
series near ‖ω‖ = 0, so it is stable there. Euler forward: ``q⁺ = (I + T/2 S(ω)) q``.

*Misprints* on the "double integrated quaternion" slide:

* ``F(t)`` prints the (1,1) block as ``I₄ T/2 S(ω)``; it is ``I₄ + T/2 S(ω)``.
* ``G(t)`` prints ``(T³/4 S(ω) I₄, T I₃)ᵀ`` — dimensionally impossible (S(ω) is 4×4, v is 3-D)
  and the wrong power. With ``ω(t+τ) = ω + τ v`` the chain rule gives
  ``q(t+T) ≈ q + T/2 S̄(q) ω + T²/4 S̄(q) v``, so ``G = (T²/4 S̄(q), T I₃)ᵀ``. The exact
  Jacobians of the ZOH form below reduce to these first-order F, G as T → 0 (tested).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.rotation import (
    S,
    Sbar,
    quat_exp,
    quat_exp_jac,
    quat_left,
    quat_mul,
    quat_normalize,
    quat_right,
    rate_noise_gain,
)

Array = np.ndarray

NORM_CHOICES = ("projection", "virtual_measurement")


# ----------------------------------------------------------------------------- gyro input


@njit(cache=True)
def quat_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``q̇ = ½ S(u + w) q``."""
    return 0.5 * S(u + w) @ x


@njit(cache=True)
def quat_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """ZOH ``q ⊗ exp((u + w)T)`` (p[0] = 0) or Euler forward ``(I + T/2 S(u + w)) q``."""
    om = u + w
    if p[0] > 0.5:
        return x + 0.5 * T * (S(om) @ x)
    return quat_mul(x, quat_exp(om * T))


@njit(cache=True)
def quat_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = ∂f/∂q``, ``G = ∂f/∂w`` (= ∂f/∂u) of the chosen discretisation."""
    if p[0] > 0.5:
        return np.eye(4) + 0.5 * T * S(u), 0.5 * T * Sbar(x)
    r = u * T
    F = quat_right(quat_exp(r))
    G = quat_left(x) @ quat_exp_jac(r) * T
    return F, G


@njit(cache=True)
def quat_A(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂q = ½ S(u)``."""
    return 0.5 * S(u)


@njit(cache=True)
def quat_Bw(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂w = ½ S̄(q)``."""
    return 0.5 * Sbar(x)


@dataclasses.dataclass(frozen=True)
class QuaternionParams(MotionParams):
    """Parameters of ``quaternion``."""

    discretization: str = param("zoh", "zoh: exact closed form; euler: I + T/2 S(ω)",
                                ("zoh", "euler"))
    norm: str = param("projection", "keep ‖q‖ = 1 by projection after each step, or by the "
                      "virtual measurement ‖q‖² = 1 (sensor quaternion_norm)", NORM_CHOICES)
    norm_std: float = param(1e-3, "std of the virtual norm measurement")


class _QuatNorm:
    """Mix-in: quaternion projection / virtual norm measurement."""

    quaternion_slice = slice(0, 4)
    params: QuaternionParams

    def normalize(self, x: Array) -> Array:
        """Project q onto the unit sphere (identity when the norm is a virtual measurement)."""
        x = np.array(x, dtype=np.float64)
        if self.params.norm == "projection":
            s = self.quaternion_slice
            x[s] = quat_normalize(x[s])
        return x

    def norm_sensor(self):
        """The virtual measurement ``qᵀq = 1`` bound to this state layout, or None."""
        if self.params.norm != "virtual_measurement":
            return None
        from fusecli.models.sensors.inertial import QuaternionNorm, QuaternionNormParams

        return QuaternionNorm(QuaternionNormParams(std=self.params.norm_std)).bind(
            self.state_names)


class Quaternion(_QuatNorm, MotionModel):
    """Orientation quaternion driven by the gyroscope as input (strapdown integration).

    State order ``qw, qx, qy, qz`` [1] (body-to-world, Hamilton, scalar first). Input
    ``gx, gy, gz`` [rad/s] (gyro, body rates); noise ``w_gx, w_gy, w_gz`` [rad/s] adds to the
    gyro. Continuous ``q̇ = ½ S(u + w) q``. Discrete ``discretization: zoh`` (exact for ω
    constant over T): ``q⁺ = (cos(T‖ω‖/2) I + T/2 sinc(T‖ω‖/2) S(ω)) q = q ⊗ exp(ωT)``;
    ``euler``: ``q⁺ = (I + T/2 S(ω)) q`` (first order, does not keep the norm). Exact in w.
    Norm: ``norm: projection`` (``normalize``) or ``virtual_measurement`` (``norm_sensor()``).
    """

    name = "quaternion"
    Params = QuaternionParams
    state_names = ("qw", "qx", "qy", "qz")
    state_units = ("1", "1", "1", "1")
    input_names = ("gx", "gy", "gz")
    noise_names = ("w_gx", "w_gy", "w_gz")
    kernels = MotionKernels(quat_a, quat_f, quat_jac, quat_A, quat_Bw)
    equations = """
continuous  q̇ = ½ S(ω) q = ½ S̄(q) ω,   ω = u + w (gyro + noise, body rates)
discrete    zoh:   q⁺ = (cos(T‖ω‖/2) I₄ + T/2 sinc(T‖ω‖/2) S(ω)) q = q ⊗ exp(ωT)
            euler: q⁺ = (I₄ + T/2 S(ω)) q
Jacobians   zoh: F = e^{½S(ω)T}, G = L(q) ∂exp(r)/∂r · T;  euler: F = I + T/2 S(ω), G = T/2 S̄(q)
"""

    def _param_vector(self) -> Array:
        return np.array([1.0 if self.params.discretization == "euler" else 0.0])


# ----------------------------------------------------------------------------- (q, ω)


@njit(cache=True)
def qdi_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``q̇ = ½ S(ω) q``, ``ω̇ = w``."""
    out = np.empty(7)
    out[:4] = 0.5 * S(x[4:7]) @ x[:4]
    out[4:] = w
    return out


@njit(cache=True)
def _qdi_rhs(q: Array, om: Array) -> Array:
    return 0.5 * S(om) @ q


@njit(cache=True)
def qdi_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """(q, ω) step: zoh (exact at w = 0, exact first order in w), euler (lecture) or RK4."""
    q = x[:4]
    om = x[4:7]
    out = np.empty(7)
    out[4:] = om + T * w
    mode = p[0]
    if mode < 0.5:
        d = quat_exp(om * T)
        out[:4] = quat_mul(quat_mul(q, d), quat_exp(rate_noise_gain(om, T) @ w))
    elif mode < 1.5:
        out[:4] = q + 0.5 * T * (S(om) @ q) + 0.25 * T * T * (Sbar(q) @ w)
    else:
        n = max(1, int(p[1]))
        h = T / n
        qq = q.copy()
        for k in range(n):
            t0 = k * h
            k1 = _qdi_rhs(qq, om + t0 * w)
            k2 = _qdi_rhs(qq + 0.5 * h * k1, om + (t0 + 0.5 * h) * w)
            k3 = _qdi_rhs(qq + 0.5 * h * k2, om + (t0 + 0.5 * h) * w)
            k4 = _qdi_rhs(qq + h * k3, om + (t0 + h) * w)
            qq = qq + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[:4] = qq
    return out


@njit(cache=True)
def qdi_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Exact Jacobians of the ZOH form (also used for rk4), or the lecture's (corrected) F, G."""
    q = x[:4]
    om = x[4:7]
    F = np.eye(7)
    G = np.zeros((7, 3))
    if 0.5 < p[0] < 1.5:
        F[:4, :4] += 0.5 * T * S(om)
        F[:4, 4:] = 0.5 * T * Sbar(q)
        G[:4, :] = 0.25 * T * T * Sbar(q)
    else:
        r = om * T
        F[:4, :4] = quat_right(quat_exp(r))
        D = quat_left(q) @ quat_exp_jac(r)
        F[:4, 4:] = D * T
        Lqd = quat_left(quat_mul(q, quat_exp(r)))[:, 1:].copy()
        G[:4, :] = 0.5 * (Lqd @ rate_noise_gain(om, T))
    for i in range(3):
        G[4 + i, i] = T
    return F, G


@njit(cache=True)
def qdi_A(x: Array, u: Array, p: Array) -> Array:
    """``[[½S(ω), ½S̄(q)], [0, 0]]``."""
    A = np.zeros((7, 7))
    A[:4, :4] = 0.5 * S(x[4:7])
    A[:4, 4:] = 0.5 * Sbar(x[:4])
    return A


@njit(cache=True)
def qdi_Bw(x: Array, u: Array, p: Array) -> Array:
    """``(0, I₃)ᵀ``."""
    B = np.zeros((7, 3))
    for i in range(3):
        B[4 + i, i] = 1.0
    return B


# ------------------------------------------------------------ error-state attitude block
# Right perturbation q = q̂ ⊗ Exp(δθ) with body rate ω (a state, ω̇ = w_α): the linearised
# error dynamics δθ̇ = −[ω]× δθ + δω, δω̇ = w_α give over T, with φ = ωT, θ = |φ|:
#   F_θθ = Exp(φ)ᵀ = I − a[φ]× + b[φ]×²,   F_θω = T J_r(φ) = T (I − b[φ]× + c[φ]×²),
#   a = sin θ/θ, b = (1 − cos θ)/θ², c = (θ − sin θ)/θ³,
# Q_ωω = T Q_α, Q_θω = ∫₀ᵀ Γ Q_α dτ, Q_θθ = ∫₀ᵀ Γ Q_α Γᵀ dτ with Γ(τ) = τ J_r(ωτ) (6-point
# Gauss–Legendre: exact to degree 11 in τ). Used by quaternion_double_integrated and rigid_body.

_GL_X = (0.033765242898423975, 0.16939530676686776, 0.3806904069584015,
         0.6193095930415985, 0.8306046932331322, 0.966234757101576)
_GL_W = (0.08566224618958517, 0.1803807865240693, 0.23395696728634552,
         0.23395696728634552, 0.1803807865240693, 0.08566224618958517)


@njit(cache=True)
def _abc(th2: float) -> tuple[float, float, float]:
    """(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³) from θ², series for small θ."""
    if th2 < 1e-4:
        return (1.0 - th2 / 6.0 * (1.0 - th2 / 20.0), 0.5 - th2 / 24.0 * (1.0 - th2 / 30.0),
                1.0 / 6.0 - th2 / 120.0 * (1.0 - th2 / 42.0))
    th = math.sqrt(th2)
    s = math.sin(th)
    return s / th, (1.0 - math.cos(th)) / th2, (th - s) / (th2 * th)


@njit(cache=True)
def _so3(p0: float, p1: float, p2: float, ca: float, cb: float,
         scale: float) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Row-major entries of ``scale (I + ca [φ]× + cb [φ]×²)``."""
    q00, q11, q22 = -(p1 * p1 + p2 * p2), -(p0 * p0 + p2 * p2), -(p0 * p0 + p1 * p1)
    q01, q02, q12 = p0 * p1, p0 * p2, p1 * p2
    return (scale * (1.0 + cb * q00), scale * (-ca * p2 + cb * q01), scale * (ca * p1 + cb * q02),
            scale * (ca * p2 + cb * q01), scale * (1.0 + cb * q11), scale * (-ca * p0 + cb * q12),
            scale * (-ca * p1 + cb * q02), scale * (ca * p0 + cb * q12), scale * (1.0 + cb * q22))


@njit(cache=True)
def _so3_into(p0: float, p1: float, p2: float, ca: float, cb: float, out: Array, r: int,
              c: int, scale: float) -> None:
    """``out[r:r+3, c:c+3] = scale (I + ca [φ]× + cb [φ]×²)``."""
    g = _so3(p0, p1, p2, ca, cb, scale)
    for i in range(3):
        for j in range(3):
            out[r + i, c + j] = g[3 * i + j]


@njit(cache=True)
def att_Fe_into(w0: float, w1: float, w2: float, T: float, Fe: Array, o: int) -> None:
    """Write ``F_θθ = Exp(ωT)ᵀ`` at (o, o) and ``F_θω = T J_r(ωT)`` at (o, o + 3) of Fe."""
    p0, p1, p2 = w0 * T, w1 * T, w2 * T
    a, b, c = _abc(p0 * p0 + p1 * p1 + p2 * p2)
    _so3_into(p0, p1, p2, -a, b, Fe, o, o, 1.0)
    _so3_into(p0, p1, p2, -b, c, Fe, o, o + 3, T)


@njit(cache=True)
def att_Qe_add(w0: float, w1: float, w2: float, T: float, qa0: float, qa1: float, qa2: float,
               Qe: Array, o: int) -> None:
    """Add the (δθ, δω) block of Q_e at offset o (Qe zero there before; Q_ωω included)."""
    Qe[o + 3, o + 3] += T * qa0
    Qe[o + 4, o + 4] += T * qa1
    Qe[o + 5, o + 5] += T * qa2
    for n in range(6):
        tau = T * _GL_X[n]
        wt = T * _GL_W[n]
        p0, p1, p2 = w0 * tau, w1 * tau, w2 * tau
        _, b, c = _abc(p0 * p0 + p1 * p1 + p2 * p2)
        G = _so3(p0, p1, p2, -b, c, tau)  # Γ(τ) = τ J_r(ωτ), row-major
        for i in range(3):
            gi0, gi1, gi2 = G[3 * i] * qa0, G[3 * i + 1] * qa1, G[3 * i + 2] * qa2
            Qe[o + i, o + 3] += wt * gi0
            Qe[o + i, o + 4] += wt * gi1
            Qe[o + i, o + 5] += wt * gi2
            for j in range(i, 3):
                Qe[o + i, o + j] += wt * (gi0 * G[3 * j] + gi1 * G[3 * j + 1]
                                          + gi2 * G[3 * j + 2])
    for i in range(3):
        for j in range(i + 1, 3):
            Qe[o + j, o + i] = Qe[o + i, o + j]
        for j in range(3):
            Qe[o + 3 + j, o + i] = Qe[o + i, o + 3 + j]


@njit(cache=True)
def quat_jac_Fe_into(x: Array, u: Array, T: float, p: Array, Fe: Array) -> bool:
    """``quaternion``'s error-state transition ``Exp(uT)ᵀ`` (3×3: δθ̇ = −[u]× δθ + w);
    False unless the step is zoh."""
    if p[0] != 0.0:
        return False
    p0, p1, p2 = u[0] * T, u[1] * T, u[2] * T
    a, b, _ = _abc(p0 * p0 + p1 * p1 + p2 * p2)
    _so3_into(p0, p1, p2, -a, b, Fe, 0, 0, 1.0)
    return True


@njit(cache=True)
def quat_Bw_Qe_into(x: Array, u: Array, T: float, p: Array, qw: Array, Qe: Array) -> bool:
    """``quaternion``'s error-state noise ``∫₀ᵀ Exp(uτ)ᵀ Q_w Exp(uτ) dτ`` (6-point
    Gauss–Legendre; the gyro noise w is a body-rate perturbation)."""
    for i in range(3):
        for j in range(3):
            Qe[i, j] = 0.0
    q0, q1, q2 = qw[0], qw[1], qw[2]
    for n in range(6):
        tau = T * _GL_X[n]
        wt = T * _GL_W[n]
        p0, p1, p2 = u[0] * tau, u[1] * tau, u[2] * tau
        a, b, _ = _abc(p0 * p0 + p1 * p1 + p2 * p2)
        G = _so3(p0, p1, p2, -a, b, 1.0)  # Φ(τ) = Exp(uτ)ᵀ, row-major
        for i in range(3):
            gi0, gi1, gi2 = G[3 * i] * q0, G[3 * i + 1] * q1, G[3 * i + 2] * q2
            for j in range(i, 3):
                Qe[i, j] += wt * (gi0 * G[3 * j] + gi1 * G[3 * j + 1] + gi2 * G[3 * j + 2])
    for i in range(3):
        for j in range(i + 1, 3):
            Qe[j, i] = Qe[i, j]
    return True


@njit(cache=True)
def qdi_jac_Fe_into(x: Array, u: Array, T: float, p: Array, Fe: Array) -> bool:
    """Error-state transition (6×6: δθ, δω) in closed form; False unless the step is zoh."""
    if p[0] != 0.0:
        return False
    for i in range(6):
        for j in range(6):
            Fe[i, j] = 0.0
        Fe[i, i] = 1.0
    att_Fe_into(x[4], x[5], x[6], T, Fe, 0)
    return True


@njit(cache=True)
def qdi_Bw_Qe_into(x: Array, u: Array, T: float, p: Array, qw: Array, Qe: Array) -> bool:
    """Error-state process noise (6×6) of the linearised error dynamics, exactly integrated."""
    for i in range(6):
        for j in range(6):
            Qe[i, j] = 0.0
    att_Qe_add(x[4], x[5], x[6], T, qw[0], qw[1], qw[2], Qe, 0)
    return True


@dataclasses.dataclass(frozen=True)
class QuaternionDIParams(MotionParams):
    """Parameters of ``quaternion_double_integrated``."""

    discretization: str = param(
        "zoh", "zoh: q ⊗ exp(ωT) ⊗ exp(M w), exact at w = 0 and to first order in w; euler: "
        "the lecture's first-order "
        "F, G; rk4: numerical integration with `substeps` steps", ("zoh", "euler", "rk4"))
    substeps: int = param(4, "RK4 steps per sample (discretization: rk4)")
    norm: str = param("projection", "projection or virtual_measurement", NORM_CHOICES)
    norm_std: float = param(1e-3, "std of the virtual norm measurement")


_DISC = {"zoh": 0.0, "euler": 1.0, "rk4": 2.0}


class QuaternionDoubleIntegrated(_QuatNorm, MotionModel):
    """Double-integrated quaternion: orientation and body rate as states, ω̇ = w.

    State order ``qw, qx, qy, qz`` [1] (body-to-world), ``omega_x, omega_y, omega_z`` [rad/s]
    (body rates); noise ``w_alpha_x, w_alpha_y, w_alpha_z`` [rad/s²]. No input (the gyro is a
    measurement, sensor ``gyroscope``). Continuous ``q̇ = ½ S(ω) q, ω̇ = w``.
    Discrete: no closed form for w ≠ 0. ``zoh``: ``q⁺ = q ⊗ exp(ωT) ⊗ exp(M(ω, T) w)``,
    ``ω⁺ = ω + Tw`` with ``M = ∫₀ᵀ (T − s) e^{−[ω]×s} ds`` (``rotation.rate_noise_gain``) —
    exact at w = 0 and to first order in w, so F and G are the exact Jacobians of the flow;
    error O(T⁴‖w‖²) for w ≠ 0 held over the step. ``rk4``: RK4 of the
    continuous model with ``substeps`` steps (global error O((T/substeps)⁴)); its Jacobians are
    those of the exact flow. ``euler``: the lecture's first-order form, with its F(t), G(t)
    corrected (``F₁₁ = I + T/2 S(ω)``, ``G = (T²/4 S̄(q), T I)ᵀ``; see module doc).
    """

    name = "quaternion_double_integrated"
    Params = QuaternionDIParams
    state_names = ("qw", "qx", "qy", "qz", "omega_x", "omega_y", "omega_z")
    state_units = ("1", "1", "1", "1", "rad/s", "rad/s", "rad/s")
    noise_names = ("w_alpha_x", "w_alpha_y", "w_alpha_z")
    kernels = MotionKernels(qdi_a, qdi_f, qdi_jac, qdi_A, qdi_Bw)
    equations = """
continuous  q̇ = ½ S(ω) q,  ω̇ = w
discrete    zoh:   q⁺ = q ⊗ exp(ωT) ⊗ exp(M w),  ω⁺ = ω + T w,  M = ∫₀ᵀ (T−s) e^{−[ω]×s} ds
                   (exact at w = 0 and to first order in w)
            euler: (q⁺, ω⁺) ≈ F (q, ω) + G w,
                   F = [[I₄ + T/2 S(ω), T/2 S̄(q)], [0, I₃]],  G = [[T²/4 S̄(q)], [T I₃]]
                   (slide: "I₄ T/2 S(ω)" and G = (T³/4 S(ω) I₄, T I₃) — misprints)
            rk4:   numerical integration, `substeps` steps
"""

    def _param_vector(self) -> Array:
        return np.array([_DISC[self.params.discretization], float(self.params.substeps)])
