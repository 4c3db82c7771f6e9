"""The per-model calls of the compiled event loops: their contract (stubs), defined by codegen.

``kf_loop.py`` and ``pf_loop.py`` are ordinary source: they import these names from here. The
module ``codegen`` generates for one set of models is the loop's text followed by definitions
of all these names (parameters as here), one ``if slot == k`` branch per motion model or
sensor of the set, each calling that model's kernels (a slot without a branch writes NaN,
so the loop stops with a numerical error); the later definitions replace the imported
stubs before numba compiles ``run``, so the stubs here run only in plain Python (they
raise).

``IS_EKF`` chooses the Kalman loop's prediction and update (EKF or UKF); numba treats the
module-level constant as a compile-time constant and drops the other branch (a speed-up
only: the generated module defines every name for either kind).
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray

#: the Kalman loop runs the EKF's steps (the UKF's when False); set by the generated module
IS_EKF = True


def _missing(name: str) -> RuntimeError:
    return RuntimeError(f"dispatch.{name} is defined by the generated kernel module (codegen)")


def propagate(slot: int, x: Array, u: Array, w: Array, T: float, p: Array, out: Array) -> None:
    """EKF: ``out = f(x, u, w, T)`` of motion ``slot``."""
    raise _missing("propagate")


def propagate_points(slot: int, chi: Array, u: Array, w: Array, T: float, p: Array,
                     out: Array) -> None:
    """UKF: ``out[i] = f(chi[i], u, w, T)`` for every sigma point of motion ``slot``."""
    raise _missing("propagate_points")


def propagate_particles(slot: int, X: Array, u: Array, w: Array, T: float, p: Array,
                        Lq: Array, Z: Array, Xb: Array, xn: Array, rng: Array) -> None:
    """PF: ``X[i] ← f(X[i], u, 0, T) + Lq z_i`` with fresh normals z (Z, Xb, xn: work)."""
    raise _missing("propagate_particles")


def linearize(slot: int, x: Array, u: Array, T: float, p: Array, need_A: bool, need_F: bool,
              route: int, A: Array, Bw: Array, F: Array) -> None:
    """A = ∂f_c/∂x (if need_A), B_w = ∂f_c/∂w, F = ∂f/∂x (if need_F; by ``route``: the
    model's Jacobian, or e^{A T} for ``process.ROUTE_ZOH``) at x, into A, Bw, F."""
    raise _missing("linearize")


def error_state(slot: int, x: Array, u: Array, T: float, p: Array, q: Array, Fe: Array,
                Qe: Array) -> bool:
    """EKF: the model's own error-state F_e and Q_e at x; False when it has none (or n/a)."""
    raise _missing("error_state")


def measure(slot: int, x: Array, idx: Array, p: Array, yhat: Array, H: Array) -> None:
    """EKF: ``yhat = h(x)`` and ``H = ∂h/∂x`` of sensor ``slot``."""
    raise _missing("measure")


def measure_points(slot: int, X: Array, idx: Array, p: Array, Y: Array) -> None:
    """UKF / PF: ``Y[i] = h(X[i])`` of sensor ``slot`` for every row (sigma point, particle)."""
    raise _missing("measure_points")
