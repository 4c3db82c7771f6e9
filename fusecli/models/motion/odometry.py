"""Odometry / dead reckoning of (X, Y, ψ) from longitudinal speed and yaw rate.

Lecture 5, "Automotive example: odometry". The inputs are the virtual sensors
``v_xᵐ = (ω₃r₃ + ω₄r₄)/2`` and ``ψ̇ᵐ = (ω₃r₃ − ω₄r₄)/B`` (see
``fusecli.models.sensors.wheels.odometry_inputs``; the slide's ``+1`` in the ψ̇ᵐ denominator
is a misprint). *Misprint* in the summary slide: ``Y_t = Y₀ + ∫ v^y sin ψ dτ`` — it is
``v^x`` (the body longitudinal speed), as on the odometry slide.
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
def odo_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``Ẋ = v cos ψ, Ẏ = v sin ψ, ψ̇ = r`` with ``v = u₀ + w₀``, ``r = u₁ + w₁``."""
    v = u[0] + w[0]
    return np.array([v * np.cos(x[2]), v * np.sin(x[2]), u[1] + w[1]])


@njit(cache=True)
def odo_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact for v, r constant over T: ``P⁺ = P + vT e^{iψ} φ₀(irT)``, ``ψ⁺ = ψ + rT``."""
    v = u[0] + w[0]
    r = u[1] + w[1]
    p0, _, _ = phi012(1j * r * T)
    P = complex(x[0], x[1]) + v * T * cmath.exp(1j * x[2]) * p0
    return np.array([P.real, P.imag, x[2] + r * T])


@njit(cache=True)
def odo_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Exact ``F = ∂f/∂x`` and ``G = ∂f/∂w`` (= ∂f/∂u)."""
    v, r = u[0], u[1]
    p0, p1, _ = phi012(1j * r * T)
    e = cmath.exp(1j * x[2])
    F = np.eye(3)
    c = 1j * v * T * e * p0
    F[0, 2], F[1, 2] = c.real, c.imag
    G = np.zeros((3, 2))
    c = T * e * p0
    G[0, 0], G[1, 0] = c.real, c.imag
    c = v * e * 1j * T * T * p1
    G[0, 1], G[1, 1] = c.real, c.imag
    G[2, 1] = T
    return F, G


@njit(cache=True)
def odo_A(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂x``."""
    A = np.zeros((3, 3))
    A[0, 2] = -u[0] * np.sin(x[2])
    A[1, 2] = u[0] * np.cos(x[2])
    return A


@njit(cache=True)
def odo_Bw(x: Array, u: Array, p: Array) -> Array:
    """``∂a/∂w``: noise on the speed and yaw-rate inputs."""
    B = np.zeros((3, 2))
    B[0, 0] = np.cos(x[2])
    B[1, 0] = np.sin(x[2])
    B[2, 1] = 1.0
    return B


@njit(cache=True)
def odo_f_into(x: Array, u: Array, w: Array, T: float, p: Array, out: Array) -> None:
    """``out = odo_f(x, u, w, T, p)`` without allocating."""
    v = u[0] + w[0]
    r = u[1] + w[1]
    p0, _, _ = phi012_fast(1j * r * T)
    P = complex(x[0], x[1]) + v * T * cmath.exp(1j * x[2]) * p0
    out[0] = P.real
    out[1] = P.imag
    out[2] = x[2] + r * T


@njit(cache=True)
def odo_f_rows_into(X: Array, u: Array, w: Array, T: float, p: Array, out: Array) -> None:
    """``out[i] = odo_f(X[i], u, w, T, p)`` for every row (φ₀(irT) shared by all rows)."""
    v = u[0] + w[0]
    r = u[1] + w[1]
    p0, _, _ = phi012_fast(1j * r * T)
    cr = v * T * p0.real
    ci = v * T * p0.imag
    dpsi = r * T
    for i in range(X.shape[0]):
        c = math.cos(X[i, 2])
        s = math.sin(X[i, 2])
        out[i, 0] = X[i, 0] + (c * cr - s * ci)
        out[i, 1] = X[i, 1] + (c * ci + s * cr)
        out[i, 2] = X[i, 2] + dpsi


@njit(cache=True)
def odo_jac_F_into(x: Array, u: Array, T: float, p: Array, F: Array) -> None:
    """``F = odo_jac(x, u, T, p)[0]`` written into F (3×3)."""
    v, r = u[0], u[1]
    p0, _, _ = phi012_fast(1j * r * T)
    e = cmath.exp(1j * x[2])
    for i in range(3):
        for j in range(3):
            F[i, j] = 0.0
        F[i, i] = 1.0
    c = 1j * v * T * e * p0
    F[0, 2], F[1, 2] = c.real, c.imag


@njit(cache=True)
def odo_A_into(x: Array, u: Array, p: Array, A: Array) -> None:
    """``A = odo_A(x, u, p)`` written into A (3×3)."""
    for i in range(3):
        for j in range(3):
            A[i, j] = 0.0
    A[0, 2] = -u[0] * np.sin(x[2])
    A[1, 2] = u[0] * np.cos(x[2])


@njit(cache=True)
def odo_Bw_into(x: Array, u: Array, p: Array, B: Array) -> None:
    """``B = odo_Bw(x, u, p)`` written into B (3×2)."""
    for i in range(3):
        for j in range(2):
            B[i, j] = 0.0
    B[0, 0] = np.cos(x[2])
    B[1, 0] = np.sin(x[2])
    B[2, 1] = 1.0


class Odometry(MotionModel):
    """Odometry / dead reckoning: (X, Y, ψ) driven by measured speed and yaw rate.

    State order ``px, py`` [m] (world), ``psi`` [rad] (yaw, counter-clockwise from x/east).
    Inputs ``vx`` [m/s] (longitudinal speed), ``yaw_rate`` [rad/s]; noise ``w_vx``,
    ``w_yaw_rate`` adds to the inputs. Continuous ``Ẋ = v_x cos ψ, Ẏ = v_x sin ψ, ψ̇ = ψ̇ᵐ``.
    Discrete (exact for inputs constant over T, any yaw rate incl. 0):
    ``X⁺ + iY⁺ = X + iY + v_x T e^{iψ} φ₀(iψ̇T)`` (= 2v_x/ψ̇ sin(ψ̇T/2) e^{i(ψ + ψ̇T/2)}),
    ``ψ⁺ = ψ + ψ̇T``. Exact in w (w adds to the inputs). Assumes no wheel slip.
    """

    name = "odometry"
    state_names = ("px", "py", "psi")
    state_units = ("m", "m", "rad")
    input_names = ("vx", "yaw_rate")
    noise_names = ("w_vx", "w_yaw_rate")
    kernels = MotionKernels(odo_a, odo_f, odo_jac, odo_A, odo_Bw)
    equations = """
continuous  Ẋ = v_x cos ψ,  Ẏ = v_x sin ψ,  ψ̇ = ψ̇ᵐ      (u = (v_xᵐ, ψ̇ᵐ) + w)
discrete    X⁺ = X + 2v_x/ψ̇ sin(ψ̇T/2) cos(ψ + ψ̇T/2)
            Y⁺ = Y + 2v_x/ψ̇ sin(ψ̇T/2) sin(ψ + ψ̇T/2),  ψ⁺ = ψ + ψ̇T
virtual     v_xᵐ = (ω₃r₃ + ω₄r₄)/2,  ψ̇ᵐ = (ω₃r₃ − ω₄r₄)/B   (slide's "+1": misprint)
"""
