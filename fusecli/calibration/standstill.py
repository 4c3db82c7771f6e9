"""Stand-still detection as a χ² hypothesis test over a sliding time window.

Hypothesis H0 ("at rest") for every window of duration ``window_s`` centred on a gyro stamp:

* gyroscope   y_k = b_g + e_k,   e_k ~ N(0, diag σ_g²),  b_g known to within σ_b (bias tolerance);
* accelerometer y_k = a + e_k,  e_k ~ N(0, diag σ_a²),  a constant with ‖a‖ = g_ref to within
  ``acc_norm_tol`` (unknown attitude, small scale/bias errors).

The generalised likelihood-ratio statistic (the constant gravity vector estimated by the window
mean) is the sum of four independent χ² terms::

    T = Σ_k ‖(y_g,k − ȳ_g)/σ_g‖²                        3(n_g − 1) dof   gyro energy (variation)
      + Σ_axes (ȳ_g − b_g)² / (σ_g²/n_g + σ_b²)          3 dof           gyro energy (mean)
      + Σ_k ‖(y_a,k − ȳ_a)/σ_a‖²                        3(n_a − 1) dof   acc deviation from const
      + (‖ȳ_a‖ − g_ref)² / (σ̄_a²/n_a + tol²)            1 dof           ‖y_acc‖ ≈ g

so under H0, T ~ χ²(ν) with ν = 3 n_g + 3 n_a − 2 (one sensor only: drop its terms). A window is
declared at rest when T ≤ χ²_ν⁻¹(1 − P_fa), with ``P_fa`` the per-window false-alarm rate;
rests separated by at most ``max_gap_s`` (default: one window, the footprint of a single
glitch sample) are merged, then runs shorter than ``min_duration_s`` are discarded. Windows
are defined in time, not in samples (``searchsorted`` on the stamps), so jittery or bursty
stamps and rates from ~10 Hz to ~1 kHz give the same test; all window sums come from
cumulative sums (O(N), no Python loop).

Noise variances σ_g², σ_a², the bias b_g and g_ref come from the caller (config or calibration
file) or, when not given, from the quietest part of the log: the per-window variance over
``quiet_window_s`` windows is scored, and all windows within a factor 1.5 of the quietest
are pooled (pooling instead of taking the minimum avoids the downward bias of a minimum).

For a foot-mounted IMU the foot rolls during stance: pass σ's that describe the tolerated
micro-motion rather than the sensor's white noise (the test is the same, the "noise" is larger).
Reported interval bounds are the first and last window centre that passed the test.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.special import chdtri  # χ² isf; scipy.stats would cost ~0.7 s of import

from fusecli.errors import InputError

ArrayPair = tuple[np.ndarray, np.ndarray]
G0 = 9.80665


@dataclass(frozen=True)
class RestNoise:
    """Noise levels at rest: per-axis σ (gyro rad/s, acc m/s²), gyro bias, local gravity norm."""

    sigma_gyr: np.ndarray | None = None
    sigma_acc: np.ndarray | None = None
    gyro_bias: np.ndarray | None = None
    g_ref: float | None = None
    source: str = "given"


@dataclass
class StandstillResult:
    """Outcome of the detector: per-stamp statistic and flags, rest intervals, the noise used."""

    t_ns: np.ndarray
    statistic: np.ndarray
    threshold: np.ndarray
    flags: np.ndarray
    intervals_ns: np.ndarray
    noise: RestNoise
    params: dict[str, float] = field(default_factory=dict)

    @property
    def normalised_statistic(self) -> np.ndarray:
        """T divided by its threshold: ≤ 1 means at rest (handy for plotting)."""
        return self.statistic / self.threshold

    @property
    def intervals_s(self) -> np.ndarray:
        """Rest intervals as float seconds, shape (M, 2)."""
        return self.intervals_ns.astype(np.float64) * 1e-9

    def mask(self, t_ns: np.ndarray) -> np.ndarray:
        """Boolean mask of the given stamps (any stream) that fall inside a rest interval."""
        return in_intervals(t_ns, self.intervals_ns)


def in_intervals(t_ns: np.ndarray, intervals_ns: np.ndarray) -> np.ndarray:
    """True for stamps inside any closed interval [start, end] (intervals sorted, disjoint)."""
    t = np.asarray(t_ns, dtype=np.int64)
    iv = np.asarray(intervals_ns, dtype=np.int64).reshape(-1, 2)
    if iv.shape[0] == 0:
        return np.zeros(t.shape, dtype=bool)
    k = np.searchsorted(iv[:, 0], t, side="right") - 1
    ok = k >= 0
    out = np.zeros(t.shape, dtype=bool)
    out[ok] = t[ok] <= iv[k[ok], 1]
    return out


def intersect_intervals(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection of two sorted lists of disjoint closed intervals, shape (M, 2)."""
    a = np.asarray(a, dtype=np.int64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.int64).reshape(-1, 2)
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i, 0], b[j, 0]), min(a[i, 1], b[j, 1])
        if lo <= hi:
            out.append((lo, hi))
        if a[i, 1] < b[j, 1]:
            i += 1
        else:
            j += 1
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def still_wheel_intervals(t_ns: np.ndarray, wheels: np.ndarray,
                          max_rate: float = 0.05) -> np.ndarray:
    """Intervals where every wheel turns slower than ``max_rate`` rad/s (the vehicle stands)."""
    still = np.all(np.abs(np.asarray(wheels)) < max_rate, axis=1)
    r = runs(still)
    t = np.asarray(t_ns, dtype=np.int64)
    return np.stack([t[r[:, 0]], t[r[:, 1]]], axis=1) if len(r) else np.zeros((0, 2), np.int64)


