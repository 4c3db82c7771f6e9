"""Translational kinematics with n integrators in 1D/2D/3D, and 2D yaw as integrated noise.

Lecture 5, "Translational motion with n integrators" and "Rotational kinematics in 2D".

*Misprints* in the printed table's discrete column (the ZOH gain of w): for (p, v) it prints
``G = (T, T·I)ᵀ``, verified ``(T²/2·I, T·I)ᵀ``; for (p, v, a) it prints ``(T, T²/2, T·I)ᵀ``,
verified ``(T³/6·I, T²/2·I, T·I)ᵀ`` (``G = ∫₀ᵀ e^{Aτ}dτ B``; the double-integrator table on
the next slide has the right ZOH G). The slide's "motion input signal in position, velocity
and acceleration" for n = 1, 2, 3 is read as: the sensed input replaces the highest
derivative (velocity for n = 1, acceleration for n = 2, jerk for n = 3).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param

Array = np.ndarray


@njit(cache=True)
def _fact(k: int) -> float:
    r = 1.0
    for i in range(2, k + 1):
        r *= i
    return r


@njit(cache=True)
def kin_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = e^{AT}`` (blocks T^k/k!) and ``G = ∫e^{Aτ}dτ B`` of the n-fold integrator."""
    d = int(p[0])
    n = int(p[1])
    F = np.eye(d * n)
    G = np.zeros((d * n, d))
    for i in range(n):
        for j in range(i + 1, n):
            c = T ** (j - i) / _fact(j - i)
            for k in range(d):
                F[i * d + k, j * d + k] = c
        c = T ** (n - i) / _fact(n - i)
        for k in range(d):
            G[i * d + k, k] = c
    return F, G


@njit(cache=True)
def kin_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """``x⁺ = F x + G (u + w)`` (u only when sensed); exact for w, u constant over T."""
    F, G = kin_jac(x, u, T, p)
    inp = w.copy()
    if p[2] > 0.5:
        inp += u
    return F @ x + G @ inp


@njit(cache=True)
def kin_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ṗ = v, v̇ = a, …, d^n p/dt^n = w (+ u)``."""
    d = int(p[0])
    n = int(p[1])
    xd = np.zeros(d * n)
    xd[: (n - 1) * d] = x[d:]
    xd[(n - 1) * d :] = w
    if p[2] > 0.5:
        xd[(n - 1) * d :] += u
    return xd


@njit(cache=True)
def kin_A(x: Array, u: Array, p: Array) -> Array:
    """Shift matrix ``[[0, I, 0], [0, 0, I], [0, 0, 0]]``."""
    d = int(p[0])
    n = int(p[1])
    A = np.zeros((d * n, d * n))
    for i in range((n - 1) * d):
        A[i, i + d] = 1.0
    return A


@njit(cache=True)
def kin_Bw(x: Array, u: Array, p: Array) -> Array:
    """``B = (0, …, 0, I)ᵀ``."""
    d = int(p[0])
    n = int(p[1])
    B = np.zeros((d * n, d))
    for k in range(d):
        B[(n - 1) * d + k, k] = 1.0
    return B


KERNELS = MotionKernels(kin_a, kin_f, kin_jac, kin_A, kin_Bw)


@dataclasses.dataclass(frozen=True)
class KinematicParams(MotionParams):
    """Parameters of ``kinematic``."""

    dim: int = param(2, "spatial dimension 1, 2 or 3", ("1", "2", "3"))
    order: int = param(2, "number of integrators: 1 (p), 2 (p, v), 3 (p, v, a)", ("1", "2", "3"))
    input: str = param("noise", "highest derivative driven by noise only or by a sensed input",
                       ("noise", "sensed"))


def _check_int(value: object, name: str, model: str, where: str | None) -> int:
    if value not in (1, 2, 3, "1", "2", "3"):
        raise ModelError(f"parameter '{name}' of '{model}' must be 1, 2 or 3, got {value!r}",
                         where=where, hint="valid choices: 1, 2, 3")
    return int(value)


_AXES = ("x", "y", "z")
_DERIV = (("p", "m"), ("v", "m/s"), ("a", "m/s^2"), ("j", "m/s^3"))


class Kinematic(MotionModel):
    """Translational kinematics: n = 1, 2, 3 integrators in 1D, 2D or 3D (exact ZOH).

    State order: p (dim), then v (dim) if order ≥ 2, then a (dim) if order = 3, named
    ``px, py, pz, vx, …`` [m, m/s, m/s²]. Continuous: ``ṗ = v, v̇ = a, ȧ = w (+ u)`` — the
    highest derivative is white noise w (``input: noise``) or a sensed input u plus its noise
    w (``input: sensed``; u is velocity for order 1, acceleration for 2, jerk for 3).
    Discrete (exact for u, w constant over T): ``x⁺ = F x + G (u + w)``, ``F = e^{AT}`` with
    blocks ``T^k/k!·I``, ``G = (T^n/n!, …, T²/2, T)ᵀ ⊗ I``. Linear, so both Jacobian routes
    and Van Loan Q are exact. Lecture misprints in the table's G column: see module doc.
    """

    name = "kinematic"
    Params = KinematicParams
    linear = True
    kernels = KERNELS
    equations = """
