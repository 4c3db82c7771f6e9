"""Ground-vehicle models of issue 12 items 3–4: ``planar_ins`` (car IMU dead reckoning with
bias states), ``robot_ct`` (CT + gyro bias + odometry scales) and ``odometry_twist``."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.models.registry import MODELS, create_model

from ._util import assert_jac_close, fd_jac, integrate


def _ins_state(rng: np.random.Generator) -> np.ndarray:
    return np.array([3.0, -2.0, 20.0, 0.7, -0.11, 0.003, 0.004]) + rng.normal(scale=0.1,
                                                                             size=7)


@pytest.mark.parametrize("om", [0.4, 0.0, 1e-9, 3.0])
def test_planar_ins_step_is_the_integrated_model(om: float) -> None:
    """With a level-holding pitch (q = 0: ω_y = b_gy, and no roll term or a_y = v·r at
    constant v) f equals the integrated continuous model (inputs and w held over T), at turn
    rates down to ω = 0 and beyond |ωT| = 1; with a pitch rate the step differs only to first
    order in T·θ̇."""
    m = create_model("planar_ins", {"lateral_roll": True})
    assert MODELS["planar_ins"].kind == "motion"
    rng = np.random.default_rng(3)
    x = _ins_state(rng)
    th = x[4]
    wz = (om + np.sin(th) * 0.05) / np.cos(th) + x[6]   # rate about up = om exactly
    u = np.array([0.8, 0.0, 0.05, x[5], wz])  # a_y = 0 and ω_z ≠ b_gz: q ≠ 0 from the roll
    m0 = create_model("planar_ins", {"lateral_roll": False})  # q = ω_y − b_gy = 0 exactly
    for T in (0.01, 0.5):
        w = np.zeros(5)
        y = m0.f(x, u, w, T)
        np.testing.assert_allclose(y, integrate(m0, x, u, w, T), atol=1e-8)
        assert y[3] - x[3] == pytest.approx(om * T, abs=1e-12)
    u[0] = -9.81 * np.sin(th)                   # v constant (a = 0) ...
    u[1] = x[2] * (wz - x[6])                   # ... and a_y = v r: no roll, q = 0
    for T in (0.01, 0.5):
        w = np.zeros(5)
        y = m.f(x, u, w, T)
        np.testing.assert_allclose(y, integrate(m, x, u, w, T), atol=1e-8)
        assert y[3] - x[3] == pytest.approx(om * T, abs=1e-12)
    w = np.array([0.3, -0.2, 0.0, 0.0, 0.0])  # w_a, w_g add to the held rates: exact
    np.testing.assert_allclose(m0.f(x, u, w, 0.5), integrate(m0, x, u, w, 0.5), atol=1e-8)
    u2 = u + np.array([0.0, 0.0, 0.0, 0.05, 0.0])  # pitching at 0.05 rad/s for 10 ms
    err = np.abs(m.f(x, u2, None, 0.01) - integrate(m, x, u2, None, 0.01)).max()
    assert 0 < err < 1e-4


def test_planar_ins_gravity_and_yaw_axis() -> None:
    """Standing still, nose up by 6.4°, the accelerometer reads +g sin 6.4° on x: v stays 0;
    turning about the world's up axis, the gyro reads (−sin θ, 0, cos θ)·ψ̇: h follows ψ̇."""
    m = create_model("planar_ins")
    th = np.radians(-6.4)  # nose up
    x = np.array([0.0, 0.0, 0.0, 0.0, th, 0.0, 0.0])
    ax = -9.81 * np.sin(th)
    y = m.f(x, np.array([ax, 0.0, 0.0, 0.0, 0.0]), None, 1.0)
    assert y[2] == pytest.approx(0.0, abs=1e-12)
    psi_dot = 0.2
    gyr = psi_dot * np.array([-np.sin(th), 0.0, np.cos(th)])
    y = m.f(x, np.array([ax, 0.0, *gyr]), None, 1.0)   # v = 0: no centripetal a_y
    assert y[3] == pytest.approx(psi_dot, abs=1e-12) and y[4] == pytest.approx(th)
    # rolled by φ in a turn at 15 m/s: the y gyro reads ψ̇ sin φ, a_y = vψ̇ + g sin φ; the
    # roll term cancels the false pitch rate (to first order in φ)
    phi = np.radians(4.0)
    x2 = np.array([0.0, 0.0, 15.0, 0.0, 0.0, 0.0, 0.0])
    u = np.array([0.0, 15.0 * psi_dot + 9.81 * np.sin(phi), 0.0, psi_dot * np.sin(phi),
                  psi_dot * np.cos(phi)])
    q_with = create_model("planar_ins", {"lateral_roll": True}).f(x2, u, None, 1.0)[4]
    q_without = m.f(x2, u, None, 1.0)[4]  # the default: no roll term
    assert abs(q_without) == pytest.approx(psi_dot * np.sin(phi), rel=1e-9)
    assert abs(q_with) < 0.01 * abs(q_without)
    # yaw-rate noise alone (r = ±σ, no true turn, a_y = 0): no pitch rate once σ² is known
    sig = 0.031
    for var, expect in ((sig**2, 0.0), (0.0, 15.0 * sig**2 / 9.81)):
        mr = create_model("planar_ins", {"lateral_roll": True, "yaw_rate_var": var})
        q = [mr.f(x2, np.array([0.0, 0.0, 0.0, 0.0, r]), None, 1.0)[4] for r in (sig, -sig)]
        assert np.mean(q) == pytest.approx(expect, abs=1e-15)


