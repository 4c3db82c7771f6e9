"""Scoring an estimated trajectory against ground truth.

Attitude error: the error quaternion e = q_est ⊗ q_ref⁻¹ (world frame, both body-to-world)
gives the total error 2·acos|w|, the heading error 2·atan|z/w| and the inclination error
2·acos√(w²+z²) (the rotation that remains after removing the rotation about the vertical).
RMS values are over the samples where the truth says the body moves (when it says so), as in
the published comparisons of VQF. Position error: Euclidean distance after interpolating the
truth to the estimate's stamps.

Planar trajectories (a heading, no tilt: ``fusecli.heading``) are scored on heading alone:
both sides become yaw quaternions (a 3-D side its yaw ψ of ``R_z(ψ) R_y(θ) R_x(φ)``), so the
error is |ψ_est − ψ_ref| wrapped to [0°, 180°], the rotation angle evo's ``-r angle_deg`` gives
for such poses. ``align`` (Umeyama on positions) rotates the estimated orientations with the
positions, as evo does; ``align_heading`` then removes the one constant rotation about the
vertical that minimises the RMS heading error (a 6-D run's arbitrary heading, a map frame of
unknown orientation).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from fusecli.errors import InputError


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (N,4) quaternion batches, scalar first."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def attitude_errors(q_est: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, ...]:
    """Total, heading and inclination errors [rad] of e = q_est ⊗ q_ref⁻¹, per sample."""
    e = quat_multiply(q_est, q_ref * np.array([1.0, -1.0, -1.0, -1.0]))
    w, x, y, z = np.abs(e[:, 0]), e[:, 1], e[:, 2], e[:, 3]
    # atan2 forms of 2·acos|w| and 2·acos√(w²+z²): accurate near zero error
    total = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    heading = 2.0 * np.arctan2(np.abs(z), w)
    incl = 2.0 * np.arctan2(np.sqrt(x * x + y * y), np.sqrt(w * w + z * z))
    return total, heading, incl


def twist_angles(e: np.ndarray) -> np.ndarray:
    """Signed angles [rad] of the rotations about z in error quaternions e (w x y z)."""
    sign = np.where(e[:, 0] < 0, -1.0, 1.0)
    return 2.0 * np.arctan2(sign * e[:, 3], np.abs(e[:, 0]))


def heading_offset(q_est: np.ndarray, q_ref: np.ndarray) -> float:
    """The rotation δ [rad] about the vertical minimising Σ heading_err(R_z(δ) q_est, q_ref)²."""
    e = quat_multiply(q_est, q_ref * np.array([1.0, -1.0, -1.0, -1.0]))
    a = twist_angles(e)
    if not a.size:
        return 0.0
    d = -float(np.arctan2(np.mean(np.sin(a)), np.mean(np.cos(a))))  # circular mean: no wrap
    for _ in range(3):  # least squares of the wrapped residuals about that start
        d -= float(np.mean((a + d + np.pi) % (2.0 * np.pi) - np.pi))
    return float((d + np.pi) % (2.0 * np.pi) - np.pi)


def rotate_world(R: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-to-world quaternions q with the world frame rotated by R (3×3): q_R ⊗ q."""
    qR = Rotation.from_matrix(R).as_quat()[[3, 0, 1, 2]]
    return quat_multiply(np.tile(qR, (len(q), 1)), q)


def yaw_only(q: np.ndarray) -> np.ndarray:
    """The yaw quaternions R_z(ψ) of body-to-world quaternions q (w x y z)."""
    from fusecli.heading import quaternion_yaw, yaw_quaternion

    return yaw_quaternion(quaternion_yaw(q))


