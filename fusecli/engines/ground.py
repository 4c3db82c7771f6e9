"""Ground-vehicle helpers of the generic engine: the IMU mounting check and per-sample GNSS
covariances (issue 12 items 3–4).

Mounting: a planar model reads one gyro axis as the yaw rate and (``planar_ins``) one
accelerometer axis as the forward acceleration. Whether the configured axis can mean that is
seen in the log itself: at the start (a robot or car standing or driving steadily) the mean
accelerometer reading is gravity, pointing up in the sensor frame. A yaw-rate axis more than
45° from it is horizontal — the run would integrate a roll or pitch rate as the heading — and
is refused, and so is one pointing down (gravity on its minus side: it reads −ω, the heading
would turn the wrong way); a forward axis more than 45° from horizontal likewise (its sign is
not seen at rest). Smaller tilts are reported
as warnings with what they do (yaw rate read as cos·ω, gravity's share in the forward axis).

Per-sample GNSS noise: a fix stream may carry its own variances (components ``var_e``,
``var_n`` [, ``var_u``] in m², e.g. a NavSatFix's ``position_covariance[0, 4, 8]``, and
optionally ``cov_type``, 0 = unknown). The filters take one R per sensor, so the fixes are
split into groups of equal variances (exact values; more than ``MAX_GROUPS`` distinct ones
are binned to 5 % in σ²), each group a measurement stream with its own R; fixes without a
usable variance use the sensor's configured ``std``. The gate and its timeout apply per
group.
"""

from __future__ import annotations

import numpy as np

from fusecli.errors import ConfigError
from fusecli.log import Stream

#: inputs of motion models that are a yaw rate (vertical axis) or a forward acceleration
VERTICAL_INPUTS = ("omega_z", "yaw_rate")
HORIZONTAL_INPUTS = ("a_x", "a_y")
#: sensor models that read the vertical gyro axis
VERTICAL_SENSORS = ("yaw_rate_gyro",)
#: window at the start of the log whose mean accelerometer reading is taken as gravity [s]
GRAVITY_WINDOW_S = 2.0
#: tilt beyond which a configured axis is meaningless [deg]; below it, above TILT_NOTE_DEG,
#: a warning
MAX_TILT_DEG = 45.0
TILT_NOTE_DEG = 3.0
#: most covariance groups of one GNSS stream before binning
MAX_GROUPS = 32
VAR_NAMES = ("var_e", "var_n", "var_u")


def gravity_direction(acc: Stream, window_s: float = GRAVITY_WINDOW_S) -> np.ndarray | None:
    """Unit vector of the mean accelerometer reading over the first ``window_s`` seconds."""
    if acc.values.shape[1] != 3 or len(acc) == 0:
        return None
    sel = acc.t_ns <= acc.t_ns[0] + int(window_s * 1e9)
    g = acc.values[sel].mean(axis=0)
    n = float(np.linalg.norm(g))
    return g / n if n > 0 else None


def _axis_text(g: np.ndarray, comps: tuple[str, ...]) -> str:
    j = int(np.argmax(np.abs(g)))
    return f"{'+' if g[j] > 0 else '-'}{comps[j]}"


