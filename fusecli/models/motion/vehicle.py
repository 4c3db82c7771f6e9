"""Vehicle model: coordinated turn (polar velocity) with gyro-bias and rear-wheel-radius states.

For ``configs/vehicle.yaml``: a car fused from its rear wheel speeds (``rear_wheel_speeds``),
the yaw-rate gyro (``yaw_rate_gyro``) and GNSS when present (``gnss_position`` with dim 2),
estimating the rear-wheel radii online so dead reckoning holds through GNSS outages.

The first five states are exactly ``ct_polar`` (``coordinated_turn``): this module calls that
module's kernels on ``x[:5]`` and appends an identity (random-walk) block for the parameters,
so the CT maths lives in one place. numba's disk cache only watches a kernel's own file: after
editing ``coordinated_turn.py`` delete this module's ``__pycache__/vehicle.*.nb[ic]`` entries.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import MotionKernels, MotionModel, MotionParams, param
from fusecli.models.motion.coordinated_turn import (
    ct_polar_A,
    ct_polar_a,
    ct_polar_Bw,
    ct_polar_f,
    ct_polar_jac,
)

Array = np.ndarray

#: states of the CT-polar block; the rest (bgz, kl, kr) are random walks
_NCT = 5
_NPAR = 3
#: bgz and the four radius scales of ``vehicle_4w``
_NPAR4 = 5


@njit(cache=True)
def _par_a(x: Array, u: Array, w: Array, p: Array, npar: int) -> Array:
    """``ct_polar`` dynamics for the first five states, ``θ̇ = w_θ`` for the npar parameters."""
    out = np.empty(_NCT + npar)
    out[:_NCT] = ct_polar_a(x[:_NCT], u, w[:2], p)
    for i in range(npar):
        out[_NCT + i] = w[2 + i]
    return out


@njit(cache=True)
def _par_f(x: Array, u: Array, w: Array, T: float, p: Array, npar: int) -> Array:
    """Exact CT-polar step plus ``θ⁺ = θ + T w_θ`` for the npar parameters."""
    out = np.empty(_NCT + npar)
    out[:_NCT] = ct_polar_f(x[:_NCT], u, w[:2], T, p)
    for i in range(npar):
        out[_NCT + i] = x[_NCT + i] + T * w[2 + i]
    return out


@njit(cache=True)
def _par_jac(x: Array, u: Array, T: float, p: Array, npar: int) -> tuple[Array, Array]:
    """``F = diag(F_ct, I)``, ``G = diag(G_ct, T I)`` (exact, w held constant over T)."""
    Fc, Gc = ct_polar_jac(x[:_NCT], u, T, p)
    F = np.eye(_NCT + npar)
    F[:_NCT, :_NCT] = Fc
    G = np.zeros((_NCT + npar, 2 + npar))
    G[:_NCT, :2] = Gc
    for i in range(npar):
        G[_NCT + i, 2 + i] = T
    return F, G


@njit(cache=True)
def _par_A(x: Array, u: Array, p: Array, npar: int) -> Array:
    """``A = diag(A_ct, 0)``."""
    A = np.zeros((_NCT + npar, _NCT + npar))
    A[:_NCT, :_NCT] = ct_polar_A(x[:_NCT], u, p)
    return A


@njit(cache=True)
def _par_Bw(x: Array, u: Array, p: Array, npar: int) -> Array:
    """``B_w = diag(B_ct, I)``: w_a on v̇, w_alpha on ω̇, one random walk per parameter."""
    B = np.zeros((_NCT + npar, 2 + npar))
    B[:_NCT, :2] = ct_polar_Bw(x[:_NCT], u, p)
    for i in range(npar):
        B[_NCT + i, 2 + i] = 1.0
    return B


@njit(cache=True)
def vehicle_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ct_polar`` dynamics for ``px py v h omega``; ``ḃgz = w_bgz, k̇l = w_kl, k̇r = w_kr``."""
    return _par_a(x, u, w, p, _NPAR)


@njit(cache=True)
def vehicle_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact CT-polar step (ω → 0 included) plus ``θ⁺ = θ + T w_θ`` for bgz, kl, kr."""
    return _par_f(x, u, w, T, p, _NPAR)


@njit(cache=True)
def vehicle_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = diag(F_ct, I₃)``, ``G = diag(G_ct, T I₃)`` (exact, w held constant over T)."""
    return _par_jac(x, u, T, p, _NPAR)


@njit(cache=True)
def vehicle_A(x: Array, u: Array, p: Array) -> Array:
    """``A = diag(A_ct, 0₃)``."""
    return _par_A(x, u, p, _NPAR)


@njit(cache=True)
def vehicle_Bw(x: Array, u: Array, p: Array) -> Array:
    """``B_w = diag(B_ct, I₃)``: w_a on v̇, w_alpha on ω̇, one random walk per parameter."""
    return _par_Bw(x, u, p, _NPAR)


