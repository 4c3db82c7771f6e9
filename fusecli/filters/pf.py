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
saved and resumed bit-identically; Gaussians by Box–Muller (``randn``) or, in the compiled
loop, by the Marsaglia–Tsang ziggurat (``randn_zig``: one 64-bit draw per sample in 98.8 % of
cases, no transcendental function), drawn for the whole particle set at once.

Inside the loop the normalised weights are also kept linear, ``wᵢ = exp(log wᵢ)`` (recomputed
only when the log-weights change, so a resumed run sees the same bits); moments, NIS and
resampling use them without further exp calls. Systematic and stratified resampling are one
O(N) merge of the cumulative weights with the sorted points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fusecli.filters.linalg import chol, chol_quad

Array = np.ndarray

RESAMPLING = {"systematic": 0, "stratified": 1, "residual": 2, "multinomial": 3}

_GOLD = np.uint64(0x9E3779B97F4A7C15)


def _zig_tables() -> tuple[Array, Array, Array]:
    """Ziggurat tables (128 layers; Marsaglia & Tsang 2000) on a 2³¹ integer scale."""
    m1 = 2147483648.0
    dn = tn = 3.442619855899
    vn = 9.91256303526217e-3
    kn = np.zeros(128)
    wn = np.zeros(128)
    fn = np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0] = (dn / q) * m1
    kn[1] = 0.0
    wn[0] = q / m1
    wn[127] = dn / m1
    fn[0] = 1.0
    fn[127] = math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = (dn / tn) * m1
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


_ZK, _ZW, _ZF = _zig_tables()
_ZR = 3.442619855899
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
def _zig_one(rng: Array) -> float:
    """One standard normal by the ziggurat (layer from the low 7 bits, value from the top 32)."""
    while True:
        r = next_u64(rng)
        iz = int(r & np.uint64(127))
        hz = float(np.int64(r >> np.uint64(32)) - 2147483648)
        if abs(hz) < _ZK[iz]:
            return hz * _ZW[iz]
        x = hz * _ZW[iz]
        if iz == 0:
            while True:
                xx = -math.log(1.0 - uniform(rng)) * (1.0 / _ZR)
                yy = -math.log(1.0 - uniform(rng))
                if yy + yy >= xx * xx:
                    break
            return _ZR + xx if hz > 0 else -_ZR - xx
        if _ZF[iz] + uniform(rng) * (_ZF[iz - 1] - _ZF[iz]) < math.exp(-0.5 * x * x):
            return x


@njit(cache=True)
def randn_zig(rng: Array, z: Array) -> None:
    """Fill the 1-D array z with standard normal samples (ziggurat)."""
    for i in range(z.shape[0]):
        z[i] = _zig_one(rng)


@njit(cache=True)
def exp_weights(logw: Array, w: Array) -> None:
    """``w = exp(logw)`` (the linear weights the loop keeps next to the log-weights)."""
    for i in range(logw.shape[0]):
        w[i] = math.exp(logw[i])


@njit(cache=True)
def reweight_w(logw: Array, lik: Array, w: Array) -> float:
    """``log w += lik``, normalise, refresh the linear weights; returns the ESS."""
    npart = logw.shape[0]
    mx = -np.inf
    for i in range(npart):
        v = logw[i] + lik[i]
        logw[i] = v
        mx = max(mx, v)
    s = 0.0
    for i in range(npart):
        s += math.exp(logw[i] - mx)
    c = mx + math.log(s)
    s2 = 0.0
    for i in range(npart):
        v = logw[i] - c
        logw[i] = v
        wi = math.exp(v)
        w[i] = wi
        s2 += wi * wi
    return 1.0 / s2


@njit(cache=True)
def moments_w(X: Array, w: Array, xm: Array, Pm: Array) -> None:
    """Weighted mean and covariance in one pass (deviations from the first particle)."""
    npart, n = X.shape
    for a in range(n):
        xm[a] = 0.0
        for b in range(n):
            Pm[a, b] = 0.0
    sw = 0.0
    for i in range(npart):
        wi = w[i]
        sw += wi
        for a in range(n):
            da = X[i, a] - X[0, a]
            xm[a] += wi * da
            wda = wi * da
            for b in range(a, n):
                Pm[a, b] += wda * (X[i, b] - X[0, b])
    inv = 1.0 / sw
    for a in range(n):
        xm[a] *= inv
    for a in range(n):
        for b in range(a, n):
            v = Pm[a, b] * inv - xm[a] * xm[b]
            Pm[a, b] = v
            Pm[b, a] = v
    for a in range(n):
        xm[a] += X[0, a]


@njit(cache=True)
def nis_w(Yh: Array, w: Array, y: Array, R: Array, W: Array) -> float:
    """``nis`` with linear weights and a work array W (≥ 2m + 3 rows, ≥ m columns)."""
    npart, m = Yh.shape
    S = W[0:m, 0:m]
    L = W[m:2 * m, 0:m]
    yb = W[2 * m, 0:m]
    v = W[2 * m + 1, 0:m]
    t = W[2 * m + 2, 0:m]
    for a in range(m):
        yb[a] = 0.0
        for b in range(m):
            S[a, b] = R[a, b]
    for i in range(npart):
        wi = w[i]
        for a in range(m):
            yb[a] += wi * Yh[i, a]
    for i in range(npart):
        wi = w[i]
        for a in range(m):
            da = wi * (Yh[i, a] - yb[a])
            for b in range(m):
                S[a, b] += da * (Yh[i, b] - yb[b])
    if not chol(S, L):
        return np.nan
    for a in range(m):
        v[a] = y[a] - yb[a]
    return chol_quad(L, v, t)


@njit(cache=True)
def resample_w(method: int, logw: Array, w: Array, rng: Array, idx: Array,
               cdf: Array) -> None:
    """``resample`` from the linear weights: systematic / stratified as one O(N) merge."""
    npart = w.shape[0]
    if method > 1:
        resample(method, logw, rng, idx, cdf)
        return
    s = 0.0
    for i in range(npart):
        s += w[i]
        cdf[i] = s
    u0 = uniform(rng) if method == 0 else 0.0
    i = 0
    for j in range(npart):
        pt = (j + (u0 if method == 0 else uniform(rng))) / npart
        while i < npart - 1 and cdf[i] <= pt:
            i += 1
        idx[j] = i


@njit(cache=True)
def take_w(X: Array, idx: Array, Xb: Array, logw: Array, w: Array) -> None:
    """``take`` and the matching linear weights."""
    take(X, idx, Xb, logw)
    exp_weights(logw, w)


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