continuous  d/dt (p, v, a) = [[0, I, 0], [0, 0, I], [0, 0, 0]] x + (0, 0, I)ᵀ (u + w)
discrete    x⁺ = F x + G (u + w),  F = e^{AT} (blocks T^k/k!),  G = (T³/6, T²/2, T)ᵀ ⊗ I
            (order 2: G = (T²/2, T)ᵀ ⊗ I; order 1: G = T·I)
noise       Q̄ (van_loan) for order 2: q·[[T³/3, T²/2], [T²/2, T]] ⊗ I
"""
    _names: tuple[tuple[str, str], ...] = _DERIV

    def _setup(self) -> None:
        self.dim = _check_int(self.params.dim, "dim", self.name, self.where)
        self.order = _check_int(self.params.order, "order", self.name, self.where)
        self.sensed = self.params.input == "sensed"
        axes = _AXES[: self.dim]
        names, units = [], []
        for k in range(self.order):
            sym, unit = self._names[k]
            for ax in axes:
                names.append(f"{sym}{ax}")
                units.append(unit)
        self.state_names = tuple(names)
        self.state_units = tuple(units)
        top, _ = self._names[self.order]
        self.noise_names = tuple(f"w_{top}{ax}" for ax in axes)
        self.input_names = tuple(f"{top}{ax}" for ax in axes) if self.sensed else ()

    def _param_vector(self) -> Array:
        return np.array([self.dim, self.order, 1.0 if self.sensed else 0.0])


@dataclasses.dataclass(frozen=True)
class YawParams(MotionParams):
    """Parameters of ``yaw``."""

    order: int = param(1, "1: ψ̇ = w; 2: (ψ, ψ̇); 3: (ψ, ψ̇, ψ̈)", ("1", "2", "3"))
    input: str = param("noise", "noise only, or a sensed yaw rate / acceleration as input",
                       ("noise", "sensed"))


class Yaw(Kinematic):
    """2D yaw (course) as integrated white noise, ψ̇ = w, or higher orders of integration.

    The translational model with p = ψ and n = 1. State order ``psi`` [rad], ``psi_dot``
    [rad/s] (order ≥ 2), ``psi_ddot`` [rad/s²] (order 3). Continuous
    ``d^n ψ/dt^n = w (+ u)``; discrete ``x⁺ = F x + G (u + w)`` exactly as ``kinematic``
    (e.g. order 1 with a sensed yaw rate: ``ψ⁺ = ψ + T (u + w)``). ψ is not wrapped.
    """

    name = "yaw"
    Params = YawParams
    equations = """
continuous  ψ̇ = w (order 1); (ψ̇, ψ̈) = (ψ̇, w) (order 2); … ; + u when input is sensed
discrete    x⁺ = F x + G (u + w) with the kinematic F, G for n = 1
"""
    _names = (("psi", "rad"), ("psi_dot", "rad/s"), ("psi_ddot", "rad/s^2"),
              ("psi_dddot", "rad/s^3"))

    def _setup(self) -> None:
        self.dim = 1
        self.order = _check_int(self.params.order, "order", self.name, self.where)
        self.sensed = self.params.input == "sensed"
        self.state_names = tuple(s for s, _ in self._names[: self.order])
        self.state_units = tuple(u for _, u in self._names[: self.order])
        top = self._names[self.order][0]
        self.noise_names = (f"w_{top}",)
        self.input_names = (top,) if self.sensed else ()