@njit(cache=True)
def vehicle4_a(x: Array, u: Array, w: Array, p: Array) -> Array:
    """``ct_polar`` dynamics; random walks for bgz and the four radius scales."""
    return _par_a(x, u, w, p, _NPAR4)


@njit(cache=True)
def vehicle4_f(x: Array, u: Array, w: Array, T: float, p: Array) -> Array:
    """Exact CT-polar step plus ``θ⁺ = θ + T w_θ`` for bgz, kfl, kfr, krl, krr."""
    return _par_f(x, u, w, T, p, _NPAR4)


@njit(cache=True)
def vehicle4_jac(x: Array, u: Array, T: float, p: Array) -> tuple[Array, Array]:
    """``F = diag(F_ct, I₅)``, ``G = diag(G_ct, T I₅)``."""
    return _par_jac(x, u, T, p, _NPAR4)


@njit(cache=True)
def vehicle4_A(x: Array, u: Array, p: Array) -> Array:
    """``A = diag(A_ct, 0₅)``."""
    return _par_A(x, u, p, _NPAR4)


@njit(cache=True)
def vehicle4_Bw(x: Array, u: Array, p: Array) -> Array:
    """``B_w = diag(B_ct, I₅)``."""
    return _par_Bw(x, u, p, _NPAR4)


@dataclasses.dataclass(frozen=True)
class VehicleCtParams(MotionParams):
    """Parameters of ``vehicle_ct`` (noise densities; ``noise`` overrides them as PSDs)."""

    noise: float | tuple[float, ...] | None = param(
        None, "process-noise PSDs (w_a, w_alpha, w_bgz, w_kl, w_kr), one value or five; "
        "unset (default): the squares of the four densities below", unit="[w]²·s")
    accel_noise: float = param(
        0.5, "longitudinal acceleration noise density on v̇", unit="m/s²/√Hz")
    yaw_accel_noise: float = param(
        0.1, "yaw acceleration noise density on ω̇", unit="rad/s²/√Hz")
    gyro_bias_rw: float = param(
        1e-5, "gyro z bias random walk", unit="rad/s/√s")
    scale_rw: float = param(
        1e-5, "random walk of the wheel-radius scale factors kl, kr", unit="1/√s")


class VehicleCt(MotionModel):
    """Vehicle: coordinated turn (polar velocity) + gyro z bias + rear wheel-radius scales.

    State order ``px, py`` [m] (rear-axle centre, world ENU), ``v`` [m/s] (speed, forward
    along the heading), ``h`` [rad] (heading from the x/east axis, counter-clockwise, not
    wrapped), ``omega`` [rad/s] (yaw rate, counter-clockwise positive), ``bgz`` [rad/s] (gyro
    z bias), ``kl``, ``kr`` [1] (rear-left / rear-right wheel radius scale factors: true
    radius = nominal radius × k, ≈ 1).

    Continuous: ``Ẋ = v cos h, Ẏ = v sin h, v̇ = w_a, ḣ = ω, ω̇ = w_alpha`` (``ct_polar``) and
    ``ḃgz = w_bgz, k̇l = w_kl, k̇r = w_kr`` (random walks), noise
    ``w = (w_a, w_alpha, w_bgz, w_kl, w_kr)`` with PSDs ``accel_noise², yaw_accel_noise²,
    gyro_bias_rw², scale_rw², scale_rw²`` (or ``noise``). Discrete: the exact ``ct_polar``
    step for the first five states (``P⁺ = P + vT e^{ih} φ₀(iωT)``, ``h⁺ = h + ωT``; smooth at
    ω = 0, no division by ω) and ``θ⁺ = θ + T w_θ`` for bgz, kl, kr; f is exact in w (the CT
    block to first order with the exact G, as in ``ct_polar``). Jacobians are block-diagonal.

    Assumptions: planar motion, no lateral slip at the rear axle (velocity along the heading),
    rear wheels undriven and rolling without longitudinal slip, radii and gyro bias constant
    up to slow random walks.
    """

    name = "vehicle_ct"
    Params = VehicleCtParams
    state_names = ("px", "py", "v", "h", "omega", "bgz", "kl", "kr")
    state_units = ("m", "m", "m/s", "rad", "rad/s", "rad/s", "1", "1")
    noise_names = ("w_a", "w_alpha", "w_bgz", "w_kl", "w_kr")
    kernels = MotionKernels(vehicle_a, vehicle_f, vehicle_jac, vehicle_A, vehicle_Bw)
    equations = """
continuous  Ẋ = v cos h,  Ẏ = v sin h,  v̇ = w_a,  ḣ = ω,  ω̇ = w_alpha      (ct_polar)
            ḃgz = w_bgz,  k̇l = w_kl,  k̇r = w_kr                          (random walks)
discrete    X⁺ = X + 2v/ω sin(ωT/2) cos(h + ωT/2),  Y⁺ = Y + 2v/ω sin(ωT/2) sin(h + ωT/2)
            v⁺ = v,  h⁺ = h + ωT,  ω⁺ = ω,  bgz⁺ = bgz,  kl⁺ = kl,  kr⁺ = kr
            evaluated as P⁺ = P + v T e^{ih} φ₀(iωT) (no division by ω)
noise PSD   (accel_noise², yaw_accel_noise², gyro_bias_rw², scale_rw², scale_rw²)
"""

    def _noise_psd(self) -> Array:
        if self.params.noise is not None:
            return super()._noise_psd()
        pr = self.params
        dens = np.array([pr.accel_noise, pr.yaw_accel_noise, pr.gyro_bias_rw, pr.scale_rw,
                         pr.scale_rw], dtype=np.float64)
        if np.any(dens < 0) or not np.all(np.isfinite(dens)):
            raise ModelError(
                f"noise densities of model '{self.name}' must be finite and non-negative, got "
                f"accel_noise={pr.accel_noise}, yaw_accel_noise={pr.yaw_accel_noise}, "
                f"gyro_bias_rw={pr.gyro_bias_rw}, scale_rw={pr.scale_rw}", where=self.where)
        return dens**2

    def default_state(self) -> Array:
        """10 m/s, heading 0.3 rad, turning at 0.1 rad/s, no bias, nominal radii."""
        return np.array([0.0, 0.0, 10.0, 0.3, 0.1, 0.0, 1.0, 1.0])


