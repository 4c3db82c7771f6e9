"""Sequential importance resampling (SIR) particle filter steps, seeded and reproducible.

Particles ``Xᵢ`` (N, n) with log-weights. Time update (bootstrap proposal):
``Xᵢ⁺ = f(Xᵢ, u, 0, T) + vᵢ``, ``vᵢ ~ N(0, Q̄)`` with the model's discrete process noise Q̄
linearised at the weighted mean (so the PF, EKF and UKF use the same noise). Measurement
update: ``log wᵢ += −½ (y − h(Xᵢ))ᵀ R⁻¹ (y − h(Xᵢ))``, normalised; effective sample size
``ESS = 1/Σwᵢ²``; resampling when ESS < threshold·N by one of

* systematic (0): one uniform u, points (k + u)/N;   * stratified (1): (k + u_k)/N;
* residual (2): ⌊N wᵢ⌋ copies, the rest multinomial on the residual weights;
* multinomial (3): N independent uniforms (sorted).

NIS of a particle update uses the predicted measurement moments
``ȳ = Σ wᵢ h(Xᵢ)``, ``S = Σ wᵢ (h(Xᵢ) − ȳ)(h(Xᵢ) − ȳ)ᵀ + R``. Random numbers come from a
SplitMix64 generator whose state (one uint64) is part of the filter state, so a run can be
saved and resumed bit-identically; Gaussians by Box–Muller.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fusecli.filters.linalg import chol, chol_quad

Array = np.ndarray

RESAMPLING = {"systematic": 0, "stratified": 1, "residual": 2, "multinomial": 3}

_GOLD = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def next_u64(rng: Array) -> np.uint64:
    """SplitMix64 step on the state ``rng[0]``."""
    rng[0] = rng[0] + _GOLD
    z = rng[0]
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def uniform(rng: Array) -> float:
    """Uniform in [0, 1) with 53 random bits."""
    return float(next_u64(rng) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def randn(rng: Array, z: Array) -> None:
    """Fill z with standard normal samples (Box–Muller, pairs)."""
    n = z.shape[0]
    i = 0
    while i < n:
        u1 = 1.0 - uniform(rng)
        u2 = uniform(rng)
        r = math.sqrt(-2.0 * math.log(u1))
        z[i] = r * math.cos(2.0 * math.pi * u2)
        if i + 1 < n:
            z[i + 1] = r * math.sin(2.0 * math.pi * u2)
        i += 2


@njit(cache=True)
def chol_psd(Q: Array, L: Array) -> None:
    """Cholesky factor of a positive semi-definite Q (zero pivots give zero columns)."""
    n = Q.shape[0]
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(Q[i, i]))
    tol = 1e-14 * scale
    for j in range(n):
        for i in range(n):
            L[i, j] = 0.0
    for j in range(n):
        s = Q[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= tol:
            continue
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = Q[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d


@njit(cache=True)
def gauss_loglik(Yh: Array, y: Array, Lr: Array, out: Array, tmp: Array) -> None:
    """``out[i] = −½ (y − Yh[i])ᵀ R⁻¹ (y − Yh[i])`` with ``R = Lr Lrᵀ``."""
    npart, m = Yh.shape
    v = np.empty(m)
    t = np.empty(m)
    for i in range(npart):
        for a in range(m):
            v[a] = y[a] - Yh[i, a]
        out[i] = -0.5 * chol_quad(Lr, v, t)


@njit(cache=True)
def normalize_logw(logw: Array) -> None:
    """Shift log-weights so that Σ exp(logw) = 1."""
    mx = -np.inf
    for v in logw:
        mx = max(mx, v)
    s = 0.0
    for v in logw:
        s += math.exp(v - mx)
    c = mx + math.log(s)
    for i in range(logw.shape[0]):
        logw[i] -= c


@njit(cache=True)
def ess(logw: Array) -> float:
    """Effective sample size ``1/Σ wᵢ²`` of normalised log-weights."""
    s = 0.0
    for v in logw:
        w = math.exp(v)
        s += w * w
    return 1.0 / s


@njit(cache=True)
def moments(X: Array, logw: Array, xm: Array, Pm: Array) -> None:
    """Weighted mean and covariance of the particles."""
    npart, n = X.shape
    for a in range(n):
        xm[a] = 0.0
        for b in range(n):
            Pm[a, b] = 0.0
    for i in range(npart):
        w = math.exp(logw[i])
        for a in range(n):
            xm[a] += w * X[i, a]
    for i in range(npart):
        w = math.exp(logw[i])
        for a in range(n):
            da = X[i, a] - xm[a]
            for b in range(a, n):
                Pm[a, b] += w * da * (X[i, b] - xm[b])
    for a in range(n):
        for b in range(a + 1, n):
            Pm[b, a] = Pm[a, b]


@njit(cache=True)
def nis(Yh: Array, logw: Array, y: Array, R: Array) -> float:
    """NIS of y against the weighted predicted-measurement moments plus R."""
    npart, m = Yh.shape
    yb = np.zeros(m)
    for i in range(npart):
        w = math.exp(logw[i])
        for a in range(m):
            yb[a] += w * Yh[i, a]
    S = R.copy()
    for i in range(npart):
        w = math.exp(logw[i])
        for a in range(m):
            da = Yh[i, a] - yb[a]
            for b in range(m):
                S[a, b] += w * da * (Yh[i, b] - yb[b])
    L = np.zeros((m, m))
    if not chol(S, L):
        return np.nan
    v = y - yb
    return chol_quad(L, v, np.empty(m))


@njit(cache=True)
def _search(cdf: Array, points: Array, idx: Array, start: int) -> None:
    """idx[start + k] = first i with cdf[i] > points[k] (points sorted)."""
    i = 0
    n = cdf.shape[0]
    for k in range(points.shape[0]):
        while i < n - 1 and cdf[i] <= points[k]:
            i += 1
        idx[start + k] = i


@njit(cache=True)
def resample(method: int, logw: Array, rng: Array, idx: Array, cdf: Array) -> None:
    """Indices of the resampled particles into idx (cdf: work array of length N)."""
    npart = logw.shape[0]
    if method == 2:
        # residual: deterministic copies, then multinomial on the remainder
        k = 0
        res = np.empty(npart)
        rsum = 0.0
        for i in range(npart):
            nw = npart * math.exp(logw[i])
            c = int(nw)
            for _ in range(c):
                idx[k] = i
                k += 1
            res[i] = nw - c
            rsum += res[i]
        rest = npart - k
        if rest > 0:
            s = 0.0
            for i in range(npart):
                s += res[i] / rsum
                cdf[i] = s
            pts = np.empty(rest)
            for j in range(rest):
                pts[j] = uniform(rng)
            pts.sort()
            _search(cdf, pts, idx, k)
        return
    s = 0.0
    for i in range(npart):
        s += math.exp(logw[i])
        cdf[i] = s
    pts = np.empty(npart)
    if method == 0:
        u0 = uniform(rng)
        for j in range(npart):
            pts[j] = (j + u0) / npart
    elif method == 1:
        for j in range(npart):
            pts[j] = (j + uniform(rng)) / npart
    else:
        for j in range(npart):
            pts[j] = uniform(rng)
        pts.sort()
    _search(cdf, pts, idx, 0)


@njit(cache=True)
def add_noise(xi: Array, Lq: Array, z: Array, out: Array) -> None:
    """``out = xi + Lq z`` (Lq lower triangular)."""
    n = xi.shape[0]
    for a in range(n):
        s = xi[a]
        for b in range(a + 1):
            s += Lq[a, b] * z[b]
        out[a] = s


@njit(cache=True)
def reweight(logw: Array, lik: Array) -> float:
    """``log w += log-likelihood``, normalise; returns the ESS."""
    for i in range(logw.shape[0]):
        logw[i] += lik[i]
    normalize_logw(logw)
    return ess(logw)


@njit(cache=True)
def take(X: Array, idx: Array, Xb: Array, logw: Array) -> None:
    """``X ← X[idx]`` and equal weights."""
    npart = X.shape[0]
    for i in range(npart):
        for a in range(X.shape[1]):
            Xb[i, a] = X[idx[i], a]
    for i in range(npart):
        for a in range(X.shape[1]):
            X[i, a] = Xb[i, a]
    for i in range(npart):
        logw[i] = -math.log(npart)
