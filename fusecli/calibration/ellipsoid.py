"""Ellipsoid (hard/soft-iron, offset/scale/misalignment) calibration with a coverage check.

Model: a sensor measuring a vector of constant magnitude B in changing attitudes reads
y = W⁻¹ R m + b (+ noise), so the calibrated y_cal = W (y − b) lies on the sphere ‖y_cal‖ = B.
W is symmetric positive definite (any rotation part of a general W is indistinguishable from an
attitude change and is absorbed), b is the hard-iron offset / accelerometer bias.

Fit, in three steps:

1. **Coverage.** Principal axes of the raw samples. If the cloud is flat (smallest/largest
   principal σ below ``planar_ratio``) only a plane is spanned — e.g. a phone turned flat on a
   table — and only a 2-D ellipse in that plane is observable (``fit_ellipse_2d``): the offset
   along the normal and the normal row of W are reported as not calibrated.
2. **Algebraic start.** Li & Griffiths (2004) ellipsoid-specific least squares: minimise
   ‖Dv‖² subject to vᵀCv = 1 with the constraint 4J − I² > 0 (k = 4), a generalised eigenproblem
   whose solution is guaranteed to be an ellipsoid (not a hyperboloid) when the data allow.
3. **Geometric refinement.** Gauss-Newton / trust-region on the norm residual
   r_i = ‖Lᵀ(y_i − b)‖ − 1 (``scipy.optimize.least_squares``), M = LLᵀ parametrised by its
   Cholesky factor so the result is positive definite by construction, with a robust loss
   (``soft_l1``, scale = 3 × the MAD-σ of the start residuals) so samples near a disturbance
   weigh little. W = B·M^½ (symmetric square root). B is the given magnitude, or — when not
   given — the one with det W = 1 (the sensor's mean scale is kept).

Observability: the covariance of the parameters is s²(JᵀJ)⁻¹ from the Jacobian at the optimum.
If a parameter's standard deviation exceeds ``max_rel_std`` (relative to B for offsets, absolute
for the dimensionless W), the model is reduced — full W → diagonal W → sphere (scalar W) —
and what was dropped is listed in ``unobservable``; nothing is silently extrapolated.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from fusecli.errors import InputError

MODELS = ("full", "diagonal", "sphere")


class NotCalibratableError(InputError):
    """The samples do not determine the calibration (no rotation, a line, a narrow cone)."""


@dataclass(frozen=True)
class Coverage:
    """How much of the sphere the samples span."""

    principal_std: np.ndarray  # σ along the principal axes of the raw samples, descending
    axes: np.ndarray  # (3, 3) rows = principal directions
    planar: bool
    sphere_fraction: float  # fraction of 26 direction bins (cube faces/edges/corners) visited
    max_cone_deg: float  # largest angle of a sample direction from the mean direction

    def as_dict(self) -> dict[str, object]:
        """Plain-Python summary for the YAML report."""
        return {
            "principal_std": [float(x) for x in self.principal_std],
            "planar": bool(self.planar),
            "sphere_fraction": round(float(self.sphere_fraction), 3),
            "max_cone_deg": round(float(self.max_cone_deg), 1),
        }


@dataclass
class EllipsoidFit:
    """Result: y_cal = W (y − b) with ‖y_cal‖ ≈ magnitude, plus quality and what is missing."""

    offset: np.ndarray
    W: np.ndarray
    magnitude: float
    model: str
    offset_std: np.ndarray
    W_std: np.ndarray
    spread_before: float
    spread_after: float
    residual_std: float
    n_samples: int
    n_outliers: int
    spread_inliers: float
    coverage: Coverage
    magnitude_estimated: bool
    unobservable: list[str] = field(default_factory=list)
    plane_normal: np.ndarray | None = None
    #: per-axis nonlinearity d ← d + s (k2 (d/s)² + k3 (d/s)³) of d = y − b (zeros: linear)
    nonlinear_k2: np.ndarray | None = None
    nonlinear_k3: np.ndarray | None = None
    nonlinear_scale: float = 1.0
    nonlinear_note: str = ""

    def apply(self, y: np.ndarray) -> np.ndarray:
        """Calibrated samples W n(y − b), n the (optional) per-axis nonlinearity."""
        d = np.asarray(y, dtype=np.float64) - self.offset
        return apply_nonlinearity(d, self.nonlinear_k2, self.nonlinear_k3,
                                  self.nonlinear_scale) @ self.W.T


def apply_nonlinearity(d: np.ndarray, k2: np.ndarray | None, k3: np.ndarray | None,
                       scale: float) -> np.ndarray:
    """d + s·(k2 ⊙ (d/s)² + k3 ⊙ (d/s)³): the per-axis polynomial correction (identity if None)."""
    if k2 is None and k3 is None:
        return d
    u = d / scale
    out = d.copy()
    if k2 is not None:
        out += scale * np.asarray(k2) * u * u
    if k3 is not None:
        out += scale * np.asarray(k3) * u * u * u
    return out


def norm_spread(y: np.ndarray) -> float:
    """std/mean of the sample norms (0 for a perfect sphere)."""
    n = np.linalg.norm(np.asarray(y, dtype=np.float64), axis=1)
    return float(n.std() / n.mean())


def _fib_dirs() -> np.ndarray:
    d = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], float)
    d = d[np.abs(d).sum(1) > 0]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def coverage(
    y: np.ndarray, centre: np.ndarray | None = None, planar_ratio: float = 0.08
) -> Coverage:
    """Principal spread, flatness and sphere coverage of samples (about ``centre`` if given)."""
    y = np.asarray(y, dtype=np.float64)
    mu = y.mean(axis=0)
    _, s, vt = np.linalg.svd(y - mu, full_matrices=False)
    sd = s / np.sqrt(max(len(y) - 1, 1))
    planar = bool(sd[2] < planar_ratio * sd[0])
    c = mu if centre is None else centre
    d = y - c
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    bins = np.argmax(d @ _fib_dirs().T, axis=1)
    frac = len(np.unique(bins)) / 26.0
    m = d.mean(axis=0)
    m = m / max(np.linalg.norm(m), 1e-300)
    cone = float(np.degrees(np.arccos(np.clip(d @ m, -1, 1)).max()))
    return Coverage(sd, vt, planar, frac, cone)


def li_griffiths(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ellipsoid-specific algebraic fit; returns (centre, M) with (y−c)ᵀM(y−c) = 1."""
    x, yy, z = (np.asarray(y, dtype=np.float64) - 0.0).T
    D = np.stack(
        [
            x * x,
            yy * yy,
            z * z,
            2 * yy * z,
            2 * x * z,
            2 * x * yy,
            2 * x,
            2 * yy,
            2 * z,
            np.ones_like(x),
        ],
        axis=1,
    )
    S = D.T @ D
    k = 4.0
    C1 = np.zeros((6, 6))
    C1[:3, :3] = k / 2 - 1
    np.fill_diagonal(C1[:3, :3], -1.0)
    C1[3:, 3:] = -k * np.eye(3)  # 2yz, 2xz, 2xy columns: kJ − I² = vᵀC1v
    S11, S12, S22 = S[:6, :6], S[:6, 6:], S[6:, 6:]
    T = np.linalg.lstsq(S22, S12.T, rcond=None)[0]
    Mred = S11 - S12 @ T
    _, evec = np.linalg.eig(np.linalg.solve(C1, Mred))
    evec = np.real(evec)
    best, v1 = np.inf, None
    for i in range(6):  # the ellipsoid solution: vᵀC1v > 0 with the least algebraic residual
        v = evec[:, i]
        c = float(v @ C1 @ v)
        if c > 0 and np.isfinite(c):
            cost = float(v @ Mred @ v) / c
            if cost < best:
                best, v1 = cost, v
    if v1 is None:
        raise InputError("the samples do not determine an ellipsoid (no eigenvector with 4J > I²)")
    v2 = -T @ v1
    a, b, c, f, g, h = v1
    p, q, r, d = v2
    A = np.array([[a, h, g], [h, b, f], [g, f, c]])
    lin = np.array([p, q, r])
    centre = -np.linalg.solve(A, lin)
    scale = centre @ A @ centre - d
    M = A / scale
    if np.any(np.linalg.eigvalsh(M) <= 0):
        raise InputError("the algebraic fit is not an ellipsoid: the samples span too little")
    return centre, M


