"""Write a ``fuse run`` result (:class:`~fusecli.results.RunResult`) as a Rerun ``.rrd`` recording.

Everything time-varying sits on one timeline ``time``: for logs with epoch stamps (|t| > 1e6
s) a timestamp timeline (the int64 ns stamps as ``datetime64[ns]``, shown as dates); for
other logs (simulated, app or device-clock logs) a duration timeline in **seconds from the
start** (the first stamp of the run or its log: shown as ``+12.345 s``, not as a 1970 date).
Data is sent column-wise (``send_columns``) in chunks of at most ``CHUNK_ROWS`` rows: no
per-sample Python loop.

Display rate: ``write_recording(max_rate_hz=…)`` (``output.rerun_rate``, default
``fusecli.config.DISPLAY_RATE_HZ`` = 100 Hz in ``fuse run``) keeps at most one sample per
1/rate of every time series (the first of each bin; NIS keeps the largest of each bin, and
every rejected update is kept) — 1 h at 400 Hz: ~150 MB instead of 620 MB. ``None``
(``output.rerun_rate: full``) keeps every sample. ``signals`` (``output.rerun_signals``)
decides the raw/calibrated signals: ``display`` (at that rate), ``full`` (every sample, even
when the rest is thinned) or ``off``. The static 3-D path is decimated to at most
``MAX_PATH_POINTS`` points.

Entity layout (names of streams, sensors and biases are escaped with
``rr.escape_entity_path_part`` when they hold ``/`` or other special characters):

==========================================  ===============================================
entity                                      content
==========================================  ===============================================
``world``                                   static ``ViewCoordinates.RIGHT_HAND_Z_UP`` (ENU;
                                            ``FRD`` when output.frame is NED)
``world/path``                              static ``LineStrips3D`` of ``position`` (the
                                            origin when there is only attitude)
``world/body``                              ``Transform3D`` over time: quaternion (body-to-
                                            world, sent as x y z w; for planar models the
                                            yaw quaternion of the heading, so the body
                                            turns) and translation = position (none with
                                            attitude only); static ``TransformAxes3D``:
                                            body axes x red, y green, z blue
``world/gnss``                              static ``Points3D`` of ``gnss_enu``
``world/truth/path``                        static ``LineStrips3D`` of a 3-column truth
                                            ``position``
``signals/raw/<stream>``                    ``Scalars`` (N, k) of each raw stream, series
``signals/calibrated/<stream>``             names ``"<raw|calibrated> <component> [<unit>]"``
``estimate/state/<group>``                  ``Scalars`` of the state columns grouped by name
                                            (``qw qx qy qz`` → ``quaternion``, ``px py pz`` →
                                            ``position``, ``bgyro_x…`` → ``bias_gyro`` …);
                                            a lone state keeps its name; a group equal to a
                                            ``biases`` mean is left to ``estimate/bias``
``estimate/std``                            σ of all states (one entity: per-row overhead)
``estimate/filtered/<group>``               the forward filter when ``x`` is smoothed
``estimate/attitude``                       ``roll pitch yaw [deg]`` of a 3-D ``quaternion``
                                            (``R = R_z R_y R_x``; none when Euler states
                                            exist), ``yaw [deg]`` of a planar one without a
                                            heading state (the course of ``vx vy``)
``truth/<name>_rpy``                        the same of each 4-column (quaternion) truth
``reference/device_orientation``            the log's own orientation stream ``ori`` (a
                                            device's estimate, a loose reference, not truth)
``reference/device_orientation_rpy``        its roll / pitch / yaw [deg]
``estimate/bias/<name>``                    series ``x y z``, ``x+σ …``, ``x−σ …`` of
                                            ``biases[name]`` (mean bold, band faint)
``innovations/<sensor>/nis``                NIS per update attempt
``innovations/<sensor>/gate``               the χ² gate as a two-point line (if gating)
``innovations/<sensor>/rejected``           ``SeriesPoints``: NIS of the rejected updates
``innovations/<sensor>/innovation``         y − ŷ per component (when recorded)
``standstill/statistic``                    the stand-still test statistic
``standstill/threshold``                    its threshold as a two-point line
``standstill/at_rest``                      0/1 step signal of the rest intervals
``standstill/events``                       ``TextLog`` at each rest start and end
``truth/<name>``                            ``Scalars`` of each truth series
``run/report``                              static ``TextDocument`` (markdown) of the report
``run/warnings``                            ``TextLog`` of the run's warnings
==========================================  ===============================================

The blueprint (sent with the recording, made active) puts the 3-D view on the left and tabs of
time-series views on the right: *Estimate* (one plot per state group, with truth when a truth
series has the group's name; roll / pitch / yaw beside the truth's), *Biases ±σ*,
*Innovations / NIS* (NIS, gate, rejected), *Signals* (raw and calibrated of one stream in one
plot), *Stand-still* and *Run* (report and warnings). Every plot starts showing the whole run.
A truth series named like the log's own reference (``ori``, when report.json's
``reference_orientation`` says so) is logged under ``reference/`` and labelled for what it is.
"""

