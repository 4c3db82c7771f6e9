"""Sampling formulas: the lecture's double-integrator table in nD, and noise discretisation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from fusecli.errors import ModelError
from fusecli.models import sampling


def double_integrator(n: int) -> tuple[np.ndarray, ...]:
    """A, B, C, D of the nD double integrator (state p, v)."""
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, I], [Z, Z]])
    B = np.vstack([Z, I])
    C = np.hstack([I, Z])
    return A, B, C, Z


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("T", [0.01, 0.5, 2.0])
def test_double_integrator_table(n: int, T: float) -> None:
    """ZOH/FOH/BIL of the double integrator against the (corrected) lecture table."""
    A, B, C, D = double_integrator(n)
    I, Z = np.eye(n), np.zeros((n, n))
    F_expected = np.block([[I, T * I], [Z, I]])
    table = {
        "zoh": (np.vstack([T**2 / 2 * I, T * I]), C, Z),
        "foh": (np.vstack([T**2 * I, T * I]), C, T**2 / 6 * I),
        # printed: G = (T²/2, T/2); derived from M = (I − T/2 A)⁻¹: (T²/4, T/2)
        "bil": (np.vstack([T**2 / 4 * I, T / 2 * I]), np.hstack([I, T / 2 * I]), T**2 / 2 * I),
    }
    for method, (G_e, H_e, J_e) in table.items():
        F, G, H, J = sampling.c2d(A, B, C, D, T, method)
        np.testing.assert_allclose(F, F_expected, atol=1e-12, err_msg=method)
        np.testing.assert_allclose(G, G_e, atol=1e-12, err_msg=method)
        np.testing.assert_allclose(H, H_e, atol=1e-12, err_msg=method)
        np.testing.assert_allclose(J, J_e, atol=1e-12, err_msg=method)


def test_bil_printed_G_is_inconsistent() -> None:
    """With the printed BIL G = (T²/2, T/2), J = D + HG would be 3T²/4, not the printed T²/2."""
    T = 0.3
    _, G, H, J = sampling.c2d(*double_integrator(1), T, "bil")
    printed_G = np.array([[T**2 / 2], [T / 2]])
    assert not np.allclose(G, printed_G)
    assert not np.allclose(H @ printed_G, J)
    assert np.allclose(H @ G, J)


def test_foh_is_exact_for_ramp_input() -> None:
    """FOH reproduces the continuous response to a piecewise-linear input exactly."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.5]])
    D = np.array([[0.2]])
    T = 0.4
    F, G, H, J = sampling.c2d(A, B, C, D, T, "foh")
    t = np.arange(6) * T
    u = np.sin(1.3 * t) + 0.5

    def rhs(s: float, x: np.ndarray) -> np.ndarray:
        return A @ x + B[:, 0] * np.interp(s, t, u)

    sol = solve_ivp(rhs, (0, t[-1]), [0.3, -0.1], t_eval=t, rtol=1e-11, atol=1e-12,
                    max_step=T / 20)
    y_true = (C @ sol.y).ravel() + D[0, 0] * u
    # ξ_0 = x_0 − Γ₁u_0 with Γ₁ from J = D + CΓ₁ is not unique for n > m; use the definition
    big = np.zeros((4, 4))
    big[:2, :2], big[:2, 2:3], big[2:3, 3:4] = A * T, B * T, np.eye(1)
    G1 = sla.expm(big)[:2, 3:4]
    xi = np.array([0.3, -0.1]) - G1[:, 0] * u[0]
    y = []
    for k in range(len(t)):
        y.append((H @ xi)[0] + J[0, 0] * u[k])
        xi = F @ xi + G[:, 0] * u[k]
    np.testing.assert_allclose(y, y_true, atol=1e-8)


def test_zoh_nb_and_expm_nb_match_scipy() -> None:
    """The compiled expm / ZOH agree with scipy, also for a large-norm matrix."""
    rng = np.random.default_rng(1)
    for scale in (0.1, 3.0, 40.0):
        M = rng.normal(size=(5, 5)) * scale / 5
        np.testing.assert_allclose(sampling.expm_nb(M), sla.expm(M), rtol=1e-9, atol=1e-12)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    F, G = sampling.zoh_nb(A, B, 0.7)
    F2, G2 = sampling.zoh(A, B, 0.7)
    np.testing.assert_allclose(F, F2, rtol=1e-10)
    np.testing.assert_allclose(G, G2, rtol=1e-10, atol=1e-13)


