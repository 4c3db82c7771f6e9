"""Model-specific checks: lecture misprints, ω → 0 limits, quaternion forms, 22-state reduction."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fusecli.errors import ModelError
from fusecli.models import rotation as rot
from fusecli.models.registry import create_model

from ._util import fd_jac, integrate

SETTINGS = settings(max_examples=25, deadline=None)


# ------------------------------------------------------------------ coordinated turns


@pytest.mark.parametrize("name", ["ct_cartesian", "ct_polar", "odometry"])
@pytest.mark.parametrize("om", [0.0, 1e-12, 1e-6])
def test_turn_rate_to_zero(name: str, om: float) -> None:
    """At ω = 0, 1e-12, 1e-6 the CT/odometry step is finite and close to the straight line."""
    m = create_model(name)
    T = 0.5
    if name == "odometry":
        x, u = np.array([1.0, 2.0, 0.4]), np.array([10.0, om])
        straight = x + np.array([10 * T * np.cos(0.4), 10 * T * np.sin(0.4), 0.0])
    elif name == "ct_polar":
        x, u = np.array([1.0, 2.0, 10.0, 0.4, om]), np.zeros(0)
        straight = x + np.array([10 * T * np.cos(0.4), 10 * T * np.sin(0.4), 0, 0, 0])
    else:
        x, u = np.array([1.0, 2.0, 8.0, -3.0, om]), np.zeros(0)
        straight = x + np.array([8 * T, -3 * T, 0, 0, 0])
    y = m.f(x, u, None, T)
    F, G = m.jacobians(x, u, T)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(F)) and np.all(np.isfinite(G))
    # deviation from the straight line is O(v ω T²)
    assert np.abs(y - straight).max() <= 10 * 10 * abs(om) * T**2 + 1e-12
    np.testing.assert_allclose(y, integrate(m, x, u, None, T), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(F, fd_jac(lambda s: m.f(s, u, None, T), x), atol=1e-6)


def test_ct_printed_y_updates_are_misprints() -> None:
    """The slide's Cartesian and polar Y updates disagree with integration; the fixed ones agree."""
    T, om = 0.8, 0.9
    X, Y, vX, vY = 1.0, 2.0, 3.0, -1.5
    ref = integrate(create_model("ct_cartesian"), np.array([X, Y, vX, vY, om]), np.zeros(0),
                    None, T)
    printed = Y + vY / om * (1 - np.cos(om * T)) + vX / om * np.sin(om * T)
    fixed = Y + vX / om * (1 - np.cos(om * T)) + vY / om * np.sin(om * T)
    printed_x = X + vX / om * np.sin(om * T) - vY / om * (1 - np.cos(om * T))
    assert abs(printed - ref[1]) > 0.1
    assert abs(fixed - ref[1]) < 1e-9 and abs(printed_x - ref[0]) < 1e-9
    v, h = 4.0, 0.3
    ref = integrate(create_model("ct_polar"), np.array([X, Y, v, h, om]), np.zeros(0), None, T)
    printed = Y - 2 * v / om * np.sin(om * T / 2) * np.sin(h + om * T / 2)
    fixed = Y + 2 * v / om * np.sin(om * T / 2) * np.sin(h + om * T / 2)
    assert abs(printed - ref[1]) > 0.1 and abs(fixed - ref[1]) < 1e-9


def test_ct_body_and_kinematic_table_G() -> None:
    """ZOH G of the n-integrator table is (T^n/n!, …, T), not the printed (T, T) / (T, T²/2, T)."""
    T = 0.4
    _, G2 = create_model("kinematic", {"dim": 1, "order": 2}).jacobians(np.zeros(2), None, T)
    _, G3 = create_model("kinematic", {"dim": 1, "order": 3}).jacobians(np.zeros(3), None, T)
    np.testing.assert_allclose(G2[:, 0], [T**2 / 2, T])
    np.testing.assert_allclose(G3[:, 0], [T**3 / 6, T**2 / 2, T])
    assert not np.allclose(G2[:, 0], [T, T])


# ------------------------------------------------------------------ quaternion


@SETTINGS
@given(st.tuples(*[st.floats(-8, 8)] * 3), st.floats(1e-3, 1.0))
def test_quaternion_zoh_equals_expm(w: tuple, T: float) -> None:
    """Closed form = expm(½S(ω)T) q; Euler forward = first-order truncation (error O(T²))."""
    m = create_model("quaternion")
    e = create_model("quaternion", {"discretization": "euler"})
    q = rot.quat_normalize(np.array([0.3, -0.5, 0.7, 0.2]))
    om = np.array(w)
    ref = sla.expm(0.5 * rot.S(om) * T) @ q
    np.testing.assert_allclose(m.f(q, om, None, T), ref, atol=1e-12)
    err = np.abs(e.f(q, om, None, T) - ref).max()
    assert err <= 0.2 * (np.linalg.norm(om) * T) ** 2 + 1e-15