@dataclasses.dataclass(frozen=True)
class VehicleFourWheelParams(VehicleCtParams):
    """Parameters of ``vehicle_4w`` (as ``vehicle_ct``; ``noise`` takes seven PSDs)."""

    noise: float | tuple[float, ...] | None = param(
        None, "process-noise PSDs (w_a, w_alpha, w_bgz, w_kfl, w_kfr, w_krl, w_krr), one value "
        "or seven; unset (default): the squares of the four densities below", unit="[w]²·s")


class VehicleFourWheel(VehicleCt):
    """Vehicle with four wheels: coordinated turn + gyro z bias + four wheel-radius scales.

    State order ``px, py`` [m] (rear-axle centre, world ENU), ``v`` [m/s] (speed of the
    rear-axle centre along the heading), ``h`` [rad] (heading from east, counter-clockwise),
    ``omega`` [rad/s] (yaw rate), ``bgz`` [rad/s] (gyro z bias; a slow random walk, left
    alone by the filter when no gyro is configured), ``kfl, kfr, krl, krr`` [1] (radius
    scale factors of the front-left, front-right, rear-left, rear-right wheels: true radius
    = nominal × k).

    Continuous: ``Ẋ = v cos h, Ẏ = v sin h, v̇ = w_a, ḣ = ω, ω̇ = w_alpha`` (``ct_polar``) and
    random walks ``θ̇ = w_θ`` for bgz and the scales, noise ``w = (w_a, w_alpha, w_bgz, w_kfl,
    w_kfr, w_krl, w_krr)``, PSDs ``accel_noise², yaw_accel_noise², gyro_bias_rw²`` and
    ``scale_rw²`` for each scale (or ``noise``). Discrete: the exact ``ct_polar`` step and
    ``θ⁺ = θ + T w_θ``. Pair it with ``four_wheel_speeds`` (all four wheels: the front wheels
    tell speed and yaw rate through the rigid-body geometry, whatever the steering angle).

    Assumptions: planar motion, no lateral slip at the rear axle, wheels rolling without
    longitudinal slip (traction and braking slip enter as measurement noise), radii and bias
    constant up to slow random walks.
    """

    name = "vehicle_4w"
    Params = VehicleFourWheelParams
    state_names = ("px", "py", "v", "h", "omega", "bgz", "kfl", "kfr", "krl", "krr")
    state_units = ("m", "m", "m/s", "rad", "rad/s", "rad/s", "1", "1", "1", "1")
    noise_names = ("w_a", "w_alpha", "w_bgz", "w_kfl", "w_kfr", "w_krl", "w_krr")
    kernels = MotionKernels(vehicle4_a, vehicle4_f, vehicle4_jac, vehicle4_A, vehicle4_Bw)
    equations = """
continuous  Ẋ = v cos h,  Ẏ = v sin h,  v̇ = w_a,  ḣ = ω,  ω̇ = w_alpha      (ct_polar)
            ḃgz = w_bgz,  k̇ᵢ = w_kᵢ  (i = fl, fr, rl, rr)               (random walks)
discrete    P⁺ = P + v T e^{ih} φ₀(iωT),  v⁺ = v,  h⁺ = h + ωT,  ω⁺ = ω,  θ⁺ = θ
noise PSD   (accel_noise², yaw_accel_noise², gyro_bias_rw², scale_rw² × 4)
"""

    def _noise_psd(self) -> Array:
        psd = super()._noise_psd()
        if self.params.noise is not None:
            return psd
        return np.concatenate([psd[:3], np.full(4, psd[3])])

    def default_state(self) -> Array:
        """10 m/s, heading 0.3 rad, turning at 0.1 rad/s, no bias, nominal radii."""
        return np.array([0.0, 0.0, 10.0, 0.3, 0.1, 0.0, 1.0, 1.0, 1.0, 1.0])