def restrict_to_still_wheels(res: StandstillResult, t_wheels_ns: np.ndarray,
                             wheels: np.ndarray, min_duration_s: float = 0.5,
                             max_rate: float = 0.05) -> StandstillResult:
    """Keep only the rests during which the wheels stand still too.

    An IMU alone cannot tell a vehicle at rest from one cruising straight or turning at a
    constant rate (a constant yaw rate looks like a gyro bias); with wheel speeds it can.
    """
    iv = intersect_intervals(res.intervals_ns, still_wheel_intervals(t_wheels_ns, wheels,
                                                                     max_rate))
    if len(iv):
        iv = iv[(iv[:, 1] - iv[:, 0]) >= int(min_duration_s * 1e9)]
    flags = in_intervals(res.t_ns, iv)
    params = dict(res.params)
    params["wheels_still_below_rad_s"] = max_rate
    return dataclasses.replace(res, flags=flags, intervals_ns=iv, params=params)


def merge_gaps(intervals_ns: np.ndarray, max_gap_ns: int) -> np.ndarray:
    """Merge consecutive intervals separated by at most ``max_gap_ns`` (debouncing)."""
    iv = np.asarray(intervals_ns, dtype=np.int64).reshape(-1, 2)
    if len(iv) < 2 or max_gap_ns <= 0:
        return iv
    new = np.concatenate(([True], iv[1:, 0] - iv[:-1, 1] > max_gap_ns))
    grp = np.cumsum(new) - 1
    starts = iv[new, 0]
    ends = np.maximum.reduceat(iv[:, 1], np.flatnonzero(new))
    return np.stack([starts, ends], axis=1)[: grp[-1] + 1]


