"""Quaternion and Euler-angle algebra (numba-compiled), with the lecture's S(ω), S̄(q), Q(q).

Conventions (fuse-wide):

* Quaternions are Hamilton, scalar first ``q = (w, x, y, z)``; the product is
  ``(p ⊗ q)_v = p_w q_v + q_w p_v + p_v × q_v``.
* A state quaternion is **body-to-world**: ``R(q)`` maps body vectors to world,
  ``v_world = R(q) v_body = q ⊗ (0, v_body) ⊗ q*``. Body angular rates ω give
  ``q̇ = ½ q ⊗ (0, ω) = ½ S(ω) q = ½ S̄(q) ω`` — the lecture's S(ω) and S̄(q) are exactly the
  right-multiplication matrix of ``(0, ω)`` and the last three columns of the
  left-multiplication matrix of q.
* The lecture's printed ``Q(q)`` (slide "Quaternion orientation in 3D") is, entry by entry,
  our ``R(q)`` (body → world). The slide says "g in the body system is Qg"; that holds only
  for a world-to-body quaternion, which contradicts its own ``q̇ = ½S(ω)q`` with body rates.
  With our body-to-world q, a world vector in body coordinates is ``R(q)ᵀ g``.
* ``R(q)`` is evaluated in the homogeneous quadratic form (``w² + x² − y² − z²`` on the
  diagonal), so for a non-unit q it equals ``‖q‖² R(q/‖q‖)``; sensor Jacobians are the
  derivatives of that form.
* Euler angles ``(φ, θ, ψ)`` (roll, pitch, yaw) use the lecture's **xyz rule**:
  ``Q = Q^x_φ Q^y_θ Q^z_ψ`` maps world to body, so body-to-world is
  ``R = Qᵀ = R_z(ψ) R_y(θ) R_x(φ)`` — scipy's ``Rotation.from_euler("xyz", [φ, θ, ψ])``
  (lower case = extrinsic). The lecture's printed Q matrix is correct.
* Euler-rate equation (body rates ω): ``(φ̇, θ̇, ψ̇) = E(φ, θ) ω`` with
  ``E = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]``. *Misprints* on the slide: the
  left-hand side is printed ``(φ̇, ψ̇, θ̇)`` — the rows are ``(φ̇, θ̇, ψ̇)``; the relation above
  it has ``ω̇`` on the left (it is ω) and ``Q^x_φ (θ̇, 0, 0)ᵀ`` (it is ``(0, θ̇, 0)ᵀ``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

Array = np.ndarray


@njit(cache=True)
def quat_mul(p: Array, q: Array) -> Array:
    """Hamilton product ``p ⊗ q`` (scalar first)."""
    return np.array(
        [
            p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
            p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
            p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
            p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
        ]
    )


@njit(cache=True)
def quat_conj(q: Array) -> Array:
    """Conjugate ``q* = (w, −x, −y, −z)``."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


@njit(cache=True)
def quat_normalize(q: Array) -> Array:
    """Project onto the unit sphere, ``q / ‖q‖``."""
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@njit(cache=True)
def quat_left(q: Array) -> Array:
    """Left-multiplication matrix L(q): ``q ⊗ p = L(q) p``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


@njit(cache=True)
def quat_right(p: Array) -> Array:
    """Right-multiplication matrix: ``q ⊗ p = quat_right(p) q``."""
    w, x, y, z = p[0], p[1], p[2], p[3]
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


@njit(cache=True)
def S(omega: Array) -> Array:
    """The lecture's S(ω) (4×4): ``S(ω) q = q ⊗ (0, ω)``."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    return np.array(
        [[0.0, -wx, -wy, -wz], [wx, 0.0, wz, -wy], [wy, -wz, 0.0, wx], [wz, wy, -wx, 0.0]]
    )


@njit(cache=True)
def Sbar(q: Array) -> Array:
    """The lecture's S̄(q) (4×3): ``S̄(q) ω = S(ω) q = q ⊗ (0, ω)``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]])


@njit(cache=True)
def skew(v: Array) -> Array:
    """Cross-product matrix ``[v]×`` with ``[v]× u = v × u``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@njit(cache=True)