def test_planar_ins_jacobians_against_finite_differences() -> None:
    """Analytic F and G equal central finite differences of f (several states, inputs, T);
    A and B_w equal those of the continuous a."""
    m = create_model("planar_ins", {"lateral_roll": True, "yaw_rate_var": 0.001})
    rng = np.random.default_rng(4)
    for _ in range(6):
        x = _ins_state(rng)
        u = rng.normal(size=5) * np.array([1.0, 1.0, 0.3, 0.1, 0.5])
        for T in (0.01, 0.7):
            F, G = m.jacobians(x, u, T)
            assert_jac_close(F, fd_jac(lambda s, u=u, T=T: m.f(s, u, None, T), x), 1e-7, "F")
            assert_jac_close(G, fd_jac(lambda w, x=x, u=u, T=T: m.f(x, u, w, T), np.zeros(5)),
                             1e-7, "G")
        assert_jac_close(m.A(x, u), fd_jac(lambda s, u=u: m.a(s, u, None), x), 1e-7, "A")
        assert_jac_close(m.Bw(x, u), fd_jac(lambda w, x=x, u=u: m.a(x, u, w), np.zeros(5)),
                         1e-7, "Bw")


def test_planar_ins_noise_densities_and_dead_reckoning_growth() -> None:
    """The PSDs are the densities squared; over 30 s of straight level driving the speed
    variance from the accelerometer noise is q_a·t and the cross-track one v² q_g t³/3."""
    m = create_model("planar_ins", {"acc_noise": 0.1, "gyro_noise": 0.01,
                                    "pitch_gyro_noise": 0.0, "gyro_bias_rw": 0.0})
    np.testing.assert_allclose(m.noise_psd, [0.01, 1e-4, 0.0, 0.0, 0.0])
    Q = m.Q(30.0, np.array([0, 0, 20.0, 0, 0, 0, 0]), np.zeros(5))
    assert Q[2, 2] == pytest.approx(0.01 * 30.0, rel=1e-9)
    assert Q[3, 3] == pytest.approx(1e-4 * 30.0, rel=1e-9)
    assert Q[1, 1] == pytest.approx(20.0**2 * 1e-4 * 30.0**3 / 3, rel=1e-6)


def _robot_state(rng: np.random.Generator, om: float = 0.3) -> np.ndarray:
    return np.array([1.0, 2.0, 0.9, 0.4, om, 0.002, 1.03, 0.8]) + rng.normal(scale=0.05, size=8)


def test_robot_ct_is_ct_polar_plus_random_walks() -> None:
    """The first five states step like ct_polar; bgz, kv, kw are random walks; F, G, A, B_w
    equal finite differences; Q of the parameter block is T·diag(PSD)."""
    m = create_model("robot_ct")
    ct = create_model("ct_polar")
    assert m.state_names == ("px", "py", "v", "h", "omega", "bgz", "kv", "kw")
    rng = np.random.default_rng(5)
    for om in (0.3, 0.0, -1.2):
        x = _robot_state(rng, om)
        w = rng.normal(size=5)
        for T in (0.1, 1.0):
            y = m.f(x, None, w, T)
            np.testing.assert_allclose(y[:5], ct.f(x[:5], None, w[:2], T), atol=1e-13)
            np.testing.assert_allclose(y[5:], x[5:] + T * w[2:], atol=1e-15)
            F, G = m.jacobians(x, None, T)
            assert_jac_close(F, fd_jac(lambda s, T=T: m.f(s, None, None, T), x), 1e-7, "F")
            assert_jac_close(G, fd_jac(lambda v, x=x, T=T: m.f(x, None, v, T), np.zeros(5)),
                             1e-7, "G")
        np.testing.assert_allclose(m.f(x, None, None, 0.5), integrate(m, x, None, None, 0.5),
                                   atol=1e-8)
        assert_jac_close(m.A(x), fd_jac(lambda s: m.a(s, None, None), x), 1e-7, "A")
    psd = m.noise_psd
    Q = m.Q(0.1, _robot_state(rng))
    np.testing.assert_allclose(Q[5:, 5:], 0.1 * np.diag(psd[2:]), rtol=1e-9, atol=1e-22)


def test_odometry_twist_h_and_jacobian() -> None:
    """y = (kv·v, kw·ω) with the scale states, (v, ω) without them; H equals finite
    differences in both layouts."""
    s = create_model("odometry_twist", {"std": [0.02, 0.03]})
    assert MODELS["odometry_twist"].kind == "sensor"
    np.testing.assert_allclose(np.sqrt(np.diag(s.R)), [0.02, 0.03])
    robot = create_model("robot_ct")
    b = s.bind(robot.state_names)
    x = _robot_state(np.random.default_rng(6))
    np.testing.assert_allclose(b.h(x), [x[6] * x[2], x[7] * x[4]])
    assert_jac_close(b.H(x), fd_jac(b.h, x), 1e-8, "H robot_ct")
    ct = s.bind(create_model("ct_polar").state_names)  # no scale states: k = 1
    xc = x[:5]
    np.testing.assert_allclose(ct.h(xc), [xc[2], xc[4]])
    assert_jac_close(ct.H(xc), fd_jac(ct.h, xc), 1e-8, "H ct_polar")
    assert "(1 if absent)" in s.describe()


def test_yaw_rate_gyro_binds_to_robot_ct() -> None:
    """The existing yaw-rate gyro reads omega + bgz of robot_ct."""
    g = create_model("yaw_rate_gyro").bind(create_model("robot_ct").state_names)
    x = _robot_state(np.random.default_rng(7))
    np.testing.assert_allclose(g.h(x), [x[4] + x[5]])
