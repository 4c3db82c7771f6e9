"""Shared helpers of the model tests: finite differences, sample states, integration."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from fusecli.models.base import MotionModel


def fd_jac(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """Central finite-difference Jacobian of fun at x."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h * max(1.0, abs(x[i]))
        cols.append((fun(x + d) - fun(x - d)) / (2 * d[i]))
    return np.column_stack(cols) if cols else np.zeros((np.size(fun(x)), 0))


def assert_jac_close(J: np.ndarray, Jn: np.ndarray, rel: float = 1e-6, what: str = "") -> None:
    """‖J − Jn‖ ≤ rel · max(1, ‖Jn‖) (elementwise max norm)."""
    scale = max(1.0, float(np.abs(Jn).max()) if Jn.size else 1.0)
    err = float(np.abs(J - Jn).max()) if J.size else 0.0
    assert err <= rel * scale, f"{what}: Jacobian error {err:.3g} > {rel:.0e}·{scale:.3g}"


def sample_state(model: MotionModel, rng: np.random.Generator) -> np.ndarray:
    """A random state near the model's operating point (unit quaternion, θ away from ±π/2)."""
    x = model.default_state() + rng.normal(scale=0.5, size=model.n)
    if model.quaternion_slice is not None:
        s = model.quaternion_slice
        x[s] = x[s] / np.linalg.norm(x[s])
    if model.name == "euler":
        x[1] = np.clip(x[1], -1.2, 1.2)
    return x


def sample_input(model: MotionModel, rng: np.random.Generator) -> np.ndarray:
    """A random input vector."""
    return rng.normal(scale=1.0, size=len(model.input_names))


def integrate(model: MotionModel, x: np.ndarray, u: np.ndarray, w: np.ndarray | None,
              T: float, rtol: float = 1e-10) -> np.ndarray:
    """solve_ivp (DOP853) of the continuous model with u, w constant over T."""
    sol = solve_ivp(lambda _t, s: model.a(s, u, w), (0.0, T), x, method="DOP853",
                    rtol=rtol, atol=1e-12)
    return sol.y[:, -1]
