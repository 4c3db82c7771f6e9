"""Coordinated-turn models: 2D world coordinates (Cartesian, polar velocity) and body coordinates.

Lecture 5, "Coordinated turns in 2D world coordinates" and "Automotive example: coordinated
turns in 2D body coordinates".

The exact discretisations are written with complex numbers, ``P = X + iY``, and the
functions ``φ_k(z) = ∫₀¹ s^k e^{zs} ds`` (``sampling.phi012``), which are smooth at z = 0, so
ω → 0 needs no special case and no division by ω: ``∫₀ᵀ e^{iωτ}dτ = T φ₀(iωT)``
(= ``sin(ωT)/ω + i(1 − cos ωT)/ω``).

*Misprints* on the slide (verified by integrating the continuous model):

* Cartesian Y update printed ``Y + v^Y/ω (1 − cos ωT) + v^X/ω sin ωT``; verified
  ``Y + v^X/ω (1 − cos ωT) + v^Y/ω sin ωT`` (v^X and v^Y swapped).
* Polar Y update printed ``Y − 2v/ω sin(ωT/2) sin(h + ωT/2)``; verified with ``+``.
The continuous A matrices and the X updates are correct as printed.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numba import njit

from fusecli.models.base import MotionKernels, MotionModel
from fusecli.models.sampling import phi012, phi012_fast

Array = np.ndarray


@njit(cache=True)
def _cmat(c: complex) -> Array:
    """Real 2×2 matrix of multiplication by the complex number c."""
    return np.array([[c.real, -c.imag], [c.imag, c.real]])


# -------------------------------------------------------------------------- Cartesian


@njit(cache=True)
def ct_cart_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``Ẋ = vX, Ẏ = vY, v̇X = −ω vY + w_ax, v̇Y = ω vX + w_ay, ω̇ = w_α``."""
    return np.array([x[2], x[3], -x[4] * x[3] + w[0], x[4] * x[2] + w[1], w[2]])


@njit(cache=True)
def ct_cart_A(x: Array, u: Array, p: Array) -> Array:
    """The lecture's Cartesian A (correct as printed)."""
    A = np.zeros((5, 5))
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    A[2, 3] = -x[4]
    A[2, 4] = -x[3]
    A[3, 2] = x[4]
    A[3, 4] = x[2]
    return A


@njit(cache=True)
def ct_cart_Bw(x: Array, u: Array, p: Array) -> Array:
    """Noise on v̇X, v̇Y (world accelerations) and ω̇."""
    B = np.zeros((5, 3))
    B[2, 0] = 1.0
    B[3, 1] = 1.0
    B[4, 2] = 1.0
    return B


@njit(cache=True)
def _ct_cart_parts(x: Array, T: float) -> tuple[complex, complex, complex, complex, complex]:
    om = x[4]
    z = 1j * om * T
    p0, p1, p2 = phi012(z)
    e = cmath.exp(z)
    return p0, p1, p2, e, complex(x[2], x[3])


@njit(cache=True)
def ct_cart_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact flow at w = 0 plus the exact first-order noise term G w."""
    p0, p1, p2, e, V = _ct_cart_parts(x, T)
    a = complex(w[0], w[1])
    al = w[2]
    P = complex(x[0], x[1]) + V * T * p0 + a * T * T * (p0 - p1) + 1j * V * al * T**3 / 2 * p2
    Vn = V * e + a * T * p0 + 1j * V * e * T * T / 2 * al
    return np.array([P.real, P.imag, Vn.real, Vn.imag, x[4] + T * al])


@njit(cache=True)
def ct_cart_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Exact ``F = ∂f/∂x`` and ``G = ∂f/∂w`` (w held constant over T) at w = 0."""
    p0, p1, p2, e, V = _ct_cart_parts(x, T)
    F = np.eye(5)
    F[0:2, 2:4] = _cmat(T * p0)
    c = V * 1j * T * T * p1
    F[0, 4], F[1, 4] = c.real, c.imag
    F[2:4, 2:4] = _cmat(e)
    c = 1j * T * V * e
    F[2, 4], F[3, 4] = c.real, c.imag
    G = np.zeros((5, 3))
    G[0:2, 0:2] = _cmat(T * T * (p0 - p1))
    G[2:4, 0:2] = _cmat(T * p0)
    c = 1j * V * T**3 / 2 * p2
    G[0, 2], G[1, 2] = c.real, c.imag
    c = 1j * V * e * T * T / 2
    G[2, 2], G[3, 2] = c.real, c.imag
    G[4, 2] = T
    return F, G


