r"""Error-state (multiplicative) EKF for orientation, with an RTS smoother.

Conventions
-----------
* Quaternion ``q = (w, x, y, z)``, Hamilton, scalar first, **body-to-world**: ``R(q)`` maps body
  vectors to the world frame; ``scipy.spatial.transform.Rotation.from_quat(q[[1, 2, 3, 0]])``
  is the same rotation.
* World frame ENU (x east, y north — magnetic north as seen by the magnetometer at start —,
  z up). Gravity ``g = (0, 0, -9.81)``: an accelerometer at rest reads ``e = (0, 0, +9.81)``
  in the world, i.e. ``R(q)^T e`` in the body.
* Units: rad/s, m/s², µT (any unit for the magnetometer, ``mag_noise`` in the same unit), time
  stamps int64 ns, ``dt`` in float seconds from the stamps (never an assumed rate).

State (order matters: it is the order of P)
--------------------------------------------
nominal ``x = (q, b_g)``; error state ``δx = (δθ, δb)`` in R⁶ with the attitude error in the
**world** frame, ``q_true = Exp(δθ) ⊗ q``, ``b_true = b + δb``; covariance ``P`` (6×6) of δx.
The world-frame error makes the accelerometer see only (δθ_x, δθ_y) and the heading error be
δθ_z, which is what the metrics below and the heading-only magnetometer update need.

Time update (which instant a gyro sample stands for)
----------------------------------------------------
By default (``gyro_point_samples: false``) a gyro sample stands for the rate over the interval
before its stamp and is held over it: the convention of VQF, Madgwick, x-io Fusion and of
qmt's ``quatToGyrStrapdown``, with which optical truth is commonly synchronised (the truth's
rotation from the previous frame to this one). With ``gyro_point_samples: true`` the samples
are instants of a continuous rate (RepoIMU aligns its truth so, see its README) and the rate
over (t_a, t_b] is interpolated linearly to the interval's midpoint (midpoint rule, second
order). Using the wrong one shifts the gyro by half a sample step: 1–2° transients at 5 rad/s
and 90 Hz (RepoIMU, smoothed mean 2.00° with the held convention vs 1.63° with the right one;
``bench_attitude_real.py --held-gyro``), 0.2° of inclination RMS on 286 Hz vigorous motion.
``q ← q ⊗ Exp(ω̄ dt)``, ``ω̄ = ω − b``, ``Exp(v) = (cos(|v|/2), sin(|v|/2) v/|v|)``,
renormalised. Error dynamics
``δθ̇ = −R(q) (δb + n_g)``, ``δḃ = n_b`` give

    Φ = [[I, G], [0, I]],  G = −R(q_k) dt,   Q = diag((σ_g² + c_s² |ω̄|²) dt I, σ_b² dt I)

(``c_s = gyro_scale_noise``: rate-dependent noise for scale-factor / misalignment errors, which
grow with the rotation rate; the O(σ_b² dt²) cross terms are below 1e-12 and left out). P is
propagated by 3×3 blocks: ``A' = A + G Cᵀ + C Gᵀ + G B Gᵀ + Q_θ``, ``C' = C + G B``,
``B' = B + σ_b² dt I``. A measurement stamped between gyro samples is processed after
propagating to its own stamp.

Fast rotation (checked for issue 10, up to 20 rad/s at 286 Hz, |ω| dt ≈ 0.07 rad): with the
error in the world frame, ``Φ_θθ = I`` exactly and the white part of ``Q_θ`` is exact (isotropic
noise is rotation invariant), so large ω dt does not degrade the attitude block. The bias
coupling uses R at the start of the interval instead of ``∫ R dτ / dt``: a relative error of
~|ω| dt / 2 (3.5 % at 20 rad/s, 286 Hz) on a term that matters only through the bias. The
nominal step is exact for a held rate; for interval-mean samples of a coning motion the
residual (the two-sample coning term ``Δθ_{k−1} × Δθ_k / 12``) was below 0.13° over a 150 s
``rotation_extreme`` trial (fusecli.simulate.imu_realistic), so it is not applied.

Accelerometer: gravity from the low-passed world-frame specific force
----------------------------------------------------------------------
Why: during hand-held or pendulum motion the linear acceleration is large (±1–1.5 g) and
time-correlated for seconds, so a raw sample is not "gravity plus white noise", and a χ² gate
on it lets 6–8 m/s² errors through as tilt. But the velocity of such motion is bounded, so the
world-frame linear acceleration averages out: ``LP_τ(a_lin)(t) = (v(t) − v̄_τ(t)) / τ`` for a
first-order low-pass, at most 2 |v|max / τ. Hence (as in VQF) the measurement is the
world-frame specific force ``f_w = R(q) y_acc`` low-passed (``acc_lp_tau``, exact step
``α = 1 − exp(−dt/τ)``) into ``f̄``; its residual

    r = f̄ − g e_z ≈ g e_z × δθ + w:   r_x = −g δθ_y,  r_y = g δθ_x   (H on δθ only)

where ``w`` is the low-passed linear acceleration. Every attitude correction δθ injected into q
is applied to ``f̄`` too (``f̄ ← Exp(δθ) f̄``): the samples in the filter memory were rotated
with the uncorrected attitude and a world-frame correction applies to them alike, so the filter
never sees its own corrections again (the role of VQF's separate inertial frame).
Noise ``σ² = acc_noise² + acc_motion_gain² · LP_τ(|f_w − f̄|²)``: a floor (calibration
residual) plus a fraction of the motion intensity. ``w`` is correlated over ~τ, so each update
gets ``σ² · τ/dt``: one independent measurement per τ whatever the sample rate (a logger that
repeats held samples does not add information). The χ² gate (3 dof, ``r_z`` the norm error
included) uses the instantaneous σ². This is not a white-noise model: on a model-matched
simulation the filter is consistent only with ``acc_lp_tau`` below the sample step (the raw
measurement, tested so); the tilt NEES on real data is printed by bench_attitude_real.py.

Gate timeout with covariance matching: an accelerometer rejected continuously for
``acc_max_reject_s`` means the *filter* is wrong (a saturated gyro, an unmodelled jolt), not
the sensor: δ is added to both tilt variances so that their mean matches the residual
(E[r rᵀ] = S), and the update is applied. The δ is an impulse of process noise: P stays
positive definite, and the smoother adds the same δ to its prediction, back-dated to the last
state at or before ``acc_lp_tau`` ahead of the rejections' start (the low-passed force shows a
tilt error about τ late; at the earliest the second stored state). Between that time and the
timeout the smoother's model has the impulse and the filter's did not, so smoothed variances
there can exceed the filtered ones.

Rest (zero-rate pseudo-measurement, VQF-like)
---------------------------------------------
First-order low-pass filters (``rest_filter_tau``, Euler steps ``x += dt/τ (u − x)``) of gyro
and accelerometer; a gyro sample is a rest candidate when ``|ω − ω_lp| < th_g``,
``|ω_lp − b| < th_g`` and ``|a − a_lp| < th_a``. After ``rest_min_s`` of candidates the mean ω̄
of ``rest_decimation`` gyro samples is a measurement of the bias: ``ω̄ − b = δb + v``,
``v ~ N(0, rest_gyro_noise² / n)`` per axis (scalar Joseph updates on the bias rows).

Magnetometer (heading only; a reference that cannot lock in a heading error)
----------------------------------------------------------------------------
References: the *original* field (horizontal norm and vertical component, world frame), taken at
initialisation, whose horizontal direction defines north, and the reference *in use* (equal to
it unless the field changed for good). Samples identical to the previous one are skipped
(``mag_skip_repeats``), and so is a second sample at the same stamp (its weight dt/τ is 0).
Unit-free noise: the field direction has std ``σ_d = mag_dir_noise``
(rad; or ``mag_noise / |m_ref|`` when ``mag_noise`` is given in the sensor's unit).

* **Disturbance test** (χ², 2 dof, false-alarm rate ``mag_gate_alpha``): the relative norm error
  ``(|m| − |m_ref|) / |m_ref|`` and the dip error, each with variance σ_d². It never looks at the
  horizontal direction (that is the heading being estimated), so a field with the original norm
  and dip is always taken as the original field: a drifted heading is corrected, never adopted.
  A disturbance that only turns the horizontal direction is indistinguishable from a heading
  change and is not rejected; the correlation-time weighting limits what it does.
* A field matching the original reference makes it the reference in use again (with its north).
  A rejected field that stays stable in the world frame (norm and dip within the test of a
  candidate taken from it) for ``mag_max_reject_s`` becomes the reference in use (another room),
  taken with the current heading, so the heading does not jump. The world-frame field of a
  magnet fixed to the sensor, or of a sensor moving near one, turns with the sensor and never
  becomes such a candidate: it is rejected for as long as it lasts (gyro-only heading).
* **Clean-field wait**: after a rejection the field must pass the test for ``mag_corr_s``
  before it is used again (a sensor swept past a magnet crosses the reference's norm and dip
  for a moment while its direction is still wrong); those samples count as rejected.
* **Update**: the heading residual ``r = atan2(m_w × u, u · m_w)`` in the horizontal plane
  (``m_w = R(q) y_mag``, u the reference's horizontal direction, ``a × b = a_x b_y − a_y b_x``;
  ``atan2(m_x, m_y)`` for the original north ``u = (0, 1)``), linearised
  ``r ≈ δθ_z − m_z (m_x δθ_x + m_y δθ_y) / h²`` (h² floored as in the variance), variance
  ``σ_ψ² = σ_d² |m|² / max(h, mag_min_horizontal |m|)² + (mag_gyro_gain |ω̄|)²`` (direction noise
  projected on the horizontal plane; the latency of a held magnetometer grows with the rate),
  given as ``σ_ψ² · max(1, mag_corr_s / dt)`` (field distortions are correlated over
  ``mag_corr_s``).
  With ``mag_tilt_lock`` (default) the gain rows of δθ_x, δθ_y are zero: a magnetic error can
  never tilt the inclination (the Joseph form keeps P exact for this sub-optimal gain).
* **Heading recovery**: the residual r of accepted samples is low-passed (time constant
  ``mag_corr_s / 3``, exact step) into r̄; when ``r̄²`` exceeds the χ²(1) quantile
  (``1 − mag_gate_alpha``) times one sample's heading innovation variance s_ψ for
  ``mag_corr_s / 3`` on end, the filter has lost its heading (gyro errors during a
  disturbance): the heading row and column of P are scaled (a congruence, so P stays positive
  definite and keeps the heading–bias correlation) so that s_ψ matches ``r̄²`` (to first order),
  and the next updates pull the heading back within seconds. The added variance is a
  process-noise impulse for the smoother, back-dated to the state where the inconsistency
  began (as for the tilt, smoothed variances can exceed filtered ones in between).

Defaults, physically read: ``gyro_scale_noise`` 0.01 √s is a 1 % scale/misalignment error
correlated over ~1 s (consumer MEMS after factory calibration; RepoIMU's gyro/Vicon gains are
0.4–1.1 % off); ``acc_lp_tau`` 1 s and ``acc_motion_gain`` 0.2 were chosen on the RepoIMU
pendulum recordings with optical truth (``benchmarks/bench_attitude_real.py``; a flat optimum)
together with the realistic suite and a simulated minute of 1–1.5 g shaking
(``tests/filters/test_attitude_scenarios.py``), on which a larger gain or τ tilts by 5–15°. The
acc gate (5 %, 0.25 s timeout) matters where the gyro saturates (RepoIMU segment 3): a tilt
error of tens of degrees is then matched in P within a quarter of a second instead of being
worked off over ~15 s. The rest logic follows VQF's published defaults.

Covariance update: Joseph form ``P = (I − K H) P (I − K H)ᵀ + K R Kᵀ``, symmetrised, after
which the error state is injected (``q ← Exp(K r)_θ ⊗ q``, ``b ← b + (K r)_b``; the reset Jacobian
``I − [δθ/2]×`` is taken as I). Non-finite state → :class:`fusecli.errors.NumericalError` naming
the sample time and the update that produced it (the kernel returns a status code).

Smoother (offline): Rauch–Tung–Striebel over the error state around the filtered nominal
trajectory — see :func:`fusecli.filters.attitude_kernel.rts_kernel`. It stores per
propagation step q, b and the covariance-matching impulses (float64), P's upper triangle
(float32) and the state time and gyro index (int64; dt and ω are recomputed from the streams):
172 B/sample.

Initialisation: mean of the accelerometer (and magnetometer) samples in the first
``init_window_s``: tilt from gravity (body z of the world = a/|a|), heading from the horizontal
magnetic field (world x = m × a / |m × a|, east); without magnetometer the heading is the one of
the shortest rotation taking body z to the measured up, and its σ is π.

Design (VQF style): :class:`AttitudeParams` (frozen, user-facing), coefficients derived once
(:func:`attitude_coefficients`), mutable state :class:`AttitudeState` (arrays, copyable).

Public API
----------
``AttitudeParams``, ``AttitudeState``, ``AttitudeResult``, ``AttitudeFilter`` (chunked online
processing with ``save()``/``restore()``), ``run_attitude(t_gyr_ns, gyr, t_acc_ns, acc,
t_mag_ns=None, mag=None, params=AttitudeParams(), smoother=False) -> AttitudeResult``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fusecli import progress
from fusecli.errors import InputError, NumericalError
from fusecli.filters import attitude_kernel as ak

__all__ = [
    "POSITIVE_PARAMS",
    "AttitudeFilter",
    "AttitudeParams",
    "AttitudeResult",
    "AttitudeState",
    "attitude_coefficients",
    "chi2_quantile",
    "gate_threshold",
    "run_attitude",
]


#: AttitudeParams fields that must be > 0 (the other numbers are >= 0; 0 often means "off",
#: mag_noise 0 = use mag_dir_noise). One list for the dataclass and the config layer.
POSITIVE_PARAMS = ("gyro_noise", "acc_noise", "acc_lp_tau", "mag_dir_noise", "mag_corr_s",
                   "gravity", "init_tilt_std", "init_heading_std", "init_bias_std",
                   "rest_filter_tau", "rest_decimation")


@dataclass(frozen=True)
class AttitudeParams:
    """Parameters of the attitude EKF (SI units; see the module docstring for their roles)."""

    gyro_noise: float = 1.5e-4  # gyro white-noise density [rad/s/√Hz]
    gyro_bias_rw: float = 5e-5  # gyro bias random walk [rad/s²/√Hz]
    gyro_scale_noise: float = 0.01  # rate-dependent gyro noise [√s]: σ_g² += (c |ω|)² (scale)
    gyro_point_samples: bool = False  # True: samples are instants (interpolate); False: a
    #                                   sample is the rate over the interval before it (held)
    acc_noise: float = 0.05  # error floor of the low-passed specific force [m/s²]
    acc_lp_tau: float = 1.0  # time constant of the world-frame accelerometer low-pass [s]
    acc_motion_gain: float = 0.2  # σ_acc += c · RMS(f_w − f̄): residual linear acceleration [-]
    acc_gate_alpha: float = 0.05  # false-alarm rate of the acc χ² gate (0: no gate)
    acc_max_reject_s: float = 0.25  # rejected this long: the filter is wrong, match P [s]
    use_mag: bool = True
    mag_noise: float = 0.0  # magnetometer noise in its own unit (0: use mag_dir_noise)
    mag_dir_noise: float = 0.03  # std of the field direction (distortion, calibration) [rad]
    mag_corr_s: float = 3.0  # correlation time of the heading errors [s]
    mag_gate_alpha: float = 1e-4  # false-alarm rate of the norm/dip χ² test (0: no test)
    mag_max_reject_s: float = 20.0  # a new field stable this long becomes the reference [s]
    mag_tilt_lock: bool = True
    mag_min_horizontal: float = 0.1  # floor of |m_h| / |m| in the heading noise [-]
    mag_gyro_gain: float = 0.01  # [s] heading noise std += c |ω| (latency, held samples)
    mag_skip_repeats: bool = True  # skip magnetometer samples identical to the previous one
    gravity: float = 9.81
    init_window_s: float = 0.05
    init_tilt_std: float = 0.05  # [rad]
    init_heading_std: float = 0.2  # [rad] with magnetometer; π without
    init_bias_std: float = 0.02  # [rad/s]
    rest_gyro_noise: float = 3e-3  # zero-rate update std per gyro sample at rest [rad/s] (0: off)
    rest_th_gyr: float = 0.035  # rest: |ω − ω_lp|, |ω_lp − b| below [rad/s] (2 °/s)
    rest_th_acc: float = 0.5  # rest: |a − a_lp| below [m/s²]
    rest_min_s: float = 1.5  # rest confirmed after [s]
    rest_filter_tau: float = 0.5  # time constant of the rest low-pass filters [s]
    rest_decimation: int = 8  # zero-rate update from the mean of this many rest samples

    def __post_init__(self) -> None:
        """Validate ranges."""
        for name in POSITIVE_PARAMS:
            if name == "rest_decimation":
                continue  # an integer, checked below
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"AttitudeParams.{name} must be a positive number, got {v!r}")
        for name in ("gyro_bias_rw", "gyro_scale_noise", "acc_motion_gain", "mag_noise",
                     "mag_gyro_gain", "rest_gyro_noise", "mag_min_horizontal"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"AttitudeParams.{name} must be a number >= 0, got {v!r}")
        for name in ("acc_gate_alpha", "mag_gate_alpha"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"AttitudeParams.{name} must be in [0, 1), got {v!r}")
        for name in ("rest_th_gyr", "rest_th_acc", "rest_min_s", "init_window_s"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"AttitudeParams.{name} must be a number >= 0, got {v!r}")
        for name in ("acc_max_reject_s", "mag_max_reject_s"):  # inf: never
            v = getattr(self, name)
            if not v >= 0:
                raise ValueError(f"AttitudeParams.{name} must be >= 0 (or inf), got {v!r}")
        for name in ("acc_lp_tau", "mag_corr_s", "rest_filter_tau"):
            if getattr(self, name) > 1e6:  # the kernel keeps times in int64 ns
                raise ValueError(f"AttitudeParams.{name} must be at most 1e6 s, got "
                                 f"{getattr(self, name)!r}")
        if not self.rest_decimation >= 1:
            raise ValueError("AttitudeParams.rest_decimation must be >= 1, got "
                             f"{self.rest_decimation!r}")


def chi2_quantile(prob: float, dof: int) -> float:
    """Quantile of the χ² distribution (scipy.special.chdtri: the inverse survival function)."""
    from scipy.special import chdtri

    return float(chdtri(dof, 1.0 - prob))


def gate_threshold(alpha: float, dof: int, off: float = 0.0) -> float:
    """χ² threshold of a gate with false-alarm rate alpha (``off`` when alpha is 0: no gate)."""
    return chi2_quantile(1.0 - alpha, dof) if alpha > 0 else off


def attitude_coefficients(p: AttitudeParams) -> np.ndarray:
    """Derive the kernel coefficients (a one-element COEFF_DTYPE array) from the parameters."""
    arr = ak.new_coefficients()
    co = arr[0]
    co["gyr_var"] = p.gyro_noise**2
    co["bias_var"] = p.gyro_bias_rw**2
    co["gyr_scale_var"] = p.gyro_scale_noise**2
    co["gyr_interp"] = 1.0 if p.gyro_point_samples else 0.0
    co["acc_var"] = p.acc_noise**2
    co["acc_lp_rate"] = 1.0 / p.acc_lp_tau
    co["acc_motion_gain2"] = p.acc_motion_gain**2
    co["g"] = p.gravity
    co["acc_gate"] = gate_threshold(p.acc_gate_alpha, 3)
    co["acc_max_rej"] = p.acc_max_reject_s * 1e9
    co["use_mag"] = 1.0 if p.use_mag else 0.0
    co["mag_noise"] = p.mag_noise
    co["mag_dir_var"] = p.mag_dir_noise**2
    co["mag_corr_t"] = p.mag_corr_s
    co["mag_gate"] = gate_threshold(p.mag_gate_alpha, 2)
    co["mag_gate1"] = gate_threshold(p.mag_gate_alpha, 1)
    co["mag_max_rej"] = p.mag_max_reject_s * 1e9
    co["mag_hmin"] = p.mag_min_horizontal
    co["mag_tilt_lock"] = 1.0 if p.mag_tilt_lock else 0.0
    co["mag_gyr_gain"] = p.mag_gyro_gain
    co["mag_skip_repeat"] = 1.0 if p.mag_skip_repeats else 0.0
    co["rest_var"] = p.rest_gyro_noise**2
    co["rest_th_gyr"] = p.rest_th_gyr**2
    co["rest_th_acc"] = p.rest_th_acc**2
    co["rest_min_t"] = p.rest_min_s * 1e9
    co["rest_alpha_tau"] = 1.0 / p.rest_filter_tau
    co["rest_decim"] = float(max(1, p.rest_decimation))
    return arr


_EMPTY_T = np.zeros(0, dtype=np.int64)
_EMPTY_V = np.zeros((0, 3))


@dataclass
class AttitudeState:
    """Mutable filter state: the kernel's STATE_DTYPE record (a one-element array) plus the
    measurements waiting for the next gyro chunk."""

    st: np.ndarray
    pend_t_acc: np.ndarray = field(default_factory=lambda: _EMPTY_T.copy())
    pend_acc: np.ndarray = field(default_factory=lambda: _EMPTY_V.copy())
    pend_t_mag: np.ndarray = field(default_factory=lambda: _EMPTY_T.copy())
    pend_mag: np.ndarray = field(default_factory=lambda: _EMPTY_V.copy())

    def copy(self) -> AttitudeState:
        """Deep copy (what save/restore hands out)."""
        return AttitudeState(self.st.copy(), self.pend_t_acc.copy(),
                             self.pend_acc.copy(), self.pend_t_mag.copy(), self.pend_mag.copy())

    @property
    def t_ns(self) -> int:
        """Time of the state [ns]."""
        return int(self.st[0]["t"])

    @property
    def q(self) -> np.ndarray:
        """Quaternion (w, x, y, z), body-to-world."""
        return self.st[0]["q"].copy()

    @property
    def bias(self) -> np.ndarray:
        """Gyro bias [rad/s]."""
        return self.st[0]["b"].copy()

    @property
    def P(self) -> np.ndarray:
        """Error-state covariance (6×6, order δθ_world, δb)."""
        return self.st[0]["P"].reshape(6, 6).copy()


@dataclass
class AttitudeResult:
    """Filter (and smoother) output, one row per gyro sample; NIS/flags per measurement."""

    t_ns: np.ndarray
    q: np.ndarray
    bias: np.ndarray
    P_diag: np.ndarray
    t_acc_ns: np.ndarray
    nis_acc: np.ndarray
    acc_rejected: np.ndarray
    t_mag_ns: np.ndarray
    nis_mag: np.ndarray
    mag_rejected: np.ndarray
    P: np.ndarray | None = None
    q_smooth: np.ndarray | None = None
    bias_smooth: np.ndarray | None = None
    P_diag_smooth: np.ndarray | None = None
    events: dict[str, int] = field(default_factory=dict)


#: State counters reported as AttitudeResult.events (totals since initialisation).
EVENT_FIELDS = ("n_acc_rej", "n_acc_forced", "n_mag_rej", "n_mag_newref", "n_mag_recover",
                "n_rest")


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation matrix (Shepperd)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return qa if qa[0] >= 0 else -qa


def initial_quaternion(acc: np.ndarray, mag: np.ndarray | None = None) -> np.ndarray:
    """Body-to-world quaternion from one (mean) accelerometer and optional magnetometer sample."""
    a = np.asarray(acc, dtype=float)
    na = np.linalg.norm(a)
    if not na > 0:
        raise InputError("accelerometer reads zero at initialisation; cannot find 'up'")
    z = a / na  # world up in body coordinates
    if mag is not None:
        e = np.cross(np.asarray(mag, dtype=float), z)
        ne = np.linalg.norm(e)
        if ne > 1e-9 * max(1.0, np.linalg.norm(mag)):
            x = e / ne
            y = np.cross(z, x)
            return _quat_from_matrix(np.array([x, y, z]))
    # shortest rotation taking body z to up (world z): q such that R(q) z_b_up ... inverse of it
    c = z[2]
    v = np.array([z[1], -z[0], 0.0])  # (z_body_up) x (0,0,1) direction, world->body axis
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([1.0 + c, v[0], v[1], v[2]])
    # q rotates body vector z to world e_z: R(q) z = e_z
    return q / np.linalg.norm(q)


def _as_stream(t: np.ndarray | None, v: np.ndarray | None, name: str) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """Validate one stamped stream → (int64 stamps, C-contiguous float64 (N, 3))."""
    if t is None or v is None:
        return _EMPTY_T.copy(), _EMPTY_V.copy()
    ta = np.ascontiguousarray(t, dtype=np.int64)
    va = np.ascontiguousarray(v, dtype=np.float64)
    if va.ndim != 2 or va.shape[1] != 3 or ta.ndim != 1 or ta.shape[0] != va.shape[0]:
        raise InputError(f"{name}: expected stamps (N,) and values (N, 3), got {ta.shape} "
                         f"and {va.shape}")
    if ta.shape[0] > 1 and np.any(np.diff(ta) < 0):
        k = int(np.argmax(np.diff(ta) < 0))
        raise InputError(f"{name}: time stamps go backwards at sample {k + 1} "
                         f"({ta[k] * 1e-9:.6f} s → {ta[k + 1] * 1e-9:.6f} s)",
                         hint="sort the log by time")
    return ta, va


class AttitudeFilter:
    """Online attitude EKF over stamped chunks; state can be saved and restored bit-exactly."""

    def __init__(self, params: AttitudeParams | None = None,
                 state: AttitudeState | None = None) -> None:
        self.params = params if params is not None else AttitudeParams()
        self.coeffs = attitude_coefficients(self.params)
        self._state = state.copy() if state is not None else None
        self._W = np.zeros(ak.W_LEN)

    # --- state handling ----------------------------------------------------------------------
    def initialize(self, t_ns: int, acc: np.ndarray, mag: np.ndarray | None = None) -> None:
        """Start at t_ns from a (mean) accelerometer and optional magnetometer vector."""
        p = self.params
        if t_ns < 0:
            raise InputError(f"attitude filter: negative time stamp {t_ns} ns",
                             hint="the online filter needs stamps >= 0 (run_attitude shifts)")
        use_mag = mag is not None and p.use_mag
        q = initial_quaternion(acc, mag if use_mag else None)
        if use_mag:
            mg = np.asarray(mag, dtype=float)
            up = np.asarray(acc, dtype=float) / np.linalg.norm(acc)
            if not np.linalg.norm(np.cross(mg, up)) > 1e-9 * max(1.0, np.linalg.norm(mg)):
                # a zero (or vertical) field defines no heading (initial_quaternion ignored it)
                # and no usable reference: start as without one, the first real sample is it
                use_mag = False
        arr = ak.new_state()
        st = arr[0]
        st["q"] = q
        P = np.zeros((6, 6))
        P[0, 0] = P[1, 1] = p.init_tilt_std**2
        P[2, 2] = p.init_heading_std**2 if use_mag else math.pi**2
        P[3:, 3:] = np.eye(3) * p.init_bias_std**2
        st["P"] = P.ravel()
        st["t"] = int(t_ns)
        for k in ("t_gyr", "t_acc", "t_mag", "acc_rej_start", "mag_rej_start", "rest_start",
                  "acc_rej_row", "mag_incons_row",
                  "mag_incons_start", "mag_clean_start", "cand_start"):
            st[k] = -1
        st["mag_uy"] = 1.0
        if use_mag:
            mw = _rot(q) @ np.asarray(mag, dtype=float)
            ak.take_original_reference(st, self.coeffs[0], math.hypot(mw[0], mw[1]),
                                       float(mw[2]))
        self._state = AttitudeState(arr)

    def save(self) -> AttitudeState:
        """A deep copy of the mutable state."""
        if self._state is None:
            raise RuntimeError("AttitudeFilter.save() before initialize()")
        return self._state.copy()

    @classmethod
    def restore(cls, params: AttitudeParams, state: AttitudeState) -> AttitudeFilter:
        """A fresh filter continuing from a saved state."""
        return cls(params, state)

    @property
    def initialized(self) -> bool:
        """True once initialize() ran or a state was restored."""
        return self._state is not None

    # --- processing -----------------------------------------------------------------------------
    def update(self, t_gyr_ns: np.ndarray, gyr: np.ndarray, t_acc_ns: np.ndarray | None = None,
               acc: np.ndarray | None = None, t_mag_ns: np.ndarray | None = None,
               mag: np.ndarray | None = None, *, full_cov: bool = False,
               _store: bool = False, _report: Callable[[int], None] | None = None,
               _chunk: int | None = None) -> AttitudeResult:
        """Process one chunk; measurements after the chunk's last gyro stamp wait for the next.

        The kernel runs over it in pieces of gyro samples (``_chunk``, default adapted to
        ``loop.CHUNK_SECONDS`` per call; cut between distinct stamps), each continuing the
        smoother's store, telling ``_report`` their sample counts: the result is that of one
        call, bit for bit.
        """
        if self._state is None:
            raise RuntimeError("AttitudeFilter.update() before initialize()")
        s = self._state
        tg, g = _as_stream(t_gyr_ns, gyr, "gyro")
        ta, a = _as_stream(t_acc_ns, acc, "accelerometer")
        tm, m = _as_stream(t_mag_ns, mag, "magnetometer")
        if s.pend_t_acc.size:
            ta = np.concatenate([s.pend_t_acc, ta])
            a = np.concatenate([s.pend_acc, a])
        if s.pend_t_mag.size:
            tm = np.concatenate([s.pend_t_mag, tm])
            m = np.concatenate([s.pend_mag, m])
        if not self.params.use_mag:
            tm, m = _EMPTY_T.copy(), _EMPTY_V.copy()
        for tx, name in ((tg, "gyro"), (ta, "accelerometer"), (tm, "magnetometer")):
            if tx.size and tx[0] < 0:  # the kernel marks unset times with -1
                raise InputError(f"{name}: negative time stamp {int(tx[0])} ns",
                                 hint="the online filter needs stamps >= 0 (run_attitude "
                                 "shifts)")
        ng, na, nm = tg.shape[0], ta.shape[0], tm.shape[0]
        # every row is written by the kernel (NaN where a state is missing), every consumed
        # measurement too: no prefill (page faults + a pass over the memory)
        out_q = np.empty((ng, 4))
        out_b = np.empty((ng, 3))
        out_pd = np.empty((ng, 6))
        nis_a = np.empty(na)
        ok_a = np.empty(na, dtype=np.bool_)
        nis_m = np.empty(nm)
        ok_m = np.empty(nm, dtype=np.bool_)
        out_P = np.empty((ng, 6, 6)) if full_cov else np.zeros((0, 6, 6))
        n_store = ng + na + nm + 1 if _store else 0
        store = np.empty((n_store, ak.STORE_LEN))
        store_P = np.empty((n_store, 21), dtype=np.float32)
        store_ti = np.empty((n_store, 2), dtype=np.int64)
        info = np.zeros(6, dtype=np.int64)
        status, where, ca, cm = self._run_pieces(
            (tg, g, ta, a, tm, m), (out_q, out_b, out_pd, out_P, nis_a, ok_a, nis_m, ok_m),
            (store, store_P, store_ti), info, _report, _chunk)
        ns = int(info[4])
        if status != ak.STATUS_OK:
            kind = {ak.STATUS_GYR: ("gyro propagation", tg),
                    ak.STATUS_ACC: ("accelerometer update", ta),
                    ak.STATUS_MAG: ("magnetometer update", tm)}[status]
            t_bad = kind[1][where] * 1e-9
            raise NumericalError(
                f"attitude filter state became non-finite at t = {t_bad:.6f} s in the "
                f"{kind[0]} (sample {where})",
                hint="check the input for NaN/inf values or absurd magnitudes")
        s.pend_t_acc, s.pend_acc = ta[ca:].copy(), a[ca:].copy()
        s.pend_t_mag, s.pend_mag = tm[cm:].copy(), m[cm:].copy()
        res = AttitudeResult(tg, out_q, out_b, out_pd, ta[:ca], nis_a[:ca], ~ok_a[:ca], tm[:cm],
                             nis_m[:cm], ~ok_m[:cm], out_P if full_cov else None,
                             events={k: int(s.st[0][k]) for k in EVENT_FIELDS})
        if _store:
            self._last_store = (store, store_P, store_ti, ns, tg, g)
        return res

    def _run_pieces(self, streams: tuple[np.ndarray, ...], outs: tuple[np.ndarray, ...],
                    stores: tuple[np.ndarray, ...], info: np.ndarray,
                    report: Callable[[int], None] | None, chunk: int | None
                    ) -> tuple[int, int, int, int]:
        """``run_kernel`` over the streams in pieces of gyro samples; (status, index of the
        failing sample in its stream, acc consumed, mag consumed); info[4]: store rows."""
        from fusecli.filters import loop

        tg, g, ta, a, tm, m = streams
        out_q, out_b, out_pd, out_P, nis_a, ok_a, nis_m, ok_m = outs
        store, store_P, store_ti = stores
        full = out_P.shape[0] > 0
        ng = tg.shape[0]
        size = loop.CHUNK_FIRST if chunk is None else max(1, int(chunk))
        g0 = ia = im = 0
        while True:
            g1 = min(ng, g0 + size)
            while 0 < g1 < ng and tg[g1] == tg[g1 - 1]:
                g1 += 1  # equal stamps in one piece (ties: gyro before acc, as in one call)
            last = g1 >= ng
            ns0 = int(info[4])
            info[:4] = 0
            info[5] = 0 if last else 1
            t0 = time.perf_counter()
            ak.run_kernel(tg[g0:g1], g[g0:g1], ta[ia:], a[ia:], tm[im:], m[im:],
                          self.coeffs[0], self._state.st[0], self._W,  # type: ignore[union-attr]
                          out_q[g0:g1], out_b[g0:g1], out_pd[g0:g1],
                          out_P[g0:g1] if full else out_P, nis_a[ia:], ok_a[ia:], nis_m[im:],
                          ok_m[im:], store, store_P, store_ti, info)
            status = int(info[0])
            if status != ak.STATUS_OK:
                base = {ak.STATUS_GYR: g0, ak.STATUS_ACC: ia, ak.STATUS_MAG: im}[status]
                return status, base + int(info[1]), ia + int(info[2]), im + int(info[3])
            if store.shape[0] > 0 and g0 > 0:
                store_ti[ns0:int(info[4]), 1] += g0  # the rows name gyro samples of the piece
            ia += int(info[2])
            im += int(info[3])
            if report is not None:
                report(g1 - g0)
            if last:
                return status, 0, ia, im
            if chunk is None:
                spent = time.perf_counter() - t0
                grow = 4.0 if spent <= 0.0 else min(4.0, loop.CHUNK_SECONDS / spent)
                size = int(min(loop.CHUNK_MAX, max(loop.CHUNK_MIN, size * grow)))
            g0 = g1


def _rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body-to-world) of a quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _ffill_rows(a: np.ndarray, written: np.ndarray) -> None:
    """Forward-fill rows that the smoother did not write (duplicate gyro stamps); NaN before
    the first written row."""
    if written.all():
        return
    a[~written] = np.nan
    idx = np.where(written, np.arange(written.size), 0)
    np.maximum.accumulate(idx, out=idx)
    a[:] = a[idx]


def run_attitude(t_gyr_ns: np.ndarray, gyr: np.ndarray, t_acc_ns: np.ndarray, acc: np.ndarray,
                 t_mag_ns: np.ndarray | None = None, mag: np.ndarray | None = None,
                 params: AttitudeParams | None = None, smoother: bool = False,
                 full_cov: bool = False) -> AttitudeResult:
    """Run the attitude EKF (and optionally the RTS smoother) over whole stamped streams."""
    p = params if params is not None else AttitudeParams()
    tg, g = _as_stream(t_gyr_ns, gyr, "gyro")
    ta, a = _as_stream(t_acc_ns, acc, "accelerometer")
    tm, m = _as_stream(t_mag_ns, mag, "magnetometer")
    if tg.size == 0 or ta.size == 0:
        raise InputError("attitude filter needs gyro and accelerometer samples; got "
                         f"{tg.size} gyro and {ta.size} accelerometer samples")
    # the kernel marks unset times with -1: a log with stamps < 0 is run shifted (exactly)
    shift = max(0, -min(int(x[0]) for x in (tg, ta, tm) if x.size))
    if shift:
        tg, ta, tm = tg + shift, ta + shift, tm + shift
    t0 = int(tg[0])
    w_ns = int(p.init_window_s * 1e9)
    sel_a = ta <= max(ta[0], t0) + w_ns
    a0 = a[sel_a].mean(axis=0)
    m0 = None
    if p.use_mag and tm.size:
        sel_m = tm <= max(tm[0], t0) + w_ns
        if tm[0] <= t0 + w_ns:
            m0 = m[sel_m].mean(axis=0)
    if not np.all(np.isfinite(a0)) or (m0 is not None and not np.all(np.isfinite(m0))):
        raise NumericalError("non-finite accelerometer/magnetometer samples in the "
                             f"initialisation window (first {p.init_window_s} s)")
    f = AttitudeFilter(p)
    f.initialize(t0, a0, m0)
    if m0 is None and p.use_mag:
        assert f._state is not None
        f._state.st[0]["mag_ref_valid"] = 0  # the reference is the first magnetometer sample
    with progress.task("filtering", total=tg.size, unit="sample") as bar:
        res = f.update(tg, g, ta, a, tm if p.use_mag else None, m if p.use_mag else None,
                       full_cov=full_cov, _store=smoother, _report=bar.update)
    if smoother:
        store, store_P, store_ti, ns, tgs, gs = f._last_store
        n = tg.size
        sq = np.empty((n, 4))
        sb = np.empty((n, 3))
        spd = np.empty((n, 6))
        written = np.zeros(n, dtype=np.bool_)
        with progress.task("smoothing", total=n, unit="sample") as bar:  # one compiled call
            bad = ak.rts_kernel(store, store_P, store_ti, ns, tgs, gs, f.coeffs[0], sq, sb,
                                spd, written, np.zeros((6, 6, 6)), np.zeros(ak.RTS_WK_LEN),
                                ak.new_state()[0])
            bar.set(n)
        if bad >= 0:
            raise NumericalError(f"RTS smoother: predicted covariance not positive definite at "
                                 f"step {bad}")
        for arr in (sq, sb, spd):
            _ffill_rows(arr, written)
        res.q_smooth, res.bias_smooth, res.P_diag_smooth = sq, sb, spd
    if shift:
        res.t_ns, res.t_acc_ns, res.t_mag_ns = (res.t_ns - shift, res.t_acc_ns - shift,
                                                res.t_mag_ns - shift)
    return res
