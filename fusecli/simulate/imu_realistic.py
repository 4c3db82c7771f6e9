r"""Realistic phone-grade IMU trials (BROAD-like) with the imperfections real sensors have.

:func:`simulate_trial` builds one trial of a given kind (see :data:`TRIAL_KINDS`): rests
("breaks") between motion phases, like the trials of the BROAD benchmark (Laidig et al. 2021,
optical ground truth, 286 Hz); :func:`simulate_imu` in :mod:`fusecli.simulate.imu` stays the
model-matched simulator. Conventions as there: quaternions (w, x, y, z) body-to-world, world ENU,
field along +y (magnetic north) with a downward dip, acc at rest = +g on the up axis.

Motion (handheld box)
---------------------
* Angular rate: Gaussian-smoothed noise (time scale 0.12 s for fast, 0.25 s for slow motion)
  times the phase's amplitude (per-axis std 0.5 rad/s slow, 2.5 rad/s fast: BROAD's fast trials
  reach several hundred °/s). Phases are separated by rests of 1.5–6 s (the filters' bias and
  rest logic see real stand-stills); the first rest is 0.5–4 s long, so initialisation may fall
  shortly before motion.
* Linear acceleration: **back-and-forth translation** from a bounded position (smoothed noise,
  0.3 s / 0.6 s time scale, times the phase envelope) differentiated twice, so the acceleration
  has zero mean over seconds; scaled to a peak of 1–3 m/s² (slow) or 5–10 m/s² (fast). Plus the
  **lever arm** of a sensor 3–10 cm from the rotation centre: ω̇ × r + ω × (ω × r) (a few m/s² at
  fast rotations) — the acceleration every handheld rotation comes with.
* **Tapping**: half-sine body-frame impulses of 10–50 m/s² lasting 2–8 ms (1–2 samples), every
  0.3–1.5 s during tapping phases, with a small angular jolt (≤ 1 rad/s for 20 ms).
* **Vibration**: 2–4 sinusoids of 5–50 Hz, 0.5–3 m/s² each (body frame), with an angular
  vibration of 0.02–0.15 rad/s (a box on a vibrating machine / shaker).

Gyroscope ``ω_m = (I + S_g + M_g) ω + b(t) + n_g``
---------------------------------------------------
* scale factors S_g = diag(±1–3 %) (uncalibrated phone MEMS: ±1–3 % sensitivity tolerance);
* misalignment / cross-axis M_g: off-diagonal N(0, 1°) (datasheets: cross-axis ±1–2 %);
* white noise 0.007–0.01 °/s/√Hz (BMI160 0.007, LSM6DS3 ~0.01 °/s/√Hz);
* bias b(t) = b0 + warm-up ramp + bias instability + rate random walk: b0 ±0.3 °/s per axis
  (what is left after the factory/OS offset compensation), a warm-up drift
  ``Δb (1 − exp(−t/τ))`` with |Δb| ≤ 0.25 °/s and τ = 20–80 s (temperature settling), bias
  instability ("flicker") as the sum of first-order Gauss–Markov processes with τ = 5, 30, 200 s
  of 10 °/h each (datasheets: a few to ~10 °/h), and a rate random walk of 2e-5 rad/s²/√Hz.

Accelerometer ``a_m = (I + S_a + M_a) R(q)ᵀ (a_lin + g e_z) + o_a + n_a``
---------------------------------------------------------------------------
scale ±1 %, cross-axis N(0, 0.3°), offsets ±0.05–0.2 m/s² per axis (phone accelerometers:
zero-g offset ±40–150 mg before calibration; after an OS calibration ±0.1 m/s² is typical),
white noise 150–200 µg/√Hz.

Magnetometer ``m_m = (I + E) R(q(t − τ_m))ᵀ (m_w + d(t)) + h + n_m``
---------------------------------------------------------------------
* own rate 50, 75 or 100 Hz (phones: 50–100 Hz), stamps with a latency τ_m of 0–20 ms (the
  stamp is later than the instant the field was measured) and ±5 % stamp jitter;
* soft/hard-iron residuals after calibration: E symmetric with entries N(0, 1.5 %), h with
  |h| ≈ 1 % of the field (what an ellipsoid fit leaves, 0.5–2 %); noise 0.3–0.5 µT per sample;
* field 49 µT with 66° dip (central Europe, BROAD was recorded in Berlin);
* **long disturbances** (magnet nearby, trial kinds ``magnet_*``): a world-frame vector of
  15–40 µT (changes norm and dip), modulated ±40 % on a 1 s time scale while the box moves near
  the magnet, ramped in/out over 1–2 s, lasting 10–60 s;
* **permanent shift** (``office``): from some point on the field changes by a constant 3–8 µT
  vector (ramped over 2 s) — moving to another spot of an office: the new field is the one the
  magnetometer sees from then on, with a slightly different north.

The truth frame is the ENU frame of the *undisturbed* field at the start, so heading errors of
a 9-D estimator that follows a permanently shifted field are real errors; the benchmark also
reports errors after removing a constant heading offset per trial (as BROAD's evaluation does).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation, Slerp

from fusecli.simulate.imu import ImuSim, _integrate, _rot_T_apply

__all__ = ["TRIAL_KINDS", "heading_offset", "hold_at", "remove_heading", "simulate_trial"]

#: Trial kinds of the realistic suite (BROAD-like: undisturbed motion types, then disturbances).
TRIAL_KINDS: tuple[str, ...] = (
    "rotation_slow", "rotation_fast", "translation_slow", "translation_fast", "combined_slow",
    "combined_fast", "interrupted", "tapping", "vibration", "magnet_static", "magnet_moving",
    "office",
)

_DEG = math.pi / 180.0


def _smooth(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """(n, 3) Gaussian-smoothed white noise scaled to unit std per axis."""
    x = gaussian_filter1d(rng.standard_normal((n, 3)), sigma, axis=0, mode="reflect")
    return x / (x.std(axis=0) + 1e-12)


def _gauss_markov(rng: np.random.Generator, n: int, dt: float, tau: float,
                  sigma: float) -> np.ndarray:
    """(n, 3) first-order Gauss–Markov process with stationary std sigma and time constant tau."""
    phi = math.exp(-dt / tau)
    e = rng.standard_normal((n, 3)) * sigma * math.sqrt(1.0 - phi * phi)
    x = np.empty((n, 3))
    x[0] = sigma * rng.standard_normal(3)
    # first-order recursion, vectorised via lfilter
    from scipy.signal import lfilter

    x[1:] = lfilter([1.0], [1.0, -phi], e[1:], axis=0, zi=(phi * x[0])[None, :])[0]
    return x


def _phases(kind: str, rng: np.random.Generator, duration: float) -> list[tuple[str, float]]:
    """(phase, seconds) sequence: rests between motion phases, the trial kind's motions."""
    motion = {
        "rotation_slow": ["rot_slow"], "rotation_fast": ["rot_fast"],
        "translation_slow": ["tr_slow"], "translation_fast": ["tr_fast"],
        "combined_slow": ["comb_slow"], "combined_fast": ["comb_fast"],
        "interrupted": ["comb_fast", "rot_fast"], "tapping": ["tap", "comb_slow"],
        "vibration": ["vib", "vib_move"], "magnet_static": ["comb_slow", "rot_slow"],
        "magnet_moving": ["comb_fast", "comb_slow"], "office": ["comb_slow", "tr_slow",
                                                                "rot_slow"],
    }[kind]
    short = kind == "interrupted"
    out = [("rest", float(rng.uniform(0.5, 4.0)))]
    while sum(p[1] for p in out) < duration - 4.0:
        m = motion[int(rng.integers(len(motion)))]
        out.append((m, float(rng.uniform(3.0, 8.0) if short else rng.uniform(8.0, 20.0))))
        out.append(("rest", float(rng.uniform(1.0, 2.5) if short else rng.uniform(1.5, 6.0))))
    return out