from __future__ import annotations

import contextvars
import json
import os
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fusecli.io.atomic import atomic_path
from fusecli.io.series import (
    REFERENCES,
    is_reference,
    state_groups,
    thin_rows,
    truth_quaternions,
)
from fusecli.io.series import attitude_names as _attitude_names
from fusecli.io.series import attitude_series as attitude_series
from fusecli.io.series import is_position_truth as _is_position_truth
from fusecli.results import RunResult

#: Values of the ``RERUN`` environment variable that turn writing off. The SDK itself accepts
#: ``0/false/off`` (case-insensitive); fuse also takes ``no``.
OFF_VALUES = frozenset({"off", "0", "false", "no"})
#: Rows per chunk sent with ``send_columns`` (keeps chunks a few MB for lazy loading).
CHUNK_ROWS = 100_000
_MAX_RATE: contextvars.ContextVar[float | None] = contextvars.ContextVar("max_rate", default=None)
#: None: timestamp timeline (epoch stamps); an int: the stamp of ``time`` = 0 (duration timeline)
_T0: contextvars.ContextVar[int | None] = contextvars.ContextVar("t0", default=None)
#: entity prefix of the log's own references (``truth`` entries that are not truth)
REFERENCE_PREFIX = "reference"
SIGNALS = ("display", "full", "off")
#: Most points of the static 3-D path line strip.
MAX_PATH_POINTS = 100_000
TIMELINE = "time"

_AXIS_COLORS = {"x": (230, 70, 70), "y": (70, 170, 70), "z": (70, 110, 230), "w": (140, 140, 140)}


def rerun_disabled() -> bool:
    """True when the ``RERUN`` environment variable turns Rerun logging off."""
    return os.environ.get("RERUN", "").strip().lower() in OFF_VALUES


def write_recording(
    result: RunResult, path: str | Path, *, app_id: str = "fuse", title: str | None = None,
    max_rate_hz: float | None = None, signals: str = "display",
) -> bool:
    """Write ``result`` to ``path`` (.rrd, atomically); False, writing nothing, if Rerun is off.

    ``max_rate_hz`` thins every time series to at most that many samples per second (the
    first sample of each 1/max_rate bin; NIS the largest) — ``fuse run`` uses
    ``output.rerun_rate`` (100 Hz unless set); None keeps full resolution. ``signals``:
    the raw/calibrated signals at that rate (``display``), at every sample (``full``) or not
    at all (``off``).
    """
    if signals not in SIGNALS:
        raise ValueError(f"signals must be one of {SIGNALS}, not {signals!r}")
    if rerun_disabled():
        return False
    tokens = (_MAX_RATE.set(max_rate_hz), _T0.set(time_origin(result)))
    try:
        return _write(result, path, app_id, title, signals)
    finally:
        _T0.reset(tokens[1])
        _MAX_RATE.reset(tokens[0])