def interpolate_quaternions(t_ref: np.ndarray, q_ref: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Slerp reference quaternions (w first) to stamps t (clipped to the reference span)."""
    rot = Rotation.from_quat(q_ref[:, [1, 2, 3, 0]])
    tt = np.clip(t, t_ref[0], t_ref[-1]).astype(np.float64)
    out = Slerp(t_ref.astype(np.float64), rot)(tt).as_quat()
    return out[:, [3, 0, 1, 2]]


@dataclass
class Score:
    """RMS errors of a trajectory (degrees and metres) over the evaluated samples."""

    samples: int
    attitude_samples: int = 0  # samples in the attitude RMS (the moving ones, when masked)
    position_samples: int = 0
    attitude_total_deg: float | None = None
    attitude_heading_deg: float | None = None
    attitude_inclination_deg: float | None = None
    position_rmse_m: float | None = None
    position_final_m: float | None = None
    position_max_m: float | None = None
    heading_only: bool = False  # planar: attitude scored on heading alone
    heading_offset_deg: float | None = None  # the yaw removed by align_heading

    def as_dict(self) -> dict[str, Any]:
        """The score as a plain dict (JSON-ready)."""
        return dict(self.__dict__)


def umeyama_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation t minimising Σ‖R src_i + t − dst_i‖² (Umeyama, no scale)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    C = (dst - mu_d).T @ (src - mu_s) / len(src)
    U, _, Vt = np.linalg.svd(C)
    S = np.eye(src.shape[1])
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[-1, -1] = -1.0
    R = U @ S @ Vt
    return R, mu_d - R @ mu_s


def _rms_deg(a: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(a * a))))


def fit_alignment(t_ns: np.ndarray, pos: np.ndarray, t_ref_ns: np.ndarray, pos_ref: np.ndarray,
                  skip_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The rigid (R 3×3, t) mapping estimated positions onto the truth (Umeyama; 2-D if planar)."""
    lo, hi = max(t_ns[0], t_ref_ns[0]), min(t_ns[-1], t_ref_ns[-1])
    sel = (t_ns >= lo + skip_s * 1e9) & (t_ns <= hi)
    t = t_ns[sel]
    pr = np.column_stack([np.interp(t, t_ref_ns, pos_ref[:, j]) for j in range(3)])
    pe = pos[sel]
    planar = np.allclose(pe[:, 2], 0) and np.allclose(pr[:, 2], 0)
    d = 2 if planar else 3
    Rd, td = umeyama_rigid(pe[:, :d], pr[:, :d])
    R, tr = np.eye(3), np.zeros(3)
    R[:d, :d], tr[:d] = Rd, td
    return R, tr


def score(t_ns: np.ndarray, q: np.ndarray | None, pos: np.ndarray | None,
          t_ref_ns: np.ndarray, q_ref: np.ndarray | None, pos_ref: np.ndarray | None,
          moving: np.ndarray | None = None, *, skip_s: float = 0.0,
          align: bool = False, align_heading: bool = False, heading_only: bool = False,
          world_rotation: np.ndarray | None = None) -> Score:
    """Score estimates (at t_ns) against truth (at t_ref_ns) over their common time span.

    ``moving`` (per truth sample, bool) restricts attitude RMS to moving samples;
    ``skip_s`` ignores the first seconds (filter convergence); ``align`` first fits the rigid
    transform (rotation + translation, Umeyama) that best maps the estimated positions onto the
    truth — for dead reckoning, whose frame is its own start pose (evo's ``--align``) — and
    rotates the estimated orientations with it (or by ``world_rotation`` when given, a 3×3
    fitted on other truth rows); ``align_heading`` then removes the constant yaw offset that
    minimises the heading RMS; ``heading_only`` scores the attitude by heading alone (planar).
    """
    lo, hi = max(t_ns[0], t_ref_ns[0]), min(t_ns[-1], t_ref_ns[-1])
    sel = (t_ns >= lo + skip_s * 1e9) & (t_ns <= hi) & truth_covers(t_ns, t_ref_ns)
    if not sel.any():
        raise InputError("the trajectory and the truth do not overlap in time")
    t = t_ns[sel]
    out = Score(samples=int(sel.sum()))
    fit = (fit_alignment(t_ns, pos, t_ref_ns, pos_ref, skip_s)
           if align and pos is not None and pos_ref is not None else None)
    R = world_rotation if world_rotation is not None else None if fit is None else fit[0]
    if q is not None and q_ref is not None:
        qe = q[sel]
        if heading_only:
            qe, q_ref = yaw_only(qe), yaw_only(q_ref)
        qr = interpolate_quaternions(t_ref_ns, q_ref, t)
        mask = np.ones(t.size, dtype=bool)
        if moving is not None:
            idx = np.clip(np.searchsorted(t_ref_ns, t), 0, t_ref_ns.size - 1)
            mask = moving[idx].astype(bool)
            if not mask.any():
                mask[:] = True
        qe = qe[mask]
        if align and R is not None:
            qe = rotate_world(R, qe)
        if align_heading:
            d = heading_offset(qe, qr[mask])
            qe = rotate_world(Rotation.from_rotvec([0.0, 0.0, d]).as_matrix(), qe)
            out.heading_offset_deg = float(np.degrees(d))
        tot, head, inc = attitude_errors(qe, qr[mask])
        out.attitude_samples = int(mask.sum())
        out.attitude_heading_deg = _rms_deg(head)
        out.heading_only = heading_only
        if not heading_only:
            out.attitude_total_deg = _rms_deg(tot)
            out.attitude_inclination_deg = _rms_deg(inc)
    if pos is not None and pos_ref is not None:
        pr = np.column_stack([np.interp(t, t_ref_ns, pos_ref[:, j]) for j in range(3)])
        pe = pos[sel]
        if fit is not None:
            pe = pe @ fit[0].T + fit[1]
        err = np.linalg.norm(pe - pr, axis=1)
        out.position_samples = int(err.size)
        out.position_rmse_m = float(np.sqrt(np.mean(err**2)))
        out.position_final_m = float(err[-1])
        out.position_max_m = float(err.max())
    return out


#: a gap in the truth longer than this many median truth steps is not interpolated across
TRUTH_GAP_FACTOR = 5.0


def truth_covers(t_ns: np.ndarray, t_ref_ns: np.ndarray) -> np.ndarray:
    """True for the estimates that the truth brackets closely: not inside a truth gap longer
    than ``TRUTH_GAP_FACTOR`` median truth steps (rows without truth, a dropout), where
    interpolating the truth would score the estimate against a guess."""
    if t_ref_ns.size < 3:
        return np.ones(t_ns.shape, dtype=bool)
    step = np.diff(t_ref_ns)
    limit = TRUTH_GAP_FACTOR * float(np.median(step))
    i = np.clip(np.searchsorted(t_ref_ns, t_ns), 1, t_ref_ns.size - 1)
    exact = t_ref_ns[np.clip(np.searchsorted(t_ref_ns, t_ns), 0, t_ref_ns.size - 1)] == t_ns
    return exact | (step[i - 1] <= limit)


#: largest |‖q‖ − 1| accepted as a unit quaternion (files print ~6 digits)
QUAT_NORM_TOL = 1e-2


def unit_quaternions(t_ns: np.ndarray, q: np.ndarray, what: str, source: str) -> np.ndarray:
    """The quaternions normalised; a non-finite, zero or non-unit one is an InputError."""
    finite = np.isfinite(q).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise InputError(f"the {what}'s quaternion at t = {t_ns[i] * 1e-9:.6g} s (row {i + 1}) "
                         f"is not finite: {q[i].tolist()}", where=source,
                         hint="every row of a trajectory needs an orientation")
    norm = np.linalg.norm(q, axis=1)
    bad = np.abs(norm - 1.0) > QUAT_NORM_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"the {what}'s quaternion at t = {t_ns[i] * 1e-9:.6g} s (row {i + 1}) "
                         f"has norm {norm[i]:.6g}, not 1: {q[i].tolist()}", where=source,
                         hint="quaternions are unit w x y z (scalar first); all-zero rows are "
                              "not orientations")
    return q / norm[:, None]


