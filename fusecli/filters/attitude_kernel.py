"""Compiled kernels of the error-state attitude EKF (see :mod:`fusecli.filters.attitude`).

Everything here is allocation-free scalar code over preallocated arrays, ``@njit(cache=True)``,
and reaches its helpers as module-level globals so that numba's on-disk cache works (a jitted
function passed as an argument is never cached). The equations are documented in
:mod:`fusecli.filters.attitude`; this module only fixes the array layouts.

Speed rules (measured; see ``benchmarks/bench_filters.py``):

* The two entry points (:func:`run_kernel`, :func:`rts_kernel`) are compiled with
  ``_nrt=False``: helpers inlined at the numba-IR level (``inline="always"``) otherwise
  incref/decref every array argument on every call, atomic operations that cost ~25 % of the
  filter and ~35 % of the smoother. Hence no allocation in them: work arrays come from the
  caller. Plain (not inlined) jitted calls are worse still.
* ``error_model="numpy"`` (no zero-division branches), ``fastmath=False`` everywhere (the
  NaN checks and the bit-identical save/restore rely on IEEE semantics; fastmath in the
  smoother gained nothing measurable).
* Small fixed-size updates are unrolled with the operands in locals (:func:`joseph6`): stores
  into ``st`` would otherwise force reloads of everything read through another array.

Named parts (VQF's Params / Coefficients / State split)
    parameters: :class:`~fusecli.filters.attitude.AttitudeParams` (user-facing, frozen);
    coefficients ``co``: a :data:`COEFF_DTYPE` record derived once from them;
    state ``st``: a :data:`STATE_DTYPE` record (quaternion, bias, covariance, field references,
    low-pass memories, rejection timers, counters); ``W`` is scratch (rotation matrix and the
    accumulated error-state correction). One function per job: :func:`propagate`,
    :func:`acc_update`, :func:`mag_update` (with :func:`field_nis`, :func:`inflate_heading`),
    :func:`rest_step`, :func:`inject`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ---- named parts (VQF's split): coefficients derived once, mutable state ------------------
# Both are numpy structured scalars (one-element record arrays on the Python side): numba reads
# and writes their fields in place, caches kernels that take them, and a copy of the array is a
# bit-exact snapshot (save/restore).

#: Mutable filter state. Floats first, then int64 fields.
STATE_DTYPE = np.dtype([
    ("q", np.float64, 4),  # quaternion (w, x, y, z), body-to-world
    ("b", np.float64, 3),  # gyro bias [rad/s]
    ("P", np.float64, 36),  # error-state covariance, row-major 6x6, order δθ_world(3), δb(3)
    ("mag_h", np.float64),  # field reference in use: horizontal norm (world)
    ("mag_v", np.float64),  # ... vertical component (world)
    ("mag_ux", np.float64),  # ... horizontal unit direction, x (world)
    ("mag_uy", np.float64),  # ... y (initially (0, 1): the field at start defines north)
    ("mag0_h", np.float64),  # original field reference (defines north): horizontal norm
    ("mag0_v", np.float64),  # ... vertical component
    ("mag_dir_var", np.float64),  # variance of the field direction [rad^2]
    ("mag_last", np.float64, 3),  # last magnetometer sample (exact repeats are skipped)
    ("head_res_lp", np.float64),  # low-passed heading residual of accepted samples [rad]
    ("cand_h", np.float64),  # candidate new field while the reference is rejected: horizontal
    ("cand_v", np.float64),  # ... and vertical component (world)
    ("gyr_lp", np.float64, 3),  # low-passed gyro (rest detection)
    ("acc_lp", np.float64, 3),  # low-passed accelerometer (rest detection)
    ("acc_last", np.float64, 3),  # last accelerometer sample
    ("gyr_last", np.float64, 3),  # last gyro sample (raw)
    ("rest_sum", np.float64, 4),  # sum of the rest gyro samples not yet used, and their count
    ("force_lp", np.float64, 3),  # low-passed world-frame specific force (gravity measurement)
    ("force_var", np.float64),  # low-passed |f_w - force_lp|^2 (motion intensity)
    ("extra_tilt", np.float64),  # covariance-matching impulses since the last smoother row
    ("extra_head", np.float64),  # ... on the heading variance
    ("t", np.int64),  # [ns] time of the state
    ("t_gyr", np.int64),  # [ns] stamp of the last gyro sample (-1: none yet)
    ("t_acc", np.int64),  # [ns] stamp of the last accelerometer sample (-1: none)
    ("t_mag", np.int64),  # [ns] stamp of the last magnetometer sample used (-1: none)
    ("acc_rej_start", np.int64),  # [ns] start of the current acc rejection run (-1: none)
    ("mag_rej_start", np.int64),  # [ns] start of the current mag rejection run (-1: none)
    ("mag_clean_start", np.int64),  # [ns] since when the field passes after a rejection
    ("cand_start", np.int64),  # [ns] since when the candidate field is stable (-1: none)
    ("mag_incons_start", np.int64),  # [ns] start of inconsistent heading residuals (-1)
    ("rest_start", np.int64),  # [ns] start of the current rest candidate (-1: moving)
    ("mag_ref_valid", np.int64),  # 1: the field references are set
    ("mag_orig", np.int64),  # 1: the reference in use is the original one
    ("mag_last_valid", np.int64),  # 1: mag_last holds a sample
    ("acc_last_valid", np.int64),  # 1: acc_last holds a sample
    ("rest_init", np.int64),  # 1: the rest low-pass filters are initialised
    ("n_acc_rej", np.int64),  # rejected accelerometer updates
    ("n_acc_forced", np.int64),  # tilt-covariance inflations after the acc gate timeout
    ("n_mag_rej", np.int64),  # rejected magnetometer samples
    ("n_mag_newref", np.int64),  # re-referencings of the magnetic field
    ("n_mag_recover", np.int64),  # heading-covariance inflations (heading recovered)
    ("n_rest", np.int64),  # zero-rate pseudo-measurements applied
    ("acc_rej_row", np.int64),  # smoother row at the start of the acc rejection run
    ("mag_incons_row", np.int64),  # smoother row at the start of the heading inconsistency
], align=True)

#: Coefficients, derived once from AttitudeParams (attitude.attitude_coefficients).
COEFF_DTYPE = np.dtype([
    ("gyr_var", np.float64),  # gyro noise PSD sigma_g^2 [rad^2/s]
    ("gyr_scale_var", np.float64),  # rate-dependent gyro PSD: sigma_g^2 += c |w|^2 [s]
    ("gyr_interp", np.float64),  # 1: point samples (interpolate to the midpoint); 0: held
    ("bias_var", np.float64),  # bias random-walk PSD sigma_b^2 [rad^2/s^3]
    ("g", np.float64),  # gravity magnitude [m/s^2]
    ("acc_var", np.float64),  # floor variance of the low-passed specific force [(m/s^2)^2]
    ("acc_lp_rate", np.float64),  # [1/s] 1 / acc_lp_tau
    ("acc_motion_gain2", np.float64),  # (acc_motion_gain)^2: variance += this * force_var
    ("acc_gate", np.float64),  # chi2 threshold, 3 dof (<= 0: gate off)
    ("acc_max_rej", np.float64),  # [ns] after this long rejecting: covariance matching
    ("use_mag", np.float64),  # 1: magnetometer used
    ("mag_noise", np.float64),  # magnetometer noise in its unit (<= 0: use mag_dir_var)
    ("mag_dir_var", np.float64),  # [rad^2] field-direction variance
    ("mag_corr_t", np.float64),  # [s] correlation time of the heading errors
    ("mag_gate", np.float64),  # chi2 threshold of the norm/dip test, 2 dof (<= 0: off)
    ("mag_gate1", np.float64),  # chi2 threshold, 1 dof, of the heading-consistency test
    ("mag_max_rej", np.float64),  # [ns] after this long rejecting: a new field reference
    ("mag_hmin", np.float64),  # [-] floor of h / |m| in the heading noise
    ("mag_tilt_lock", np.float64),  # 1: magnetometer gain on tilt forced to zero
    ("mag_gyr_gain", np.float64),  # [s] heading noise std += c |w| (latency, held samples)
    ("mag_skip_repeat", np.float64),  # 1: skip magnetometer samples identical to the last
    ("rest_th_gyr", np.float64),  # [(rad/s)^2] rest: |w - w_lp|^2 and |w_lp - b|^2 below
    ("rest_th_acc", np.float64),  # [(m/s^2)^2] rest: |a - a_lp|^2 below this
    ("rest_min_t", np.float64),  # [ns] rest confirmed after this long
    ("rest_alpha_tau", np.float64),  # [1/s] inverse time constant of the rest low-passes
    ("rest_var", np.float64),  # [(rad/s)^2] zero-rate update variance per sample (<=0: off)
    ("rest_decim", np.float64),  # zero-rate update with the mean of this many rest samples
], align=True)


def new_state() -> np.ndarray:
    """A zeroed one-element state array; pass ``arr[0]`` to the kernels."""
    return np.zeros(1, dtype=STATE_DTYPE)


def new_coefficients() -> np.ndarray:
    """A zeroed one-element coefficient array; pass ``arr[0]`` to the kernels."""
    return np.zeros(1, dtype=COEFF_DTYPE)


# ---- work array layout ---------------------------------------------------------------------
W_R = 0  # 9: rotation matrix body->world (scratch)
W_DX = 9  # 6: accumulated error-state correction, not yet injected
W_LEN = 16

STORE_LEN = 9  # float64 q(4) b(3) extra_tilt extra_head; float32 P upper (21); int64 (t, ig)
RTS_WK_LEN = W_LEN + 28  # 1-D work array of rts_kernel; plus a (6, 6, 6) one and a state

# kernel status codes
STATUS_OK = 0
STATUS_GYR = 1
STATUS_ACC = 2
STATUS_MAG = 3


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def quat_to_rot(q: np.ndarray, W: np.ndarray) -> None:
    """Write the body-to-world rotation matrix of quaternion q into W[0:9]."""
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    W[0] = 1.0 - 2.0 * (y * y + z * z)
    W[1] = 2.0 * (x * y - w * z)
    W[2] = 2.0 * (x * z + w * y)
    W[3] = 2.0 * (x * y + w * z)
    W[4] = 1.0 - 2.0 * (x * x + z * z)
    W[5] = 2.0 * (y * z - w * x)
    W[6] = 2.0 * (x * z - w * y)
    W[7] = 2.0 * (y * z + w * x)
    W[8] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def quat_normalize(q: np.ndarray) -> None:
    """Normalise q in place (one Newton step of 1/sqrt when already near unit)."""
    n2 = q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2
    d = n2 - 1.0
    # 1/sqrt(n2) = 1 - d/2 + 3d^2/8 - ...; error O(d^3) < 1e-18
    inv = 1.0 - 0.5 * d + 0.375 * d * d if -1e-6 < d < 1e-6 else 1.0 / math.sqrt(n2)
    q[0] *= inv
    q[1] *= inv
    q[2] *= inv
    q[3] *= inv


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def exp_coeffs(a2: float) -> tuple[float, float]:
    """(cos(a/2), sin(a/2)/a) for a^2 = a2; Taylor to a^8 below a = 0.1 (exact to double)."""
    if a2 < 0.01:
        c = 1.0 - a2 * (1.0 / 8.0 - a2 * (1.0 / 384.0 - a2 * (1.0 / 46080.0
                                                             - a2 * (1.0 / 10321920.0))))
        s = 0.5 - a2 * (1.0 / 48.0 - a2 * (1.0 / 3840.0 - a2 * (1.0 / 645120.0
                                                              - a2 * (1.0 / 185794560.0))))
        return c, s
    a = math.sqrt(a2)
    return math.cos(0.5 * a), math.sin(0.5 * a) / a


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def quat_mul_right_exp(q: np.ndarray, vx: float, vy: float, vz: float) -> None:
    """q <- q ⊗ Exp(v) (rotation vector v in the body frame), closed form stable as |v|->0."""
    c, s = exp_coeffs(vx * vx + vy * vy + vz * vz)
    bx = s * vx
    by = s * vy
    bz = s * vz
    aw = q[0]
    ax = q[1]
    ay = q[2]
    az = q[3]
    q[0] = aw * c - ax * bx - ay * by - az * bz
    q[1] = aw * bx + ax * c + ay * bz - az * by
    q[2] = aw * by - ax * bz + ay * c + az * bx
    q[3] = aw * bz + ax * by - ay * bx + az * c
    quat_normalize(q)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def quat_mul_left_exp(q: np.ndarray, vx: float, vy: float, vz: float) -> None:
    """q <- Exp(v) ⊗ q (rotation vector v in the world frame), closed form stable as |v|->0."""
    c, s = exp_coeffs(vx * vx + vy * vy + vz * vz)
    ax = s * vx
    ay = s * vy
    az = s * vz
    bw = q[0]
    bx = q[1]
    by = q[2]
    bz = q[3]
    q[0] = c * bw - ax * bx - ay * by - az * bz
    q[1] = c * bx + ax * bw + ay * bz - az * by
    q[2] = c * by - ax * bz + ay * bw + az * bx
    q[3] = c * bz + ax * by - ay * bx + az * bw
    quat_normalize(q)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def propagate(st: np.void, W: np.ndarray, co: np.void, w0: float, w1: float, w2: float,
              dt: float) -> None:
    """Time update over dt [s] with gyro rate w (held over the interval), nominal and P."""
    # error-state transition Phi = [[I, G], [0, I]], G = -R(q) dt  (world-frame attitude error)
    quat_to_rot(st.q, W)
    P = st.P
    g00 = -W[0] * dt
    g01 = -W[1] * dt
    g02 = -W[2] * dt
    g10 = -W[3] * dt
    g11 = -W[4] * dt
    g12 = -W[5] * dt
    g20 = -W[6] * dt
    g21 = -W[7] * dt
    g22 = -W[8] * dt
    # B = P_bb, C = P_theta,b
    b00 = P[21]
    b01 = P[22]
    b02 = P[23]
    b11 = P[28]
    b12 = P[29]
    b22 = P[35]
    c00 = P[3]
    c01 = P[4]
    c02 = P[5]
    c10 = P[9]
    c11 = P[10]
    c12 = P[11]
    c20 = P[15]
    c21 = P[16]
    c22 = P[17]
    # GB = G B
    gb00 = g00 * b00 + g01 * b01 + g02 * b02
    gb01 = g00 * b01 + g01 * b11 + g02 * b12
    gb02 = g00 * b02 + g01 * b12 + g02 * b22
    gb10 = g10 * b00 + g11 * b01 + g12 * b02
    gb11 = g10 * b01 + g11 * b11 + g12 * b12
    gb12 = g10 * b02 + g11 * b12 + g12 * b22
    gb20 = g20 * b00 + g21 * b01 + g22 * b02
    gb21 = g20 * b01 + g21 * b11 + g22 * b12
    gb22 = g20 * b02 + g21 * b12 + g22 * b22
    # T = G C^T
    t00 = g00 * c00 + g01 * c01 + g02 * c02
    t01 = g00 * c10 + g01 * c11 + g02 * c12
    t02 = g00 * c20 + g01 * c21 + g02 * c22
    t10 = g10 * c00 + g11 * c01 + g12 * c02
    t11 = g10 * c10 + g11 * c11 + g12 * c12
    t12 = g10 * c20 + g11 * c21 + g12 * c22
    t20 = g20 * c00 + g21 * c01 + g22 * c02
    t21 = g20 * c10 + g21 * c11 + g22 * c12
    t22 = g20 * c20 + g21 * c21 + g22 * c22
    ux = w0 - st.b[0]
    uy = w1 - st.b[1]
    uz = w2 - st.b[2]
    qg = (co.gyr_var + co.gyr_scale_var * (ux * ux + uy * uy + uz * uz)) * dt
    qb = co.bias_var * dt
    # A' = A + T + T^T + GB G^T + Q_theta
    a00 = P[0] + 2.0 * t00 + (gb00 * g00 + gb01 * g01 + gb02 * g02) + qg
    a01 = P[1] + t01 + t10 + (gb00 * g10 + gb01 * g11 + gb02 * g12)
    a02 = P[2] + t02 + t20 + (gb00 * g20 + gb01 * g21 + gb02 * g22)
    a11 = P[7] + 2.0 * t11 + (gb10 * g10 + gb11 * g11 + gb12 * g12) + qg
    a12 = P[8] + t12 + t21 + (gb10 * g20 + gb11 * g21 + gb12 * g22)
    a22 = P[14] + 2.0 * t22 + (gb20 * g20 + gb21 * g21 + gb22 * g22) + qg
    P[0] = a00
    P[1] = a01
    P[2] = a02
    P[6] = a01
    P[7] = a11
    P[8] = a12
    P[12] = a02
    P[13] = a12
    P[14] = a22
    # C' = C + G B
    c00 += gb00
    c01 += gb01
    c02 += gb02
    c10 += gb10
    c11 += gb11
    c12 += gb12
    c20 += gb20
    c21 += gb21
    c22 += gb22
    P[3] = c00
    P[4] = c01
    P[5] = c02
    P[9] = c10
    P[10] = c11
    P[11] = c12
    P[15] = c20
    P[16] = c21
    P[17] = c22
    P[18] = c00
    P[19] = c10
    P[20] = c20
    P[24] = c01
    P[25] = c11
    P[26] = c21
    P[30] = c02
    P[31] = c12
    P[32] = c22
    # B' = B + Q_b
    P[21] = b00 + qb
    P[28] = b11 + qb
    P[35] = b22 + qb
    # nominal: q <- q ⊗ Exp((w - b) dt)
    quat_mul_right_exp(st.q, (w0 - st.b[0]) * dt, (w1 - st.b[1]) * dt,
                       (w2 - st.b[2]) * dt)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def interval_rate(tp: int, p0: float, p1: float, p2: float, tn: int, n0: float, n1: float,
                  n2: float, tl: int, t: int, interp: bool) -> tuple[float, float, float]:
    """Gyro rate over (tl, t] between the samples (tp, p) and (tn, n), tp < t <= tn.

    Point samples (interp): the rate interpolated linearly to the interval's midpoint, the
    midpoint rule of the strapdown integral (second order; a held sample is first order and
    leads a swing by half a sample step). Otherwise, or without a previous sample (tp < 0),
    the next sample n is held over the interval.
    """
    if not interp or tp < 0 or tn <= tp:
        return n0, n1, n2
    f = (0.5 * (tl + t) - tp) / (tn - tp)
    if f < 0.0:
        f = 0.0
    elif f > 1.0:
        f = 1.0
    return p0 + f * (n0 - p0), p1 + f * (n1 - p1), p2 + f * (n2 - p2)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def inv3_sym_quad(s00: float, s01: float, s02: float, s11: float, s12: float, s22: float,
                  r0: float, r1: float, r2: float) -> float:
    """r^T S^-1 r for a symmetric 3x3 S by the closed-form (adjugate) inverse."""
    k00 = s11 * s22 - s12 * s12
    k01 = s02 * s12 - s01 * s22
    k02 = s01 * s12 - s02 * s11
    k11 = s00 * s22 - s02 * s02
    k12 = s01 * s02 - s00 * s12
    k22 = s00 * s11 - s01 * s01
    det = s00 * k00 + s01 * k01 + s02 * k02
    return (r0 * (k00 * r0 + k01 * r1 + k02 * r2) + r1 * (k01 * r0 + k11 * r1 + k12 * r2)
            + r2 * (k02 * r0 + k12 * r1 + k22 * r2)) / det


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def joseph6(st: np.void, W: np.ndarray, u0: float, u1: float, u2: float, u3: float,
            u4: float, u5: float, k0: float, k1: float, k2: float, k3: float, k4: float,
            k5: float, s: float, re: float) -> None:
    """P <- P - K u^T - u K^T + s K K^T (Joseph form for a scalar measurement with P h^T = u,
    innovation variance s and any gain K; symmetric by construction), W_DX += K re.

    Unrolled over the 21 upper-triangle entries with u and K in registers (no reloads through
    possibly aliasing arrays). Entry (i, j): ((P_ij - k_i u_j) - u_i k_j) + (s k_i) k_j, the
    evaluation order of the former loop form (bit-identical).
    """
    P = st.P
    sk0 = s * k0
    sk1 = s * k1
    sk2 = s * k2
    sk3 = s * k3
    sk4 = s * k4
    sk5 = s * k5
    v = P[0] - k0 * u0 - u0 * k0 + sk0 * k0
    P[0] = v
    v = P[1] - k0 * u1 - u0 * k1 + sk0 * k1
    P[1] = v
    P[6] = v
    v = P[2] - k0 * u2 - u0 * k2 + sk0 * k2
    P[2] = v
    P[12] = v
    v = P[3] - k0 * u3 - u0 * k3 + sk0 * k3
    P[3] = v
    P[18] = v
    v = P[4] - k0 * u4 - u0 * k4 + sk0 * k4
    P[4] = v
    P[24] = v
    v = P[5] - k0 * u5 - u0 * k5 + sk0 * k5
    P[5] = v
    P[30] = v
    v = P[7] - k1 * u1 - u1 * k1 + sk1 * k1
    P[7] = v
    v = P[8] - k1 * u2 - u1 * k2 + sk1 * k2
    P[8] = v
    P[13] = v
    v = P[9] - k1 * u3 - u1 * k3 + sk1 * k3
    P[9] = v
    P[19] = v
    v = P[10] - k1 * u4 - u1 * k4 + sk1 * k4
    P[10] = v
    P[25] = v
    v = P[11] - k1 * u5 - u1 * k5 + sk1 * k5
    P[11] = v
    P[31] = v
    v = P[14] - k2 * u2 - u2 * k2 + sk2 * k2
    P[14] = v
    v = P[15] - k2 * u3 - u2 * k3 + sk2 * k3
    P[15] = v
    P[20] = v
    v = P[16] - k2 * u4 - u2 * k4 + sk2 * k4
    P[16] = v
    P[26] = v
    v = P[17] - k2 * u5 - u2 * k5 + sk2 * k5
    P[17] = v
    P[32] = v
    v = P[21] - k3 * u3 - u3 * k3 + sk3 * k3
    P[21] = v
    v = P[22] - k3 * u4 - u3 * k4 + sk3 * k4
    P[22] = v
    P[27] = v
    v = P[23] - k3 * u5 - u3 * k5 + sk3 * k5
    P[23] = v
    P[33] = v
    v = P[28] - k4 * u4 - u4 * k4 + sk4 * k4
    P[28] = v
    v = P[29] - k4 * u5 - u4 * k5 + sk4 * k5
    P[29] = v
    P[34] = v
    v = P[35] - k5 * u5 - u5 * k5 + sk5 * k5
    P[35] = v
    W[W_DX] += k0 * re
    W[W_DX + 1] += k1 * re
    W[W_DX + 2] += k2 * re
    W[W_DX + 3] += k3 * re
    W[W_DX + 4] += k4 * re
    W[W_DX + 5] += k5 * re


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def scalar_update(st: np.void, W: np.ndarray, h0: float, h1: float, h2: float, r: float,
                  var: float, lock_tilt: bool) -> None:
    """One scalar measurement r = h·δθ + v (H has no bias part), Joseph form.

    The correction is accumulated in W[W_DX:+6] (not yet injected), and the residual is
    reduced by h·δθ accumulated so far, so that successive scalar updates with independent
    noise equal the joint vector update exactly.
    """
    P = st.P
    # u = P h^T (6), s = h u + var
    u0 = P[0] * h0 + P[1] * h1 + P[2] * h2
    u1 = P[6] * h0 + P[7] * h1 + P[8] * h2
    u2 = P[12] * h0 + P[13] * h1 + P[14] * h2
    u3 = P[18] * h0 + P[19] * h1 + P[20] * h2
    u4 = P[24] * h0 + P[25] * h1 + P[26] * h2
    u5 = P[30] * h0 + P[31] * h1 + P[32] * h2
    s = h0 * u0 + h1 * u1 + h2 * u2 + var
    inv_s = 1.0 / s
    if lock_tilt:
        k0 = 0.0
        k1 = 0.0
    else:
        k0 = u0 * inv_s
        k1 = u1 * inv_s
    re = r - (h0 * W[W_DX] + h1 * W[W_DX + 1] + h2 * W[W_DX + 2])
    joseph6(st, W, u0, u1, u2, u3, u4, u5, k0, k1, u2 * inv_s, u3 * inv_s, u4 * inv_s,
            u5 * inv_s, s, re)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def axis_update(st: np.void, W: np.ndarray, c: int, hc: float, r: float,
                var: float) -> None:
    """Scalar measurement r = hc·δx_c + v on error-state axis c alone (h = hc e_c).

    :func:`scalar_update` with a one-hot h (the acc rows, the zero-rate rows): the same
    arithmetic with the products by zero left out (bit-identical), u = hc P[:, c].
    """
    P = st.P
    u0 = P[c] * hc
    u1 = P[6 + c] * hc
    u2 = P[12 + c] * hc
    u3 = P[18 + c] * hc
    u4 = P[24 + c] * hc
    u5 = P[30 + c] * hc
    s = P[7 * c] * hc * hc + var
    inv_s = 1.0 / s
    re = r - hc * W[W_DX + c]
    joseph6(st, W, u0, u1, u2, u3, u4, u5, u0 * inv_s, u1 * inv_s, u2 * inv_s, u3 * inv_s,
            u4 * inv_s, u5 * inv_s, s, re)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def bias_update(st: np.void, W: np.ndarray, i: int, r: float, var: float) -> None:
    """Scalar measurement r = δb_i + v of bias axis i (zero-rate pseudo-measurement), Joseph.

    Same accumulation rule as :func:`scalar_update`: the residual is reduced by the part of the
    correction already accumulated in W[W_DX:+6].
    """
    P = st.P
    c = 3 + i
    u0 = P[c]
    u1 = P[6 + c]
    u2 = P[12 + c]
    u3 = P[18 + c]
    u4 = P[24 + c]
    u5 = P[30 + c]
    s = P[7 * c] + var
    inv_s = 1.0 / s
    re = r - W[W_DX + c]
    joseph6(st, W, u0, u1, u2, u3, u4, u5, u0 * inv_s, u1 * inv_s, u2 * inv_s, u3 * inv_s,
            u4 * inv_s, u5 * inv_s, s, re)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def rest_step(st: np.void, W: np.ndarray, co: np.void, t: int,
              dt: float, w0: float, w1: float, w2: float, ax: float, ay: float,
              az: float) -> None:
    """Rest detection (VQF-like) on one gyro sample and, at rest, a zero-rate update.

    Low-pass filters (first order, time constant CO_REST_ALPHA_TAU) of gyro and acc; the sample
    is a rest candidate when |w - w_lp| < th_g, |w_lp - b| < th_g and |a - a_lp| < th_a; after
    CO_REST_MIN_T of candidates the gyro sample is used as a measurement of the bias:
    w_m - b = δb + v, v ~ N(0, CO_REST_VAR) per axis.
    """
    if st.rest_init == 0:
        st.gyr_lp[0] = w0
        st.gyr_lp[1] = w1
        st.gyr_lp[2] = w2
        st.acc_lp[0] = ax
        st.acc_lp[1] = ay
        st.acc_lp[2] = az
        st.rest_init = 1
        st.rest_start = -1
        return
    al = dt * co.rest_alpha_tau  # Euler step of the first-order low-pass, dt << tau
    if al > 1.0:
        al = 1.0
    st.gyr_lp[0] += al * (w0 - st.gyr_lp[0])
    st.gyr_lp[1] += al * (w1 - st.gyr_lp[1])
    st.gyr_lp[2] += al * (w2 - st.gyr_lp[2])
    st.acc_lp[0] += al * (ax - st.acc_lp[0])
    st.acc_lp[1] += al * (ay - st.acc_lp[1])
    st.acc_lp[2] += al * (az - st.acc_lp[2])
    thg = co.rest_th_gyr
    rest = ((w0 - st.gyr_lp[0]) ** 2 + (w1 - st.gyr_lp[1]) ** 2 + (w2 - st.gyr_lp[2]) ** 2
            < thg)
    if rest:
        rest = ((st.gyr_lp[0] - st.b[0]) ** 2 + (st.gyr_lp[1] - st.b[1]) ** 2
                + (st.gyr_lp[2] - st.b[2]) ** 2 < thg)
    if rest:
        rest = ((ax - st.acc_lp[0]) ** 2 + (ay - st.acc_lp[1]) ** 2
                + (az - st.acc_lp[2]) ** 2 < co.rest_th_acc)
    if rest:
        if st.rest_start < 0:
            st.rest_start = t
        elif t - st.rest_start >= co.rest_min_t:
            st.rest_sum[0] += w0
            st.rest_sum[1] += w1
            st.rest_sum[2] += w2
            st.rest_sum[3] += 1.0
            nk = st.rest_sum[3]
            if nk >= co.rest_decim:
                # the mean of nk samples: one update with var / nk (same information, cheaper)
                inv = 1.0 / nk
                var = co.rest_var * inv
                bias_update(st, W, 0, st.rest_sum[0] * inv - st.b[0], var)
                bias_update(st, W, 1, st.rest_sum[1] * inv - st.b[1], var)
                bias_update(st, W, 2, st.rest_sum[2] * inv - st.b[2], var)
                inject(st, W)
                st.n_rest += 1
                for k in range(4):
                    st.rest_sum[k] = 0.0
    else:
        st.rest_start = -1
        for k in range(4):
            st.rest_sum[k] = 0.0


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def inject(st: np.void, W: np.ndarray) -> None:
    """Inject the accumulated error state into the nominal state and clear it.

    The low-passed world-frame specific force is rotated with the attitude correction: it was
    built from samples rotated into the world with the uncorrected attitude, and a world-frame
    correction Exp(δθ) applies to them alike (f_w = R(q) a, q ← Exp(δθ) ⊗ q). Without this the
    filter would see its own corrections again in the filter memory and over-correct.
    """
    st.b[0] += W[W_DX + 3]
    st.b[1] += W[W_DX + 4]
    st.b[2] += W[W_DX + 5]
    dx = W[W_DX]
    dy = W[W_DX + 1]
    dz = W[W_DX + 2]
    quat_mul_left_exp(st.q, dx, dy, dz)
    # f <- Exp(d) f to second order (|d| is a fraction of a degree per update)
    fx = st.force_lp[0]
    fy = st.force_lp[1]
    fz = st.force_lp[2]
    cx = dy * fz - dz * fy
    cy = dz * fx - dx * fz
    cz = dx * fy - dy * fx
    st.force_lp[0] = fx + cx + 0.5 * (dy * cz - dz * cy)
    st.force_lp[1] = fy + cy + 0.5 * (dz * cx - dx * cz)
    st.force_lp[2] = fz + cz + 0.5 * (dx * cy - dy * cx)
    for i in range(6):
        W[W_DX + i] = 0.0


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def small_atan2(y: float, x: float) -> float:
    """atan2(y, x), by its odd series (to t^11, error < 1e-17) when |y| < 0.05 x."""
    if x > 0.0 and -0.05 * x < y < 0.05 * x:
        t = y / x
        t2 = t * t
        return t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 * (1.0 / 7.0 - t2 * (1.0 / 9.0
                                                                              - t2 / 11.0)))))
    return math.atan2(y, x)


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def acc_update(st: np.void, W: np.ndarray, co: np.void, t: int,
               ax: float, ay: float, az: float) -> tuple[float, bool]:
    """Gravity update from the low-passed world-frame specific force, with a chi2 gate.

    f_w = R(q) a is low-passed (first order, exact step 1 − exp(−dt/τ)) into f̄; its residual
    f̄ − g e_z = g e_z × δθ + w is the measurement, w the low-passed linear acceleration with
    variance σ² = σ_0² + c² · LP(|f_w − f̄|²). w is correlated over ~τ, so each update gets the
    variance σ² τ / dt: one independent measurement per τ whatever the sample rate.
    """
    quat_to_rot(st.q, W)
    g = co.g
    fx = W[0] * ax + W[1] * ay + W[2] * az
    fy = W[3] * ax + W[4] * ay + W[5] * az
    fz = W[6] * ax + W[7] * ay + W[8] * az
    tl = st.t_acc
    st.t_acc = t
    if tl < 0:
        st.force_lp[0] = fx
        st.force_lp[1] = fy
        st.force_lp[2] = fz
        st.force_var = 0.0
        return math.nan, True
    dt = (t - tl) * 1e-9
    if dt <= 0.0:
        return math.nan, True  # a second sample at the same stamp adds nothing to the filter
    rate = co.acc_lp_rate
    al = 1.0 - math.exp(-dt * rate)
    st.force_lp[0] += al * (fx - st.force_lp[0])
    st.force_lp[1] += al * (fy - st.force_lp[1])
    st.force_lp[2] += al * (fz - st.force_lp[2])
    ex = fx - st.force_lp[0]
    ey = fy - st.force_lp[1]
    ez = fz - st.force_lp[2]
    st.force_var += al * (ex * ex + ey * ey + ez * ez - st.force_var)
    var = co.acc_var + co.acc_motion_gain2 * st.force_var
    # world-frame residual r = f̄ - (0,0,g) = g e x dtheta:  r_x = -g dth_y,  r_y = g dth_x
    rx = st.force_lp[0]
    ry = st.force_lp[1]
    rz = st.force_lp[2] - g
    P = st.P
    g2 = g * g
    s00 = g2 * P[7] + var
    s01 = -g2 * P[1]
    s11 = g2 * P[0] + var
    det = s00 * s11 - s01 * s01
    nis = (rx * rx * s11 - 2.0 * rx * ry * s01 + ry * ry * s00) / det + rz * rz / var
    gate = co.acc_gate
    if gate > 0.0 and nis > gate:
        start = st.acc_rej_start
        if start < 0:
            st.acc_rej_start = t
            start = t
        if t - start <= co.acc_max_rej:
            st.n_acc_rej += 1
            return nis, False
        # rejected for the whole timeout: the filter, not the sensor, is wrong (a gyro that
        # saturated, an unmodelled jolt): covariance matching on the tilt block (E[r rᵀ] = S)
        inflate_tilt(st, 0.5 * (rx * rx + ry * ry) / g2 - var / g2)
        st.n_acc_forced += 1
    st.acc_rej_start = -1
    scale = 1.0 / (dt * rate)
    if scale < 1.0:
        scale = 1.0
    var_u = var * scale
    axis_update(st, W, 1, -g, rx, var_u)
    axis_update(st, W, 0, g, ry, var_u)
    inject(st, W)
    return nis, True


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _set_mag_reference(st: np.void, co: np.void, h: float, v: float, ux: float,
                       uy: float) -> None:
    """Take (horizontal norm h, vertical v, horizontal direction u) as the field reference."""
    st.mag_h = h
    st.mag_v = v
    st.mag_ux = ux
    st.mag_uy = uy
    n2 = h * h + v * v
    if co.mag_noise > 0.0 and n2 > 0.0:
        st.mag_dir_var = co.mag_noise ** 2 / n2
    else:
        st.mag_dir_var = co.mag_dir_var


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def take_original_reference(st: np.void, co: np.void, h: float, v: float) -> None:
    """The field (h, v) seen with the current attitude is the original reference and defines
    north (u = (0, 1)); it is also the reference in use. Called by the kernel for the first
    field and by AttitudeFilter.initialize."""
    _set_mag_reference(st, co, h, v, 0.0, 1.0)
    st.mag0_h = h
    st.mag0_v = v
    st.mag_ref_valid = 1
    st.mag_orig = 1


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def field_nis(h: float, v: float, rh: float, rv: float, dvar: float) -> float:
    """NIS (2 dof) of a world-frame field (h, v) against a reference (rh, rv): relative norm
    error and dip error, each with the field-direction variance dvar."""
    n = math.sqrt(h * h + v * v)
    nr = math.sqrt(rh * rh + rv * rv)
    if nr <= 0.0:
        return math.inf
    en = (n - nr) / nr
    ed = math.atan2(v * rh - h * rv, h * rh + v * rv)  # dip(m) - dip(ref)
    return (en * en + ed * ed) / dvar


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def mag_update(st: np.void, W: np.ndarray, co: np.void, t: int,
               mx: float, my: float, mz: float, w2: float) -> tuple[float, bool]:
    """Magnetometer: norm/dip test against the field references, then heading-only update.

    The test never looks at the horizontal direction (that is the heading being estimated):
    a field with the original norm and dip is always the original field, so a heading error
    can never be locked in. A field that differs for longer than CO_MAG_MAX_REJ becomes the
    reference in use (another room), taken with the current heading; the original one stays
    and is used again as soon as the field matches it.
    """
    if co.mag_skip_repeat > 0.5:
        if (st.mag_last_valid == 1 and mx == st.mag_last[0] and my == st.mag_last[1]
                and mz == st.mag_last[2]):
            return math.nan, True  # a held (repeated) sample carries no new information
        st.mag_last[0] = mx
        st.mag_last[1] = my
        st.mag_last[2] = mz
        st.mag_last_valid = 1
    quat_to_rot(st.q, W)
    vx = W[0] * mx + W[1] * my + W[2] * mz
    vy = W[3] * mx + W[4] * my + W[5] * mz
    vz = W[6] * mx + W[7] * my + W[8] * mz
    h2 = vx * vx + vy * vy
    h = math.sqrt(h2)
    tl = st.t_mag
    st.t_mag = t
    if tl >= 0 and t <= tl:
        # a second sample at the same stamp: the heading errors are correlated over
        # mag_corr_s (weight dt / τ = 0), it adds nothing (as for the accelerometer)
        return math.nan, True
    if st.mag_ref_valid == 0:
        # first field seen: it is the original reference and defines north (not a zero or
        # non-finite reading: a logger's placeholder before the sensor delivers)
        if not h2 + vz * vz > 0.0 or not math.isfinite(h2 + vz * vz):
            return math.nan, True
        take_original_reference(st, co, h, vz)
        return math.nan, True
    dvar = st.mag_dir_var
    gate = co.mag_gate
    nis = field_nis(h, vz, st.mag_h, st.mag_v, dvar)
    if gate > 0.0:
        nis0 = nis if st.mag_orig == 1 else field_nis(h, vz, st.mag0_h, st.mag0_v, dvar)
        if nis0 <= gate and st.mag_orig == 0:
            # the original field is back: use it (and its north) again
            _set_mag_reference(st, co, st.mag0_h, st.mag0_v, 0.0, 1.0)
            st.mag_orig = 1
            nis = nis0
        elif nis > gate:
            if st.mag_rej_start < 0:
                st.mag_rej_start = t
            st.mag_clean_start = -1
            # a new field must be stable (norm and dip, world frame) for mag_max_reject_s before
            # it becomes the reference: another room's field is, a magnet fixed to the sensor
            # or a sensor moving near one is not (its world-frame field turns with the sensor)
            if st.cand_start < 0 or field_nis(h, vz, st.cand_h, st.cand_v, dvar) > gate:
                st.cand_h = h
                st.cand_v = vz
                st.cand_start = t
            if t - st.cand_start <= co.mag_max_rej:
                st.n_mag_rej += 1
                st.mag_incons_start = -1
                return nis, False
            # a stable new field: it is the reference from now on; keep the current heading
            if h > 0.0:
                _set_mag_reference(st, co, h, vz, vx / h, vy / h)
            st.mag_orig = 0
            st.n_mag_newref += 1
            st.cand_start = -1
        elif st.mag_rej_start >= 0:
            # after a disturbance the field must pass the test for one correlation time before
            # it is used again: a sensor swept past a magnet crosses the reference's norm and
            # dip for a moment while its direction is still wrong
            if st.mag_clean_start < 0:
                st.mag_clean_start = t
            if t - st.mag_clean_start < co.mag_corr_t * 1e9:
                st.n_mag_rej += 1
                return nis, False
    st.mag_rej_start = -1
    st.mag_clean_start = -1
    # heading-only update: r = angle(ref) - angle(meas) in the horizontal plane, ref along
    # u = (ux, uy): r = atan2(u x v, u . v) (= atan2(vx, vy) for u = (0, 1))
    ux = st.mag_ux
    uy = st.mag_uy
    r = small_atan2(uy * vx - ux * vy, ux * vx + uy * vy)
    n2 = h2 + vz * vz
    hmin2 = co.mag_hmin ** 2 * n2
    hh2 = h2 if h2 > hmin2 else hmin2
    inv_h2 = 1.0 / hh2 if hh2 > 0.0 else 0.0
    # heading noise: field direction projected on the horizontal plane, plus latency |w| c
    hvar = dvar * n2 * inv_h2 + co.mag_gyr_gain ** 2 * w2
    h0 = -vz * vx * inv_h2
    h1 = -vz * vy * inv_h2
    # heading consistency: the low-passed residual of clean-field samples (before each update
    # corrects it) against its spread; inconsistent for a third of the correlation time -> the
    # filter has lost its heading: inflate the heading variance to the residual (covariance
    # matching); the slow correlation-time weighting alone would take ~τ P / σ² to correct it
    dt = (t - tl) * 1e-9 if tl >= 0 else 0.0
    tau = co.mag_corr_t
    al = 1.0 - math.exp(-3.0 * dt / tau) if tau > 0.0 else 1.0
    st.head_res_lp += al * (r - st.head_res_lp)
    P = st.P
    s_h = (h0 * (P[0] * h0 + P[1] * h1 + P[2]) + h1 * (P[6] * h0 + P[7] * h1
           + P[8]) + (P[12] * h0 + P[13] * h1 + P[14]) + hvar)
    rb = st.head_res_lp
    if co.mag_gate1 > 0.0 and rb * rb > co.mag_gate1 * s_h:
        if st.mag_incons_start < 0:
            st.mag_incons_start = t
        elif t - st.mag_incons_start >= tau * (1e9 / 3.0):
            inflate_heading(st, rb * rb - (s_h - P[14]))
            st.n_mag_recover += 1
            st.mag_incons_start = -1
            st.head_res_lp = 0.0
    else:
        st.mag_incons_start = -1
    if dt <= 0.0:
        # the first sample after initialisation: the initial heading was taken from it (and
        # its neighbours), an update would count it twice
        return nis, True
    scale = tau / dt
    if scale < 1.0:
        scale = 1.0
    scalar_update(st, W, h0, h1, 1.0, r, hvar * scale, co.mag_tilt_lock > 0.5)
    inject(st, W)
    return nis, True


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def inflate_tilt(st: np.void, target: float) -> None:
    """Covariance matching on the tilt: add δ to both tilt variances so that their mean becomes
    target (if larger). An additive impulse of process noise, so P stays positive definite and
    the smoother can add the same δ to its prediction (kept in st.extra_tilt)."""
    P = st.P
    d = target - 0.5 * (P[0] + P[7])
    if not d > 0.0:
        return
    P[0] += d
    P[7] += d
    st.extra_tilt += d


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def inflate_heading(st: np.void, target: float) -> None:
    """Covariance matching on the heading: scale the heading row and column of P so that its
    variance becomes target (if larger). A congruence with diag(1, 1, s, 1, 1, 1): P stays
    positive definite and the heading keeps its correlation with the bias, so the updates that
    follow correct the bias that drifted it too. The added variance is kept in st.extra_head
    (an impulse of process noise at this time for the smoother)."""
    P = st.P
    v = P[14]
    if not (target > v > 0.0):
        return
    s = math.sqrt(target / v)
    for k in range(6):
        if k != 2:
            P[6 * 2 + k] *= s
            P[6 * k + 2] *= s
    P[14] = target
    st.extra_head += target - v


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _finite(st: np.void) -> bool:
    """True if q, b and diag(P) are finite."""
    q = st.q
    b = st.b
    s = q[0] + q[1] + q[2] + q[3] + b[0] + b[1] + b[2]
    s += st.P[0] + st.P[7] + st.P[14] + st.P[21] + st.P[28] + st.P[35]
    return s - s == 0.0


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _write_nan(k0: int, k1: int, out_q: np.ndarray, out_b: np.ndarray, out_pd: np.ndarray,
               out_P: np.ndarray) -> None:
    """Mark output rows k0..k1-1 as not written (NaN; a gyro stamp repeated by the next)."""
    for k in range(k0, k1):
        if out_P.shape[0] > 0:
            for a in range(6):
                for b in range(6):
                    out_P[k, a, b] = math.nan
        for j in range(4):
            out_q[k, j] = math.nan
        for j in range(3):
            out_b[k, j] = math.nan
        for j in range(6):
            out_pd[k, j] = math.nan


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _write_out(st: np.void, k: int, out_q: np.ndarray, out_b: np.ndarray,
               out_pd: np.ndarray, out_P: np.ndarray) -> None:
    """Copy q, b, diag(P) (and P if out_P is not empty) into output row k."""
    if out_P.shape[0] > 0:
        for a in range(6):
            for b in range(6):
                out_P[k, a, b] = st.P[6 * a + b]
    for j in range(4):
        out_q[k, j] = st.q[j]
    for j in range(3):
        out_b[k, j] = st.b[j]
    for j in range(6):
        out_pd[k, j] = st.P[7 * j]


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _store_row(st: np.void, store: np.ndarray, store_P: np.ndarray, store_ti: np.ndarray,
               j: int, t: int, ig: int) -> None:
    """Save the filtered state (before a propagation) for the smoother.

    q, b in float64 (the smoothed state is the filtered one plus a correction); P's upper
    triangle in float32 (the backward pass recomputes P_p from it in float64, so the smoother
    stays the exact RTS of a P_f rounded to 6e-8 relative, far below its uncertainty); the state
    time t and the index ig of the gyro sample that propagates from it (dt and ω are
    recomputed from the streams, bit-identical to the forward pass).
    """
    for c in range(4):
        store[j, c] = st.q[c]
    for c in range(3):
        store[j, 4 + c] = st.b[c]
    # covariance-matching impulses since the previous row (applied at this row's time)
    store[j, 7] = st.extra_tilt
    store[j, 8] = st.extra_head
    st.extra_tilt = 0.0
    st.extra_head = 0.0
    c = 0
    for a in range(6):
        for b in range(a, 6):
            store_P[j, c] = st.P[6 * a + b]
            c += 1
    store_ti[j, 0] = t
    store_ti[j, 1] = ig


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def backdate_impulse(store: np.ndarray, store_ti: np.ndarray, ns: int, col: int, d: float,
                     row: int, t_err: int) -> bool:
    """Add a covariance-matching impulse d (store column col) to the last stored row at or
    before t_err, searching back from row; the filter could only add it when it found out.
    Row r's impulse is read for the prediction into row r, so r >= 1 (row 0 has none: an
    impulse there would be lost). False while fewer than two rows are stored (the impulse then
    stays with the row being accumulated)."""
    if ns <= 1:
        return False
    r = row if row >= 1 else 1
    while r > 1 and store_ti[r, 0] > t_err:
        r -= 1
    store[r, col] += d
    return True


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, _nrt=False)
def run_kernel(t_gyr: np.ndarray, gyr: np.ndarray, t_acc: np.ndarray, acc: np.ndarray,
               t_mag: np.ndarray, mag: np.ndarray, co: np.void, st: np.void, W: np.ndarray,
               out_q: np.ndarray, out_b: np.ndarray, out_pd: np.ndarray, out_P: np.ndarray,
               nis_acc: np.ndarray, acc_ok: np.ndarray, nis_mag: np.ndarray,
               mag_ok: np.ndarray, store: np.ndarray, store_P: np.ndarray,
               store_ti: np.ndarray,
               info: np.ndarray) -> None:
    """Merge the three sorted streams on the fly and run the filter over them.

    info (int64, 6) on return: status, stream index of the failing event, acc consumed, mag
    consumed, smoother rows on the store. Given: info[4] the rows already on the store (a pass
    run in chunks continues it; 0 otherwise), info[5] = 1 when more chunks of the same pass
    follow (the store's final row waits for the last one).
    Measurements stamped after the last gyro sample are left unconsumed (the caller keeps them
    for the next chunk). On ties the order is gyro, acc, mag.
    """
    ng = t_gyr.shape[0]
    na = t_acc.shape[0]
    nm = t_mag.shape[0]
    use_mag = co.use_mag > 0.5
    do_store = store.shape[0] > 0
    t_end = t_gyr[ng - 1] if ng > 0 else np.int64(-(2**62))
    big = np.int64(2**62)
    ig = 0
    ia = 0
    im = 0
    ns = info[4]
    kw = -1  # last output row written; rows skipped over are set to NaN (outputs come empty)
    info[0] = STATUS_OK
    do_rest = co.rest_var > 0.0
    while True:
        tg = t_gyr[ig] if ig < ng else big
        ta = t_acc[ia] if (ia < na and t_acc[ia] <= t_end) else big
        tm = t_mag[im] if (use_mag and im < nm and t_mag[im] <= t_end) else big
        if tg == big and ta == big and tm == big:
            break
        if tg <= ta and tg <= tm:
            t = tg
            kind = 0
        elif ta <= tm:
            t = ta
            kind = 1
        else:
            t = tm
            kind = 2
        tl = st.t
        if t > tl:
            if ig > 0 and t_gyr[ig - 1] == tl:
                if ig - 1 > kw + 1:
                    _write_nan(kw + 1, ig - 1, out_q, out_b, out_pd, out_P)
                _write_out(st, ig - 1, out_q, out_b, out_pd, out_P)
                kw = ig - 1
            # propagate to t with the gyro sample that covers (t_last, t]: the next one
            w0, w1, w2 = interval_rate(st.t_gyr, st.gyr_last[0], st.gyr_last[1],
                                       st.gyr_last[2], t_gyr[ig], gyr[ig, 0], gyr[ig, 1],
                                       gyr[ig, 2], tl, t, co.gyr_interp > 0.5)
            dt = (t - tl) * 1e-9
            if do_store:
                _store_row(st, store, store_P, store_ti, ns, tl, ig)
                ns += 1
            propagate(st, W, co, w0, w1, w2, dt)
            st.t = t
            if not _finite(st):
                info[0] = STATUS_GYR
                info[1] = ig
                break
        if kind == 0:
            st.gyr_last[0] = gyr[ig, 0]
            st.gyr_last[1] = gyr[ig, 1]
            st.gyr_last[2] = gyr[ig, 2]
            if do_rest and st.acc_last_valid == 1 and st.t_gyr >= 0:
                rest_step(st, W, co, t, (t - st.t_gyr) * 1e-9, gyr[ig, 0],
                          gyr[ig, 1], gyr[ig, 2], st.acc_last[0], st.acc_last[1],
                          st.acc_last[2])
            st.t_gyr = t
            ig += 1
        elif kind == 1:
            st.acc_last[0] = acc[ia, 0]
            st.acc_last[1] = acc[ia, 1]
            st.acc_last[2] = acc[ia, 2]
            st.acc_last_valid = 1
            e0 = st.extra_tilt
            rs = st.acc_rej_start
            nis, ok = acc_update(st, W, co, t, acc[ia, 0], acc[ia, 1], acc[ia, 2])
            if do_store:
                if st.acc_rej_start == t:
                    st.acc_rej_row = ns
                elif (st.extra_tilt > e0 and 0 <= st.acc_rej_row < ns
                      and backdate_impulse(store, store_ti, ns, 7, st.extra_tilt - e0,
                                           st.acc_rej_row,
                                           rs - np.int64(1e9 / co.acc_lp_rate))):
                    # the tilt went wrong before the rejections began (the low-passed force
                    # shows it about τ late): the smoother's impulse now sits there
                    st.extra_tilt = e0
            nis_acc[ia] = nis
            acc_ok[ia] = ok
            ia += 1
            if not _finite(st):
                info[0] = STATUS_ACC
                info[1] = ia - 1
                break
        else:
            wlx = st.gyr_last[0] - st.b[0]
            wly = st.gyr_last[1] - st.b[1]
            wlz = st.gyr_last[2] - st.b[2]
            e0 = st.extra_head
            nis, ok = mag_update(st, W, co, t, mag[im, 0], mag[im, 1], mag[im, 2],
                                 wlx * wlx + wly * wly + wlz * wlz)
            if do_store:
                if st.mag_incons_start == t:
                    st.mag_incons_row = ns
                elif (st.extra_head > e0 and 0 <= st.mag_incons_row < ns
                      and backdate_impulse(store, store_ti, ns, 8, st.extra_head - e0,
                                           st.mag_incons_row, store_ti[st.mag_incons_row, 0])):
                    st.extra_head = e0  # lost when the inconsistent residuals began
            nis_mag[im] = nis
            mag_ok[im] = ok
            im += 1
            if not _finite(st):
                info[0] = STATUS_MAG
                info[1] = im - 1
                break
    if info[0] == STATUS_OK and ng > 0 and st.t == t_gyr[ng - 1]:
        if ng - 1 > kw + 1:
            _write_nan(kw + 1, ng - 1, out_q, out_b, out_pd, out_P)
        _write_out(st, ng - 1, out_q, out_b, out_pd, out_P)
        kw = ng - 1
    _write_nan(kw + 1, ng, out_q, out_b, out_pd, out_P)
    if do_store and info[0] == STATUS_OK and info[5] == 0:
        _store_row(st, store, store_P, store_ti, ns, st.t, ng)
        ns += 1
    info[2] = ia
    info[3] = im
    info[4] = ns


# ---- RTS smoother ----------------------------------------------------------------------------


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _load_P(store_P: np.ndarray, j: int, P: np.ndarray) -> None:
    """Unpack the upper-triangle covariance of smoother row j into the 6x6 array P."""
    c = 0
    for a in range(6):
        for b in range(a, 6):
            v = np.float64(store_P[j, c])
            P[a, b] = v
            P[b, a] = v
            c += 1


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _row_slot(store_ti: np.ndarray, j: int, t_gyr: np.ndarray) -> int:
    """Output row of smoother row j: the gyro sample whose stamp is the row's time, or -1."""
    ig = store_ti[j, 1]
    return ig - 1 if (ig > 0 and t_gyr[ig - 1] == store_ti[j, 0]) else -1


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
def _chol_solve6(A: np.ndarray, B: np.ndarray, L: np.ndarray) -> bool:
    """Solve A X = B in place (X -> B) for SPD 6x6 A by Cholesky; False if not PD.

    The reciprocals of L's diagonal are kept in the diagonal of L (multiplications instead of
    72 divisions in the triangular solves).
    """
    for i in range(6):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = 1.0 / math.sqrt(s)
            else:
                L[i, j] = s * L[j, j]
    for c in range(6):
        for i in range(6):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * B[k, c]
            B[i, c] = s * L[i, i]
        for i in range(5, -1, -1):
            s = B[i, c]
            for k in range(i + 1, 6):
                s -= L[k, i] * B[k, c]
            B[i, c] = s * L[i, i]
    return True


@njit(cache=True, fastmath=False, error_model="numpy", boundscheck=False, _nrt=False)
def rts_kernel(store: np.ndarray, store_P: np.ndarray, store_ti: np.ndarray, ns: int,
               t_gyr: np.ndarray, gyr: np.ndarray, co: np.void,
               sm_q: np.ndarray, sm_b: np.ndarray, sm_pd: np.ndarray,
               written: np.ndarray, wk6: np.ndarray, wk: np.ndarray, st: np.void) -> int:
    """Rauch–Tung–Striebel backward pass in the error state; returns the failing row or -1.

    For each stored propagation step j (filtered state x_f, P_f before it, gyro w, dt):
    x_p = f(x_f), P_p = Phi P_f Phi^T + Q, C = P_f Phi^T P_p^-1,
    dx = [Log(q_s ⊗ q_p^-1); b_s - b_p], x_s = x_f ⊞ C dx, P_s = P_f + C (P_s' - P_p) C^T.
    """
    # work arrays and a work state from the caller (no allocation: the kernel runs without NRT
    # refcounting)
    W = wk[0:W_LEN]
    o = W_LEN
    qs = wk[o:o + 4]
    bs = wk[o + 4:o + 7]
    g = wk[o + 7:o + 16]
    dx = wk[o + 16:o + 22]
    corr = wk[o + 22:o + 28]
    Pf = wk6[0]
    Pp = wk6[1]
    Ps = wk6[2]
    M = wk6[3]
    D = wk6[4]
    L = wk6[5]
    interp = co.gyr_interp > 0.5
    j = ns - 1
    for c in range(4):
        qs[c] = store[j, c]
    for c in range(3):
        bs[c] = store[j, 4 + c]
    _load_P(store_P, j, Ps)
    slot = _row_slot(store_ti, j, t_gyr)
    if slot >= 0:
        for c in range(4):
            sm_q[slot, c] = qs[c]
        for c in range(3):
            sm_b[slot, c] = bs[c]
        for c in range(6):
            sm_pd[slot, c] = Ps[c, c]
        written[slot] = True
    for j in range(ns - 2, -1, -1):
        # recompute the prediction exactly as the forward pass did
        for c in range(4):
            st.q[c] = store[j, c]
        for c in range(3):
            st.b[c] = store[j, 4 + c]
        _load_P(store_P, j, Pf)
        for a in range(6):
            for b in range(6):
                st.P[6 * a + b] = Pf[a, b]
        dt = (store_ti[j + 1, 0] - store_ti[j, 0]) * 1e-9
        ig = store_ti[j, 1]
        quat_to_rot(st.q, W)
        for c in range(9):
            g[c] = -W[c] * dt
        if ig > 0:
            w0, w1, w2 = interval_rate(t_gyr[ig - 1], gyr[ig - 1, 0], gyr[ig - 1, 1],
                                       gyr[ig - 1, 2], t_gyr[ig], gyr[ig, 0], gyr[ig, 1],
                                       gyr[ig, 2], store_ti[j, 0], store_ti[j + 1, 0], interp)
        else:
            w0, w1, w2 = gyr[ig, 0], gyr[ig, 1], gyr[ig, 2]
        propagate(st, W, co, w0, w1, w2, dt)
        for a in range(6):
            for b in range(6):
                Pp[a, b] = st.P[6 * a + b]
        # the filter's covariance-matching impulses at the next row's time are process noise
        Pp[0, 0] += store[j + 1, 7]
        Pp[1, 1] += store[j + 1, 7]
        Pp[2, 2] += store[j + 1, 8]
        # M = Phi P_f  (Phi = [[I, G], [0, I]]) ; C^T = P_p^-1 Phi P_f
        for a in range(6):
            for b in range(6):
                M[a, b] = Pf[a, b]
        for a in range(3):
            for b in range(6):
                s = 0.0
                for k in range(3):
                    s += g[3 * a + k] * Pf[3 + k, b]
                M[a, b] += s
        if not _chol_solve6(Pp, M, L):
            return j
        # M now holds C^T ; dx = smoothed(j+1) minus predicted
        # Log(q_s ⊗ q_p^-1)
        pw = st.q[0]
        px = -st.q[1]
        py = -st.q[2]
        pz = -st.q[3]
        ew = qs[0] * pw - qs[1] * px - qs[2] * py - qs[3] * pz
        ex = qs[0] * px + qs[1] * pw + qs[2] * pz - qs[3] * py
        ey = qs[0] * py - qs[1] * pz + qs[2] * pw + qs[3] * px
        ez = qs[0] * pz + qs[1] * py - qs[2] * px + qs[3] * pw
        if ew < 0.0:
            ew = -ew
            ex = -ex
            ey = -ey
            ez = -ez
        vn = math.sqrt(ex * ex + ey * ey + ez * ez)
        f = 2.0 if vn < 1e-12 else 2.0 * math.atan2(vn, ew) / vn
        dx[0] = f * ex
        dx[1] = f * ey
        dx[2] = f * ez
        dx[3] = bs[0] - st.b[0]
        dx[4] = bs[1] - st.b[1]
        dx[5] = bs[2] - st.b[2]
        # corr = C dx
        for a in range(6):
            s = 0.0
            for k in range(6):
                s += M[k, a] * dx[k]
            corr[a] = s
        # P_s,j = P_f + C (P_s - P_p) C^T
        for a in range(6):
            for b in range(6):
                D[a, b] = Ps[a, b] - Pp[a, b]
        for a in range(6):
            for b in range(6):
                s = 0.0
                for k in range(6):
                    s += D[a, k] * M[k, b]
                L[a, b] = s  # (Ps - Pp) C^T
        for a in range(6):
            for b in range(a, 6):
                s = Pf[a, b]
                for k in range(6):
                    s += M[k, a] * L[k, b]
                Ps[a, b] = s
                Ps[b, a] = s
        for c in range(4):
            st.q[c] = store[j, c]
        for c in range(3):
            st.b[c] = store[j, 4 + c]
        quat_mul_left_exp(st.q, corr[0], corr[1], corr[2])
        for c in range(4):
            qs[c] = st.q[c]
        for c in range(3):
            bs[c] = st.b[c] + corr[3 + c]
        slot = _row_slot(store_ti, j, t_gyr)
        if slot >= 0:
            for c in range(4):
                sm_q[slot, c] = qs[c]
            for c in range(3):
                sm_b[slot, c] = bs[c]
            for c in range(6):
                sm_pd[slot, c] = Ps[c, c]
            written[slot] = True
    return -1