def runs(flags: np.ndarray) -> np.ndarray:
    """Index pairs (first, last) of the runs of True in a boolean array, shape (M, 2)."""
    f = np.concatenate(([False], np.asarray(flags, dtype=bool), [False]))
    d = np.diff(f.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return np.stack([starts, ends], axis=1)


class WindowSums:
    """Sums of x and x² over time windows [tq − h, tq + h] by cumulative sums (centred x)."""

    def __init__(self, t_ns: np.ndarray, x: np.ndarray):
        self.t = np.asarray(t_ns, dtype=np.int64)
        x = np.asarray(x, dtype=np.float64).reshape(len(self.t), -1)
        self.centre = np.median(x, axis=0) if len(x) else np.zeros(x.shape[1])
        xc = x - self.centre
        z = np.zeros((1, x.shape[1]))
        self.c1 = np.concatenate((z, np.cumsum(xc, axis=0)))
        self.c2 = np.concatenate((z, np.cumsum(xc * xc, axis=0)))

    def query(self, tq_ns: np.ndarray, half_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (n, mean (M,k), sum of squared deviations from the mean (M,k))."""
        i0 = np.searchsorted(self.t, tq_ns - half_ns, side="left")
        i1 = np.searchsorted(self.t, tq_ns + half_ns, side="right")
        n = (i1 - i0).astype(np.float64)
        s1 = self.c1[i1] - self.c1[i0]
        s2 = self.c2[i1] - self.c2[i0]
        with np.errstate(invalid="ignore", divide="ignore"):
            m = s1 / n[:, None]
            ss = np.maximum(s2 - s1 * m, 0.0)
        return n, m + self.centre, ss


def _check(name: str, pair: ArrayPair | None) -> ArrayPair | None:
    if pair is None:
        return None
    t, v = np.asarray(pair[0], dtype=np.int64), np.asarray(pair[1], dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] != t.shape[0]:
        raise InputError(f"stream {name!r} must have 3 components, got shape {v.shape}")
    if t.size < 3:
        raise InputError(f"stream {name!r} has only {t.size} samples; stand-still needs more")
    return t, v


def _floor(sigma: np.ndarray) -> np.ndarray:
    """Keep estimated σ positive: an axis with no visible noise (quantised, held) gets 5 % of
    the largest axis σ (or 1e-9 when every axis is noiseless)."""
    return np.maximum(sigma, max(0.05 * float(np.max(sigma)), 1e-9))


def estimate_rest_noise(
    gyr: ArrayPair | None,
    acc: ArrayPair | None,
    *,
    quiet_window_s: float = 1.0,
    pool_factor: float = 1.5,
) -> RestNoise:
    """Estimate σ_gyr, σ_acc, gyro bias and ‖g‖ from the quietest windows of the log."""
    gyr, acc = _check("gyr", gyr), _check("acc", acc)
    ref = gyr if gyr is not None else acc
    if ref is None:
        raise InputError("stand-still detection needs a 'gyr' or an 'acc' stream")
    t = ref[0]
    span = t[-1] - t[0]
    win_ns = int(min(quiet_window_s * 1e9, max(span // 4, 1)))
    step = max(1, len(t) // 20000)  # score at most ~20k window centres
    tq = t[::step]
    tq = tq[(tq - t[0] >= win_ns // 2) & (t[-1] - tq >= win_ns // 2)]
    if tq.size == 0:
        tq = t[len(t) // 2 : len(t) // 2 + 1]
    half = win_ns // 2
    score = np.zeros(tq.shape)
    parts: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for name, pair in (("gyr", gyr), ("acc", acc)):
        if pair is None:
            continue
        n, m, ss = WindowSums(*pair).query(tq, half)
        var = ss / np.maximum(n - 1, 1)[:, None]
        tot = var.sum(axis=1)
        tot[n < 3] = np.inf
        parts[name] = (n, m, var)
        fin = np.isfinite(tot)
        med = np.median(tot[fin]) if fin.any() else 1.0
        score = score + tot / (med if med > 0 else 1.0)
    best = float(np.min(score))
    if not np.isfinite(best):
        raise InputError("no window with enough samples to estimate the rest noise")
    sel = score <= best * pool_factor if best > 0 else score == best
    out: dict[str, np.ndarray | float | None] = {}
    if "gyr" in parts:
        n, m, var = parts["gyr"]
        out["sigma_gyr"] = _floor(np.sqrt(np.mean(var[sel], axis=0)))
        out["gyro_bias"] = np.mean(m[sel], axis=0)
    if "acc" in parts:
        n, m, var = parts["acc"]
        out["sigma_acc"] = _floor(np.sqrt(np.mean(var[sel], axis=0)))
        out["g_ref"] = float(np.mean(np.linalg.norm(m[sel], axis=1)))
    return RestNoise(
        sigma_gyr=out.get("sigma_gyr"),  # type: ignore[arg-type]
        sigma_acc=out.get("sigma_acc"),  # type: ignore[arg-type]
        gyro_bias=out.get("gyro_bias"),  # type: ignore[arg-type]
        g_ref=out.get("g_ref"),  # type: ignore[arg-type]
        source="estimated from the quietest part of the log",
    )


def _axes(x: float | np.ndarray | None, name: str) -> np.ndarray | None:
    if x is None:
        return None
    a = np.broadcast_to(np.asarray(x, dtype=np.float64), (3,)).copy()
    if not np.all(a > 0):
        raise InputError(f"{name} must be positive, got {a.tolist()}")
    return a


def detect_standstill(
    gyr: ArrayPair | None = None,
    acc: ArrayPair | None = None,
    *,
    noise: RestNoise | None = None,
    window_s: float = 0.25,
    false_alarm: float = 1e-6,
    min_duration_s: float = 0.5,
    max_gap_s: float | None = None,
    gyro_bias_tol: float = 0.005,
    acc_norm_tol: float | None = None,
) -> StandstillResult:
    """Detect rest intervals from (t_ns, values) gyro and/or acc pairs by the windowed χ² test."""
    gyr, acc = _check("gyr", gyr), _check("acc", acc)
    if gyr is None and acc is None:
        raise InputError("stand-still detection needs a 'gyr' or an 'acc' stream")
    if not 0 < false_alarm < 1:
        raise InputError(f"false_alarm must be in (0, 1), got {false_alarm}")
    given = noise or RestNoise()
    need_est = (gyr is not None and (given.sigma_gyr is None or given.gyro_bias is None)) or (
        acc is not None and (given.sigma_acc is None or given.g_ref is None)
    )
    est = estimate_rest_noise(gyr, acc) if need_est else RestNoise()
    sg = _axes(given.sigma_gyr if given.sigma_gyr is not None else est.sigma_gyr, "sigma_gyr")
    sa = _axes(given.sigma_acc if given.sigma_acc is not None else est.sigma_acc, "sigma_acc")
    bg = given.gyro_bias if given.gyro_bias is not None else est.gyro_bias
    g_ref = given.g_ref if given.g_ref is not None else (est.g_ref or G0)
    nothing_given = all(
        x is None for x in (given.sigma_gyr, given.sigma_acc, given.gyro_bias, given.g_ref)
    )
    source = given.source if not need_est else (est.source if nothing_given else "given+estimated")
    used = RestNoise(sg, sa, None if bg is None else np.asarray(bg, float), g_ref, source)

    tq = gyr[0] if gyr is not None else acc[0]  # type: ignore[index]
    # evaluate the test ~8 times per window, not at every sample: the windowed statistic
    # changes little between neighbours, and long high-rate logs get ~10× cheaper
    if len(tq) > 1:
        per_window = window_s / max(float(np.median(np.diff(tq[: 10_000]))) * 1e-9, 1e-9)
        tq = tq[:: max(1, int(per_window // 8))]
    half = int(window_s * 0.5e9)
    stat = np.zeros(tq.shape)
    dof = np.zeros(tq.shape)
    valid = np.ones(tq.shape, dtype=bool)
    if gyr is not None and sg is not None:
        n, m, ss = WindowSums(gyr[0], gyr[1] / sg).query(tq, half)
        mean = m * sg
        b = np.zeros(3) if bg is None else np.asarray(bg, float)
        with np.errstate(invalid="ignore", divide="ignore"):
            mterm = ((mean - b) ** 2 / (sg**2 / n[:, None] + gyro_bias_tol**2)).sum(axis=1)
        stat += ss.sum(axis=1) + mterm
        dof += 3 * n
        valid &= n >= 2
    if acc is not None and sa is not None:
        n, m, ss = WindowSums(acc[0], acc[1] / sa).query(tq, half)
        mean = m * sa
        tol = 0.02 * g_ref if acc_norm_tol is None else acc_norm_tol
        var_bar = float(np.mean(sa**2))
        with np.errstate(invalid="ignore", divide="ignore"):
            nterm = (np.linalg.norm(mean, axis=1) - g_ref) ** 2 / (var_bar / n + tol**2)
        stat += ss.sum(axis=1) + nterm
        dof += 3 * n - 2
        valid &= n >= 2
    stat = np.where(valid, stat, np.inf)
    dof = np.maximum(dof, 1)
    udof, inv = np.unique(dof, return_inverse=True)
    thr = chdtri(udof, false_alarm)[inv]
    flags = valid & (stat <= thr)
    r = runs(flags)
    iv = np.stack([tq[r[:, 0]], tq[r[:, 1]]], axis=1) if len(r) else np.zeros((0, 2), np.int64)
    iv = merge_gaps(iv, int((window_s if max_gap_s is None else max_gap_s) * 1e9))
    keep = (iv[:, 1] - iv[:, 0]) >= int(min_duration_s * 1e9)
    iv = iv[keep]
    flags = in_intervals(tq, iv)
    params = {
        "window_s": window_s,
        "false_alarm": false_alarm,
        "min_duration_s": min_duration_s,
        "max_gap_s": window_s if max_gap_s is None else max_gap_s,
        "gyro_bias_tol": gyro_bias_tol,
        "acc_norm_tol": 0.02 * g_ref if acc_norm_tol is None else acc_norm_tol,
    }
    return StandstillResult(tq, stat, thr, flags, iv.astype(np.int64), used, params)
