"""Gyro bias, bias tracks, rest noise levels and Allan deviation.

* **Bias from rests.** During a rest the gyro reads b_g + e_k, so the mean of the n rest samples
  estimates b_g with standard error σ/√n (white noise; coloured noise makes this optimistic —
  the Allan deviation at τ = rest length is the honest figure, reported beside it).
* **Bias track.** With several rests the bias is known at each rest's mid-time; between rests it
  is interpolated linearly, outside it is held. Removing a constant bias error δ from a
  dead-reckoning chain turns position error growth from ∝ δ t³ (bias → angle ∝ t → tilt-coupled
  gravity leaks into acceleration ∝ t → position ∝ t³) into one bounded by the interpolation
  residual, i.e. the lecture's "cubic to linear" claim.
* **Accelerometer bias** is not separable from attitude with one rest: a rest only gives
  R(q)ᵀg + b_a. With rests in several attitudes, the rest means lie on a sphere of radius g
  around b_a (an ellipsoid with scale errors): see ``ellipsoid.fit_ellipsoid``.
* **Allan deviation** (overlapping estimator, by cumulative sums): σ²(τ) =
  ⟨(Ω̄_{k+m} − Ω̄_k)²⟩/2 at cluster sizes m on a log grid. From its slopes (IEEE 952): the white
  noise density N (slope −½, read at τ = 1 s; rad/s/√Hz = angle random walk), the bias
  instability B = min σ / √(2 ln 2 / π) (flat part), the rate random walk K (slope +½, read at
  τ = 3 s) where the log is long enough to show it. A config uses N as ``noise_density``
  (per-sample σ = N √f_s) and K as ``bias_random_walk``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusecli.calibration.standstill import in_intervals
from fusecli.errors import InputError


@dataclass(frozen=True)
class BiasEstimate:
    """A per-axis bias with its standard error, noise σ and the number of samples used."""

    bias: np.ndarray
    std: np.ndarray
    noise_std: np.ndarray
    n: int


@dataclass(frozen=True)
class BiasTrack:
    """Bias known at knot times (rest mid-times): linear in between, held outside."""

    t_ns: np.ndarray
    bias: np.ndarray
    std: np.ndarray

    def at(self, t_ns: np.ndarray) -> np.ndarray:
        """Bias at the given stamps, shape (N, 3)."""
        t = np.asarray(t_ns, dtype=np.float64)
        k = np.asarray(self.t_ns, dtype=np.float64)
        return np.stack([np.interp(t, k, self.bias[:, j]) for j in range(self.bias.shape[1])], 1)


def rest_statistics(
    t_ns: np.ndarray, values: np.ndarray, intervals_ns: np.ndarray
) -> list[BiasEstimate]:
    """Mean, standard error and noise σ of the samples inside each rest interval."""
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values, dtype=np.float64)
    out = []
    for t0, t1 in np.asarray(intervals_ns, dtype=np.int64).reshape(-1, 2):
        i0, i1 = np.searchsorted(t, [t0, t1 + 1])
        seg = v[i0:i1]
        n = len(seg)
        if n < 2:
            continue
        sd = seg.std(axis=0, ddof=1)
        out.append(BiasEstimate(seg.mean(axis=0), sd / np.sqrt(n), sd, n))
    return out


def gyro_bias(t_ns: np.ndarray, gyr: np.ndarray, intervals_ns: np.ndarray) -> BiasEstimate:
    """Gyro bias pooled over all rest intervals (each rest's own mean removed for the σ)."""
    stats = rest_statistics(t_ns, gyr, intervals_ns)
    if not stats:
        raise InputError("no rest interval with samples: the gyro bias cannot be estimated")
    n = np.array([s.n for s in stats], dtype=np.float64)
    means = np.stack([s.bias for s in stats])
    var = np.stack([s.noise_std**2 for s in stats])
    pooled = np.sqrt(((n - 1)[:, None] * var).sum(0) / (n - 1).sum())
    bias = (n[:, None] * means).sum(0) / n.sum()
    return BiasEstimate(bias, pooled / np.sqrt(n.sum()), pooled, int(n.sum()))


def gyro_bias_track(t_ns: np.ndarray, gyr: np.ndarray, intervals_ns: np.ndarray) -> BiasTrack:
    """Bias track: one knot per rest (its mid-time and mean), interpolated linearly between."""
    iv = np.asarray(intervals_ns, dtype=np.int64).reshape(-1, 2)
    stats = rest_statistics(t_ns, gyr, iv)
    if not stats:
        raise InputError("no rest interval with samples: no gyro bias track")
    keep = [
        i
        for i, (a, b) in enumerate(iv)
        if np.searchsorted(t_ns, b + 1) - np.searchsorted(t_ns, a) >= 2
    ]
    mids = (iv[keep, 0] + iv[keep, 1]) // 2
    return BiasTrack(mids, np.stack([s.bias for s in stats]), np.stack([s.std for s in stats]))


def rest_noise_std(values: np.ndarray, t_ns: np.ndarray, intervals_ns: np.ndarray) -> np.ndarray:
    """Per-axis noise σ at rest, pooled over intervals (each interval's mean removed)."""
    mask = in_intervals(t_ns, intervals_ns)
    if mask.sum() < 3:
        raise InputError("fewer than 3 rest samples: no noise estimate")
    return gyro_bias(t_ns, values, intervals_ns).noise_std


def allan_deviation(
    x: np.ndarray, fs: float, *, n_taus: int = 60, max_frac: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of rate samples x (N,) or (N,k) at rate fs.

    Returns (tau (M,), adev (M,k), number of difference terms (M,)). Cluster sizes are log-spaced
    from 1 sample to ``max_frac`` of the log (so each point averages ≥ ~9 independent clusters).
    """
    v = np.asarray(x, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    n = v.shape[0]
    if n < 30:
        raise InputError(f"Allan deviation needs a long static log; got {n} samples")
    m_max = max(1, int(n * max_frac))
    ms = np.unique(np.round(np.logspace(0, np.log10(m_max), n_taus)).astype(np.int64))
    c = np.concatenate((np.zeros((1, v.shape[1])), np.cumsum(v - v.mean(0), axis=0)))
    adev = np.empty((len(ms), v.shape[1]))
    terms = np.empty(len(ms), dtype=np.int64)
    for i, m in enumerate(ms):  # one vectorised pass per cluster size (≤ n_taus iterations)
        s = c[m:] - c[:-m]  # sums of m consecutive samples
        d = s[m:] - s[:-m]  # difference of adjacent cluster sums
        adev[i] = np.sqrt(0.5 * np.mean(d * d, axis=0)) / m
        terms[i] = d.shape[0]
    return ms / fs, adev, terms


@dataclass(frozen=True)
class AllanParameters:
    """Noise parameters read off an Allan deviation curve (per axis)."""

    noise_density: np.ndarray  # N: unit/√Hz (rad/s/√Hz = rad/√s: angle random walk)
    bias_instability: np.ndarray  # B: unit (flat part / 0.664)
    bias_instability_tau: np.ndarray  # τ at the minimum, s
    rate_random_walk: np.ndarray  # K: unit·√Hz; NaN when the log is too short to show it
    fs: float

    def noise_std(self) -> np.ndarray:
        """Per-sample white-noise σ at the log's rate: N √fs."""
        return self.noise_density * np.sqrt(self.fs)


def _slope_line(tau: np.ndarray, ad: np.ndarray, slope: float, at: float, sel: np.ndarray) -> float:
    """Fit log ad = slope·log τ + c on sel, return the line's value at τ = at."""
    if sel.sum() == 0:
        return float("nan")
    c = np.median(np.log(ad[sel]) - slope * np.log(tau[sel]))
    return float(np.exp(c + slope * np.log(at)))


def allan_parameters(tau: np.ndarray, adev: np.ndarray, fs: float) -> AllanParameters:
    """Read N (slope −½ at τ=1), B (minimum / 0.664) and K (slope +½ at τ=3) off the curve."""
    ad = adev if adev.ndim == 2 else adev[:, None]
    lt = np.log(tau)
    n_ax = ad.shape[1]
    N, B, Bt, K = (np.full(n_ax, np.nan) for _ in range(4))
    for j in range(n_ax):
        la = np.log(ad[:, j])
        slope = np.gradient(la, lt)
        imin = int(np.argmin(ad[:, j]))
        before = np.arange(len(tau)) <= imin
        white = before & (np.abs(slope + 0.5) < 0.15)
        if not white.any():
            white = np.arange(len(tau)) < max(3, imin // 2)
        N[j] = _slope_line(tau, ad[:, j], -0.5, 1.0, white)
        B[j] = ad[imin, j] / np.sqrt(2 * np.log(2) / np.pi)
        Bt[j] = tau[imin]
        rrw = (np.arange(len(tau)) > imin) & (np.abs(slope - 0.5) < 0.15)
        K[j] = _slope_line(tau, ad[:, j], 0.5, 3.0, rrw) if rrw.sum() >= 2 else np.nan
    return AllanParameters(N, B, Bt, K, fs)