def _sym_sqrt(M: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(np.maximum(w, 0))) @ V.T


def _unpack(p: np.ndarray, model: str, dim: int) -> tuple[np.ndarray, np.ndarray]:
    b = p[:dim]
    if model == "full":
        L = np.zeros((dim, dim))
        L[np.tril_indices(dim)] = p[dim:]
    elif model == "diagonal":
        L = np.diag(p[dim:])
    else:
        L = np.eye(dim) * p[dim]
    return b, L


def _pack(b: np.ndarray, M: np.ndarray, model: str) -> np.ndarray:
    dim = len(b)
    if model == "full":
        L = np.linalg.cholesky(M)
        return np.concatenate([b, L[np.tril_indices(dim)]])
    if model == "diagonal":
        return np.concatenate([b, np.sqrt(np.diag(M))])
    return np.concatenate([b, [np.sqrt(np.trace(M) / dim)]])


def _refine(y, b0, M0, model, f_scale, loss):
    dim = y.shape[1]

    def res(p):
        b, L = _unpack(p, model, dim)
        return np.linalg.norm((y - b) @ L, axis=1) - 1.0

    def jac(p):
        b, L = _unpack(p, model, dim)
        d = y - b
        z = d @ L  # (N, dim): Lᵀ(y − b)
        nz = np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-300)
        u = z / nz
        Jb = -(u @ L.T)
        if model == "full":
            rows, cols = np.tril_indices(dim)
            JL = d[:, rows] * u[:, cols]  # ∂‖Lᵀd‖/∂L_rc = d_r u_c
        elif model == "diagonal":
            JL = d * u
        else:
            JL = (d * u).sum(axis=1, keepdims=True)
        return np.concatenate([Jb, JL], axis=1)

    sol = least_squares(
        res, _pack(b0, M0, model), jac=jac, loss=loss, f_scale=f_scale, method="trf", x_scale="jac"
    )
    return sol