def time_origin(r: RunResult) -> int | None:
    """The stamp shown as 0 s (first stamp of the run and its logs), or None for epoch stamps
    (a timestamp timeline)."""
    from fusecli.io.trajectory import epoch_stamps

    firsts = [int(r.t_ns[0])] if r.n else []
    for log in (r.raw, r.calibrated):
        firsts += [int(s.t_ns[0]) for _, s in (log.items() if log is not None else ())
                   if len(s)]
    if not firsts:
        return 0
    t0 = min(firsts)
    return None if epoch_stamps(np.array([t0, max(firsts)], np.int64)) else t0


def _thin(t_ns: np.ndarray) -> np.ndarray | None:
    """Indices keeping at most one sample per 1/max_rate bin, or None (keep all)."""
    return thin_rows(np.asarray(t_ns, np.int64), _MAX_RATE.get())


def _write(result: RunResult, path: str | Path, app_id: str, title: str | None,
           signals: str) -> bool:
    rec = rr.RecordingStream(app_id, recording_id=uuid.uuid4().hex)
    if not rr.is_enabled(rec):  # the SDK decided otherwise (e.g. a value fuse does not know)
        return False
    with atomic_path(path) as tmp:
        try:
            rec.save(tmp)
            if title:
                rec.send_recording_name(title)
            _log_result(rec, result, signals)
            rec.send_blueprint(build_blueprint(result), make_active=True, make_default=True)
            rec.flush()
        finally:
            # Dropping the file sink writes the footer (chunk manifest) and closes the file.
            rec.disconnect()
    return True


# ---------------------------------------------------------------------------------------------
# Entity names


def entity_part(name: str) -> str:
    """One entity-path part for a stream/sensor name (escaped when it holds ``/`` etc.)."""
    return str(rr.escape_entity_path_part(name))


def _truth_components(name: str, k: int) -> list[str]:
    if k == 4:
        return ["w", "x", "y", "z"]
    if k == 3:
        return ["x", "y", "z"]
    if k == 1:
        return [name]
    return [f"{name}[{i}]" for i in range(k)]


# ---------------------------------------------------------------------------------------------
# Column-wise sending


def _time(t_ns: np.ndarray) -> rr.TimeColumn:
    t0 = _T0.get()
    t = np.asarray(t_ns, np.int64)
    if t0 is None:
        return rr.TimeColumn(TIMELINE, timestamp=t.astype("datetime64[ns]"))
    return rr.TimeColumn(TIMELINE, duration=(t - t0).astype("timedelta64[ns]"))


def _send(
    rec: rr.RecordingStream,
    entity: str,
    t_ns: np.ndarray,
    columns: Callable[..., Any],
    *arrays: np.ndarray,
) -> None:
    """Send ``columns(*arrays[slice])`` in chunks of at most CHUNK_ROWS rows."""
    n = len(t_ns)
    for i in range(0, n, CHUNK_ROWS):
        sl = slice(i, i + CHUNK_ROWS)
        rec.send_columns(entity, indexes=[_time(t_ns[sl])],
                         columns=columns(*(a[sl] for a in arrays)))


def _scalars(rec: rr.RecordingStream, entity: str, t_ns: np.ndarray, values: np.ndarray) -> None:
    v = np.asarray(values, np.float64)
    if v.ndim == 1:
        v = v.reshape(-1, 1)
    keep = _thin(np.asarray(t_ns, np.int64))
    if keep is not None:
        t_ns, v = np.asarray(t_ns)[keep], v[keep]
    _send(rec, entity, t_ns, lambda a: rr.Scalars.columns(scalars=a), v)


def _lines(
    rec: rr.RecordingStream,
    entity: str,
    names: Sequence[str],
    *,
    colors: Sequence[tuple[int, ...]] | None = None,
    width: float | Sequence[float] | None = None,
    aggregation: str | None = None,
) -> None:
    if isinstance(width, int | float):
        width = [float(width)] * len(names)
    rec.log(entity, rr.SeriesLines(
        names=list(names),
        colors=colors,
        widths=width,
        aggregation_policy=aggregation,
    ), static=True)


