"""``report.html``: a static, self-contained picture of a run (matplotlib, Agg, no display).

One HTML file with the figures inline as base64 PNG (no other file, no script, no network),
readable on a server or in CI where the Rerun viewer cannot render. What it shows, each only
when the result has it:

* **summary** — model, filter, samples, duration and rate; per sensor the updates, the
  rejections and the gate as probability and χ² threshold, the mean NIS; the difference to the
  log's own orientation (a device's estimate, a loose reference); warnings;
* **attitude** — roll, pitch, yaw [deg] (``R = R_z R_y R_x``; the heading alone for planar
  models) with a ±σ band (σ of the world-frame attitude error mapped to the angles, see
  ``fusecli.io.series.euler_std_deg``) and the reference or truth orientation when present;
* **path** — the 2-D position (x east, y north; NED: x north, y east) over the GNSS points;
* **other states** ±σ (velocity, rates, scale factors … of generic models);
* **innovations / NIS** — per sensor, NIS on a log scale, the χ² gate, the rejected updates;
* **biases** ±σ per component;
* **stand-still** — the detector's statistic, its threshold and the rest intervals.

Long series are thinned for plotting only: a line keeps the smallest and largest value of
each of ``BINS`` blocks (every spike stays visible), bands the block's extremes, scattered
points at most ``MAX_POINTS``; a 1 h, 400 Hz run plots in well under a second.
"""

from __future__ import annotations

import base64
import html
import io
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fusecli.io import series as sv
from fusecli.io.atomic import atomic_open
from fusecli.results import RunResult

#: blocks of the min/max envelope of a line (≤ 2·BINS points per series; ~1 per pixel column
#: of the 710-pixel-wide plot area)
BINS = 700
#: smooth series (attitude, biases, states) are read at a stride keeping at most this many
#: samples before their envelope is taken (1 h at 400 Hz: every 15th sample, 27 Hz; spiky
#: series — NIS, the stand-still statistic — always use every sample)
MAX_SMOOTH = 100_000
#: most points of a path or of scattered GNSS fixes
MAX_POINTS = 5000
#: most markers of rejected updates per sensor (a marker costs more to draw than a vertex)
MAX_MARKERS = 1500
DPI = 72
_W = 11.0  # figure width [in]
ROW_IN = 2.0  # height of one row of a time plot [in] (a figure: 0.7 + ROW_IN · rows)
_COLORS = ("#d64545", "#3a9a3a", "#3f62d6", "#888888")


def _figure(rows: int, height: float | None = None, sharex: bool = True
            ) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    height = ROW_IN if height is None else height
    h = 0.7 + height * rows
    fig = Figure(figsize=(_W, h), dpi=DPI)
    # fixed margins (a constrained layout measures every text again: ~0.1 s a figure)
    fig.subplots_adjust(left=0.08, right=0.985, top=1 - 0.15 / h, bottom=0.5 / h,
                        hspace=0.3 / height * 1.2)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    from matplotlib.ticker import MaxNLocator

    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.yaxis.set_major_locator(MaxNLocator(4))
    return fig, list(axes)


def _log_axis(ax: Any) -> None:
    """A log y axis with plain tick labels (mathtext 10^k labels cost ~0.1 s a figure)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_yscale("log", nonpositive="clip")
    ax.yaxis.set_major_locator(LogLocator(numticks=6))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_locator(NullLocator())  # each tick is two lines and a text to draw


def _png(fig: Any) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    buf = io.BytesIO()
    FigureCanvasAgg(fig).print_png(buf, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


class _Time:
    """Seconds from the run's first stamp (the x axis of every time plot)."""

    def __init__(self, r: RunResult) -> None:
        self.t0 = int(r.t_ns[0]) if r.n else 0

    def __call__(self, t_ns: np.ndarray) -> np.ndarray:
        return (np.asarray(t_ns, np.int64) - self.t0) * 1e-9


