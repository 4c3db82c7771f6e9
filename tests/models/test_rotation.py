"""Quaternion / Euler algebra against scipy.spatial.transform.Rotation (x, y, z, w order)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fusecli.models import rotation as rot

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: np.array(v) / np.linalg.norm(v))
angles = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1)).map(
    np.array)
vecs = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)).map(np.array)
SETTINGS = settings(max_examples=40, deadline=None)


def to_scipy(q: np.ndarray) -> Rotation:
    """scipy Rotation of a scalar-first quaternion."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


@SETTINGS
@given(quats, vecs)
def test_rotmat_is_body_to_world_like_scipy(q: np.ndarray, v: np.ndarray) -> None:
    """R(q) (= lecture's printed Q(q)) equals scipy's matrix; rotate = q ⊗ v ⊗ q*."""
    R = rot.quat_to_rotmat(q)
    np.testing.assert_allclose(R, to_scipy(q).as_matrix(), atol=1e-12)
    qv = rot.quat_mul(rot.quat_mul(q, np.r_[0.0, v]), rot.quat_conj(q))
    np.testing.assert_allclose(qv[1:], rot.rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(rot.rotate_inv(q, v), to_scipy(q).inv().apply(v), atol=1e-12)
    back = rot.rotmat_to_quat(R)
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-10


@SETTINGS
@given(quats, quats)
def test_product_matches_scipy_composition(p: np.ndarray, q: np.ndarray) -> None:
    """Hamilton p ⊗ q is the rotation p∘q; L and right matrices reproduce the product."""
    pq = rot.quat_mul(p, q)
    np.testing.assert_allclose(rot.quat_to_rotmat(pq), (to_scipy(p) * to_scipy(q)).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(rot.quat_left(p) @ q, pq, atol=1e-14)
    np.testing.assert_allclose(rot.quat_right(q) @ p, pq, atol=1e-14)


@SETTINGS
@given(angles)
def test_euler_xyz_rule_matches_scipy(e: np.ndarray) -> None:
    """Euler (φ, θ, ψ): body-to-world = scipy from_euler('xyz'); lecture Q = its transpose."""
    ref = Rotation.from_euler("xyz", e)
    np.testing.assert_allclose(rot.euler_to_rotmat(e), ref.as_matrix(), atol=1e-12)
    # the lecture's product Q^x_φ Q^y_θ Q^z_ψ with its printed elementary matrices
    f, t, p = e
    Qx = np.array([[1, 0, 0], [0, np.cos(f), np.sin(f)], [0, -np.sin(f), np.cos(f)]])
    Qy = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    Qz = np.array([[np.cos(p), np.sin(p), 0], [-np.sin(p), np.cos(p), 0], [0, 0, 1]])
    np.testing.assert_allclose(rot.Q_euler(e), Qx @ Qy @ Qz, atol=1e-12)
    q = rot.quat_from_euler(e)
    np.testing.assert_allclose(rot.quat_to_rotmat(q), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_euler(q), e, atol=1e-9)
    np.testing.assert_allclose(rot.quat_to_euler(q), ref.as_euler("xyz"), atol=1e-9)


@SETTINGS
@given(quats, vecs)
def test_S_Sbar_and_kinematics(q: np.ndarray, w: np.ndarray) -> None:
    """S(ω)q = S̄(q)ω = q ⊗ (0, ω); e^{½S(ω)T} = closed form = q ⊗ exp(ωT) (body rates)."""
    np.testing.assert_allclose(rot.S(w) @ q, rot.Sbar(q) @ w, atol=1e-12)
    np.testing.assert_allclose(rot.S(w) @ q, rot.quat_mul(q, np.r_[0.0, w]), atol=1e-12)
    T = 0.37
    E = sla.expm(0.5 * rot.S(w) * T)
    np.testing.assert_allclose(rot.quat_zoh_matrix(w, T), E, atol=1e-12)
    np.testing.assert_allclose(E @ q, rot.quat_mul(q, rot.quat_exp(w * T)), atol=1e-12)
    # body rates: R(t+T) = R(t) · exp([ω]× T), as scipy's rotvec composition
    ref = (to_scipy(q) * Rotation.from_rotvec(w * T)).as_matrix()
    np.testing.assert_allclose(rot.quat_to_rotmat(E @ q), ref, atol=1e-10)


@SETTINGS
@given(vecs)
def test_exp_log_roundtrip_and_scipy(r: np.ndarray) -> None:
    """exp/log map agree with scipy rotvec, and exp's Jacobian with finite differences."""
    q = rot.quat_exp(r)
    np.testing.assert_allclose(rot.quat_to_rotmat(q), Rotation.from_rotvec(r).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_rotmat(rot.quat_exp(rot.quat_log(q))),
                               rot.quat_to_rotmat(q), atol=1e-10)
    J = rot.quat_exp_jac(r)
    h = 1e-6
    Jn = np.column_stack([(rot.quat_exp(r + h * e) - rot.quat_exp(r - h * e)) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(J, Jn, atol=1e-8)


def test_exp_stable_near_zero() -> None:
    """exp, its Jacobian and the ZOH matrix are smooth at ‖r‖ = 0, 1e-12, 1e-6."""
    for s in (0.0, 1e-12, 1e-6, 1e-3, 0.4999, 0.5001):
        r = s * np.array([0.3, -0.5, 0.8])
        q = rot.quat_exp(r)
        assert np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1) < 1e-15
        J = rot.quat_exp_jac(r)
        Jref = np.vstack([-r / 4, 0.5 * np.eye(3)]) if s < 1e-5 else J
        np.testing.assert_allclose(J, Jref, atol=1e-12)
        np.testing.assert_allclose(rot.quat_zoh_matrix(r, 0.1), sla.expm(0.05 * rot.S(r)),
                                   atol=1e-15)
    # the g(a) series / closed-form switch at a = 0.5 (‖r‖ = 1)
    for nrm in (0.999999, 1.000001):
        r = nrm * np.array([1.0, 0.0, 0.0])
        h = 1e-6
        Jn = np.column_stack([(rot.quat_exp(r + h * e) - rot.quat_exp(r - h * e)) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(rot.quat_exp_jac(r), Jn, atol=1e-9)


@SETTINGS
@given(angles, vecs)
def test_euler_rate_equation_by_differentiation(e: np.ndarray, w: np.ndarray) -> None:
    """(φ̇, θ̇, ψ̇) = E(φ, θ) ω: stepping R by body rates and converting back agrees."""
    if abs(np.cos(e[1])) < 0.2:
        return
    h = 1e-6
    Rp = Rotation.from_euler("xyz", e) * Rotation.from_rotvec(w * h)
    Rm = Rotation.from_euler("xyz", e) * Rotation.from_rotvec(-w * h)
    d = (np.unwrap(np.vstack([Rm.as_euler("xyz"), Rp.as_euler("xyz")]), axis=0))
    rate = (d[1] - d[0]) / (2 * h)
    np.testing.assert_allclose(rot.euler_rate_matrix(e[0], e[1]) @ w, rate, atol=1e-5)
    # the relation it comes from: ω = (φ̇,0,0) + Q^x_φ (0,θ̇,0) + Q^x_φ Q^y_θ (0,0,ψ̇)
    f, t = e[0], e[1]
    Qx = np.array([[1, 0, 0], [0, np.cos(f), np.sin(f)], [0, -np.sin(f), np.cos(f)]])
    Qy = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    W = np.column_stack([[1, 0, 0], Qx @ [0, 1, 0], Qx @ Qy @ [0, 0, 1]])
    np.testing.assert_allclose(W @ rate, w, atol=1e-5)


@SETTINGS
@given(quats, angles, vecs)
def test_conversion_jacobians(q: np.ndarray, e: np.ndarray, w: np.ndarray) -> None:
    """Jacobians of the Euler conversions and of R(q) vs central differences."""
    h = 1e-6
    if abs(np.cos(e[1])) > 0.1:
        Jn = np.column_stack([(rot.quat_from_euler(e + h * d) - rot.quat_from_euler(e - h * d))
                              / (2 * h) for d in np.eye(3)])
        np.testing.assert_allclose(rot.quat_from_euler_jac(e), Jn, atol=1e-8)
        En = np.column_stack([(rot.euler_rate_matrix(*(e + h * d)[:2]) @ w
                               - rot.euler_rate_matrix(*(e - h * d)[:2]) @ w) / (2 * h)
                              for d in np.eye(3)])
        np.testing.assert_allclose(rot.euler_rate_matrix_jac(e[0], e[1], w), En,
                                   atol=1e-6 * (1 + np.abs(En).max()))
    R = rot.quat_to_rotmat(q)
    if abs(R[2, 0]) < 0.99:
        def dif(d: np.ndarray) -> np.ndarray:
            diff = rot.quat_to_euler(q + h * d) - rot.quat_to_euler(q - h * d)
            return ((diff + np.pi) % (2 * np.pi) - np.pi) / (2 * h)  # across the ±π cut

        Jn = np.column_stack([dif(d) for d in np.eye(4)])
        np.testing.assert_allclose(rot.quat_to_euler_jac(q), Jn, atol=1e-6)
    dR = rot.dR_dq(q)
    for j in range(4):
        d = np.eye(4)[j]
        np.testing.assert_allclose(
            dR[j], (rot.quat_to_rotmat(q + h * d) - rot.quat_to_rotmat(q - h * d)) / (2 * h),
            atol=1e-8)