def test_van_loan_matches_quadrature() -> None:
    """Van Loan equals the integral ∫ e^{Aτ} BQBᵀ e^{Aᵀτ} dτ (both Python and compiled)."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-0.5, -1.0, -0.2]])
    Bw = np.array([[0.0, 0.1], [0.0, 0.0], [1.0, 0.3]])
    Qw = np.diag([0.7, 0.2])
    T = 1.3
    taus = np.linspace(0, T, 401)
    vals = np.array([sla.expm(A * s) @ Bw @ Qw @ Bw.T @ sla.expm(A * s).T for s in taus])
    from scipy.integrate import simpson

    Q_quad = simpson(vals, x=taus, axis=0)
    _, Qv = sampling.van_loan(A, Bw, Qw, T)
    np.testing.assert_allclose(Qv, Q_quad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sampling.van_loan_nb(A, Bw @ Qw @ Bw.T, T), Qv, rtol=1e-10)


def test_double_integrator_van_loan_closed_form() -> None:
    """Van Loan gives q·[[T³/3, T²/2], [T²/2, T]] for the double integrator."""
    A, B, _, _ = double_integrator(1)
    for T in (0.01, 1.0, 5.0):
        _, Qd = sampling.van_loan(A, B, np.eye(1) * 2.0, T)
        np.testing.assert_allclose(Qd, 2.0 * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]]),
                                   rtol=1e-11)


def test_noise_approximations_diverge_from_van_loan_as_T_grows() -> None:
    """TQ and TGQGᵀ agree with Van Loan to first order; their relative error grows with T."""
    A, B, _, _ = double_integrator(2)
    Qw = np.diag([1.0, 0.5])
    Ts = np.array([1e-3, 1e-2, 1e-1, 1.0, 10.0])
    errs: dict[str, list[float]] = {"TQ": [], "TGQGT": []}
    for T in Ts:
        exact = sampling.van_loan(A, B, Qw, T)[1]
        for method in errs:
            approx = sampling.discretize_noise(method, A, B, Qw, T)
            errs[method].append(np.linalg.norm(approx - exact) / np.linalg.norm(exact))
    for method, e in errs.items():
        e = np.array(e)
        assert np.all(np.diff(e) > 0), (method, e)  # monotone in T
        assert e[0] < 2e-3, (method, e)  # → 0 as T → 0 (first order)
        assert e[-1] > 0.5, (method, e)  # useless at T = 10 s for this model
        # first order: error ∝ T for small T
        assert 5 < e[1] / e[0] < 20, (method, e)


def test_unknown_methods_raise_model_error() -> None:
    """Unknown c2d / noise method names are user errors listing the choices."""
    A, B, C, D = double_integrator(1)
    with pytest.raises(ModelError, match="zoh"):
        sampling.c2d(A, B, C, D, 0.1, "tustin")
    with pytest.raises(ModelError, match="van_loan"):
        sampling.discretize_noise("exact", A, B, np.eye(1), 0.1)


def test_phi012_series_matches_closed_form() -> None:
    """φ_k(z) is continuous across the series / closed-form switch and exact at 0."""
    for z in (0.999j, 1.001j, 0.7 + 0.7j, 2.0j, -1.5j):
        p = sampling.phi012(z)
        s = np.linspace(0, 1, 20001)
        from scipy.integrate import simpson

        for k in range(3):
            ref = simpson(s**k * np.exp(z * s), x=s)
            assert abs(p[k] - ref) < 1e-12
    assert sampling.phi012(0j) == (1.0, 0.5, 1.0 / 3.0)


def test_rk4_error_is_fourth_order() -> None:
    """The generic RK4 helper has global error O(h⁴)."""
    a = lambda x: np.array([x[1], -x[0]])  # noqa: E731
    exact = np.array([np.cos(2.0), -np.sin(2.0)])
    e1 = np.linalg.norm(sampling.rk4(a, np.array([1.0, 0.0]), 2.0, 10) - exact)
    e2 = np.linalg.norm(sampling.rk4(a, np.array([1.0, 0.0]), 2.0, 20) - exact)
    assert 12 < e1 / e2 < 20