# per phase: (rate std [rad/s], rate time scale [s], translation peak [m/s²], translation
# time scale [s], tapping, vibration)
_PHASE = {
    "rest": (0.0, 0.25, 0.0, 0.6, False, False),
    "rot_slow": (0.5, 0.25, 0.3, 0.6, False, False),
    "rot_fast": (2.5, 0.12, 1.0, 0.3, False, False),
    "tr_slow": (0.08, 0.3, 2.0, 0.6, False, False),
    "tr_fast": (0.2, 0.2, 8.0, 0.25, False, False),
    "comb_slow": (0.5, 0.25, 2.0, 0.5, False, False),
    "comb_fast": (2.0, 0.12, 7.0, 0.25, False, False),
    "tap": (0.15, 0.3, 0.3, 0.6, True, False),
    "vib": (0.05, 0.3, 0.2, 0.6, False, True),
    "vib_move": (0.4, 0.25, 1.0, 0.5, False, True),
}


def simulate_trial(kind: str, seed: int = 0, duration_s: float = 90.0,
                   rate_hz: float = 285.0) -> ImuSim:
    """Simulate one realistic trial of the given kind (see the module docstring).

    Gyro and accelerometer share the stamps ``t_ns``; the magnetometer has its own, later
    (latency) and slower stamps. ``moving`` marks samples inside motion phases (the metric's
    "moving part"); ``mag_disturbed`` marks magnetometer samples with a disturbance > 1 µT.
    """
    if kind not in TRIAL_KINDS:
        raise ValueError(f"unknown trial kind {kind!r}; expected one of {TRIAL_KINDS}")
    rng = np.random.default_rng([seed, TRIAL_KINDS.index(kind)])
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    t = np.arange(n) * dt
    t_ns = np.round(t * 1e9).astype(np.int64) + 1_000_000_000

    # --- motion ---------------------------------------------------------------------------------
    phases = _phases(kind, rng, duration_s)
    env_w = np.zeros(n)
    env_p = np.zeros(n)
    tscale_w = np.full(n, 0.25)
    tscale_p = np.full(n, 0.6)
    tap_mask = np.zeros(n, dtype=bool)
    vib_mask = np.zeros(n, dtype=bool)
    moving = np.zeros(n, dtype=bool)
    t0 = 0.0
    for ph, length in phases:
        sel = (t >= t0) & (t < t0 + length)
        aw, sw, ap, sp, tap, vib = _PHASE[ph]
        env_w[sel] = aw * rng.uniform(0.7, 1.3)
        env_p[sel] = ap * rng.uniform(0.6, 1.25)
        tscale_w[sel], tscale_p[sel] = sw, sp
        tap_mask[sel] = tap
        vib_mask[sel] = vib
        moving[sel] = ph != "rest"
        t0 += length
    s_env = 0.25 * rate_hz
    env_w = gaussian_filter1d(env_w, s_env, mode="nearest")
    env_w[~moving & (env_w < 0.02)] = 0.0
    # two noise bandwidths blended by the phase's time scale
    w_fast = _smooth(rng, n, 0.12 * rate_hz)
    w_slow = _smooth(rng, n, 0.25 * rate_hz)
    mix = np.clip((tscale_w - 0.12) / 0.13, 0.0, 1.0)
    mix = gaussian_filter1d(mix, s_env, mode="nearest")[:, None]
    w = (mix * w_slow + (1.0 - mix) * w_fast) * env_w[:, None]
    # translation: bounded position -> zero-mean acceleration
    p_f = _smooth(rng, n, 0.25 * rate_hz)
    p_s = _smooth(rng, n, 0.6 * rate_hz)
    mixp = gaussian_filter1d(np.clip((tscale_p - 0.25) / 0.35, 0.0, 1.0), s_env,
                             mode="nearest")[:, None]
    unit = mixp * p_s + (1.0 - mixp) * p_f
    lin_unit = np.gradient(np.gradient(unit, dt, axis=0), dt, axis=0)
    # per-phase gain so that each motion phase reaches its peak; rests get none; the gain is
    # smoothed before differentiating so phase boundaries add no steps
    gain = np.zeros(n)
    t0 = 0.0
    for ph, length in phases:
        sel = (t >= t0) & (t < t0 + length)
        pk = np.abs(lin_unit[sel]).max() if sel.any() else 0.0
        if ph != "rest" and pk > 0:
            gain[sel] = env_p[sel] / pk
        t0 += length
    gain = gaussian_filter1d(gain, 0.3 * rate_hz, mode="nearest")
    pos = unit * gain[:, None]
    lin = np.gradient(np.gradient(pos, dt, axis=0), dt, axis=0)
    lin = gaussian_filter1d(lin, 0.01 * rate_hz, axis=0)  # no steps at phase boundaries
    # tapping (body frame) and its angular jolt
    acc_body_extra = np.zeros((n, 3))
    tap_idx = np.flatnonzero(tap_mask)
    if tap_idx.size:
        k = tap_idx[0]
        while k <= tap_idx[-1]:
            if tap_mask[k]:
                width = rng.uniform(0.002, 0.008)
                peak = rng.uniform(10.0, 50.0)
                u = rng.standard_normal(3)
                u /= np.linalg.norm(u)
                ts = t[k] + rng.uniform(0.0, dt)
                sel = (t >= ts - dt) & (t <= ts + width + dt)
                ph = np.clip((t[sel] - ts) / width, 0.0, 1.0)
                acc_body_extra[sel] += peak * np.sin(math.pi * ph)[:, None] * u
                if not np.any(np.sin(math.pi * ph) > 0.3):  # pulse fell between samples
                    acc_body_extra[np.argmin(np.abs(t - ts - 0.5 * width))] += 0.6 * peak * u
                jolt = (t >= ts) & (t < ts + 0.02)
                w[jolt] += rng.uniform(0.2, 1.0) * rng.standard_normal(3) / math.sqrt(3.0)
            k += max(1, int(rng.uniform(0.3, 1.5) * rate_hz))
    # vibration
    w_vib = np.zeros((n, 3))
    if vib_mask.any():
        env_v = gaussian_filter1d(vib_mask.astype(float), 0.05 * rate_hz)[:, None]
        for _ in range(int(rng.integers(2, 5))):
            f = rng.uniform(5.0, 50.0)
            amp = rng.uniform(0.5, 3.0)
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            phase = rng.uniform(0, 2 * math.pi)
            acc_body_extra += env_v * amp * np.sin(2 * math.pi * f * t + phase)[:, None] * u
            v = rng.standard_normal(3)
            v /= np.linalg.norm(v)
            w_vib += env_v * rng.uniform(0.02, 0.15) * np.sin(2 * math.pi * f * t
                                                               + rng.uniform(0, 6.3))[:, None] * v
    w = w + w_vib
    q0 = Rotation.random(random_state=int(rng.integers(2**31))).as_quat()[[3, 0, 1, 2]]
    dts = np.full(n, dt)
    q = _integrate(q0, w, dts)
    rot = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    # lever arm: the sensor is r_b away from the rotation centre
    r_b = rng.standard_normal(3)
    r_b *= rng.uniform(0.03, 0.10) / np.linalg.norm(r_b)
    wdot = np.gradient(w, dt, axis=0)
    lever_b = np.cross(wdot, r_b) + np.cross(w, np.cross(w, r_b))
    lin_w = lin + rot.apply(lever_b)

    # --- gyroscope ------------------------------------------------------------------------------
    S_g = np.diag(rng.uniform(0.01, 0.03, 3) * rng.choice([-1.0, 1.0], 3))
    M_g = rng.normal(0.0, 1.0 * _DEG, (3, 3))
    np.fill_diagonal(M_g, 0.0)
    T_g = np.eye(3) + S_g + M_g
    gyro_noise = rng.uniform(0.007, 0.01) * _DEG  # rad/s/√Hz
    b0 = rng.uniform(-0.3, 0.3, 3) * _DEG
    db = rng.uniform(-0.25, 0.25, 3) * _DEG
    tau_w = rng.uniform(20.0, 80.0)
    bias = b0 + db * (1.0 - np.exp(-t / tau_w))[:, None]
    for tau in (5.0, 30.0, 200.0):
        bias += _gauss_markov(rng, n, dt, tau, 10.0 / 3600.0 * _DEG)
    bias += np.cumsum(2e-5 * math.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
    gyr = w @ T_g.T + bias + gyro_noise / math.sqrt(dt) * rng.standard_normal((n, 3))

    # --- accelerometer --------------------------------------------------------------------------
    gravity = 9.81
    S_a = np.diag(rng.uniform(-0.01, 0.01, 3))
    M_a = rng.normal(0.0, 0.3 * _DEG, (3, 3))
    np.fill_diagonal(M_a, 0.0)
    T_a = np.eye(3) + S_a + M_a
    o_a = rng.uniform(0.05, 0.2, 3) * rng.choice([-1.0, 1.0], 3)
    acc_noise = rng.uniform(150e-6, 200e-6) * gravity  # m/s²/√Hz
    f_b = _rot_T_apply(q, lin_w + np.array([0.0, 0.0, gravity])) + acc_body_extra
    acc = f_b @ T_a.T + o_a + acc_noise / math.sqrt(dt) * rng.standard_normal((n, 3))

    # --- magnetometer ---------------------------------------------------------------------------
    field, dip = 49.0, 66.0 * _DEG
    m_world = field * np.array([0.0, math.cos(dip), -math.sin(dip)])
    mag_rate = float(rng.choice([50.0, 75.0, 100.0]))
    latency = rng.uniform(0.0, 0.02)
    dm = 1.0 / mag_rate
    tm_meas = np.arange(rng.uniform(0, dm), t[-1] - 0.03, dm)
    tm_meas = tm_meas + 0.05 * dm * rng.uniform(-1.0, 1.0, tm_meas.size)
    tm_meas = np.clip(tm_meas, 0.0, t[-1])
    slerp = Slerp(t, rot)
    q_mag = slerp(tm_meas).as_quat()[:, [3, 0, 1, 2]]
    t_mag_ns = np.round((tm_meas + latency) * 1e9).astype(np.int64) + t_ns[0]
    d = np.zeros((tm_meas.size, 3))
    if kind in ("magnet_static", "magnet_moving"):
        n_dist = 1 if kind == "magnet_static" else 2
        slots = np.sort(rng.uniform(5.0, duration_s - 20.0, n_dist))
        for ts in slots:
            length = rng.uniform(10.0, 60.0) if kind == "magnet_static" else rng.uniform(10.0,
                                                                                         30.0)
            te = min(ts + length, duration_s - 2.0)
            rise = rng.uniform(1.0, 2.0)
            ramp = np.clip(np.minimum(tm_meas - ts, te - tm_meas) / rise, 0.0, 1.0)
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            d0 = rng.uniform(15.0, 40.0) * u
            mod = 1.0 + 0.4 * _smooth(rng, tm_meas.size, 1.0 * mag_rate)
            if kind == "magnet_moving":
                d0 = d0[None, :] * mod + 0.3 * np.linalg.norm(d0) * _smooth(
                    rng, tm_meas.size, 1.5 * mag_rate)
            else:
                d0 = d0[None, :] * (1.0 + 0.1 * (mod - 1.0))
            d += ramp[:, None] * d0
    if kind == "office":
        ts = rng.uniform(0.3, 0.6) * duration_s
        u = rng.standard_normal(3)
        u /= np.linalg.norm(u)
        d += np.clip((tm_meas - ts) / 2.0, 0.0, 1.0)[:, None] * rng.uniform(3.0, 8.0) * u
        # and a few short local disturbances (a desk lamp, a laptop)
        for _ in range(2):
            ts2 = rng.uniform(5.0, duration_s - 10.0)
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            ramp = np.clip(np.minimum(tm_meas - ts2, ts2 + rng.uniform(2.0, 6.0) - tm_meas)
                           / 0.7, 0.0, 1.0)
            d += ramp[:, None] * rng.uniform(5.0, 15.0) * u
    E = rng.normal(0.0, 0.015, (3, 3))
    E = 0.5 * (E + E.T)
    h = rng.standard_normal(3)
    h *= 0.01 * field / np.linalg.norm(h)
    mag_noise = rng.uniform(0.3, 0.5)
    mag = _rot_T_apply(q_mag, m_world + d) @ (np.eye(3) + E).T + h
    mag += mag_noise * rng.standard_normal(mag.shape)
    keep = t_mag_ns <= t_ns[-1]
    return ImuSim(t_ns, gyr, acc, q, bias, lin_w, t_mag_ns[keep], mag[keep],
                  np.linalg.norm(d[keep], axis=1) > 1.0, m_world, moving)


def hold_at(t_src_ns: np.ndarray, v: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Zero-order hold of a stamped stream at other stamps (the latest sample at or before).

    What a logger that writes every sensor at the gyro rate does with a slower magnetometer
    (values repeat); before the first sample the first one is used.
    """
    idx = np.searchsorted(t_src_ns, t_ns, side="right") - 1
    return np.ascontiguousarray(v[np.clip(idx, 0, len(t_src_ns) - 1)])


def heading_offset(q_est: np.ndarray, q_ref: np.ndarray,
                   sel: np.ndarray | None = None) -> float:
    """Mean (circular) heading angle [rad] of e = q_est ⊗ q_ref⁻¹ about the world z axis."""
    a = q_est
    b = q_ref * np.array([1.0, -1.0, -1.0, -1.0])
    w = a[:, 0] * b[:, 0] - a[:, 1] * b[:, 1] - a[:, 2] * b[:, 2] - a[:, 3] * b[:, 3]
    z = a[:, 0] * b[:, 3] + a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1] + a[:, 3] * b[:, 0]
    psi = 2.0 * np.arctan2(z * np.sign(w + 1e-300), np.abs(w))
    if sel is not None:
        psi = psi[sel]
    return float(np.arctan2(np.mean(np.sin(psi)), np.mean(np.cos(psi))))


def remove_heading(q: np.ndarray, psi: float) -> np.ndarray:
    """Rz(−psi) ⊗ q: the estimate with a constant world-frame heading offset removed."""
    c, s = math.cos(0.5 * psi), -math.sin(0.5 * psi)
    out = np.empty_like(q)
    out[:, 0] = c * q[:, 0] - s * q[:, 3]
    out[:, 1] = c * q[:, 1] - s * q[:, 2]
    out[:, 2] = c * q[:, 2] + s * q[:, 1]
    out[:, 3] = c * q[:, 3] + s * q[:, 0]
    return out
