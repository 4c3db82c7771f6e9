"""Sampling of continuous-time models: c2d (ZOH, FOH, BIL) and process-noise discretisation.

Lecture 5, "Sampling formulas" and "Sampling of state noise". Conventions:

* LTI model ``ẋ = A x + B u, y = C x + D u`` → ``x⁺ = F x + G u, y = H x + J u``.
* **ZOH** (input piecewise constant): ``F = e^{AT}``, ``G = ∫₀ᵀ e^{Aτ} dτ B``, ``H = C``, ``J = D``.
* **FOH** (input piecewise linear, non-causal triangle hold). With
  ``Γ₀ = ∫₀ᵀ e^{Aτ}dτ B`` and ``Γ₁ = (1/T)∫₀ᵀ e^{A(T−τ)} τ dτ B`` the exact sampled model is
  ``x⁺ = Φx + (Γ₀ − Γ₁)u_k + Γ₁u_{k+1}``; with the state ``ξ = x − Γ₁u`` it becomes
  ``F = Φ``, ``G = Γ₀ + (Φ − I)Γ₁``, ``H = C``, ``J = D + CΓ₁`` (a direct term appears).
  For the double integrator this gives the lecture's ``G = (T², T)ᵀ``, ``J = T²/6``: correct.
* **BIL** (Tustin), the lecture's form: ``M = (I − T/2·A)⁻¹``, ``F = M(I + T/2·A)``,
  ``G = T/2·M·B``, ``H = C·M``, ``J = D + H·G``.
  *Misprint*: the lecture's double-integrator table gives BIL ``G = (T²/2, T/2)ᵀ``; its own
  formula gives ``G = (T²/4, T/2)ᵀ`` (``M = [[I, T/2·I],[0, I]]``); with that G its printed
  ``J = T²/2`` is consistent, with the printed G it would not be. Verified form: ``T²/4``.

Process noise ``w`` with power spectral density ``Q`` (units ``[w]²·s``) entering as
``ẋ = a(x, u) + B_w w``:

* ``"TQ"`` (12.14d): ``Q̄ = T·B_w Q B_wᵀ`` — the noise's total influence over one interval.
* ``"TGQGT"`` (12.14e): the noise enters as a state noise just after the sample,
  ``x(t+T) = f(x(t) + v)``, ``Cov v = T·B_w Q B_wᵀ``, so ``Q̄ = T·Ḡ Q Ḡᵀ`` with
  ``Ḡ = F·B_w`` (F = ∂f/∂x). Note: reading the printed G as the ZOH input gain
  ``∫e^{Aτ}dτ B`` makes ``T·GQGᵀ`` dimensionally wrong (an extra factor T²); ``Ḡ = F B_w`` is
  the gain of the sentence on the slide.
* ``"van_loan"``: exact ``Q̄ = ∫₀ᵀ e^{Aτ} B_w Q B_wᵀ e^{Aᵀτ} dτ`` (Van Loan 1978) via one
  matrix exponential of ``[[−A, B_wQB_wᵀ], [0, Aᵀ]]·T``. Exact for LTI models; for nonlinear
  models exact for the linearisation at the given point.

Both approximations agree with Van Loan to first order in T; their relative error grows
roughly linearly with T (see ``tests/models/test_sampling.py``).

The ``*_nb`` functions are numba-compiled versions for use inside compiled filter loops.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numba import njit

from fusecli.errors import ModelError

C2D_METHODS = ("zoh", "foh", "bil")
NOISE_METHODS = ("TQ", "TGQGT", "van_loan")

Array = np.ndarray


def _expm(M: Array) -> Array:
    """``scipy.linalg.expm``, imported on first use (0.2 s that the compiled loops never need)."""
    from scipy.linalg import expm

    return expm(M)


def _mat(a: Array | None, rows: int, cols: int) -> Array:
    """Return ``a`` as a float64 (rows, cols) array; zeros when None."""
    if a is None:
        return np.zeros((rows, cols))
    return np.asarray(a, dtype=np.float64).reshape(rows, cols)


def c2d(
    A: Array,
    B: Array,
    C: Array | None = None,
    D: Array | None = None,
    T: float = 1.0,
    method: str = "zoh",
) -> tuple[Array, Array, Array, Array]:
    """Sample an LTI model ``(A, B, C, D)`` to ``(F, G, H, J)`` by ZOH, FOH or BIL."""
    A = np.asarray(A, dtype=np.float64)
    n = A.shape[0]
    B = np.zeros((n, 0)) if B is None else np.asarray(B, dtype=np.float64).reshape(n, -1)
    m = B.shape[1]
    C = np.eye(n) if C is None else np.atleast_2d(np.asarray(C, dtype=np.float64))
    p = C.shape[0]
    D = np.zeros((p, m)) if D is None else _mat(D, p, m)
    T = float(T)
    if method == "zoh":
        F, G = zoh(A, B, T)
        return F, G, C.copy(), D.copy()
    if method == "foh":
        big = np.zeros((n + 2 * m, n + 2 * m))
        big[:n, :n] = A * T
        big[:n, n : n + m] = B * T
        big[n : n + m, n + m :] = np.eye(m)
        E = _expm(big)
        Phi, G0, G1 = E[:n, :n], E[:n, n : n + m], E[:n, n + m :]
        G = G0 + (Phi - np.eye(n)) @ G1
        return Phi, G, C.copy(), D + C @ G1
    if method == "bil":
        M = np.linalg.inv(np.eye(n) - T / 2 * A)
        F = M @ (np.eye(n) + T / 2 * A)
        G = T / 2 * M @ B
        H = C @ M
        return F, G, H, D + H @ G
    raise ModelError(
        f"unknown discretisation method {method!r}", hint=f"choose one of {', '.join(C2D_METHODS)}"
    )


def zoh(A: Array, B: Array, T: float) -> tuple[Array, Array]:
    """ZOH: ``F = e^{AT}``, ``G = ∫₀ᵀ e^{Aτ}dτ B`` from one augmented matrix exponential."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64).reshape(A.shape[0], -1)
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * T
    big[:n, n:] = B * T
    E = _expm(big)
    return E[:n, :n], E[:n, n:]