def test_quaternion_tiny_rate_and_norm_handling() -> None:
    """Stable at ‖ω‖ → 0; projection renormalises; virtual measurement gives qᵀq with 2qᵀ."""
    m = create_model("quaternion")
    q = rot.quat_normalize(np.array([0.9, 0.1, -0.2, 0.3]))
    for s in (0.0, 1e-12, 1e-8):
        om = s * np.array([1.0, 2.0, -1.0])
        np.testing.assert_allclose(m.f(q, om, None, 0.01), sla.expm(0.005 * rot.S(om)) @ q,
                                   atol=1e-15)
    assert abs(np.linalg.norm(m.normalize(2 * q)) - 1) < 1e-15
    assert m.norm_sensor() is None
    v = create_model("quaternion", {"norm": "virtual_measurement", "norm_std": 1e-4})
    np.testing.assert_allclose(v.normalize(2 * q), 2 * q)
    s = v.norm_sensor()
    assert s.R[0, 0] == pytest.approx(1e-8)
    assert s.h(2 * q)[0] == pytest.approx(4.0)
    np.testing.assert_allclose(s.H(2 * q), [4 * q])


def test_double_integrated_lecture_F_G_corrected() -> None:
    """Euler variant = the lecture's F(t), G(t) with F₁₁ = I + T/2 S(ω), G = (T²/4 S̄(q), T I);
    the exact Jacobians approach them as T → 0, and the printed T³/4 power is wrong."""
    q = rot.quat_normalize(np.array([0.8, 0.2, -0.4, 0.1]))
    om = np.array([0.5, -1.0, 0.7])
    x = np.r_[q, om]
    eul = create_model("quaternion_double_integrated", {"discretization": "euler"})
    zoh = create_model("quaternion_double_integrated")
    errs = []
    for T in (0.02, 0.01):
        F, G = eul.jacobians(x, None, T)
        F_lect = np.block([[np.eye(4) + T / 2 * rot.S(om), T / 2 * rot.Sbar(q)],
                           [np.zeros((3, 4)), np.eye(3)]])
        G_lect = np.vstack([T**2 / 4 * rot.Sbar(q), T * np.eye(3)])
        np.testing.assert_allclose(F, F_lect, atol=1e-15)
        np.testing.assert_allclose(G, G_lect, atol=1e-15)
        Fz, Gz = zoh.jacobians(x, None, T)
        errs.append((np.abs(Fz - F_lect).max() / T, np.abs(Gz - G_lect)[:4].max() / T**2))
        # the true q-block of G is ≈ T²/4 S̄(q): the printed T³/4 is off by a factor ~T
        Gq = Gz[:4]
        assert np.abs(Gq - T**2 / 4 * rot.Sbar(q)).max() < 0.05 * T**2
        assert np.abs(Gq - T**3 / 4 * rot.Sbar(q)).max() > 0.2 * T**2
    # relative mismatch is first order in T (halving T halves it)
    assert errs[1][0] < 0.6 * errs[0][0] and errs[1][1] < 0.6 * errs[0][1]


def test_rk4_variant_error_and_zoh_first_order_in_w() -> None:
    """RK4 matches solve_ivp with w ≠ 0; zoh's error for w ≠ 0 is second order in w."""
    x = np.r_[rot.quat_normalize(np.array([0.8, 0.2, -0.4, 0.1])), 1.0, -2.0, 0.5]
    rk = create_model("quaternion_double_integrated", {"discretization": "rk4", "substeps": 16})
    zoh = create_model("quaternion_double_integrated")
    T = 0.5
    errs = []
    for scale in (0.2, 0.1):
        w = scale * np.array([1.0, 0.5, -2.0])
        ref = integrate(zoh, x, None, w, T, rtol=1e-12)
        assert np.abs(rk.f(x, None, w, T) - ref).max() < 1e-7
        errs.append(np.abs(zoh.f(x, None, w, T) - ref).max())
    assert 3.0 < errs[0] / errs[1] < 5.0  # O(w²)