def _axis_colors(components: Sequence[str], alpha: int = 255) -> list[tuple[int, ...]] | None:
    keys = [c.rsplit("_", 1)[-1].lower() for c in components]
    if not keys or not all(k in _AXIS_COLORS for k in keys) or len(set(keys)) != len(keys):
        return None
    return [(*_AXIS_COLORS[k], alpha) for k in keys]


def _constant_line(
    rec: rr.RecordingStream, entity: str, t_ns: np.ndarray, value: float, name: str
) -> None:
    """A horizontal line from the first to the last stamp (a threshold or gate)."""
    if len(t_ns) == 0 or not np.isfinite(value):
        return
    t = np.array([t_ns[0], t_ns[-1]] if len(t_ns) > 1 else [t_ns[0]], np.int64)
    _lines(rec, entity, [name], colors=[(200, 60, 60, 255)], width=1.5)
    _scalars(rec, entity, t, np.full(len(t), float(value)))


# ---------------------------------------------------------------------------------------------
# What gets logged


def _log_result(rec: rr.RecordingStream, r: RunResult, signals: str = "display") -> None:
    _log_world(rec, r)
    token = _MAX_RATE.set(None) if signals == "full" else None
    try:
        for kind, log in (("raw", r.raw), ("calibrated", r.calibrated)):
            if log is None or signals == "off":
                continue
            alpha = 110 if kind == "raw" else 255
            for name, s in log.items():
                if len(s) == 0:
                    continue
                entity = f"signals/{kind}/{entity_part(name)}"
                unit = f" [{s.unit}]" if s.unit else ""
                _lines(rec, entity, [f"{kind} {c}{unit}" for c in s.components],
                       colors=_axis_colors(s.components, alpha), aggregation="MinMax")
                _scalars(rec, entity, s.t_ns, s.values)
    finally:
        if token is not None:
            _MAX_RATE.reset(token)
    _log_estimate(rec, r)
    _log_attitude(rec, r)
    _log_innovations(rec, r)
    _log_standstill(rec, r)
    for name, (t, v) in r.truth.items():
        v = np.asarray(v, np.float64).reshape(len(t), -1)
        comps = _truth_components(name, v.shape[1])
        entity, label = truth_entity(r, name), truth_label(r, name)
        _lines(rec, entity, [f"{label} {c}" for c in comps], width=1.0,
               colors=[(120, 120, 120, 200)] * len(comps) if v.shape[1] > 3 else None)
        _scalars(rec, entity, np.asarray(t, np.int64), v)
    _log_run(rec, r)


def _decimate(n: int, most: int) -> np.ndarray:
    if n <= most:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, most).round().astype(np.int64))