def quat_to_rotmat(q: Array) -> Array:
    """Body-to-world R(q) in homogeneous form (= the lecture's printed Q(q))."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )


Q_quat = quat_to_rotmat
"""The lecture's Q(q): numerically our body-to-world R(q) (see module doc)."""


@njit(cache=True)
def dR_dq(q: Array) -> Array:
    """Derivatives ``∂R/∂q_j`` of the homogeneous R(q), shape (4, 3, 3)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out = np.empty((4, 3, 3))
    out[0] = 2.0 * np.array([[w, -z, y], [z, w, -x], [-y, x, w]])
    out[1] = 2.0 * np.array([[x, y, z], [y, -x, -w], [z, w, -x]])
    out[2] = 2.0 * np.array([[-y, x, w], [x, y, z], [-w, z, -y]])
    out[3] = 2.0 * np.array([[-z, -w, x], [w, -z, y], [x, y, z]])
    return out


@njit(cache=True)
def rotate(q: Array, v: Array) -> Array:
    """Rotate a body vector to world: ``R(q) v``."""
    return quat_to_rotmat(q) @ v


@njit(cache=True)
def rotate_inv(q: Array, v: Array) -> Array:
    """Express a world vector in body coordinates: ``R(q)ᵀ v``."""
    return quat_to_rotmat(q).T @ v


@njit(cache=True)
def rotmat_to_quat(R: Array) -> Array:
    """Unit quaternion (w ≥ 0) of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr >= max(R[0, 0], R[1, 1], R[2, 2]):
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = s / 4
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = s / 4
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = s / 4
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = s / 4
    if q[0] < 0:
        q = -q
    return quat_normalize(q)


@njit(cache=True)
def _sinc_half(a: float) -> float:
    """``sin(a)/a`` stable at a → 0."""
    if abs(a) < 1e-3:
        a2 = a * a
        return 1.0 - a2 / 6.0 + a2 * a2 / 120.0
    return math.sin(a) / a


@njit(cache=True)
def _g(a: float) -> float:
    """``(cos a − sin a / a) / a²`` stable at a → 0 (→ −1/3)."""
    if abs(a) < 0.5:
        a2 = a * a
        s = 0.0
        p = 1.0
        fact = 6.0  # (2k+1)! for k = 1
        for k in range(1, 9):
            s += (-1.0) ** k * 2.0 * k / fact * p
            p *= a2
            fact *= (2 * k + 2) * (2 * k + 3)
        return s
    return (math.cos(a) - math.sin(a) / a) / (a * a)


@njit(cache=True)
def quat_exp(r: Array) -> Array:
    """Unit quaternion of rotation vector r: ``(cos(‖r‖/2), sin(‖r‖/2) r/‖r‖)``."""
    n = math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2)
    a = 0.5 * n
    sig = 0.5 * _sinc_half(a)
    return np.array([math.cos(a), sig * r[0], sig * r[1], sig * r[2]])


@njit(cache=True)
def quat_exp_jac(r: Array) -> Array:
    """Jacobian ``∂ quat_exp(r)/∂r`` (4×3), stable as ‖r‖ → 0."""
    n = math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2)
    a = 0.5 * n
    sig = 0.5 * _sinc_half(a)
    g8 = _g(a) / 8.0
    J = np.zeros((4, 3))
    for j in range(3):
        J[0, j] = -0.5 * sig * r[j]
        for i in range(3):
            J[1 + i, j] = g8 * r[i] * r[j]
        J[1 + j, j] += sig
    return J


