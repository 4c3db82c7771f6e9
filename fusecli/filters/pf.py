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

Inside the loop the weights are also kept linear, ``wᵢ = exp(log wᵢ)`` with the log-weights
shifted to a maximum of 0 rather than normalised (recomputed only when the log-weights change,
so a resumed run sees the same bits); moments, NIS, ESS and resampling use them divided by
Σw, without further exp calls. Systematic and stratified resampling are one
O(N) merge of the cumulative weights with the sorted points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fusecli.filters.linalg import chol, chol_quad, chol_solve1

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
    """Fill the 1-D array z with standard normal samples (ziggurat; state kept in a register)."""
    st = rng[0]
    for i in range(z.shape[0]):
        st = st + _GOLD
        r = st
        r = (r ^ (r >> np.uint64(30))) * _M1
        r = (r ^ (r >> np.uint64(27))) * _M2
        r = r ^ (r >> np.uint64(31))
        iz = int(r & np.uint64(127))
        hz = float(np.int64(r >> np.uint64(32)) - 2147483648)
        if abs(hz) < _ZK[iz]:
            z[i] = hz * _ZW[iz]
            continue
        # rare slow path (1.2 %): wedge or tail, as _zig_one after this first draw
        rng[0] = st
        x = hz * _ZW[iz]
        if iz == 0:
            while True:
                xx = -math.log(1.0 - uniform(rng)) * (1.0 / _ZR)
                yy = -math.log(1.0 - uniform(rng))
                if yy + yy >= xx * xx:
                    break
            z[i] = _ZR + xx if hz > 0 else -_ZR - xx
        elif _ZF[iz] + uniform(rng) * (_ZF[iz - 1] - _ZF[iz]) < math.exp(-0.5 * x * x):
            z[i] = x
        else:
            z[i] = _zig_one(rng)
        st = rng[0]
    rng[0] = st


@njit(cache=True)
def add_noise_rows(Xf: Array, Lq: Array, Z: Array, X: Array) -> None:
    """``X[i] = Xf[i] + Lq Z[i·n:(i+1)·n]`` for every particle (Lq lower triangular)."""
    npart, n = X.shape
    if n == 3:
        l00, l10, l11, l20, l21, l22 = Lq[0, 0], Lq[1, 0], Lq[1, 1], Lq[2, 0], Lq[2, 1], Lq[2, 2]
        for i in range(npart):
            z0, z1, z2 = Z[3 * i], Z[3 * i + 1], Z[3 * i + 2]
            X[i, 0] = Xf[i, 0] + l00 * z0
            X[i, 1] = Xf[i, 1] + (l10 * z0 + l11 * z1)
            X[i, 2] = Xf[i, 2] + (l20 * z0 + l21 * z1 + l22 * z2)
        return
    for i in range(npart):
        o = i * n
        for a in range(n):
            s = Xf[i, a]
            for b in range(a + 1):
                s += Lq[a, b] * Z[o + b]
            X[i, a] = s


@njit(cache=True)
def loglik_nis(Yh: Array, y: Array, Lr: Array, R: Array, w: Array, lik: Array,
               tmp: Array, W: Array) -> float:
    """``gauss_loglik`` into lik and the returned ``nis_w`` (two states: one fused pass)."""
    npart, m = Yh.shape
    if m != 2:
        gauss_loglik_ws(Yh, y, Lr, lik, W[0, :m], W[1, :m])  # free rows until nis_w
        return nis_w(Yh, w, y, R, W)
    l00, l10, l11 = Lr[0, 0], Lr[1, 0], Lr[1, 1]
    i00 = 1.0 / l00
    i11 = 1.0 / l11
    y0, y1 = y[0], y[1]
    r0, r1 = Yh[0, 0], Yh[0, 1]
    sw = s0 = s1 = s00 = s01 = s11 = 0.0
    for i in range(npart):
        a0 = Yh[i, 0]
        a1 = Yh[i, 1]
        t0 = (y0 - a0) * i00
        t1 = ((y1 - a1) - l10 * t0) * i11
        lik[i] = -0.5 * (t0 * t0 + t1 * t1)
        wi = w[i]
        d0 = a0 - r0
        d1 = a1 - r1
        sw += wi
        w0 = wi * d0
        s0 += w0
        s1 += wi * d1
        s00 += w0 * d0
        s01 += w0 * d1
        s11 += wi * d1 * d1
    inv = 1.0 / sw
    m0, m1 = s0 * inv, s1 * inv
    S00 = s00 * inv - m0 * m0 + R[0, 0]
    S01 = s01 * inv - m0 * m1 + 0.5 * (R[0, 1] + R[1, 0])
    S11 = s11 * inv - m1 * m1 + R[1, 1]
    det = S00 * S11 - S01 * S01
    if not (S00 > 0.0 and det > 0.0):
        return np.nan
    v0 = y0 - (m0 + r0)
    v1 = y1 - (m1 + r1)
    return (S11 * v0 * v0 - 2.0 * S01 * v0 * v1 + S00 * v1 * v1) / det


