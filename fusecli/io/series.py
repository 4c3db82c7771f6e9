"""The views of a RunResult that every display writer shows (Rerun recording, report.html).

State columns grouped by name, roll/pitch/yaw of the attitude with its standard deviation,
which truth series are quaternions, which ``truth`` entry is the log's own (loose) reference,
and the thinning of long series for display (min/max envelope, no Python loop per sample).
Nothing here imports a plotting or recording library.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from fusecli.results import RunResult

_GROUP_LABELS = {
    "p": "position", "pos": "position", "v": "velocity", "vel": "velocity",
    "a": "acceleration", "acc": "acceleration", "q": "quaternion", "omega": "angular_velocity",
    "w": "angular_velocity", "bacc": "bias_acc", "ba": "bias_acc", "bgyro": "bias_gyro",
    "bg": "bias_gyro", "bgyr": "bias_gyro", "bmag": "bias_mag",
}
_STATE_RE = re.compile(r"^(?P<prefix>[A-Za-z][A-Za-z0-9]*?)_?(?P<axis>[wxyz])$")

#: ``truth`` entries that are the log's own estimate (a device's orientation), not truth:
#: name → label shown for it
REFERENCES = {"ori": "device ori (loose reference)"}


def state_groups(state_names: Sequence[str]) -> dict[str, list[tuple[int, str]]]:
    """Group state columns by name: ``{label: [(column index, component name), …]}``."""
    by_prefix: dict[str, list[tuple[int, str]]] = {}
    for i, name in enumerate(state_names):
        m = _STATE_RE.match(name)
        key = m.group("prefix") if m else name
        by_prefix.setdefault(key, []).append((i, m.group("axis") if m else name))
    groups: dict[str, list[tuple[int, str]]] = {}
    for prefix, members in by_prefix.items():
        if len(members) < 2:  # a lone "vx" or "psi" keeps its own name
            i = members[0][0]
            groups[state_names[i]] = [(i, state_names[i])]
            continue
        label = _GROUP_LABELS.get(prefix, prefix)
        if label in groups:
            label = prefix
        groups[label] = members
    return groups


def is_reference(r: RunResult, name: str) -> bool:
    """True when ``r.truth[name]`` is the log's own loose reference (not ground truth)."""
    ref = r.report.get("reference_orientation") if isinstance(r.report, dict) else None
    return name in REFERENCES and (isinstance(ref, dict) and ref.get("stream") == name)


def is_position_truth(name: str, values: np.ndarray) -> bool:
    """True for a 3-column truth named like a position."""
    return name.lower() in {"position", "pos", "p"} and values.ndim == 2 and values.shape[1] == 3


def truth_quaternions(r: RunResult) -> list[str]:
    """Names of the 4-column (quaternion) truth/reference series."""
    return [n for n, (t, v) in r.truth.items()
            if np.asarray(v).reshape(len(t), -1).shape[1] == 4 and not is_position_truth(n, v)]


def attitude_names(r: RunResult) -> list[str] | None:
    """Names of the roll/pitch/yaw series shown, or None (none is shown)."""
    from fusecli.heading import HEADING_STATES

    if r.quaternion is None or not r.n or {"phi", "theta", "psi"} <= set(r.state_names):
        return None
    q = np.asarray(r.quaternion, np.float64)
    # planar: the heading alone, unless a state already holds it; in NED (output.frame) the
    # yaw about up turned into NED has w = z = 0 (body z up = world −z), not x = y = 0
    ned = isinstance(r.report, dict) and r.report.get("frame") == "NED"
    if not np.any(q[:, 1:3]) or (ned and not np.any(q[:, [0, 3]])):
        if set(HEADING_STATES) & set(r.state_names):
            return None
        return ["yaw [deg]"]
    return ["roll [deg]", "pitch [deg]", "yaw [deg]"]