@njit(cache=True)
def quat_log(q: Array) -> Array:
    """Rotation vector of a unit quaternion (shortest rotation, angle in [0, π])."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    nv = math.sqrt(x * x + y * y + z * z)
    k = 2.0 / w if nv < 1e-12 else 2.0 * math.atan2(nv, w) / nv
    return np.array([k * x, k * y, k * z])


@njit(cache=True)
def quat_zoh_matrix(omega: Array, T: float) -> Array:
    """Closed form ``e^{½S(ω)T} = cos(T‖ω‖/2) I + (T/2) sinc(T‖ω‖/2) S(ω)``."""
    n = math.sqrt(omega[0] ** 2 + omega[1] ** 2 + omega[2] ** 2)
    a = 0.5 * T * n
    return math.cos(a) * np.eye(4) + 0.5 * T * _sinc_half(a) * S(omega)


# ----------------------------------------------------------------------------- Euler angles


@njit(cache=True)
def euler_to_rotmat(e: Array) -> Array:
    """Body-to-world ``R = R_z(ψ) R_y(θ) R_x(φ)`` of Euler angles ``e = (φ, θ, ψ)``."""
    cf, sf = math.cos(e[0]), math.sin(e[0])
    ct, st = math.cos(e[1]), math.sin(e[1])
    cp, sp = math.cos(e[2]), math.sin(e[2])
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


@njit(cache=True)
def Q_euler(e: Array) -> Array:
    """The lecture's ``Q = Q^x_φ Q^y_θ Q^z_ψ`` (world → body), ``= euler_to_rotmat(e)ᵀ``."""
    return euler_to_rotmat(e).T.copy()


@njit(cache=True)
def quat_from_euler(e: Array) -> Array:
    """Unit quaternion ``q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)`` (body-to-world, xyz rule)."""
    cf, sf = math.cos(e[0] / 2), math.sin(e[0] / 2)
    ct, st = math.cos(e[1] / 2), math.sin(e[1] / 2)
    cp, sp = math.cos(e[2] / 2), math.sin(e[2] / 2)
    return np.array(
        [
            cp * ct * cf + sp * st * sf,
            cp * ct * sf - sp * st * cf,
            cp * st * cf + sp * ct * sf,
            sp * ct * cf - cp * st * sf,
        ]
    )


@njit(cache=True)
def quat_from_euler_jac(e: Array) -> Array:
    """Jacobian ``∂ quat_from_euler(e)/∂e`` (4×3)."""
    cf, sf = math.cos(e[0] / 2), math.sin(e[0] / 2)
    ct, st = math.cos(e[1] / 2), math.sin(e[1] / 2)
    cp, sp = math.cos(e[2] / 2), math.sin(e[2] / 2)
    J = np.empty((4, 3))
    # d/dφ: cf → −sf/2, sf → cf/2
    J[0, 0] = 0.5 * (-cp * ct * sf + sp * st * cf)
    J[1, 0] = 0.5 * (cp * ct * cf + sp * st * sf)
    J[2, 0] = 0.5 * (-cp * st * sf + sp * ct * cf)
    J[3, 0] = 0.5 * (-sp * ct * sf - cp * st * cf)
    # d/dθ
    J[0, 1] = 0.5 * (-cp * st * cf + sp * ct * sf)
    J[1, 1] = 0.5 * (-cp * st * sf - sp * ct * cf)
    J[2, 1] = 0.5 * (cp * ct * cf - sp * st * sf)
    J[3, 1] = 0.5 * (-sp * st * cf - cp * ct * sf)
    # d/dψ
    J[0, 2] = 0.5 * (-sp * ct * cf + cp * st * sf)
    J[1, 2] = 0.5 * (-sp * ct * sf - cp * st * cf)
    J[2, 2] = 0.5 * (-sp * st * cf + cp * ct * sf)
    J[3, 2] = 0.5 * (cp * ct * cf + sp * st * sf)
    return J