def check_mounting(uses: list[tuple[str, str, str, str, str]],
                   log: dict[str, Stream]) -> list[str]:
    """Check the axes a config reads against gravity in the log; warnings, or ConfigError.

    ``uses``: (sensor name, stream, component, "vertical" | "horizontal", where) entries —
    the gyro axis read as yaw rate, the accelerometer axis read as forward acceleration.
    """
    if "acc" not in log:
        return []
    acc = log["acc"]
    g = gravity_direction(acc)
    if g is None:
        return []
    comps = acc.components
    mean = acc.values[acc.t_ns <= acc.t_ns[0] + int(GRAVITY_WINDOW_S * 1e9)].mean(axis=0)
    shown = ", ".join(f"{v:.2f}" for v in mean)
    notes = []
    for name, stream, comp, kind, where in uses:
        if stream.split("@")[0] not in ("acc", "gyr") or comp not in comps:
            continue
        gc = float(g[comps.index(comp)])
        c = abs(gc)
        tilt = float(np.degrees(np.arccos(min(1.0, c)))) if kind == "vertical" else \
            float(np.degrees(np.arcsin(min(1.0, c))))
        up = _axis_text(g, comps)
        if kind == "vertical" and gc < 0.0 and tilt <= MAX_TILT_DEG:
            # the axis points down: its rate is −ω about the world's up axis (heading mirrored)
            raise ConfigError(
                f"sensor {name!r}: {stream} {comp} points down in this log: the accelerometer "
                f"sees gravity on {up} (mean of the first {GRAVITY_WINDOW_S:g} s: ({shown}) "
                f"m/s²), so {stream} {comp} reads minus the yaw rate",
                where=where,
                hint=(f"flip the axes in the input mapping so that {up} becomes +z "
                      f"(input.streams.{stream}.axes: [...])"))
        if tilt > MAX_TILT_DEG:
            what = "horizontal" if kind == "vertical" else "vertical"
            raise ConfigError(
                f"sensor {name!r}: {stream} {comp} is {what} in this log: the accelerometer "
                f"sees gravity on {up} (mean of the first {GRAVITY_WINDOW_S:g} s: ({shown}) "
                f"m/s²), so {stream} {comp} cannot be the "
                + ("yaw rate" if kind == "vertical" else "forward acceleration"),
                where=where,
                hint=(f"rotate the streams in the input mapping so that {up} becomes z "
                      f"(input.streams.{stream}.axes: [...]), or read component "
                      f"{up.lstrip('+-')}" if kind == "vertical" else
                      "rotate the streams in the input mapping (input.streams."
                      f"{stream}.axes: [...]) so that x points forward"))
        if tilt > TILT_NOTE_DEG:
            if kind == "vertical":
                notes.append(f"sensor {name!r}: {stream} {comp} is {tilt:.1f}° from vertical "
                             f"(gravity in the first {GRAVITY_WINDOW_S:g} s: ({shown}) m/s²): "
                             f"alone it reads {np.cos(np.radians(tilt)):.4f}·ω of a level turn")
            else:
                notes.append(f"sensor {name!r}: {stream} {comp} is tilted {tilt:.1f}° from "
                             f"horizontal: it sees {9.81 * c:.2f} m/s² of gravity (first "
                             f"{GRAVITY_WINDOW_S:g} s: ({shown}) m/s²), a constant a pitch or "
                             "bias state has to take up")
    return notes


def message_variances(stream: Stream, dim: int) -> np.ndarray | None:
    """(N, dim) variances [m²] a fix stream carries (NaN where unusable), or None."""
    names = VAR_NAMES[:dim]
    if not all(n in stream.components for n in names):
        return None
    var = np.column_stack([stream.column(n) for n in names]).astype(np.float64)
    bad = ~np.all(np.isfinite(var) & (var > 0), axis=1)
    if "cov_type" in stream.components:
        bad |= stream.column("cov_type") <= 0  # COVARIANCE_TYPE_UNKNOWN
    var[bad] = np.nan
    return var


def covariance_groups(var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group rows of equal variances: (group index per row, −1 for unusable; group values)."""
    ok = np.all(np.isfinite(var), axis=1)
    gid = np.full(len(var), -1, dtype=np.int64)
    if not ok.any():
        return gid, np.zeros((0, var.shape[1]))
    vals, inv = np.unique(var[ok], axis=0, return_inverse=True)
    if len(vals) > MAX_GROUPS:  # bins of 5 % in σ², each at its geometric mean
        key = np.round(np.log(var[ok]) / np.log(1.05)).astype(np.int64)
        keys, inv = np.unique(key, axis=0, return_inverse=True)
        vals = np.exp(np.array([np.log(var[ok][inv.ravel() == k]).mean(axis=0)
                                for k in range(len(keys))]))
    gid[ok] = inv.ravel()
    return gid, vals


def split_stream(stream: Stream, gid: np.ndarray, k: int) -> Stream:
    """The rows of group k (−1: the rows without a usable variance)."""
    sel = gid == k
    return Stream(stream.t_ns[sel], stream.values[sel], stream.components, stream.unit,
                  stream.frame)


def crop_to_inputs(work: dict[str, Stream], inputs: list[str],
                   measurements: list[str]) -> list[str]:
    """Drop measurements outside the time span every input stream covers (warnings).

    A model driven by sensed inputs cannot predict before its inputs start, and after they end
    it would hold their last values: fixes there (a GPS log longer than the IMU's) only mislead
    the initial state and the smoother.
    """
    spans = [(int(work[k].t_ns[0]), int(work[k].t_ns[-1])) for k in inputs if len(work[k])]
    if not spans:
        return []
    t0, t1 = max(a for a, _ in spans), min(b for _, b in spans)
    notes = []
    for k in measurements:
        s = work[k]
        sel = (s.t_ns >= t0) & (s.t_ns <= t1)
        if not sel.all():
            work[k] = Stream(s.t_ns[sel], s.values[sel], s.components, s.unit, s.frame)
            notes.append(f"stream {k!r}: {int((~sel).sum())} of {len(s)} samples outside the "
                         f"inputs' span ({t0 * 1e-9:.3f}–{t1 * 1e-9:.3f} s) not used")
    return notes