def roll_pitch_yaw(q: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw [rad] of body-to-world quaternions w x y z, ``R = R_z R_y R_x``.

    The closed form (as ``fusecli.heading.roll_pitch_yaw``, ~10× faster on long series);
    quaternions need not be normalised.
    """
    q = np.asarray(q, np.float64)
    if not len(q):
        return np.zeros((0, 3))
    w, x, y, z = q.T
    n2 = w * w + x * x + y * y + z * z
    with np.errstate(invalid="ignore", divide="ignore"):
        roll = np.arctan2(2.0 * (w * x + y * z), n2 - 2.0 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2.0 * (w * y - z * x) / n2, -1.0, 1.0))
        yaw = np.arctan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def attitude_series(r: RunResult, rows: np.ndarray | None = None
                    ) -> tuple[list[str], np.ndarray] | None:
    """Names and (N, k) values [deg] of the roll/pitch/yaw series (``rows``: a subset)."""
    names = attitude_names(r)
    if names is None:
        return None
    q = np.asarray(r.quaternion, np.float64)
    if rows is not None:
        q = q[rows]
    rpy = roll_pitch_yaw(q)
    return names, np.degrees(rpy[:, 3 - len(names):])


def euler_std_deg(q: np.ndarray, tilt_x: np.ndarray, tilt_y: np.ndarray,
                  heading: np.ndarray) -> np.ndarray:
    """(N, 3) σ of roll, pitch, yaw [deg] from σ of the world-frame attitude error [rad].

    With q_true = Exp(δθ) ⊗ q and ``R = R_z(ψ) R_y(θ) R_x(φ)``, a world-frame rotation δθ
    changes the angles by ``J⁻¹ δθ``, J = [R_z R_y e_x, R_z e_y, e_z]; the three error axes
    are taken as independent (fuse writes their σ only). Near θ = ±90° roll and yaw are not
    defined: their σ is capped at 180°.
    """
    rpy = roll_pitch_yaw(q)
    th, ps = rpy[:, 1], rpy[:, 2]
    ct = np.cos(th)
    ct = np.where(np.abs(ct) < 1e-6, 1e-6, ct)
    cp, sp, tt = np.cos(ps), np.sin(ps), np.sin(th) / ct
    vx, vy, vz = tilt_x**2, tilt_y**2, heading**2
    # rows of J⁻¹: roll = (cψ δx + sψ δy)/cθ; pitch = −sψ δx + cψ δy;
    # yaw = tanθ (cψ δx + sψ δy) + δz
    roll = np.sqrt(cp**2 * vx + sp**2 * vy) / np.abs(ct)
    pitch = np.sqrt(sp**2 * vx + cp**2 * vy)
    yaw = np.sqrt(tt**2 * (cp**2 * vx + sp**2 * vy) + vz)
    return np.minimum(np.degrees(np.column_stack([roll, pitch, yaw])), 180.0)


def attitude_std_deg(r: RunResult, rows: np.ndarray) -> np.ndarray | None:
    """σ [deg] of the attitude series at ``rows`` (None when the result has none)."""
    names = attitude_names(r)
    if names is None:
        return None
    if len(names) == 3 and all(k in r.extra for k in ("std_tilt_x", "std_tilt_y",
                                                      "std_heading")):
        e = r.extra
        return euler_std_deg(np.asarray(r.quaternion, np.float64)[rows],
                             np.asarray(e["std_tilt_x"])[rows], np.asarray(e["std_tilt_y"])[rows],
                             np.asarray(e["std_heading"])[rows])
    if len(names) == 1:
        from fusecli.heading import HEADING_STATES

        for h in HEADING_STATES:
            if h in r.state_names:
                return np.degrees(np.asarray(r.std)[rows, r.state_names.index(h)])[:, None]
    return None


# --------------------------------------------------------------------------- thinning


def thin_rows(t_ns: np.ndarray, rate_hz: float | None) -> np.ndarray | None:
    """Indices keeping at most one sample per 1/rate bin (the first), or None (keep all)."""
    if rate_hz is None or len(t_ns) < 2:
        return None
    span = (int(t_ns[-1]) - int(t_ns[0])) * 1e-9
    if len(t_ns) <= rate_hz * span * 1.05:
        return None
    b = np.floor((t_ns - t_ns[0]) * (1e-9 * rate_hz)).astype(np.int64)
    return np.flatnonzero(np.concatenate(([True], np.diff(b) > 0)))


def _bins(n: int, bins: int) -> tuple[int, int]:
    per = -(-n // bins)
    return per, -(-n // per)


def envelope_rows(y: np.ndarray, bins: int) -> np.ndarray:
    """Indices of the smallest and largest finite value of ``y`` in each of ``bins`` equal
    blocks of samples, in order: a line through them shows every spike of the full series."""
    y = np.asarray(y, np.float64)
    n = y.size
    if n <= 2 * bins:
        return np.arange(n)
    per, nb = _bins(n, bins)
    pad = np.full(per * nb, np.nan)
    pad[:n] = y
    blocks = pad.reshape(nb, per)
    ok = np.isfinite(blocks)
    lo = np.argmin(np.where(ok, blocks, np.inf), axis=1)
    hi = np.argmax(np.where(ok, blocks, -np.inf), axis=1)
    base = np.arange(nb) * per
    idx = np.concatenate([base + lo, base + hi])
    idx = np.unique(idx[idx < n])
    return idx[np.isfinite(y[idx])]


def block_extremes(lo: np.ndarray, hi: np.ndarray, bins: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(block centre index, min of ``lo``, max of ``hi``) over equal blocks: a σ band, or the
    min/max envelope of a series (``lo`` is ``hi``). NaNs are skipped (all-NaN block: NaN)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    n = lo.size
    if n <= 2 * bins:
        return np.arange(n), lo, hi
    per = -(-n // bins)
    full = n // per
    with np.errstate(invalid="ignore"):
        mn = np.fmin.reduce(lo[:full * per].reshape(full, per), axis=1)
        mx = np.fmax.reduce(hi[:full * per].reshape(full, per), axis=1)
        if full * per < n:
            mn = np.append(mn, np.fmin.reduce(lo[full * per:]))
            mx = np.append(mx, np.fmax.reduce(hi[full * per:]))
    centre = np.minimum(np.arange(mn.size) * per + per // 2, n - 1)
    return centre, mn, mx


def even_rows(n: int, most: int) -> np.ndarray:
    """At most ``most`` indices spread evenly over ``n`` samples (first and last kept)."""
    if n <= most:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, most).round().astype(np.int64))