def noise_tq(Bw: Array, Qw: Array, T: float) -> Array:
    """(12.14d): ``Q̄ = T·B_w Q B_wᵀ``."""
    Bw = np.atleast_2d(np.asarray(Bw, dtype=np.float64))
    return T * Bw @ np.atleast_2d(Qw) @ Bw.T


def noise_tgqgt(F: Array, Bw: Array, Qw: Array, T: float) -> Array:
    """(12.14e): noise enters just after the sample, ``Q̄ = T·(F B_w) Q (F B_w)ᵀ``."""
    Gb = np.asarray(F, dtype=np.float64) @ np.atleast_2d(np.asarray(Bw, dtype=np.float64))
    return T * Gb @ np.atleast_2d(Qw) @ Gb.T


def van_loan(A: Array, Bw: Array, Qw: Array, T: float) -> tuple[Array, Array]:
    """Exact ``(F, Q̄)`` with ``Q̄ = ∫₀ᵀ e^{Aτ}B_wQB_wᵀe^{Aᵀτ}dτ`` (Van Loan's method)."""
    A = np.asarray(A, dtype=np.float64)
    Bw = np.atleast_2d(np.asarray(Bw, dtype=np.float64))
    n = A.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -A * T
    big[:n, n:] = Bw @ np.atleast_2d(Qw) @ Bw.T * T
    big[n:, n:] = A.T * T
    E = _expm(big)
    F = E[n:, n:].T
    Qd = F @ E[:n, n:]
    return F, 0.5 * (Qd + Qd.T)


def discretize_noise(
    method: str, A: Array, Bw: Array, Qw: Array, T: float, F: Array | None = None
) -> Array:
    """Discrete process noise by ``"TQ"``, ``"TGQGT"`` or ``"van_loan"`` (see module doc)."""
    if method == "TQ":
        return noise_tq(Bw, Qw, T)
    if method == "TGQGT":
        if F is None:
            F = _expm(np.asarray(A, dtype=np.float64) * T)
        return noise_tgqgt(F, Bw, Qw, T)
    if method == "van_loan":
        return van_loan(A, Bw, Qw, T)[1]
    raise ModelError(
        f"unknown noise discretisation {method!r}",
        hint=f"choose one of {', '.join(NOISE_METHODS)}",
    )