def _log_world(rec: rr.RecordingStream, r: RunResult) -> None:
    ned = r.report.get("frame") == "NED"  # output.frame NED (fusecli.pipeline.to_ned)
    rec.log("world", rr.ViewCoordinates.FRD if ned else rr.ViewCoordinates.RIGHT_HAND_Z_UP,
            static=True)
    pos = None if r.position is None else np.asarray(r.position, np.float64)
    if pos is not None:
        finite = pos[np.isfinite(pos).all(axis=1)]
        keep = _decimate(len(finite), MAX_PATH_POINTS)
        path = finite[keep]
        extent = float(np.ptp(path, axis=0).max()) if len(path) else 0.0
    else:
        path = np.zeros((2, 3)) if r.quaternion is not None else np.zeros((0, 3))
        extent = 0.0
    if len(path):
        rec.log("world/path", rr.LineStrips3D([path], colors=[(230, 160, 40)],
                                              labels=["path"]), static=True)
    if r.quaternion is not None or pos is not None:
        axis = max(0.3, 0.08 * extent) if pos is not None else 1.0
        rec.log("world/body", rr.TransformAxes3D(axis), static=True)
        keep = _thin(r.t_ns)
        rows = slice(None) if keep is None else keep
        t_body = np.asarray(r.t_ns)[rows]
        xyzw = None if r.quaternion is None else np.asarray(r.quaternion)[rows][:, [1, 2, 3, 0]]
        pos = None if pos is None else pos[rows]
        if xyzw is not None and pos is not None:
            _send(rec, "world/body", t_body,
                  lambda q, p: rr.Transform3D.columns(quaternion=q, translation=p), xyzw, pos)
        elif xyzw is not None:  # attitude only: the body turns at the origin
            _send(rec, "world/body", t_body, lambda q: rr.Transform3D.columns(quaternion=q),
                  xyzw)
        else:
            _send(rec, "world/body", t_body, lambda p: rr.Transform3D.columns(translation=p),
                  pos)
    if r.gnss_enu is not None and len(r.gnss_enu[0]):
        pts = np.asarray(r.gnss_enu[1], np.float64)[:, :3]
        if ned:  # the fixes beside a NED path: (north, east, down)
            pts = pts[:, [1, 0, 2]] * [1.0, 1.0, -1.0]
        rec.log("world/gnss", rr.Points3D(pts, colors=[(40, 180, 220)], radii=[-2.0]),
                static=True)
    for name, (_, v) in r.truth.items():
        v = np.asarray(v, np.float64)
        if _is_position_truth(name, v):
            ok = v[np.isfinite(v).all(axis=1)]
            rec.log("world/truth/path", rr.LineStrips3D(
                [ok[_decimate(len(ok), MAX_PATH_POINTS)]], colors=[(150, 150, 150)],
                labels=["truth"]), static=True)
            break


def logged_state_groups(r: RunResult) -> dict[str, list[tuple[int, str]]]:
    """The state groups written under ``estimate/state``: those not equal to a logged bias."""
    groups = state_groups(r.state_names)
    if not r.biases or not r.n:
        return groups
    means = [np.asarray(m, np.float64).reshape(r.n, -1) for m, _ in r.biases.values()]
    x = np.asarray(r.x)
    return {label: members for label, members in groups.items()
            if not any(m.shape[1] == len(members)
                       and np.array_equal(x[:, [i for i, _ in members]], m, equal_nan=True)
                       for m in means)}


def _log_estimate(rec: rr.RecordingStream, r: RunResult) -> None:
    if r.n:
        x = np.asarray(r.x, np.float64)
        fx = np.asarray(r.filtered_x, np.float64) if r.filtered_x is not None else None
        for label, members in logged_state_groups(r).items():
            idx = [i for i, _ in members]
            comps = [c for _, c in members]
            part = entity_part(label)
            _lines(rec, f"estimate/state/{part}", comps, colors=_axis_colors(comps))
            _scalars(rec, f"estimate/state/{part}", r.t_ns, x[:, idx])
            if fx is not None and fx.shape == x.shape:
                _lines(rec, f"estimate/filtered/{part}", [f"filtered {c}" for c in comps],
                       colors=_axis_colors(comps, 110), width=1.0)
                _scalars(rec, f"estimate/filtered/{part}", r.t_ns, fx[:, idx])
        if r.std is not None and np.shape(r.std) == x.shape:
            # one entity for all σ: far less per-row overhead than one entity per group
            _lines(rec, "estimate/std", [f"σ {n}" for n in r.state_names])
            _scalars(rec, "estimate/std", r.t_ns, r.std)
    for name, (mean, sd) in r.biases.items():
        mean = np.asarray(mean, np.float64).reshape(r.n, -1)
        sd = np.asarray(sd, np.float64).reshape(mean.shape)
        comps = ["x", "y", "z"] if mean.shape[1] == 3 else [str(i) for i in range(mean.shape[1])]
        k = len(comps)
        colors = _axis_colors(comps) or [(90, 90, 200, 255)] * k
        faint = [(*c[:3], 110) for c in colors]
        entity = f"estimate/bias/{entity_part(name)}"
        _lines(rec, entity, [*comps, *(f"{c}+σ" for c in comps), *(f"{c}−σ" for c in comps)],
               colors=[*colors, *faint, *faint], width=[2.0] * k + [1.0] * 2 * k)
        _scalars(rec, entity, r.t_ns, np.hstack([mean, mean + sd, mean - sd]))