class CtCartesian(MotionModel):
    """Coordinated turn, 2D world coordinates, Cartesian velocity (exact, any ω incl. 0).

    State order ``px, py`` [m], ``vx, vy`` [m/s] (world), ``omega`` [rad/s] (turn rate).
    Continuous: ``Ẋ = vX, Ẏ = vY, v̇X = −ω vY, v̇Y = ω vX, ω̇ = 0`` + noise
    ``w = (w_ax, w_ay, w_alpha)`` on v̇X, v̇Y, ω̇. Discrete (exact at w = 0; complex form
    ``P⁺ = P + V·T φ₀(iωT)``, ``V⁺ = V e^{iωT}``):
    ``X⁺ = X + vX/ω sin ωT − vY/ω (1 − cos ωT)``, ``Y⁺ = Y + vX/ω (1 − cos ωT) + vY/ω sin ωT``
    (printed Y update has vX, vY swapped), ``vX⁺ = vX cos ωT − vY sin ωT``,
    ``vY⁺ = vX sin ωT + vY cos ωT``, ``ω⁺ = ω``. w enters to first order with the exact
    ``G = ∂φ_T/∂w`` for w constant over the step.
    """

    name = "ct_cartesian"
    state_names = ("px", "py", "vx", "vy", "omega")
    state_units = ("m", "m", "m/s", "m/s", "rad/s")
    noise_names = ("w_ax", "w_ay", "w_alpha")
    kernels = MotionKernels(ct_cart_a, ct_cart_f, ct_cart_jac, ct_cart_A, ct_cart_Bw)
    equations = """
continuous  Ẋ = vX,  Ẏ = vY,  v̇X = −ω vY + w_ax,  v̇Y = ω vX + w_ay,  ω̇ = w_alpha
discrete    X⁺ = X + vX/ω sin ωT − vY/ω (1 − cos ωT)
            Y⁺ = Y + vX/ω (1 − cos ωT) + vY/ω sin ωT      (slide: vX, vY swapped)
            vX⁺ = vX cos ωT − vY sin ωT,  vY⁺ = vX sin ωT + vY cos ωT,  ω⁺ = ω
            evaluated as P⁺ = P + V T φ₀(iωT), V⁺ = V e^{iωT} (no division by ω)
"""

    def default_state(self) -> Array:
        """A representative point: 10 m/s east, turning at 0.1 rad/s."""
        return np.array([0.0, 0.0, 10.0, 0.0, 0.1])


# -------------------------------------------------------------------------- polar


@njit(cache=True)
def ct_polar_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``Ẋ = v cos h, Ẏ = v sin h, v̇ = w_a, ḣ = ω, ω̇ = w_α``."""
    return np.array([x[2] * np.cos(x[3]), x[2] * np.sin(x[3]), w[0], x[4], w[1]])


@njit(cache=True)
def ct_polar_A(x: Array, u: Array, p: Array) -> Array:
    """The lecture's polar A (correct as printed)."""
    A = np.zeros((5, 5))
    c, s = np.cos(x[3]), np.sin(x[3])
    A[0, 2] = c
    A[0, 3] = -x[2] * s
    A[1, 2] = s
    A[1, 3] = x[2] * c
    A[3, 4] = 1.0
    return A