@njit(cache=True)
def quat_to_euler(q: Array) -> Array:
    """Euler angles (φ, θ, ψ) of a quaternion (xyz rule; scale invariant; θ ∈ [−π/2, π/2])."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n2 = w * w + x * x + y * y + z * z
    s = 2.0 * (x * z - w * y) / n2
    s = min(1.0, max(-1.0, s))
    return np.array(
        [
            math.atan2(2.0 * (y * z + w * x), w * w - x * x - y * y + z * z),
            -math.asin(s),
            math.atan2(2.0 * (x * y + w * z), w * w + x * x - y * y - z * z),
        ]
    )


@njit(cache=True)
def quat_to_euler_jac(q: Array) -> Array:
    """Jacobian ``∂ quat_to_euler(q)/∂q`` (3×4)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    J = np.empty((3, 4))
    # φ = atan2(a, b)
    a = 2.0 * (y * z + w * x)
    b = w * w - x * x - y * y + z * z
    da = np.array([2 * x, 2 * w, 2 * z, 2 * y])
    db = np.array([2 * w, -2 * x, -2 * y, 2 * z])
    J[0] = (b * da - a * db) / (a * a + b * b)
    # θ = −asin(s), s = c / n2
    n2 = w * w + x * x + y * y + z * z
    c = 2.0 * (x * z - w * y)
    dc = np.array([-2 * y, 2 * z, -2 * w, 2 * x])
    s = c / n2
    ds = dc / n2 - c * 2.0 * q / (n2 * n2)
    J[1] = -ds / math.sqrt(max(1e-300, 1.0 - s * s))
    # ψ = atan2(a, b)
    a = 2.0 * (x * y + w * z)
    b = w * w + x * x - y * y - z * z
    da = np.array([2 * z, 2 * y, 2 * x, 2 * w])
    db = np.array([2 * w, 2 * x, -2 * y, -2 * z])
    J[2] = (b * da - a * db) / (a * a + b * b)
    return J


@njit(cache=True)
def euler_rate_matrix(phi: float, theta: float) -> Array:
    """E(φ, θ) with ``(φ̇, θ̇, ψ̇) = E ω`` for body rates ω (singular at θ = ±π/2)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


@njit(cache=True)
def euler_rate_matrix_jac(phi: float, theta: float, omega: Array) -> Array:
    """``∂(E(φ, θ) ω)/∂(φ, θ, ψ)`` (3×3; last column zero)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st, tt = math.cos(theta), math.sin(theta), math.tan(theta)
    sec2 = 1.0 / (ct * ct)
    wy, wz = omega[1], omega[2]
    J = np.zeros((3, 3))
    J[0, 0] = cf * tt * wy - sf * tt * wz
    J[0, 1] = sec2 * (sf * wy + cf * wz)
    J[1, 0] = -sf * wy - cf * wz
    J[2, 0] = (cf * wy - sf * wz) / ct
    J[2, 1] = (sf * wy + cf * wz) * st * sec2
    return J


@njit(cache=True)
def _f3(x: float) -> float:
    """``(x − sin x)/x³`` stable at 0 (→ 1/6)."""
    if abs(x) < 1.0:
        x2 = x * x
        s, p, fact = 0.0, 1.0, 6.0
        for k in range(10):
            s += (-1.0) ** k * p / fact
            p *= x2
            fact *= (2 * k + 4) * (2 * k + 5)
        return s
    return (x - math.sin(x)) / (x * x * x)


@njit(cache=True)
def _f4(x: float) -> float:
    """``(x²/2 − 1 + cos x)/x⁴`` stable at 0 (→ 1/24)."""
    if abs(x) < 1.0:
        x2 = x * x
        s, p, fact = 0.0, 1.0, 24.0
        for k in range(10):
            s += (-1.0) ** k * p / fact
            p *= x2
            fact *= (2 * k + 5) * (2 * k + 6)
        return s
    return (0.5 * x * x - 1.0 + math.cos(x)) / (x**4)


@njit(cache=True)
def rate_noise_gain(omega: Array, T: float) -> Array:
    """``M = ∫₀ᵀ (T − s) e^{−[ω]× s} ds`` (3×3): first-order effect of ω̇ = w on the attitude.

    With ``ω(τ) = ω + τw`` the exact flow of ``q̇ = ½ q ⊗ (0, ω(τ))`` is, to first order in w,
    ``q(T) = q ⊗ exp(ωT) ⊗ exp(M w)``. ``M = T²/2 I − T³ f₃(‖ω‖T)[ω]× + T⁴ f₄(‖ω‖T)[ω]×²``.
    """
    n = math.sqrt(omega[0] ** 2 + omega[1] ** 2 + omega[2] ** 2)
    K = skew(omega)
    return 0.5 * T * T * np.eye(3) - T**3 * _f3(n * T) * K + T**4 * _f4(n * T) * (K @ K)