#: entity of the estimate's roll / pitch / yaw series
ATTITUDE_ENTITY = "estimate/attitude"


def truth_entity(r: RunResult, name: str, suffix: str = "") -> str:
    """Entity of a truth series: ``truth/<name>``, or ``reference/<what>`` for the log's own
    loose reference (the device's orientation ``ori``)."""
    if is_reference(r, name):
        return f"{REFERENCE_PREFIX}/{entity_part(_REFERENCE_PARTS[name] + suffix)}"
    return f"truth/{entity_part(name + suffix)}"


def truth_label(r: RunResult, name: str) -> str:
    """Series-name prefix of a truth series (``truth``, or what the reference is)."""
    return REFERENCES[name] if is_reference(r, name) else "truth"


#: entity names of the references (fusecli.io.series.REFERENCES)
_REFERENCE_PARTS = {"ori": "device_orientation"}


def _log_attitude(rec: rr.RecordingStream, r: RunResult) -> None:
    from fusecli.io.series import roll_pitch_yaw

    series = attitude_series(r)
    if series is None:
        return
    names, values = series
    colors = [(*_AXIS_COLORS[a], 255) for a in "xyz"[-len(names):]]
    _lines(rec, ATTITUDE_ENTITY, names, colors=colors)
    _scalars(rec, ATTITUDE_ENTITY, r.t_ns, values)
    if len(names) < 3:
        return
    for name in truth_quaternions(r):
        t, v = r.truth[name]
        q = np.asarray(v, np.float64).reshape(len(t), 4)
        ok = np.isfinite(q).all(axis=1) & (np.linalg.norm(q, axis=1) > 0)
        entity = truth_entity(r, name, "_rpy")
        _lines(rec, entity, [f"{truth_label(r, name)} {c}" for c in names], width=1.0,
               colors=[(*c[:3], 120) for c in colors])
        _scalars(rec, entity, np.asarray(t, np.int64)[ok], np.degrees(roll_pitch_yaw(q[ok])))


def _log_innovations(rec: rr.RecordingStream, r: RunResult) -> None:
    for name, s in r.sensors.items():
        t = np.asarray(s.t_ns, np.int64)
        if t.size == 0:
            continue
        base = f"innovations/{entity_part(name)}"
        nis = np.asarray(s.nis, np.float64)
        _lines(rec, f"{base}/nis", [f"NIS {name} (dof {s.dof})"], colors=[(60, 60, 200, 255)],
               aggregation="Max")
        keep = _thin(t)
        if keep is None:
            _scalars(rec, f"{base}/nis", t, nis)
        else:  # the largest NIS of each display bin (a spike is never thinned away)
            with np.errstate(invalid="ignore"):
                peak = np.fmax.reduceat(nis, keep)
            token = _MAX_RATE.set(None)
            try:
                _scalars(rec, f"{base}/nis", t[keep], peak)
            finally:
                _MAX_RATE.reset(token)
        _constant_line(rec, f"{base}/gate", t, float(s.gate), f"χ² gate {float(s.gate):.3g}")
        rejected = np.asarray(s.rejected, bool)
        if rejected.any():
            rec.log(f"{base}/rejected", rr.SeriesPoints(
                names=[f"rejected ({int(rejected.sum())})"], colors=[(220, 30, 30)],
                markers=["cross"], marker_sizes=[4.0]), static=True)
            token = _MAX_RATE.set(None)  # every rejected update, whatever the display rate
            try:
                _scalars(rec, f"{base}/rejected", t[rejected], nis[rejected])
            finally:
                _MAX_RATE.reset(token)
        if s.innovation is not None:
            inn = np.asarray(s.innovation, np.float64).reshape(t.size, -1)
            comps = list(s.innovation_names) or [f"{name}[{i}]" for i in range(inn.shape[1])]
            _lines(rec, f"{base}/innovation", [f"y−ŷ {c}" for c in comps],
                   colors=_axis_colors(comps))
            _scalars(rec, f"{base}/innovation", t, inn)