@njit(cache=True)
def ct_polar_Bw(x: Array, u: Array, p: Array) -> Array:
    """Noise on v̇ and ω̇."""
    B = np.zeros((5, 2))
    B[2, 0] = 1.0
    B[4, 1] = 1.0
    return B


@njit(cache=True)
def ct_polar_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact flow at w = 0 plus the exact first-order noise term G w."""
    v, h, om = x[2], x[3], x[4]
    p0, p1, p2 = phi012(1j * om * T)
    eh = cmath.exp(1j * h)
    P = complex(x[0], x[1]) + v * T * eh * p0
    P += eh * (w[0] * T * T * p1 + 1j * v * w[1] * T**3 / 2 * p2)
    return np.array([P.real, P.imag, v + T * w[0], h + om * T + T * T / 2 * w[1],
                     om + T * w[1]])


@njit(cache=True)
def ct_polar_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Exact ``F = ∂f/∂x`` and ``G = ∂f/∂w`` (w held constant over T) at w = 0."""
    v, h, om = x[2], x[3], x[4]
    p0, p1, p2 = phi012(1j * om * T)
    eh = cmath.exp(1j * h)
    F = np.eye(5)
    c = T * eh * p0
    F[0, 2], F[1, 2] = c.real, c.imag
    c = 1j * v * T * eh * p0
    F[0, 3], F[1, 3] = c.real, c.imag
    c = v * eh * 1j * T * T * p1
    F[0, 4], F[1, 4] = c.real, c.imag
    F[3, 4] = T
    G = np.zeros((5, 2))
    c = eh * T * T * p1
    G[0, 0], G[1, 0] = c.real, c.imag
    c = 1j * v * eh * T**3 / 2 * p2
    G[0, 1], G[1, 1] = c.real, c.imag
    G[2, 0] = T
    G[3, 1] = T * T / 2
    G[4, 1] = T
    return F, G


@njit(cache=True)
def _phi0_imag(th: float) -> tuple[float, float]:
    """``φ₀(iθ) = sin θ/θ + i (1 − cos θ)/θ`` (real, imaginary), series for |θ| < ½."""
    if abs(th) >= 0.5:
        return math.sin(th) / th, (1.0 - math.cos(th)) / th
    t2 = th * th
    re = 1.0
    im = 0.5
    tr = 1.0   # θ^{2k}/(2k+1)!
    ti = 0.5   # θ^{2k}/(2k+2)!
    for k in range(1, 12):
        tr *= -t2 / ((2 * k) * (2 * k + 1))
        ti *= -t2 / ((2 * k + 1) * (2 * k + 2))
        re += tr
        im += ti
        if abs(tr) < 1e-18:
            break
    return re, im * th


@njit(cache=True)
def _ct_polar_position(px: float, py: float, v: float, h: float, om: float,
                       T: float) -> tuple[float, float]:
    """Exact position after T at w = 0: ``P + vT e^{ih} φ₀(iωT)`` in real arithmetic."""
    a, b = _phi0_imag(om * T)
    c = math.cos(h)
    s = math.sin(h)
    vt = v * T
    return px + vt * (c * a - s * b), py + vt * (s * a + c * b)


@njit(cache=True)
def ct_polar_f_into(x: Array, u: Array, w: Array, T: float, p: Array, out: Array) -> None:
    """``out = ct_polar_f(x, u, w, T, p)`` without allocating (real arithmetic for w = 0)."""
    v, h, om = x[2], x[3], x[4]
    if w[0] == 0.0 and w[1] == 0.0:
        out[0], out[1] = _ct_polar_position(x[0], x[1], v, h, om, T)
        out[2] = v
        out[3] = h + om * T
        out[4] = om
        return
    p0, p1, p2 = phi012_fast(1j * om * T)
    eh = cmath.exp(1j * h)
    P = complex(x[0], x[1]) + v * T * eh * p0
    P += eh * (w[0] * T * T * p1 + 1j * v * w[1] * T**3 / 2 * p2)
    out[0] = P.real
    out[1] = P.imag
    out[2] = v + T * w[0]
    out[3] = h + om * T + T * T / 2 * w[1]
    out[4] = om + T * w[1]


