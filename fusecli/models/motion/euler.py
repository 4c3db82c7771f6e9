"""Euler-angle orientation (xyz rule) driven by the gyroscope; refuses or warns near gimbal lock.

Lecture 5, "Euler orientation in 3D" and "Euler rotation in 3D". Angles ``(φ, θ, ψ)`` with
body-to-world ``R = R_z(ψ) R_y(θ) R_x(φ)`` (the lecture's ``Q = Rᵀ`` maps world to body).
Euler-rate equation ``(φ̇, θ̇, ψ̇) = E(φ, θ) ω``; the slide prints the left-hand side as
``(φ̇, ψ̇, θ̇)`` — a misprint (see ``rotation``). E is singular at ``θ = ±π/2``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.rotation import (
    euler_rate_matrix,
    euler_rate_matrix_jac,
    quat_exp,
    quat_exp_jac,
    quat_from_euler,
    quat_from_euler_jac,
    quat_left,
    quat_mul,
    quat_right,
    quat_to_euler,
    quat_to_euler_jac,
)

Array = np.ndarray


@njit(cache=True)
def euler_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``(φ̇, θ̇, ψ̇) = E(φ, θ)(u + w)``."""
    return euler_rate_matrix(x[0], x[1]) @ (u + w)


@njit(cache=True)
def _wrap_near(a: float, ref: float) -> float:
    """``a + 2πk`` closest to ref."""
    return ref + (a - ref + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def euler_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact for ω constant over T: through ``q⁺ = q(x) ⊗ exp(ωT)`` and back to angles."""
    q1 = quat_mul(quat_from_euler(x), quat_exp((u + w) * T))
    e = quat_to_euler(q1)
    e[0] = _wrap_near(e[0], x[0])
    e[2] = _wrap_near(e[2], x[2])
    return e


@njit(cache=True)
def euler_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """Chain rule through the quaternion: ``F = ∂e/∂q⁺ · R(δ) · ∂q/∂e``, G likewise."""
    q = quat_from_euler(x)
    r = u * T
    d = quat_exp(r)
    q1 = quat_mul(q, d)
    Je = quat_to_euler_jac(q1)
    F = Je @ quat_right(d) @ quat_from_euler_jac(x)
    G = Je @ quat_left(q) @ quat_exp_jac(r) * T
    return F, G


@njit(cache=True)
def euler_A(x: Array, u: Array, p: Array) -> Array:
    """``∂(E(φ, θ) u)/∂(φ, θ, ψ)``."""
    return euler_rate_matrix_jac(x[0], x[1], u)


@njit(cache=True)
def euler_Bw(x: Array, u: Array, p: Array) -> Array:
    """``E(φ, θ)``."""
    return euler_rate_matrix(x[0], x[1])


@dataclasses.dataclass(frozen=True)
class EulerParams(MotionParams):
    """Parameters of ``euler``."""

    gimbal_margin: float = param(0.05, "distance from θ = ±π/2 where the model acts", unit="rad")
    gimbal_action: str = param("warn", "warn or refuse (ModelError) near gimbal lock",
                               ("warn", "refuse"))


class Euler(MotionModel):
    """Euler angles (roll φ, pitch θ, yaw ψ; xyz rule) integrated from gyro rates.

    State order ``phi, theta, psi`` [rad]; R(body→world) = R_z(ψ)R_y(θ)R_x(φ) (scipy
    ``from_euler("xyz", …)``). Input ``gx, gy, gz`` [rad/s] (body rates); noise
    ``w_gx, w_gy, w_gz`` adds to them. Continuous
    ``(φ̇, θ̇, ψ̇) = [[1, sφtθ, cφtθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]] ω``. Discrete: exact for
    ω constant over T, computed through the quaternion ``q(φ,θ,ψ) ⊗ exp(ωT)`` and converted
    back (φ, ψ kept continuous with the previous value); Jacobians by the chain rule.
    Singular at ``θ = ±π/2``: within ``gimbal_margin`` it warns or refuses (ModelError) —
    use the ``quaternion`` model there.
    """

    name = "euler"
    Params = EulerParams
    state_names = ("phi", "theta", "psi")
    state_units = ("rad", "rad", "rad")
    input_names = ("gx", "gy", "gz")
    noise_names = ("w_gx", "w_gy", "w_gz")
    kernels = MotionKernels(euler_a, euler_f, euler_jac, euler_A, euler_Bw)
    equations = """
continuous  (φ̇, θ̇, ψ̇) = E(φ, θ) ω,  E = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]
            from ω = (φ̇,0,0) + Q^x_φ (0,θ̇,0) + Q^x_φ Q^y_θ (0,0,ψ̇)
            (slide: LHS printed (φ̇, ψ̇, θ̇), ω̇ for ω and (θ̇,0,0) — misprints)
discrete    exact for constant ω: e⁺ = euler(q(e) ⊗ exp(ωT))
rotation    world→body Q = Q^x_φ Q^y_θ Q^z_ψ (lecture), body→world R = Qᵀ = R_z R_y R_x
"""

    def _check(self, x: Array) -> None:
        gap = math.pi / 2 - abs(math.remainder(float(x[1]), 2 * math.pi))
        if gap < self.params.gimbal_margin:
            msg = (f"euler: pitch θ = {x[1]:.4f} rad is within {self.params.gimbal_margin} rad "
                   "of ±π/2 (gimbal lock): the Euler-rate equation is singular there")
            hint = "use the 'quaternion' motion model, which has no singularity"
            if self.params.gimbal_action == "refuse":
                raise ModelError(msg, where=self.where, hint=hint)
            warnings.warn(f"{msg} — {hint}", RuntimeWarning, stacklevel=3)