def rest_step(rests: Sequence[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """The rest intervals as a 0/1 step signal: stamps and values (4 points per interval)."""
    if not rests:
        return np.zeros(0, np.int64), np.zeros(0)
    r = np.asarray(sorted(rests), np.int64).reshape(-1, 2)
    t = np.stack([r[:, 0] - 1, r[:, 0], r[:, 1], r[:, 1] + 1], axis=1).ravel()
    v = np.tile([0.0, 1.0, 1.0, 0.0], len(r))
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _log_standstill(rec: rr.RecordingStream, r: RunResult) -> None:
    if r.standstill_stat is not None:
        t, stat, threshold = r.standstill_stat
        t = np.asarray(t, np.int64)
        if t.size:
            _lines(rec, "standstill/statistic", ["stand-still statistic"],
                   colors=[(60, 60, 200, 255)], aggregation="MinMax")
            _scalars(rec, "standstill/statistic", t, np.asarray(stat, np.float64))
            _constant_line(rec, "standstill/threshold", t, float(threshold),
                           f"threshold {float(threshold):.3g}")
    if r.rests:
        t, v = rest_step(r.rests)
        # no aggregation: averaging the 1-ns-apart step corners over a pixel would draw 0.5
        _lines(rec, "standstill/at_rest", ["at rest (0/1)"], colors=[(40, 160, 40, 255)],
               width=2.0, aggregation="Off")
        _scalars(rec, "standstill/at_rest", t, v)
        iv = np.asarray(sorted(r.rests), np.int64).reshape(-1, 2)
        te = iv.ravel()
        dur = (iv[:, 1] - iv[:, 0]) * 1e-9
        text = [s for d in dur for s in (f"rest starts ({d:.2f} s)", f"rest ends ({d:.2f} s)")]
        _send(rec, "standstill/events", te,
              lambda tx: rr.TextLog.columns(text=list(tx), level=["INFO"] * len(tx)),
              np.asarray(text, dtype=object))


def _report_markdown(r: RunResult) -> str:
    lines = ["# fuse run", "", f"{r.n} output samples, states: {', '.join(r.state_names)}", ""]
    if r.sensors:
        lines += ["| sensor | updates | rejected | gate | NIS mean (accepted) |",
                  "|---|---|---|---|---|"]
        for name, s in r.sensors.items():
            m = s.summary()
            mean = "–" if m["nis_mean_accepted"] is None else f"{m['nis_mean_accepted']:.3g}"
            gate = "–" if m["gate"] is None else f"{m['gate']:.3g}"
            lines.append(f"| {name} | {m['updates']} | {m['rejected']} | {gate} | {mean} |")
        lines.append("")
    if r.rests:
        lines += [f"{len(r.rests)} stand-still intervals", ""]
    if r.report:
        lines += ["```json", json.dumps(r.report, indent=2, default=str), "```"]
    return "\n".join(lines)


def _log_run(rec: rr.RecordingStream, r: RunResult) -> None:
    rec.log("run/report", rr.TextDocument(_report_markdown(r), media_type="text/markdown"),
            static=True)
    if r.warnings:
        t0 = int(r.t_ns[0]) if r.n else 0
        t = np.full(len(r.warnings), t0, np.int64)
        rec.send_columns("run/warnings", indexes=[_time(t)], columns=rr.TextLog.columns(
            text=list(r.warnings), level=["WARN"] * len(r.warnings)))


# ---------------------------------------------------------------------------------------------
# Blueprint


def _series_view(name: str, entities: Sequence[str], **kwargs: Any) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        name=name, origin="/", contents=[f"+ /{e}/**" for e in entities],
        axis_x=rrb.TimeAxis(view_range=_WHOLE_RUN),
        plot_legend=rrb.PlotLegend("RightTop", visible=True), **kwargs)


#: The x-axis shows the whole run (the 0.41 viewer otherwise shows ±30 s around the cursor).
#: Not linked to the global axis: a linked axis ignores a view's own range and starts as that
#: cursor window (seen in the web viewer), which hides most of a run.
_WHOLE_RUN = rr.TimeRange(start=rr.TimeRangeBoundary.infinite(),
                          end=rr.TimeRangeBoundary.infinite())


def _stack(name: str, views: list[Any]) -> rrb.Container:
    if len(views) > 4:
        return rrb.Grid(*views, grid_columns=2, name=name)
    return rrb.Vertical(*views, name=name)


def build_blueprint(r: RunResult) -> rrb.Blueprint:
    """The layout: 3-D view left, tabs of time-series views (estimate, biases, NIS …) right."""
    tabs: list[rrb.Container] = []
    truth_used: set[str] = set()
    if r.n:
        views = []
        for label in logged_state_groups(r):
            part = entity_part(label)
            ents = [f"estimate/state/{part}", f"estimate/filtered/{part}"]
            if label in r.truth:
                ents.append(truth_entity(r, label))
                truth_used.add(label)
            views.append(_series_view(label, ents))
        if _attitude_names(r) is not None:
            views.append(_series_view("roll / pitch / yaw", [ATTITUDE_ENTITY, *(
                truth_entity(r, n, "_rpy") for n in truth_quaternions(r))]))
        rest = [truth_entity(r, n) for n in r.truth if n not in truth_used]
        refs = [e for e in rest if e.startswith(f"{REFERENCE_PREFIX}/")]
        if refs:
            views.append(_series_view("reference (the log's own estimate)", refs))
        rest = [e for e in rest if e not in refs]
        if rest:
            views.append(_series_view("truth", rest))
        if r.std is not None:
            views.append(_series_view("σ of all states", ["estimate/std"]))
        tabs.append(_stack("Estimate", views))
    if r.biases:
        tabs.append(_stack("Biases ±σ", [
            _series_view(f"{name} bias ±σ", [f"estimate/bias/{entity_part(name)}"])
            for name in r.biases]))
    if any(s.t_ns.size for s in r.sensors.values()):
        tabs.append(_stack("Innovations / NIS", [
            _series_view(f"{name} NIS", [f"innovations/{entity_part(name)}/nis",
                                         f"innovations/{entity_part(name)}/gate",
                                         f"innovations/{entity_part(name)}/rejected"])
            for name, s in r.sensors.items() if s.t_ns.size]))
    streams: list[str] = []
    for log in (r.raw, r.calibrated):
        for name in log or ():
            if name not in streams:
                streams.append(name)
    if streams:
        tabs.append(_stack("Signals", [
            _series_view(name, [f"signals/raw/{entity_part(name)}",
                                f"signals/calibrated/{entity_part(name)}"])
            for name in streams]))
    if r.standstill_stat is not None or r.rests:
        tabs.append(rrb.Vertical(
            _series_view("stand-still statistic", ["standstill/statistic",
                                                   "standstill/threshold"]),
            _series_view("at rest", ["standstill/at_rest"]),
            rrb.TextLogView(origin="/standstill/events", name="rest intervals"),
            row_shares=[3, 1, 1], name="Stand-still"))
    tabs.append(rrb.Vertical(
        rrb.TextDocumentView(origin="/run/report", name="report"),
        rrb.TextLogView(origin="/run/warnings", name="warnings"),
        row_shares=[3, 1], name="Run"))
    spatial = rrb.Spatial3DView(origin="/world", name="3-D (ENU)")
    return rrb.Blueprint(
        rrb.Horizontal(spatial, rrb.Tabs(*tabs, active_tab=0), column_shares=[2, 3]),
        rrb.TimePanel(timeline=TIMELINE, expanded=True),
        rrb.SelectionPanel(expanded=False),
        collapse_panels=False,
    )