def _cov(J: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    Jw = J * np.sqrt(w)[:, None]
    dof = max(len(r) - J.shape[1], 1)
    s2 = float((w * r * r).sum() / dof)
    return s2 * np.linalg.pinv(Jw.T @ Jw)


def _w_std(p: np.ndarray, cov: np.ndarray, model: str, dim: int, B: float) -> np.ndarray:
    """Std of the entries of W = B·sqrt(LLᵀ) by finite-difference propagation."""

    def wmat(q):
        _, L = _unpack(q, model, dim)
        return B * _sym_sqrt(L @ L.T)

    W0 = wmat(p)
    G = np.zeros((dim * dim, len(p)))
    for i in range(dim, len(p)):
        h = 1e-6 * max(abs(p[i]), 1e-12)
        q = p.copy()
        q[i] += h
        G[:, i] = (wmat(q) - W0).ravel() / h
    return np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0)).reshape(dim, dim)


def _fit_model(y: np.ndarray, b0: np.ndarray, M0: np.ndarray, model: str, loss: str):
    dim = y.shape[1]
    r0 = np.linalg.norm((y - b0) @ np.linalg.cholesky(M0), axis=1) - 1.0
    mad = 1.4826 * np.median(np.abs(r0 - np.median(r0)))
    f_scale = max(3.0 * mad, 1e-9)
    sol = _refine(y, b0, M0, model, f_scale, loss)
    b, L = _unpack(sol.x, model, dim)
    r = sol.fun
    med = np.median(r)
    sig = 1.4826 * np.median(np.abs(r - med))
    out = np.abs(r - med) > 3 * max(sig, 1e-12)  # outliers: beyond 3 robust σ
    if loss != "linear" and out.any() and (~out).sum() > 3 * len(sol.x):
        # polish: plain least squares on the inliers (the robust fit only chose them)
        sol = _refine(y[~out], b, L @ L.T, model, f_scale, "linear")
        b, L = _unpack(sol.x, model, dim)
        r = np.linalg.norm((y - b) @ L, axis=1) - 1.0
        out = np.abs(r - np.median(r)) > 3 * max(sig, 1e-12)
        return sol.x, b, L @ L.T, r, out, _cov(sol.jac, sol.fun, np.ones(len(sol.fun)))
    # covariance from the inliers (the robust loss already down-weighted the rest)
    w = (~out).astype(float)
    cov = _cov(sol.jac, r, w)
    return sol.x, b, L @ L.T, r, out, cov