def _line(ax: Any, ts: np.ndarray, y: np.ndarray, *, color: str, label: str | None = None,
          **kw: Any) -> None:
    """A series as a line, or, when longer than 2·BINS, as its min/max envelope per block
    (filled: far cheaper to draw than a zigzag through every extreme, and the same picture)."""
    y = np.asarray(y, np.float64)
    if y.size <= 2 * BINS:
        ax.plot(ts, y, lw=0.8, color=color, label=label, **kw)
        return
    c, lo, hi = sv.block_extremes(y, y, BINS)
    ax.fill_between(ts[c], lo, hi, color=color, lw=0.7, edgecolor=color, label=label,
                    **kw)


def _band(ax: Any, ts: np.ndarray, y: np.ndarray, sd: np.ndarray, color: str) -> None:
    c, lo, hi = sv.block_extremes(y - sd, y + sd, BINS)
    ax.fill_between(ts[c], lo, hi, color=color, alpha=0.22, lw=0, label=None)


def _smooth_rows(n: int) -> np.ndarray | slice:
    """Rows of a smooth series read for plotting (a stride: at most MAX_SMOOTH)."""
    step = -(-n // MAX_SMOOTH)
    return slice(None) if step <= 1 else slice(0, n, step)


def _fig_attitude(r: RunResult, tm: _Time) -> tuple[Any, str] | None:
    names = sv.attitude_names(r)
    if names is None:
        return None
    sub = np.arange(r.n)[_smooth_rows(r.n)]
    full = sv.attitude_series(r, sub)
    assert full is not None
    _, values = full
    ts = tm(np.asarray(r.t_ns)[sub])
    # σ on the blocks only (one value per block centre is what a band can show)
    rows = sv.block_extremes(values[:, 0], values[:, 0], BINS)[0]  # the block centres
    sd = sv.attitude_std_deg(r, sub[rows])
    refs = [n for n in sv.truth_quaternions(r)] if len(names) == 3 else []
    fig, axes = _figure(len(names))
    for j, (ax, name) in enumerate(zip(axes, names, strict=True)):
        color = _COLORS[3 - len(names) + j]
        if sd is not None:
            c, lo, hi = sv.block_extremes(values[:, j], values[:, j], BINS)
            ax.fill_between(ts[c], lo - sd[:, j], hi + sd[:, j], color=color, alpha=0.22,
                            lw=0, label="±σ")
        _line(ax, ts, values[:, j], color=color, label="estimate")
        for name_ref in refs:
            t, q = r.truth[name_ref]
            q = np.asarray(q, np.float64).reshape(len(t), 4)
            k = sv.even_rows(len(t), 2 * BINS)
            qk = q[k]
            ok = np.isfinite(qk).all(axis=1) & (np.linalg.norm(qk, axis=1) > 0)
            rpy = np.degrees(sv.roll_pitch_yaw(qk[ok]))
            label = sv.REFERENCES[name_ref] if sv.is_reference(r, name_ref) else \
                f"truth {name_ref}"
            ax.plot(tm(np.asarray(t)[k][ok]), rpy[:, j], lw=0.7, color="#444444", alpha=0.6,
                    ls="--", label=label)
        ax.set_ylabel(name)
        if not name.startswith("pitch"):
            ax.set_ylim(-185, 185)
    axes[0].legend(loc="upper right", fontsize="small", ncol=3)  # the same in every row
    axes[-1].set_xlabel("time since start [s]")
    note = ("±σ: the filter's attitude-error σ mapped to the angles" if sd is not None
            else "no σ of the angles in this result")
    return fig, f"Attitude (R = R_z(yaw) R_y(pitch) R_x(roll), body-to-world). {note}."


def _fig_path(r: RunResult, world: str) -> tuple[Any, str] | None:
    if r.position is None:
        return None
    pos = np.asarray(r.position, np.float64)
    fig, (ax,) = _figure(1, height=5.5, sharex=False)
    k = sv.even_rows(len(pos), MAX_POINTS)
    ax.plot(pos[k, 0], pos[k, 1], lw=1.0, color="#e08a1e", label="estimate")
    if r.gnss_enu is not None and len(r.gnss_enu[0]):
        g = np.asarray(r.gnss_enu[1], np.float64)
        if world == "NED" and g.shape[1] >= 2:
            g = g[:, [1, 0]]
        kg = sv.even_rows(len(g), MAX_POINTS)
        ax.plot(g[kg, 0], g[kg, 1], ".", ms=3, color="#2aa7d6", alpha=0.7,
                label=f"GNSS ({len(g)} fixes)")
    for name, (_, v) in r.truth.items():
        v = np.asarray(v, np.float64)
        if sv.is_position_truth(name, v):
            kt = sv.even_rows(len(v), MAX_POINTS)
            ax.plot(v[kt, 0], v[kt, 1], lw=0.8, color="#777777", ls="--", label="truth")
    ax.plot(pos[:1, 0], pos[:1, 1], "o", color="k", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    a, b = ("north", "east") if world == "NED" else ("east", "north")
    ax.set_xlabel(f"x ({a}) [m]")
    ax.set_ylabel(f"y ({b}) [m]")
    ax.legend(loc="upper right", fontsize="small")
    return fig, f"Path in the local {world} frame (2-D), over the GNSS points."


def _other_groups(r: RunResult) -> dict[str, list[tuple[int, str]]]:
    groups = sv.state_groups(r.state_names)
    skip = {"quaternion", "position"}
    bias_means = [np.asarray(m, np.float64).reshape(r.n, -1) for m, _ in r.biases.values()]
    out = {}
    x = np.asarray(r.x)
    for label, members in groups.items():
        idx = [i for i, _ in members]
        if label in skip or all(r.state_names[i] in ("qw", "qx", "qy", "qz", "x", "y", "z")
                                for i in idx):
            continue
        if r.position is not None and all(r.state_names[i] in ("px", "py", "pz") for i in idx):
            continue
        few = sv.even_rows(r.n, 1000)  # a group equal to a bias mean on 1000 rows is that bias
        if any(m.shape[1] == len(idx) and np.array_equal(x[few][:, idx], m[few], equal_nan=True)
               for m in bias_means):
            continue
        out[label] = members
    return _merge_lone_states(out)


def _merge_lone_states(groups: dict[str, list[tuple[int, str]]]
                       ) -> dict[str, list[tuple[int, str]]]:
    """Neighbouring one-state groups named alike (same first letter and length: the wheel
    scales kfl kfr krl krr) share one plot: fewer rows, each still labelled."""
    out: dict[str, list[tuple[int, str]]] = {}
    run: list[tuple[str, list[tuple[int, str]]]] = []

    def flush() -> None:
        if len(run) > 1:
            out[" ".join(label for label, _ in run)] = [m for _, ms in run for m in ms]
        elif run:
            out[run[0][0]] = run[0][1]
        run.clear()

    for label, members in groups.items():
        lone = len(members) == 1
        if lone and run and (label[0], len(label)) == (run[0][0][0], len(run[0][0])):
            run.append((label, members))
            continue
        flush()
        if lone:
            run.append((label, members))
        else:
            out[label] = members
    flush()
    return out


def _fig_states(r: RunResult, tm: _Time) -> tuple[Any, str] | None:
    groups = _other_groups(r)
    if not groups:
        return None
    groups = dict(list(groups.items())[:8])
    fig, axes = _figure(len(groups))
    rows = _smooth_rows(r.n)
    ts = tm(np.asarray(r.t_ns)[rows])
    x, sd = np.asarray(r.x, np.float64)[rows], np.asarray(r.std, np.float64)[rows]
    for ax, (label, members) in zip(axes, groups.items(), strict=True):
        for k, (i, comp) in enumerate(members):
            color = _COLORS[k % len(_COLORS)]
            _band(ax, ts, x[:, i], sd[:, i], color)
            _line(ax, ts, x[:, i], color=color, label=comp)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize="small", ncol=4)
    axes[-1].set_xlabel("time since start [s]")
    return fig, "Other states ±σ (units in report.json, columns)."


def _fig_nis(r: RunResult, tm: _Time) -> tuple[Any, str] | None:
    sensors = [(n, s) for n, s in r.sensors.items() if s.t_ns.size]
    if not sensors:
        return None
    fig, axes = _figure(len(sensors))
    for ax, (name, s) in zip(axes, sensors, strict=True):
        ts = tm(s.t_ns)
        nis = np.asarray(s.nis, np.float64)
        pos = np.where(nis > 0, nis, np.nan)
        _line(ax, ts, pos, color="#3f62d6", label=f"NIS (dof {s.dof})")
        if np.isfinite(s.gate) and s.gate > 0:
            from fusecli.io.describe import gate_entry

            p = gate_entry(float(s.gate), int(s.dof))["gate_probability"]
            ax.axhline(float(s.gate), color="#d64545", lw=1.2,
                       label=f"gate χ² {float(s.gate):.3g} (p = {p:.4g})")
        rej = np.flatnonzero(np.asarray(s.rejected, bool))
        if rej.size:
            k = rej[sv.even_rows(rej.size, MAX_MARKERS)]
            ax.plot(ts[k], pos[k], "x", ms=3, color="#d62020", mew=0.8,
                    label=f"rejected ({rej.size} of {s.t_ns.size})")
        _log_axis(ax)
        ax.set_ylabel(f"{name} NIS")
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time since start [s]")
    return fig, ("Normalised innovation squared per update attempt (log scale), the χ² gate "
                 "and the rejected updates (by the gate, or by the engine's own checks: a "
                 "rejection below the gate is e.g. a magnetometer sample whose field norm or "
                 "dip is disturbed).")


def _fig_biases(r: RunResult, tm: _Time) -> tuple[Any, str] | None:
    if not r.biases or not r.n:
        return None
    fig, axes = _figure(len(r.biases))
    rows = _smooth_rows(r.n)
    ts = tm(np.asarray(r.t_ns)[rows])
    for ax, (name, (mean, sd)) in zip(axes, r.biases.items(), strict=True):
        mean = np.asarray(mean, np.float64).reshape(r.n, -1)
        sd = np.asarray(sd, np.float64).reshape(mean.shape)[rows]
        mean = mean[rows]
        comps = "xyz" if mean.shape[1] == 3 else [str(i) for i in range(mean.shape[1])]
        for j, c in enumerate(comps):
            color = _COLORS[j % len(_COLORS)]
            _band(ax, ts, mean[:, j], sd[:, j], color)
            _line(ax, ts, mean[:, j], color=color, label=c)
        ax.set_ylabel(f"{name} bias")
        ax.legend(loc="upper right", fontsize="small", ncol=3)
    axes[-1].set_xlabel("time since start [s]")
    return fig, "Sensor biases ±σ (the sensor's unit: rad/s for a gyroscope)."


def _fig_rests(r: RunResult, tm: _Time) -> tuple[Any, str] | None:
    if r.standstill_stat is None and not r.rests:
        return None
    fig, (ax,) = _figure(1)
    if r.standstill_stat is not None and len(r.standstill_stat[0]):
        t, stat, thr = r.standstill_stat
        _line(ax, tm(t), np.where(np.asarray(stat) > 0, stat, np.nan), color="#3f62d6",
              label="statistic")
        ax.axhline(float(thr), color="#d64545", lw=1.2, label=f"threshold {float(thr):.3g}")
        _log_axis(ax)
    if r.rests:
        iv = np.asarray(sorted(r.rests), np.int64).reshape(-1, 2)
        a = tm(iv[:, 0])
        spans = list(zip(a, tm(iv[:, 1]) - a, strict=True))
        ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="#3a9a3a",
                       alpha=0.25, label=f"at rest ({len(iv)})")
    ax.set_xlabel("time since start [s]")
    ax.set_ylabel("stand-still")
    ax.legend(loc="upper right", fontsize="small")
    total = sum(b - a for a, b in r.rests) * 1e-9
    return fig, (f"Stand-still detection: {len(r.rests)} rest interval(s), {total:.1f} s in "
                 "all (shaded).")