@njit(cache=True)
def exp_weights(logw: Array, w: Array) -> None:
    """``w = exp(logw)`` (the linear weights the loop keeps next to the log-weights)."""
    for i in range(logw.shape[0]):
        w[i] = math.exp(logw[i])


@njit(cache=True)
def reweight_w(logw: Array, lik: Array, w: Array) -> float:
    """``log w += lik`` shifted to a maximum of 0, ``w = exp(log w)``; returns the ESS.

    The weights are left unnormalised (Σw ≥ 1, no underflow of the best particle): every
    user divides by Σw, so one exp per particle suffices and a resumed run, which recomputes
    ``w = exp(log w)``, sees the same bits.
    """
    npart = logw.shape[0]
    mx = -np.inf
    for i in range(npart):
        v = logw[i] + lik[i]
        logw[i] = v
        mx = max(mx, v)
    s = 0.0
    s2 = 0.0
    for i in range(npart):
        v = logw[i] - mx
        logw[i] = v
        wi = math.exp(v)
        w[i] = wi
        s += wi
        s2 += wi * wi
    return s * s / s2


@njit(cache=True)
def _moments3(X: Array, w: Array, xm: Array, Pm: Array) -> None:
    """``moments_w`` for three states with scalar accumulators."""
    r0, r1, r2 = X[0, 0], X[0, 1], X[0, 2]
    sw = s0 = s1 = s2 = s00 = s01 = s02 = s11 = s12 = s22 = 0.0
    for i in range(X.shape[0]):
        wi = w[i]
        d0 = X[i, 0] - r0
        d1 = X[i, 1] - r1
        d2 = X[i, 2] - r2
        sw += wi
        w0 = wi * d0
        w1 = wi * d1
        s0 += w0
        s1 += w1
        s2 += wi * d2
        s00 += w0 * d0
        s01 += w0 * d1
        s02 += w0 * d2
        s11 += w1 * d1
        s12 += w1 * d2
        s22 += wi * d2 * d2
    inv = 1.0 / sw
    m0, m1, m2 = s0 * inv, s1 * inv, s2 * inv
    Pm[0, 0] = s00 * inv - m0 * m0
    Pm[0, 1] = Pm[1, 0] = s01 * inv - m0 * m1
    Pm[0, 2] = Pm[2, 0] = s02 * inv - m0 * m2
    Pm[1, 1] = s11 * inv - m1 * m1
    Pm[1, 2] = Pm[2, 1] = s12 * inv - m1 * m2
    Pm[2, 2] = s22 * inv - m2 * m2
    xm[0] = m0 + r0
    xm[1] = m1 + r1
    xm[2] = m2 + r2