@njit(cache=True)
def ct_polar_f_rows_into(X: Array, u: Array, w: Array, T: float, p: Array,
                         out: Array) -> None:
    """``out[i] = ct_polar_f(X[i], u, w, T, p)`` for every row (sigma points, particles)."""
    if w[0] != 0.0 or w[1] != 0.0:
        for i in range(X.shape[0]):
            ct_polar_f_into(X[i], u, w, T, p, out[i])
        return
    for i in range(X.shape[0]):
        v, h, om = X[i, 2], X[i, 3], X[i, 4]
        out[i, 0], out[i, 1] = _ct_polar_position(X[i, 0], X[i, 1], v, h, om, T)
        out[i, 2] = v
        out[i, 3] = h + om * T
        out[i, 4] = om


@njit(cache=True)
def ct_polar_jac_F_into(x: Array, u: Array, T: float, p: Array, F: Array) -> None:
    """``F = ct_polar_jac(x, u, T, p)[0]`` written into F (5×5)."""
    v, h, om = x[2], x[3], x[4]
    p0, p1, _ = phi012_fast(1j * om * T)
    eh = cmath.exp(1j * h)
    for i in range(5):
        for j in range(5):
            F[i, j] = 0.0
        F[i, i] = 1.0
    c = T * eh * p0
    F[0, 2], F[1, 2] = c.real, c.imag
    c = 1j * v * T * eh * p0
    F[0, 3], F[1, 3] = c.real, c.imag
    c = v * eh * 1j * T * T * p1
    F[0, 4], F[1, 4] = c.real, c.imag
    F[3, 4] = T


@njit(cache=True)
def ct_polar_A_into(x: Array, u: Array, p: Array, A: Array) -> None:
    """``A = ct_polar_A(x, u, p)`` written into A (5×5)."""
    for i in range(5):
        for j in range(5):
            A[i, j] = 0.0
    c, s = np.cos(x[3]), np.sin(x[3])
    A[0, 2] = c
    A[0, 3] = -x[2] * s
    A[1, 2] = s
    A[1, 3] = x[2] * c
    A[3, 4] = 1.0


@njit(cache=True)
def ct_polar_Bw_into(x: Array, u: Array, p: Array, B: Array) -> None:
    """``B = ct_polar_Bw(x, u, p)`` written into B (5×2)."""
    for i in range(5):
        for j in range(2):
            B[i, j] = 0.0
    B[2, 0] = 1.0
    B[4, 1] = 1.0