# --------------------------------------------------------------------------- HTML


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if np.isfinite(v) else "–"
    return html.escape(str(v))


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _summary(r: RunResult, title: str | None) -> str:
    rep = r.report if isinstance(r.report, dict) else {}
    span = (int(r.t_ns[-1]) - int(r.t_ns[0])) * 1e-9 if r.n > 1 else 0.0
    rate = (r.n - 1) / span if span > 0 else float("nan")
    filt = rep.get("filter") or {}
    rows: list[tuple[str, Any]] = [
        ("config", rep.get("config", title)), ("logs", ", ".join(map(str, rep.get("logs", [])))),
        ("model", rep.get("model")), ("filter", filt.get("type")),
        ("smoother", filt.get("smoother")), ("output samples", r.n),
        ("duration [s]", span), ("output rate [Hz]", rate),
        ("states", ", ".join(r.state_names)), ("world frame", rep.get("frame", "ENU")),
    ]
    if (rep.get("fuse") or {}).get("version"):
        rows.append(("fuse", rep["fuse"]["version"]))
    if r.n and abs(int(r.t_ns[0])) > 10**15:
        rows.append(("start (UTC)", time.strftime("%Y-%m-%d %H:%M:%S",
                                                  time.gmtime(int(r.t_ns[0]) * 1e-9))))
    out = ["<h2>Run</h2>", _table(("", ""), rows)]
    if r.sensors:
        srows = []
        for name, s in r.sensors.items():
            m = s.summary()
            from fusecli.io.describe import gate_entry

            g = gate_entry(float(s.gate), int(s.dof))
            srows.append((name, m["updates"], m["rejected"], 100 * m["rejected_fraction"],
                          g["gate_probability"], g["gate_chi2"], s.dof,
                          m["nis_mean_accepted"], m["nis_median"]))
        out += ["<h2>Sensors</h2>", _table(
            ("sensor", "updates", "rejected", "rejected [%]", "gate p", "gate χ²", "dof",
             "NIS mean (accepted)", "NIS median"), srows)]
    ref = rep.get("reference_orientation")
    if isinstance(ref, dict):
        out += ["<h2>Reference orientation</h2>",
                f"<p>{html.escape(str(ref.get('note', '')))}</p>",
                _table(("", "RMS total [deg]", "heading [deg]", "inclination [deg]"),
                       [("estimate", ref.get("rms_total_deg"), ref.get("rms_heading_deg"),
                         ref.get("rms_inclination_deg"))]
                       + ([("online (filter)", ref["online"].get("rms_total_deg"),
                            ref["online"].get("rms_heading_deg"),
                            ref["online"].get("rms_inclination_deg"))]
                          if isinstance(ref.get("online"), dict) else []))]
    if r.warnings:
        out += ["<h2>Warnings</h2><ul>"
                + "".join(f"<li>{html.escape(w)}</li>" for w in r.warnings) + "</ul>"]
    return "\n".join(out)