def test_rigid_body_sign_and_reduction() -> None:
    """q̇ = +½S(ω)q matches body-rate composition (the slide's −½ does not); with zero extra
    states the 22-state model reduces to kinematic(3, 3) and quaternion_double_integrated."""
    rb = create_model("rigid_body")
    assert rb.n == 22 and len(rb.noise_names) == 12
    rng = np.random.default_rng(2)
    q = rot.quat_normalize(rng.normal(size=4))
    om = rng.normal(size=3)
    T = 0.3
    truth = (Rotation.from_quat(np.r_[q[1:], q[0]]) * Rotation.from_rotvec(om * T)).as_matrix()
    plus = sla.expm(0.5 * rot.S(om) * T) @ q
    minus = sla.expm(-0.5 * rot.S(om) * T) @ q
    np.testing.assert_allclose(rot.quat_to_rotmat(plus), truth, atol=1e-12)
    assert np.abs(rot.quat_to_rotmat(minus) - truth).max() > 0.05

    kin = create_model("kinematic", {"dim": 3, "order": 3})
    qdi = create_model("quaternion_double_integrated")
    pva, qo = rng.normal(size=9), np.r_[q, om]
    x = np.r_[pva, qo, np.zeros(6)]
    w = rng.normal(size=12) * 0.1
    w[6:] = 0.0
    y = rb.f(x, None, w, T)
    np.testing.assert_allclose(y[:9], kin.f(pva, None, w[:3], T), atol=1e-14)
    np.testing.assert_allclose(y[9:16], qdi.f(qo, None, w[3:6], T), atol=1e-14)
    np.testing.assert_allclose(y[16:], 0.0, atol=0)
    F, G = rb.jacobians(x, None, T)
    Fk, Gk = kin.jacobians(pva, None, T)
    Fq, Gq = qdi.jacobians(qo, None, T)
    np.testing.assert_allclose(F[:9, :9], Fk, atol=1e-15)
    np.testing.assert_allclose(F[9:16, 9:16], Fq, atol=1e-15)
    np.testing.assert_allclose(G[9:16, 3:6], Gq, atol=1e-15)
    np.testing.assert_allclose(G[:9, :3], Gk, atol=1e-15)
    np.testing.assert_allclose(rb.a(x, None, w)[9:16], qdi.a(qo, None, w[3:6]), atol=1e-15)
    Q = rb.Q(T, x)
    np.testing.assert_allclose(Q[:9, :9], kin.Q(T), atol=1e-14)
    np.testing.assert_allclose(Q[9:16, 9:16], qdi.Q(T, qo), atol=1e-14)
    assert rb.quaternion_slice == slice(9, 13)
    assert np.linalg.norm(rb.normalize(np.r_[pva, 2 * q, om, np.zeros(6)])[9:13]) == \
        pytest.approx(1.0)


# ------------------------------------------------------------------ Euler


@SETTINGS
@given(st.tuples(st.floats(-3, 3), st.floats(-1.2, 1.2), st.floats(-3, 3)),
       st.tuples(*[st.floats(-2, 2)] * 3))
def test_euler_step_matches_scipy(e: tuple, w: tuple) -> None:
    """f(e, ω, T) is the Euler angles of R(e)·exp([ω]×T), like scipy (mod 2π)."""
    m = create_model("euler")
    e, om, T = np.array(e), np.array(w), 0.05
    ref = (Rotation.from_euler("xyz", e) * Rotation.from_rotvec(om * T)).as_matrix()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        got = m.f(e, om, None, T)
    np.testing.assert_allclose(rot.euler_to_rotmat(got), ref, atol=1e-10)


def test_euler_gimbal_lock_warns_or_refuses() -> None:
    """Near θ = ±π/2 the model warns (default) or raises, pointing to the quaternion model."""
    x = np.array([0.1, np.pi / 2 - 0.01, 0.2])
    with pytest.warns(RuntimeWarning, match="quaternion"):
        create_model("euler").f(x, np.zeros(3), None, 0.01)
    strict = create_model("euler", {"gimbal_action": "refuse", "gimbal_margin": 0.1})
    with pytest.raises(ModelError, match="quaternion"):
        strict.jacobians(-x, np.zeros(3), 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        strict.f(np.array([0.0, 1.4, 0.0]), np.zeros(3), None, 0.01)  # 0.17 rad away: fine


def test_unknown_names_and_params() -> None:
    """Registry errors name the key, list the choices and suggest the nearest name."""
    with pytest.raises(ModelError, match="ct_polar") as ei:
        create_model("ct_polr", where="motion.model")
    assert "did you mean 'ct_polar'" in str(ei.value) and "motion.model" in str(ei.value)
    with pytest.raises(ModelError, match="order") as ei:
        create_model("kinematic", {"ordr": 2}, where="motion")
    assert "motion.ordr" in str(ei.value) and "did you mean 'order'" in str(ei.value)
    with pytest.raises(ModelError, match="valid choices: zoh, euler"):
        create_model("quaternion", {"discretization": "zho"})
    with pytest.raises(ModelError, match="noise"):
        create_model("ct_polar", {"noise": [1.0, 2.0, 3.0]})
    with pytest.raises(ModelError, match="expected"):
        create_model("kinematic", {"dim": "three"})
    m = create_model("ct_polar", {"noise": [0.5, 0.01], "noise_discretization": "TQ"})
    np.testing.assert_allclose(m.noise_psd, [0.5, 0.01])