class CtPolar(MotionModel):
    """Coordinated turn, 2D world coordinates, polar velocity (exact, any ω incl. 0).

    State order ``px, py`` [m], ``v`` [m/s] (speed), ``h`` [rad] (heading, from the x/east
    axis, counter-clockwise), ``omega`` [rad/s]. Continuous:
    ``Ẋ = v cos h, Ẏ = v sin h, v̇ = 0, ḣ = ω, ω̇ = 0`` + noise ``w = (w_a, w_alpha)`` on v̇
    and ω̇. Discrete (exact at w = 0; ``P⁺ = P + vT e^{ih} φ₀(iωT)``):
    ``X⁺ = X + 2v/ω sin(ωT/2) cos(h + ωT/2)``, ``Y⁺ = Y + 2v/ω sin(ωT/2) sin(h + ωT/2)``
    (printed with − : misprint), ``v⁺ = v, h⁺ = h + ωT, ω⁺ = ω``. w enters to first order
    with the exact ``G = ∂φ_T/∂w`` for w constant over the step. h is not wrapped.
    """

    name = "ct_polar"
    state_names = ("px", "py", "v", "h", "omega")
    state_units = ("m", "m", "m/s", "rad", "rad/s")
    noise_names = ("w_a", "w_alpha")
    kernels = MotionKernels(ct_polar_a, ct_polar_f, ct_polar_jac, ct_polar_A, ct_polar_Bw)
    equations = """
continuous  Ẋ = v cos h,  Ẏ = v sin h,  v̇ = w_a,  ḣ = ω,  ω̇ = w_alpha
discrete    X⁺ = X + 2v/ω sin(ωT/2) cos(h + ωT/2)
            Y⁺ = Y + 2v/ω sin(ωT/2) sin(h + ωT/2)         (slide: "−", a sign typo)
            v⁺ = v,  h⁺ = h + ωT,  ω⁺ = ω
            evaluated as P⁺ = P + v T e^{ih} φ₀(iωT) (no division by ω)
"""

    def default_state(self) -> Array:
        """A representative point: 10 m/s, heading 0.3 rad, turning at 0.1 rad/s."""
        return np.array([0.0, 0.0, 10.0, 0.3, 0.1])


# -------------------------------------------------------------------------- body coordinates


@njit(cache=True)
def ct_body_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ψ̇ = v_x R⁻¹ + w_ψ``, ``(R⁻¹)˙ = w_c``."""
    return np.array([u[0] * x[1] + w[0], w[1]])


@njit(cache=True)
def ct_body_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact for v_x and w constant over T."""
    return np.array([x[0] + T * u[0] * x[1] + T * w[0] + T * T / 2 * u[0] * w[1],
                     x[1] + T * w[1]])


@njit(cache=True)
def ct_body_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = [[1, T v_x], [0, 1]]``, ``G = [[T, T² v_x/2], [0, T]]``."""
    F = np.array([[1.0, T * u[0]], [0.0, 1.0]])
    G = np.array([[T, T * T / 2 * u[0]], [0.0, T]])
    return F, G


@njit(cache=True)
def ct_body_A(x: Array, u: Array, p: Array) -> Array:
    """``A = [[0, v_x], [0, 0]]``."""
    return np.array([[0.0, u[0]], [0.0, 0.0]])


@njit(cache=True)
def ct_body_Bw(x: Array, u: Array, p: Array) -> Array:
    """``B_w = I``."""
    return np.eye(2)


class CtBody(MotionModel):
    """Coordinated turn in 2D body coordinates: heading and curvature from a speed input.

    State order ``psi`` [rad], ``curv`` = R⁻¹ [1/m] (inverse turn radius, positive to the
    left); input ``vx`` [m/s] (measured longitudinal speed); measurement of R⁻¹ with sensor
    ``curvature`` (e.g. from vision). Continuous ``ψ̇ = v_x R⁻¹ + w_psi``, ``Ṙ⁻¹ = w_curv``.
    Discrete (exact, v_x and w constant over T): ``ψ⁺ = ψ + T v_x R⁻¹ + T w_psi +
    T²/2 v_x w_curv``, ``R⁻¹⁺ = R⁻¹ + T w_curv``. Related: ``a_y = v_x² R⁻¹ = v_x ψ̇``.
    """

    name = "ct_body"
    state_names = ("psi", "curv")
    state_units = ("rad", "1/m")
    input_names = ("vx",)
    noise_names = ("w_psi", "w_curv")
    kernels = MotionKernels(ct_body_a, ct_body_f, ct_body_jac, ct_body_A, ct_body_Bw)
    equations = """
continuous  ψ̇ = v_x R⁻¹ + w_psi,  (R⁻¹)˙ = w_curv        u = v_x, y = R⁻¹
discrete    ψ⁺ = ψ + T v_x R⁻¹ + T w_psi + T²/2 v_x w_curv,  R⁻¹⁺ = R⁻¹ + T w_curv
"""