_CSS = """body{font-family:sans-serif;margin:1.5em;max-width:1000px;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;
text-align:right}td:first-child,th:first-child{text-align:left}img{max-width:100%}
figure{margin:1.2em 0}figcaption{color:#555;font-size:90%}"""

#: the figure builders in page order: (id, function, takes the world frame)
_FIGURES = ("attitude", "path", "states", "nis", "biases", "rests")


def figures(r: RunResult, world: str = "ENU") -> list[tuple[str, str, bytes]]:
    """(id, caption, PNG bytes) of every figure the result has, in page order."""
    tm = _Time(r)
    out = []
    for fid in _FIGURES:
        if fid == "path":
            made = _fig_path(r, world)
        else:
            made = globals()[f"_fig_{fid}"](r, tm) if r.n else None
        if made is None:
            continue
        fig, caption = made
        out.append((fid, caption, _png(fig)))
    return out


def render_html(r: RunResult, *, title: str | None = None, world: str = "ENU") -> str:
    """The report page: summary tables, then the figures as inline base64 PNGs."""
    head = html.escape(f"fuse run: {title}" if title else "fuse run")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{head}</title>"
             f"<style>{_CSS}</style></head><body><h1>{head}</h1>", _summary(r, title)]
    for fid, caption, png in figures(r, world):
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure id='{fid}'><img alt='{fid}' src='data:image/png;base64,{b64}'>"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report_html(r: RunResult, path: str | Path, *, title: str | None = None,
                      world: str = "ENU") -> None:
    """Write ``report.html`` (atomically): the run's summary and figures in one file."""
    text = render_html(r, title=title, world=world)
    with atomic_open(path, "wb") as fh:
        fh.write(text.encode("utf-8"))