def increasing_times(t_ns: np.ndarray, what: str, source: str) -> None:
    """InputError unless the stamps strictly increase (and there are at least two)."""
    if t_ns.size < 2:
        raise InputError(f"the {what} has {t_ns.size} sample(s); at least 2 are needed",
                         where=source)
    step = np.diff(t_ns)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise InputError(f"the {what}'s time does not increase at row {i + 1} "
                         f"(t = {t_ns[i - 1] * 1e-9:.9g} s, then {t_ns[i] * 1e-9:.9g} s)",
                         where=source, hint="sort the rows and remove repeated stamps")


def overlap_check(t_ns: np.ndarray, t_ref_ns: np.ndarray, skip_s: float, source: str) -> float:
    """Fraction of the estimate's span that the truth covers; InputError below 2 samples."""
    lo, hi = max(t_ns[0], t_ref_ns[0]), min(t_ns[-1], t_ref_ns[-1])
    n = int(((t_ns >= lo + skip_s * 1e9) & (t_ns <= hi)).sum())
    if hi <= lo or n < 2:
        raise InputError(
            f"the trajectory ({t_ns[0] * 1e-9:.6g} … {t_ns[-1] * 1e-9:.6g} s) and the truth "
            f"({t_ref_ns[0] * 1e-9:.6g} … {t_ref_ns[-1] * 1e-9:.6g} s) do not overlap in time"
            + (f" after --skip {skip_s:g}" if skip_s and hi > lo else ""), where=source,
            hint="are they of the same recording, with the time in the same unit (seconds)?")
    span = float(t_ns[-1] - t_ns[0])
    return float(hi - lo) / span if span > 0 else 1.0


def finite_json(obj: Any) -> Any:
    """A copy of a JSON-ready value with non-finite floats as None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def enu_frame_shift(trajectory: str | Path, truth_columns: dict[str, Any]) -> np.ndarray | None:
    """Offset (east, north, up) [m] taking a fuse trajectory into the truth's ENU frame.

    fuse's local ENU frame has its origin at the first GNSS fix (``enu_reference`` in the
    ``report.json`` next to the trajectory); a simulated truth gives its own origin in
    ``enu_ref_lat/lon/alt`` columns. The two origins are metres apart (the first fix is noisy),
    so positions are only comparable after this shift (the tangent planes' rotation for such
    distances is ~1e-7 rad, negligible). None when either reference is missing.
    """
    import json

    from fusecli.models.sensors.gnss import LocalENU

    report = Path(trajectory).with_name("report.json")
    keys = ("enu_ref_lat", "enu_ref_lon", "enu_ref_alt")
    if not report.is_file() or not all(k in truth_columns for k in keys):
        return None
    try:
        ref = json.loads(report.read_text()).get("enu_reference")
    except (OSError, ValueError):
        return None
    if not isinstance(ref, dict) or not {"lat_deg", "lon_deg", "alt_m"} <= ref.keys():
        return None
    lat, lon, alt = (np.asarray(truth_columns[k], dtype=float) for k in keys)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if not ok.any():
        return None
    i = int(np.argmax(ok))
    truth_ref = LocalENU(float(lat[i]), float(lon[i]), float(np.nan_to_num(alt[i])))
    enu = truth_ref.to_enu(np.array([ref["lat_deg"]]), np.array([ref["lon_deg"]]),
                           np.array([ref["alt_m"]]))
    return np.asarray(enu, dtype=float).reshape(3)