def rk4(a, x: Array, T: float, steps: int = 10) -> Array:
    """Integrate ``ẋ = a(x)`` over T by ``steps`` RK4 steps (global error O((T/steps)⁴))."""
    x = np.asarray(x, dtype=np.float64).copy()
    h = T / steps
    for _ in range(steps):
        k1 = a(x)
        k2 = a(x + h / 2 * k1)
        k3 = a(x + h / 2 * k2)
        k4 = a(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


# --------------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def expm_nb(M: Array) -> Array:
    """Matrix exponential by scaling and squaring with a degree-18 Taylor series."""
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(M[i, j])
        norm = max(norm, s)
    k = 0
    if norm > 0.5:
        k = math.ceil(math.log2(norm / 0.5))
    A = M / (2.0**k)
    E = np.eye(n)
    term = np.eye(n)
    for i in range(1, 19):
        term = term @ A / i
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


@njit(cache=True)
def zoh_nb(A: Array, B: Array, T: float) -> tuple[Array, Array]:
    """ZOH ``(F, G)`` of ``(A, B)`` over T (compiled; used for discretised linearisation)."""
    n = A.shape[0]
    m = B.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * T
    big[:n, n:] = B * T
    E = expm_nb(big)
    return E[:n, :n].copy(), E[:n, n:].copy()


@njit(cache=True)
def van_loan_nb(A: Array, Qc: Array, T: float) -> Array:
    """Van Loan ``Q̄`` for continuous state-noise intensity ``Qc = B_w Q B_wᵀ`` (compiled)."""
    n = A.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -A * T
    big[:n, n:] = Qc * T
    big[n:, n:] = A.T * T
    E = expm_nb(big)
    F = E[n:, n:].T.copy()
    Qd = F @ E[:n, n:].copy()
    return 0.5 * (Qd + Qd.T)


@njit(cache=True)
def phi012(z: complex) -> tuple[complex, complex, complex]:
    """``φ_k(z) = ∫₀¹ s^k e^{zs} ds`` for k = 0, 1, 2, stable as z → 0 (series for |z| < 1)."""
    if abs(z) < 1.0:
        p0 = 0j
        p1 = 0j
        p2 = 0j
        term = 1.0 + 0j
        for n in range(30):
            p0 += term / (n + 1)
            p1 += term / (n + 2)
            p2 += term / (n + 3)
            term = term * z / (n + 1)
        return p0, p1, p2
    e = cmath.exp(z)
    p0 = (e - 1.0) / z
    p1 = (e * (z - 1.0) + 1.0) / (z * z)
    p2 = (e * (z * z - 2.0 * z + 2.0) - 2.0) / (z * z * z)
    return p0, p1, p2


_RECIP = 1.0 / np.arange(1.0, 34.0)


@njit(cache=True)
def phi012_fast(z: complex) -> tuple[complex, complex, complex]:
    """``phi012`` with the series stopped once its terms fall below 1e-18 (real arithmetic).

    Same values as ``phi012`` to rounding (|z| < 1 needs ~|log 1e-18 / log|z|| terms instead
    of 30; for z → 0 one term); the closed form for |z| ≥ 1 is the same.
    """
    a = z.real
    b = z.imag
    if a * a + b * b < 1.0:
        tr, ti = 1.0, 0.0
        p0r = p0i = p1r = p1i = p2r = p2i = 0.0
        for n in range(30):
            c0 = _RECIP[n]
            c1 = _RECIP[n + 1]
            c2 = _RECIP[n + 2]
            p0r += tr * c0
            p0i += ti * c0
            p1r += tr * c1
            p1i += ti * c1
            p2r += tr * c2
            p2i += ti * c2
            tr, ti = (tr * a - ti * b) * c0, (tr * b + ti * a) * c0
            if abs(tr) + abs(ti) < 1e-18:
                break
        return complex(p0r, p0i), complex(p1r, p1i), complex(p2r, p2i)
    return phi012(z)