@njit(cache=True)
def ensemble_update(X: Array, w: Array, Yh: Array, y: Array, Lr: Array, R: Array, lam: float,
                    Z: Array, W: Array) -> bool:
    """Assimilate y by a stochastic ensemble Kalman step on the particles (weights kept).

    For a measurement so far in the tail that importance weights would be degenerate (gate
    timeout): the cloud and its predicted measurements are spread about their weighted means
    by √λ (covariance inflation, λ from covariance matching), then every particle moves by
    ``K (y + L_R z_i − ŷ_i)`` with ``K = P_xy (P_yy + R)⁻¹`` from the weighted cloud and
    standard normals z (perturbed observations: the moved cloud has the posterior spread).
    Z: ≥ npart·m normals; W: work, ≥ n + 2m + 2 rows of ≥ max(n, m) columns. False (nothing
    applied) when ``P_yy + R`` is not positive definite.
    """
    npart, n = X.shape
    m = Yh.shape[1]
    Pxy = W[0:n, 0:m]
    S = W[n:n + m, 0:m]
    L = W[n + m:n + 2 * m, 0:m]
    xb = W[n + 2 * m, 0:n]
    r = W[n + 2 * m + 1, 0:m]
    sw = 0.0
    for j in range(n):
        xb[j] = 0.0
    for a in range(m):
        r[a] = 0.0
    for i in range(npart):
        sw += w[i]
        for j in range(n):
            xb[j] += w[i] * X[i, j]
        for a in range(m):
            r[a] += w[i] * Yh[i, a]
    c = math.sqrt(lam)
    for i in range(npart):
        for j in range(n):
            X[i, j] = xb[j] / sw + c * (X[i, j] - xb[j] / sw)
        for a in range(m):
            Yh[i, a] = r[a] / sw + c * (Yh[i, a] - r[a] / sw)
    for j in range(n):
        xb[j] /= sw
    for a in range(m):
        r[a] /= sw
    for j in range(n):
        for a in range(m):
            Pxy[j, a] = 0.0
    for a in range(m):
        for b in range(m):
            S[a, b] = R[a, b]
    for i in range(npart):
        wi = w[i] / sw
        for a in range(m):
            da = Yh[i, a] - r[a]
            for j in range(n):
                Pxy[j, a] += wi * (X[i, j] - xb[j]) * da
            for b in range(m):
                S[a, b] += wi * da * (Yh[i, b] - r[b])
    if not chol(S, L):
        return False
    for i in range(npart):
        for a in range(m):
            e = 0.0
            for b in range(a + 1):
                e += Lr[a, b] * Z[i * m + b]
            r[a] = y[a] + e - Yh[i, a]
        chol_solve1(L, r)
        for j in range(n):
            d = 0.0
            for a in range(m):
                d += Pxy[j, a] * r[a]
            X[i, j] += d
    return True


@njit(cache=True)
def moments_w(X: Array, w: Array, xm: Array, Pm: Array) -> None:
    """Weighted mean and covariance in one pass (deviations from the first particle)."""
    npart, n = X.shape
    if n == 3:
        _moments3(X, w, xm, Pm)
        return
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
    sw = 0.0
    for i in range(npart):
        sw += w[i]
    for i in range(npart):
        wi = w[i] / sw
        for a in range(m):
            yb[a] += wi * Yh[i, a]
    for i in range(npart):
        wi = w[i] / sw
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
        normalize_logw(logw)
        resample(method, logw, rng, idx, cdf)
        return
    s = 0.0
    for i in range(npart):
        s += w[i]
        cdf[i] = s
    u0 = uniform(rng) if method == 0 else 0.0
    i = 0
    scale = s / npart
    for j in range(npart):
        pt = (j + (u0 if method == 0 else uniform(rng))) * scale
        while i < npart - 1 and cdf[i] <= pt:
            i += 1
        idx[j] = i


@njit(cache=True)
def take_w(X: Array, idx: Array, Xb: Array, logw: Array, w: Array) -> None:
    """``take`` and the matching linear weights."""
    npart, n = X.shape
    for i in range(npart):
        k = idx[i]
        for a in range(n):
            Xb[i, a] = X[k, a]
    xf = X.reshape(npart * n)
    bf = Xb.reshape(npart * n)
    for i in range(npart * n):
        xf[i] = bf[i]
    lw = -math.log(npart)
    ew = math.exp(lw)  # = exp(logw[i]) bit for bit, as a resumed run computes it
    for i in range(npart):
        logw[i] = lw
        w[i] = ew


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
    m = Yh.shape[1]
    gauss_loglik_ws(Yh, y, Lr, out, np.empty(m), np.empty(m))


@njit(cache=True)
def gauss_loglik_ws(Yh: Array, y: Array, Lr: Array, out: Array, v: Array, t: Array) -> None:
    """``gauss_loglik`` with work vectors v, t (≥ m each): no allocation."""
    npart, m = Yh.shape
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