def _finish(y, p, b, M, r, out, cov, model, magnitude, cov_info, unobs, dim):
    W0 = _sym_sqrt(M)
    if magnitude is None:
        B = float(np.linalg.det(W0) ** (-1.0 / dim))
        estimated = True
    else:
        B = float(magnitude)
        estimated = False
    W = B * W0
    b_std = np.sqrt(np.maximum(np.diag(cov)[:dim], 0))
    W_std = _w_std(p, cov, model, dim, B)
    cal = (y - b) @ W.T
    return dict(
        offset=b,
        W=W,
        magnitude=B,
        model=model,
        offset_std=b_std,
        W_std=W_std,
        spread_before=norm_spread(y),
        spread_after=norm_spread(cal),
        residual_std=float(np.std(np.linalg.norm(cal, axis=1) - B)),
        n_samples=len(y),
        n_outliers=int(out.sum()),
        spread_inliers=norm_spread(cal[~out]),
        coverage=cov_info,
        magnitude_estimated=estimated,
        unobservable=unobs,
    )


def fit_ellipsoid(
    y: np.ndarray,
    *,
    magnitude: float | None = None,
    loss: str = "soft_l1",
    models: tuple[str, ...] = MODELS,
    max_rel_std: float = 0.01,
    planar_ratio: float = 0.08,
    min_samples: int = 12,
    min_cone_deg: float = 30.0,
) -> EllipsoidFit:
    """Fit y_cal = W (y − b), ‖y_cal‖ = magnitude, to (N, 3) samples; see the module docstring."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != 3:
        raise InputError(f"ellipsoid fit needs (N, 3) samples, got shape {y.shape}")
    y = y[np.isfinite(y).all(axis=1)]
    if len(y) < min_samples:
        raise InputError(f"ellipsoid fit needs at least {min_samples} samples, got {len(y)}")
    cov0 = coverage(y, planar_ratio=planar_ratio)
    extent = float(cov0.principal_std[0] / np.linalg.norm(y, axis=1).mean())
    if extent < 0.05:
        raise NotCalibratableError(
            f"the samples barely change (spread {100 * extent:.1f} % of their norm): the sensor "
            "was not rotated, nothing of the ellipsoid is observable"
        )
    if cov0.principal_std[1] < planar_ratio * cov0.principal_std[0]:
        raise NotCalibratableError(
            "the samples lie along a line (one rotation angle or two attitudes): no ellipse or "
            "ellipsoid is observable — rotate the sensor through more attitudes"
        )
    if cov0.planar:
        return fit_ellipse_2d(
            y, magnitude=magnitude, loss=loss, coverage_info=cov0, max_rel_std=max_rel_std
        )
    try:
        c0, M0 = li_griffiths(y)
    except (InputError, np.linalg.LinAlgError):
        c0 = y.mean(axis=0)
        rad = np.linalg.norm(y - c0, axis=1).mean()
        M0 = np.eye(3) / rad**2
    cov_info = coverage(y, centre=c0, planar_ratio=planar_ratio)
    if cov_info.max_cone_deg < min_cone_deg:
        raise NotCalibratableError(
            f"the sample directions fill a cone of only {cov_info.max_cone_deg:.0f}° about the "
            f"fitted centre (need ≥ {min_cone_deg:.0f}°): offset and scale are not separable"
        )
    dropped: list[str] = []
    last = None
    for model in models:
        p, b, M, r, out, cov = _fit_model(y, c0, M0, model, loss)
        scale = 1.0 / np.sqrt(np.trace(M) / 3)  # ≈ radius in raw units
        b_rel = np.sqrt(np.maximum(np.diag(cov)[:3], 0)) / scale
        cov_b = coverage(y, centre=b, planar_ratio=planar_ratio)
        if cov_b.max_cone_deg < min_cone_deg:
            dropped.append(
                f"{model} model: directions about its centre fill a cone of only "
                f"{cov_b.max_cone_deg:.0f}° (< {min_cone_deg:.0f}°)"
            )
            continue
        res = _finish(y, p, b, M, r, out, cov, model, magnitude, cov_b, list(dropped), 3)
        w_rel = res["W_std"] / max(res["magnitude"], 1e-300) * scale if magnitude else res["W_std"]
        last = res
        ok = np.all(b_rel < max_rel_std) and np.all(np.asarray(w_rel) < max_rel_std)
        if ok:
            return EllipsoidFit(**res)
        bad = []
        if not np.all(b_rel < max_rel_std):
            bad.append("offset " + "".join("xyz"[i] for i in np.flatnonzero(b_rel >= max_rel_std)))
        if not np.all(np.asarray(w_rel) < max_rel_std):
            bad.append(f"{model} W")
        dropped.append(
            f"{model} model: poorly determined {', '.join(bad)} (rel std > {max_rel_std})"
        )
        if any("offset" in x for x in bad):
            break  # a simpler W will not make an undetermined offset observable
    if last is None:
        raise NotCalibratableError("no ellipsoid model is observable: " + "; ".join(dropped))
    last["unobservable"] = dropped
    fit = EllipsoidFit(**last)
    return fit


def _nl_unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    L = np.zeros((3, 3))
    L[np.tril_indices(3)] = p[3:9]
    return p[:3], L, p[9:12], p[12:15]


def _nl_fit(y: np.ndarray, b: np.ndarray, M: np.ndarray, scale: float,
            f_scale: float) -> np.ndarray:
    """Least-squares fit of (b, L, k2, k3) on ‖Lᵀ n(y − b)‖ = 1 from a linear start."""

    def res(p: np.ndarray) -> np.ndarray:
        bb, L, k2, k3 = _nl_unpack(p)
        d = apply_nonlinearity(y - bb, k2, k3, scale)
        return np.linalg.norm(d @ L, axis=1) - 1.0

    p0 = np.concatenate([b, np.linalg.cholesky(M)[np.tril_indices(3)], np.zeros(6)])
    return least_squares(res, p0, loss="soft_l1", f_scale=f_scale, method="trf",
                         x_scale="jac").x


def _nl_spread(y: np.ndarray, p: np.ndarray, scale: float) -> float:
    bb, L, k2, k3 = _nl_unpack(p)
    return norm_spread(apply_nonlinearity(y - bb, k2, k3, scale) @ L)


def with_nonlinearity(fit: EllipsoidFit, y: np.ndarray, *, min_gain: float = 0.03,
                      block_s: int = 500) -> EllipsoidFit:
    """Add a per-axis quadratic + cubic nonlinearity when it generalises; else return ``fit``.

    Beyond the ellipsoid (which only describes a linear sensor), real magnetometers show small
    direction-dependent odd/even-order errors. The extended model is kept only when, fitted on
    alternating blocks of ``block_s`` samples and tested on the other blocks, it lowers the
    held-out norm spread by at least ``min_gain`` (relative) in both folds — so it is chosen for
    the sensor, not for one recording's noise.
    """
    if fit.model != "full" or fit.plane_normal is not None:
        return fit
    y = np.asarray(y, dtype=np.float64)
    y = y[np.isfinite(y).all(axis=1)]
    M = (fit.W / fit.magnitude).T @ (fit.W / fit.magnitude)
    scale = float(1.0 / np.sqrt(np.trace(M) / 3))
    r0 = np.linalg.norm((y - fit.offset) @ (fit.W.T / fit.magnitude), axis=1) - 1.0
    f_scale = max(3.0 * 1.4826 * float(np.median(np.abs(r0 - np.median(r0)))), 1e-9)
    block = (np.arange(len(y)) // block_s) % 2 == 0
    gains = []
    for train in (block, ~block):
        if train.sum() < 200 or (~train).sum() < 200:
            return fit
        try:  # half of the samples may not cover enough directions: the linear fit stays
            lin = fit_ellipsoid(y[train], models=("full",))
        except NotCalibratableError:
            return fit
        if lin.model != "full":
            return fit
        Ml = (lin.W / lin.magnitude).T @ (lin.W / lin.magnitude)
        p = _nl_fit(y[train], lin.offset, Ml, scale, f_scale)
        before = norm_spread(lin.apply(y[~train]))
        after = _nl_spread(y[~train], p, scale)
        gains.append(1.0 - after / before)
    if min(gains) < min_gain:
        return fit
    p = _nl_fit(y, fit.offset, M, scale, f_scale)
    b, L, k2, k3 = _nl_unpack(p)
    W0 = _sym_sqrt(L @ L.T)
    W = fit.magnitude * W0 if not fit.magnitude_estimated else float(
        np.linalg.det(W0) ** (-1.0 / 3)) * W0
    B = fit.magnitude if not fit.magnitude_estimated else float(np.linalg.det(W0) ** (-1 / 3))
    cal = apply_nonlinearity(y - b, k2, k3, scale) @ W.T
    r = np.linalg.norm(cal, axis=1) - B
    med, sig = np.median(r), 1.4826 * np.median(np.abs(r - np.median(r)))
    out = np.abs(r - med) > 3 * max(sig, 1e-12)
    note = (f"per-axis quadratic+cubic nonlinearity kept: held-out spread "
            f"{100 * min(gains):.1f}–{100 * max(gains):.1f} % lower in 2-fold block validation")
    return dataclasses.replace(
        fit, offset=b, W=W, magnitude=B, spread_after=norm_spread(cal),
        residual_std=float(np.std(r)), spread_inliers=norm_spread(cal[~out]),
        n_outliers=int(out.sum()), nonlinear_k2=k2, nonlinear_k3=k3, nonlinear_scale=scale,
        nonlinear_note=note)


def _fitz_ellipse(y2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fitzgibbon's direct ellipse fit; returns (centre, M) with (y−c)ᵀM(y−c) = 1."""
    x, yy = y2.T
    D1 = np.stack([x * x, x * yy, yy * yy], 1)
    D2 = np.stack([x, yy, np.ones_like(x)], 1)
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    T = -np.linalg.solve(S3, S2.T)
    Mm = S1 + S2 @ T
    Mm = np.array([Mm[2] / 2, -Mm[1], Mm[0] / 2])
    _, evec = np.linalg.eig(Mm)
    evec = np.real(evec)
    cond = 4 * evec[0] * evec[2] - evec[1] ** 2
    a1 = evec[:, np.flatnonzero(cond > 0)[0]]
    a, b, c = a1
    d, e, f = T @ a1
    A = np.array([[a, b / 2], [b / 2, c]])
    centre = -np.linalg.solve(A, np.array([d, e]) / 2)
    scale = centre @ A @ centre - f
    return centre, A / scale


