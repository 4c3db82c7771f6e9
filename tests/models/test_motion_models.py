"""Verification loop over every registered motion model (and its variants).

A new model added to the registry is picked up automatically: Jacobians vs central finite
differences, closed-form discretisation vs solve_ivp, the noise gain G vs the variational
derivative of the integrated flow, Q symmetric PSD, and both Jacobian routes.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
import scipy.linalg as sla

from fusecli.models import sampling
from fusecli.models.registry import MODELS, create_model, motion_models

from ._util import assert_jac_close, fd_jac, integrate, sample_input, sample_state

pytestmark = pytest.mark.filterwarnings("ignore:euler. pitch:RuntimeWarning")

VARIANTS: list[tuple[str, dict]] = [(name, {}) for name in motion_models()]
VARIANTS += [("kinematic", {"dim": d, "order": o, "input": i})
             for d in (1, 2, 3) for o in (1, 2, 3) for i in ("noise", "sensed")]
VARIANTS += [("yaw", {"order": 2}), ("yaw", {"order": 3, "input": "sensed"}),
             ("quaternion", {"discretization": "euler"}),
             ("quaternion_double_integrated", {"discretization": "euler"}),
             ("quaternion_double_integrated", {"discretization": "rk4", "substeps": 8}),
             ("rigid_body", {"discretization": "euler"})]
#: variants whose f is only an approximation of the continuous flow
APPROX = {("quaternion", "euler"), ("quaternion_double_integrated", "euler"),
          ("quaternion_double_integrated", "rk4"), ("rigid_body", "euler"),
          ("planar_ins", None)}  # the pitch's effect held over a step (exact at θ̇ = 0)
IDS = [f"{n}-{'-'.join(f'{k}={v}' for k, v in p.items()) or 'default'}" for n, p in VARIANTS]
SPECIAL_OMEGA = (0.0, 1e-12, 1e-6, 0.7, 6.0)


def _a_of_x(m, u, w, x):
    return m.a(x, u, w)


def _a_of_w(m, x, u, w):
    return m.a(x, u, w)


def _f_of_x(m, u, w, T, x):
    return m.f(x, u, w, T)


def _f_of_w(m, x, u, T, w):
    return m.f(x, u, w, T)


def _approx(name: str, params: dict) -> bool:
    return (name, params.get("discretization")) in APPROX


def _cases(model, rng: np.random.Generator):
    """(x, u) pairs incl. zero / tiny / large turn rates for models with one."""
    out = []
    for k in range(3):
        x, u = sample_state(model, rng), sample_input(model, rng)
        out.append((x, u))
        for om in SPECIAL_OMEGA if k == 0 else ():
            x2, u2 = x.copy(), u.copy()
            if "omega" in model.state_names:
                x2[model.state_names.index("omega")] = om
            elif "yaw_rate" in model.input_names:
                u2[model.input_names.index("yaw_rate")] = om
            elif "omega_x" in model.state_names:
                i = model.state_names.index("omega_x")
                x2[i : i + 3] = om * np.array([0.6, -0.0, 0.8])
            elif model.input_names[:1] == ("gx",):
                u2 = om * np.array([0.6, 0.0, 0.8])
            else:
                continue
            out.append((x2, u2))
    return out


def test_registry_motion_models_are_all_covered() -> None:
    """Every registered motion model has a default variant in the loop."""
    assert {n for n, s in MODELS.items() if s.kind == "motion"} <= {n for n, _ in VARIANTS}
    assert len(motion_models()) >= 10


@pytest.mark.parametrize(("name", "params"), VARIANTS, ids=IDS)
def test_layout_and_shapes(name: str, params: dict) -> None:
    """Names, units, shapes of a, f, A, Bw, F, G, Q agree with the declared layout."""
    m = create_model(name, params)
    n, nu, nw = m.n, len(m.input_names), len(m.noise_names)
    assert len(m.state_units) == n and len(set(m.state_names)) == n
    assert nw >= 1
    x = m.default_state()
    u = np.zeros(nu)
    assert m.a(x, u).shape == (n,) and m.f(x, u, None, 0.1).shape == (n,)
    assert m.A(x, u).shape == (n, n) and m.Bw(x, u).shape == (n, nw)
    F, G = m.jacobians(x, u, 0.1)
    assert F.shape == (n, n) and G.shape == (n, nw)
    assert m.Q(0.1, x, u).shape == (n, n)
    doc = type(m).__doc__
    assert "State order" in doc or "state order" in doc
    assert "Continuous" in doc or "continuous" in doc


@pytest.mark.parametrize(("name", "params"), VARIANTS, ids=IDS)
def test_jacobians_vs_finite_differences(name: str, params: dict) -> None:
    """A, Bw (continuous) and F, G (discrete, at w = 0) equal central differences (rel 1e-6)."""
    m = create_model(name, params)
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    w0 = np.zeros(len(m.noise_names))
    # rk4's Jacobians are those of the exact flow (the zoh form at w = 0), not of RK4 itself
    fm = m
    if params.get("discretization") == "rk4":
        fm = create_model(name, {**params, "discretization": "zoh"})
    rel = 1e-6
    for x, u in _cases(m, rng):
        assert_jac_close(m.A(x, u), fd_jac(partial(_a_of_x, m, u, w0), x), what=f"{name} A")
        assert_jac_close(m.Bw(x, u), fd_jac(partial(_a_of_w, m, x, u), w0), what=f"{name} Bw")
        for T in (0.01, 0.3, 1.0):
            F, G = m.jacobians(x, u, T)
            assert np.all(np.isfinite(F)) and np.all(np.isfinite(G))
            Fn = fd_jac(partial(_f_of_x, fm, u, w0, T), x)
            Gn = fd_jac(partial(_f_of_w, fm, x, u, T), w0)
            assert_jac_close(F, Fn, rel, f"{name} F T={T}")
            assert_jac_close(G, Gn, rel, f"{name} G T={T}")


@pytest.mark.parametrize(("name", "params"), VARIANTS, ids=IDS)
def test_discretisation_vs_solve_ivp(name: str, params: dict) -> None:
    """Closed-form f(x, u, 0, T) equals the integrated continuous model (rtol 1e-10)."""
    m = create_model(name, params)
    rng = np.random.default_rng(7)
    for x, u in _cases(m, rng):
        for T in (0.01, 0.2, 1.0, 2.5):
            ref = integrate(m, x, u, None, T)
            got = m.f(x, u, None, T)
            if _approx(name, params):
                # first-order (euler) or RK4 schemes: error shrinks with T
                tol = 1e-9 if params.get("discretization") == "rk4" else 1.0
                if T <= 0.01:
                    assert np.abs(got - ref).max() < max(tol, 1e-3) * (1 + np.abs(ref).max())
                continue
            if name == "euler":  # angles are defined modulo 2π
                got = ref + (got - ref + np.pi) % (2 * np.pi) - np.pi
            np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9,
                                       err_msg=f"{name} T={T} x={x} u={u}")


@pytest.mark.parametrize(("name", "params"), [v for v in VARIANTS if not _approx(*v)],
                         ids=[i for v, i in zip(VARIANTS, IDS, strict=True) if not _approx(*v)])
def test_noise_gain_is_derivative_of_flow(name: str, params: dict) -> None:
    """G = ∂/∂w of the integrated flow with w held constant over the step."""
    m = create_model(name, params)
    rng = np.random.default_rng(3)
    x, u = sample_state(m, rng), sample_input(m, rng)
    T = 0.6
    _, G = m.jacobians(x, u, T)
    w0 = np.zeros(len(m.noise_names))
    Gn = fd_jac(lambda w: integrate(m, x, u, w, T, rtol=1e-12), w0, h=1e-4)
    assert_jac_close(G, Gn, rel=1e-6, what=name)


@pytest.mark.parametrize(("name", "params"), VARIANTS, ids=IDS)
def test_discretized_linearization_route(name: str, params: dict) -> None:
    """route=discretized_linearization gives expm-based F, G of (A, Bw); linear: same as exact."""
    m = create_model(name, params)
    dl = create_model(name, {**params, "route": "discretized_linearization"})
    rng = np.random.default_rng(5)
    x, u = sample_state(m, rng), sample_input(m, rng)
    T = 0.05
    F, G = dl.jacobians(x, u, T)
    F2, G2 = sampling.zoh(m.A(x, u), m.Bw(x, u), T)
    np.testing.assert_allclose(F, F2, atol=1e-12)
    np.testing.assert_allclose(G, G2, atol=1e-12)
    Fe, Ge = m.jacobians(x, u, T)
    if m.linear:
        np.testing.assert_allclose(F, Fe, atol=1e-12)
        np.testing.assert_allclose(G, Ge, atol=1e-12)
    # the routes agree to first order: the F difference shrinks like T²
    Fs, _ = dl.jacobians(x, u, T / 4)
    Fes, _ = m.jacobians(x, u, T / 4)
    d1, d2 = np.abs(F - Fe).max(), np.abs(Fs - Fes).max()
    assert d2 <= d1 / 8 + 1e-12 or (d1 < 1e-12 and d2 < 1e-12)


@pytest.mark.parametrize(("name", "params"), VARIANTS, ids=IDS)
def test_process_noise(name: str, params: dict) -> None:
    """Q(T) is symmetric PSD for all three methods, and TQ/TGQGT → Van Loan as T → 0."""
    rng = np.random.default_rng(11)
    models = {k: create_model(name, {**params, "noise_discretization": k, "noise": 0.3})
              for k in ("TQ", "TGQGT", "van_loan")}
    m = models["van_loan"]
    x, u = sample_state(m, rng), sample_input(m, rng)
    for T in (1e-3, 0.1):
        Qv = m.Q(T, x, u)
        for method, mm in models.items():
            Q = mm.Q(T, x, u)
            np.testing.assert_allclose(Q, Q.T, atol=1e-14)
            assert np.linalg.eigvalsh(Q).min() > -1e-12 * max(1.0, np.abs(Q).max()), method
            if T == 1e-3:
                assert np.abs(Q - Qv).max() <= 0.02 * np.abs(Qv).max(), method
    # Van Loan against the defining integral
    T = 0.1
    A, Bw = m.A(x, u), m.Bw(x, u)
    taus = np.linspace(0.0, T, 101)
    vals = [sla.expm(A * s) @ Bw @ (0.3 * np.eye(Bw.shape[1])) @ Bw.T @ sla.expm(A * s).T
            for s in taus]
    from scipy.integrate import simpson

    np.testing.assert_allclose(m.Q(T, x, u), simpson(vals, x=taus, axis=0), atol=1e-11)


def test_kernels_are_cached_module_level_globals() -> None:
    """Every kernel is a module-level njit(cache=True) function, callable from compiled code."""
    import importlib

    from numba import njit

    from fusecli.models.registry import sensor_models

    kernels = [k for n in motion_models() for k in create_model(n).kernels]
    kernels += [k for n in sensor_models() for k in create_model(n).kernels]
    for k in kernels:
        mod = importlib.import_module(k.py_func.__module__)
        assert getattr(mod, k.py_func.__name__) is k
        assert type(k._cache).__name__ == "FunctionCache", k.py_func.__name__

    from fusecli.models.motion.coordinated_turn import ct_polar_f, ct_polar_jac

    @njit
    def loop(x: np.ndarray, n: int) -> np.ndarray:
        u = np.zeros(0)
        w = np.zeros(2)
        p = np.zeros(1)
        for _ in range(n):
            F, _G = ct_polar_jac(x, u, 0.01, p)
            x = ct_polar_f(x, u, w, 0.01, p) + 0.0 * F[0]
        return x

    m = create_model("ct_polar")
    x0 = m.default_state()
    x = x0.copy()
    for _ in range(5):
        x = m.f(x, None, None, 0.01)
    np.testing.assert_allclose(loop(x0, 5), x, atol=1e-12)


def test_rigid_body_error_state_kernels() -> None:
    """rigid_body's closed-form error-state F_e equals E⁺(x⁺) F E(x) of its exact Jacobian and
    expm of the linearised error dynamics; its Q_e equals their Van Loan integral (expm of the
    block matrix, scipy) — including fast rotation and long steps."""
    from fusecli.filters.manifold import jac_to_err
    from fusecli.models.motion.rigid_body import (
        rb_Bw_Qe_into,
        rb_f_into,
        rb_jac_F_into,
        rb_jac_Fe_into,
    )
    from fusecli.models.sampling import van_loan

    m = create_model("rigid_body", {"noise": [0.3, 0.4, 0.5, 0.7, 0.2, 0.9, 1e-3, 2e-3, 3e-3,
                                              1e-4, 2e-4, 3e-4]})
    rng = np.random.default_rng(3)
    u = np.zeros(0)
    for T in (0.002, 0.01, 0.2):
        for om in (np.zeros(3), np.array([0.1, -0.2, 0.3]), np.array([3.0, -5.0, 2.0])):
            x = m.default_state()
            x[:9] = rng.standard_normal(9)
            q = rng.standard_normal(4)
            x[9:13] = q / np.linalg.norm(q)
            x[13:16] = om
            Fe, Qe = np.zeros((21, 21)), np.zeros((21, 21))
            assert rb_jac_Fe_into(x, u, T, m.p, Fe) and rb_Bw_Qe_into(x, u, T, m.p,
                                                                     m.noise_psd, Qe)
            F, xn = np.zeros((22, 22)), np.zeros(22)
            rb_jac_F_into(x, u, T, m.p, F)
            rb_f_into(x, u, np.zeros(12), T, m.p, xn)
            mapped = np.zeros((21, 21))
            jac_to_err(F, x, xn, 9, np.zeros((21, 22)), mapped)
            np.testing.assert_allclose(Fe, mapped, atol=1e-14)
            Ae, Ge = np.zeros((21, 21)), np.zeros((21, 12))
            for k in range(6):
                Ae[k, k + 3] = 1.0
            Ae[9:12, 9:12] = -np.array([[0, -om[2], om[1]], [om[2], 0, -om[0]],
                                        [-om[1], om[0], 0]])
            Ae[9:12, 12:15] = np.eye(3)
            for i in range(3):
                Ge[6 + i, i] = 1.0
            for i in range(9):
                Ge[12 + i, 3 + i] = 1.0
            Fv, Qv = van_loan(Ae, Ge, np.diag(m.noise_psd), T)
            np.testing.assert_allclose(Fe, Fv, atol=1e-14)
            np.testing.assert_allclose(Qe, Qv, rtol=1e-9, atol=1e-12 * np.abs(Qv).max())
            assert np.array_equal(Qe, Qe.T)
    euler = create_model("rigid_body", {"discretization": "euler"})
    assert not rb_jac_Fe_into(x, u, 0.01, euler.p, np.zeros((21, 21)))  # generic path then


def test_quaternion_double_integrated_error_state_kernels() -> None:
    """The (δθ, δω) error-state F_e / Q_e of quaternion_double_integrated: equal to the mapped
    exact Jacobian, expm of the error dynamics and their Van Loan integral."""
    from fusecli.filters.manifold import jac_to_err
    from fusecli.models.motion.quaternion import qdi_Bw_Qe_into, qdi_f, qdi_jac, qdi_jac_Fe_into
    from fusecli.models.sampling import van_loan

    m = create_model("quaternion_double_integrated", {"noise": [0.7, 0.2, 0.9]})
    rng = np.random.default_rng(5)
    u = np.zeros(0)
    for T in (0.005, 0.05, 0.3):
        for om in (np.zeros(3), np.array([0.4, 0.1, -0.2]), np.array([-4.0, 2.0, 3.0])):
            q = rng.standard_normal(4)
            x = np.concatenate([q / np.linalg.norm(q), om])
            Fe, Qe = np.zeros((6, 6)), np.zeros((6, 6))
            assert qdi_jac_Fe_into(x, u, T, m.p, Fe) and qdi_Bw_Qe_into(x, u, T, m.p,
                                                                      m.noise_psd, Qe)
            F = qdi_jac(x, u, T, m.p)[0]
            mapped = np.zeros((6, 6))
            jac_to_err(F, x, qdi_f(x, u, np.zeros(3), T, m.p), 0, np.zeros((6, 7)), mapped)
            np.testing.assert_allclose(Fe, mapped, atol=1e-14)
            Ae = np.zeros((6, 6))
            Ae[0:3, 0:3] = -np.array([[0, -om[2], om[1]], [om[2], 0, -om[0]],
                                      [-om[1], om[0], 0]])
            Ae[0:3, 3:6] = np.eye(3)
            Ge = np.vstack([np.zeros((3, 3)), np.eye(3)])
            Fv, Qv = van_loan(Ae, Ge, np.diag(m.noise_psd), T)
            np.testing.assert_allclose(Fe, Fv, atol=1e-14)
            np.testing.assert_allclose(Qe, Qv, rtol=1e-9, atol=1e-12 * np.abs(Qv).max())


def test_quaternion_error_state_kernels() -> None:
    """``quaternion`` (gyro as input): F_e = Exp(uT)ᵀ equals the mapped exact Jacobian; Q_e
    equals the Van Loan integral of δθ̇ = −[u]× δθ + w."""
    from fusecli.filters.manifold import jac_to_err
    from fusecli.models.motion.quaternion import quat_Bw_Qe_into, quat_f, quat_jac, quat_jac_Fe_into
    from fusecli.models.sampling import van_loan

    m = create_model("quaternion", {"noise": [0.7, 0.2, 0.9]})
    rng = np.random.default_rng(6)
    for T in (0.005, 0.05, 0.3):
        for om in (np.zeros(3), np.array([0.4, 0.1, -0.2]), np.array([-4.0, 2.0, 3.0])):
            q = rng.standard_normal(4)
            x = q / np.linalg.norm(q)
            Fe, Qe = np.zeros((3, 3)), np.zeros((3, 3))
            assert quat_jac_Fe_into(x, om, T, m.p, Fe) and quat_Bw_Qe_into(x, om, T, m.p,
                                                                          m.noise_psd, Qe)
            mapped = np.zeros((3, 3))
            jac_to_err(quat_jac(x, om, T, m.p)[0], x, quat_f(x, om, np.zeros(3), T, m.p), 0,
                       np.zeros((3, 4)), mapped)
            np.testing.assert_allclose(Fe, mapped, atol=1e-14)
            Ae = -np.array([[0, -om[2], om[1]], [om[2], 0, -om[0]], [-om[1], om[0], 0]])
            Fv, Qv = van_loan(Ae, np.eye(3), np.diag(m.noise_psd), T)
            np.testing.assert_allclose(Fe, Fv, atol=1e-14)
            np.testing.assert_allclose(Qe, Qv, rtol=1e-9, atol=1e-12 * np.abs(Qv).max())