def fit_ellipse_2d(
    y: np.ndarray,
    *,
    magnitude: float | None = None,
    loss: str = "soft_l1",
    coverage_info: Coverage | None = None,
    max_rel_std: float = 0.01,
) -> EllipsoidFit:
    """Planar samples: fit the 2-D ellipse in their plane; report out-of-plane terms missing.

    The returned 3-D offset has the in-plane centre and, along the normal, the samples' mean
    (not a calibration: it is listed in ``unobservable``); W is the 2-D W in the plane and the
    identity along the normal. ``magnitude`` is then the in-plane radius (the circle's radius
    is B·cos(elevation) of the field, which the plane alone cannot tell apart from B).
    """
    y = np.asarray(y, dtype=np.float64)
    cov_info = coverage_info or coverage(y)
    mu = y.mean(axis=0)
    E = cov_info.axes[:2]  # in-plane basis (2, 3)
    n = cov_info.axes[2]
    y2 = (y - mu) @ E.T
    c2, M2 = _fitz_ellipse(y2)
    p, b2, M, r, out, cov = _fit_model(y2, c2, M2, "full", loss)
    res = _finish(y2, p, b2, M, r, out, cov, "full", magnitude, cov_info, [], 2)
    W3 = E.T @ res["W"] @ E + np.outer(n, n)
    offset = mu + E.T @ res["offset"]
    ostd = np.sqrt(np.maximum(np.diag(E.T @ np.diag(res["offset_std"] ** 2) @ E), 0))
    wstd = np.abs(E.T) @ res["W_std"] @ np.abs(E)
    z2 = (y2 - res["offset"]) @ res["W"].T
    ang = np.sort(np.arctan2(z2[:, 1], z2[:, 0]))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    arc = float(np.degrees(2 * np.pi - gaps.max()))
    radius_raw = res["magnitude"] * float(np.mean(np.diag(np.linalg.inv(res["W"]))))
    if arc < 90.0 or np.any(res["offset_std"] > max_rel_std * radius_raw):
        raise NotCalibratableError(
            f"planar samples cover an arc of {arc:.0f}° about the fitted centre and leave its "
            "centre undetermined: even the in-plane ellipse is not observable — rotate further"
        )
    cal = (y - offset) @ W3.T
    in_plane = cal - np.outer(cal @ n, n)
    unobs = [
        f"samples span only a plane (normal {np.round(n, 3).tolist()}): offset and scale along "
        "the normal, and the field's elevation, are not observable — rotate the sensor about "
        "other axes too"
    ]
    return EllipsoidFit(
        offset=offset,
        W=W3,
        magnitude=res["magnitude"],
        model="planar",
        offset_std=ostd,
        W_std=wstd,
        spread_before=norm_spread(y @ E.T),
        spread_after=norm_spread(in_plane),
        residual_std=res["residual_std"],
        n_samples=len(y),
        n_outliers=res["n_outliers"],
        spread_inliers=res["spread_inliers"],
        coverage=cov_info,
        magnitude_estimated=res["magnitude_estimated"],
        unobservable=unobs,
        plane_normal=n,
    )
