"""The pipeline behind ``fuse run``: read → calibrate → estimate (filter, smoother) → result.

``run(cfg, logs)`` returns a RunResult; ``write_outputs(result, cfg, outdir)`` writes
trajectory.csv, trajectory.tum, trajectory.mcap, report.json and recording.rrd. The estimator
is chosen by ``model.name``: an engine of ``fusecli.engines`` (``attitude``) or a registry
model run by the generic filters.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from fusecli import progress
from fusecli.config import Config
from fusecli.engines import get_engine
from fusecli.errors import ConfigError
from fusecli.io import read_log
from fusecli.io.describe import column_descriptions, run_description, sensor_summaries
from fusecli.io.staging import MANIFEST, Staging
from fusecli.io.trajectory import write_trajectory_csv, write_tum
from fusecli.log import SensorLog
from fusecli.results import RunResult

Say = Callable[[str], None]


def _quiet(_msg: str) -> None:
    return None


def load_calibration_for(cfg: Config, log: SensorLog, calibration: Any, say: Say) -> Any:
    """The calibration to apply: --calibration, else calibration.file, else auto, else none."""
    from fusecli.calibration.result import Calibration, load_calibration

    if isinstance(calibration, Calibration):  # the Python API passes a fitted one
        say("calibration: given")
        return calibration
    source = calibration if calibration is not None else cfg.calibration.get("file")
    if source is not None:
        if isinstance(source, str) and source != "-" and not Path(source).is_absolute() and (
                calibration is None and cfg.source not in ("<config>", "-")):
            candidate = Path(cfg.source).parent / source
            source = str(candidate) if candidate.exists() else source
        if source == "-":
            import sys

            source = sys.stdin
        calib = load_calibration(source)
        say("calibration: loaded")
        return calib
    inline = {k: v for k, v in cfg.calibration.items() if k in ("gyr", "acc", "mag", "wheels")}
    if inline:
        from fusecli.calibration.result import from_dict

        say("calibration: inline values of the config")
        return from_dict({"fuse_calibration": 1, **inline}, f"{cfg.source}: calibration")
    if cfg.calibration.get("auto"):
        from fusecli.calibration.pipeline import calibrate_log

        say("calibration: auto (stand-still and ellipsoid fits on this log)")
        return calibrate_log(log, None, progress=say)
    return None


#: wheel-model parameters holding a radius [m] that the wheels' rad/s are multiplied by
_RADIUS_KEYS = ("radius", "radius_left", "radius_right", "nominal_radius")


def wheel_radius_conflicts(cfg: Config, calib: Any, cal_log: SensorLog) -> list[str]:
    """Warnings for wheel sensors whose radii differ from the calibration's nominal radius.

    A calibration scales each wheel's rad/s by radius/nominal_radius, so that a model with the
    nominal radius sees the calibrated speed; a model given other radii (e.g. the calibrated
    ones in ``radius_left``/``radius_right``) corrects them a second time.
    """
    from fusecli.config import WHEEL_ODOMETRY_PARAMS

    wheels = getattr(calib, "wheels", None)
    if wheels is None or "wheels" not in (cal_log.meta.get("calibrated") or []):
        return []
    nominal = float(wheels.nominal_radius)
    out = []
    for name, sc in cfg.sensors.items():
        if sc.stream != "wheels":
            continue
        params = dict(sc.params)
        if sc.model == "wheel_odometry":
            params = {**WHEEL_ODOMETRY_PARAMS, **params}
        off = {k: float(params[k]) for k in _RADIUS_KEYS
               if isinstance(params.get(k), int | float) and not isinstance(params[k], bool)
               and abs(float(params[k]) - nominal) > 1e-9 * nominal}
        if off:
            given = ", ".join(f"{k} {v:g} m" for k, v in off.items())
            out.append(
                f"sensor {name!r}: the calibration scales the wheel speeds to its nominal radius "
                f"{nominal:g} m (radius/nominal_radius), but sensors.{name}.params set {given}: "
                f"the radius correction is applied twice; set them to {nominal:g} (the "
                "nominal) or leave the wheels out of the calibration")
    return out


def detect_rests(log: SensorLog) -> Any:
    """Stand-still detection on gyro/acc (for the report and the Rerun view); None if n/a."""
    if "gyr" not in log and "acc" not in log:
        return None
    from fusecli.calibration.standstill import detect_standstill
    from fusecli.errors import FuseError

    gyr = (log["gyr"].t_ns, log["gyr"].values) if "gyr" in log else None
    acc = (log["acc"].t_ns, log["acc"].values) if "acc" in log else None
    try:
        res = detect_standstill(gyr, acc)
    except FuseError:
        return None
    if "wheels" in log:
        from fusecli.calibration.standstill import restrict_to_still_wheels

        res = restrict_to_still_wheels(res, log["wheels"].t_ns, log["wheels"].values)
    return res


def run(cfg: Config, logs: list[str] | SensorLog, *, calibration: Any = None,
        mapping: Any = None, say: Say = _quiet) -> RunResult:
    """Run the configured pipeline on the logs (paths, or a SensorLog read already)."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if isinstance(logs, SensorLog):
        log, logs = logs, list(logs.sources)
    else:
        log = read_log(logs, mapping if mapping is not None else cfg.input)
    timings["read_s"] = time.perf_counter() - t0
    say(f"read {', '.join(f'{k} {len(s)}' for k, s in log.items())} "
        f"({timings['read_s']:.1f} s)")
    t1 = time.perf_counter()
    calib = load_calibration_for(cfg, log, calibration, say)
    if calib is not None:
        from fusecli.calibration.result import apply_calibration

        cal_log = apply_calibration(log, calib)
        log.warnings.extend(wheel_radius_conflicts(cfg, calib, cal_log))
    else:
        cal_log = log
    rests = detect_rests(cal_log)
    timings["calibration_s"] = time.perf_counter() - t1
    cfg = _present_sensors(cfg, cal_log, log)
    t2 = time.perf_counter()
    engine = get_engine(cfg.model_name)
    say(f"estimating: {cfg.model_name} with {cfg.filter.type}"
        + (" + RTS smoother" if cfg.filter.smoother == "rts" else ""))
    result = engine(cfg, cal_log)
    timings["estimation_s"] = time.perf_counter() - t2
    say(f"estimated {result.n} samples ({timings['estimation_s']:.1f} s)")
    result.raw, result.calibrated = log, cal_log if calib is not None else None
    if rests is not None:
        result.rests = [(int(a), int(b)) for a, b in rests.intervals_ns]
        result.standstill_stat = (rests.t_ns, rests.statistic, float(np.median(rests.threshold)))
    result.warnings.extend(log.warnings)
    reference = compare_with_reference(result, log)
    if reference is not None:
        result.truth["ori"] = (log["ori"].t_ns, log["ori"].values)
    result.report.update({
        "reference_orientation": reference,
        "config": cfg.source,
        "logs": list(logs),
        "model": cfg.model_name,
        "filter": {"type": cfg.filter.type, "smoother": cfg.filter.smoother},
        "samples": result.n,
        "time_span_s": [int(result.t_ns[0]) * 1e-9, int(result.t_ns[-1]) * 1e-9] if result.n
        else None,
        "calibration": None if calib is None else _calibration_summary(calib),
        "rest_intervals_s": [[a * 1e-9, b * 1e-9] for a, b in result.rests],
        "sensors": sensor_summaries(result),  # the gate as probability and χ² threshold
        "timings": timings,
    })
    result.report.update(run_description(result, cfg))  # version, resolved config, --set, frame
    return result


def _present_sensors(cfg: Config, cal_log: SensorLog, log: SensorLog) -> Config:
    """Drop measurement sensors whose stream the log lacks (with a warning); inputs must exist."""
    import dataclasses

    keep = {}
    for name, sc in cfg.sensors.items():
        if sc.stream in cal_log:
            keep[name] = sc
        elif sc.role == "input":
            raise ConfigError(f"input {name!r} reads stream {sc.stream!r}, which the log does "
                              f"not have (streams: {', '.join(cal_log)})", where=sc.where)
        else:
            log.warnings.append(f"sensor {name!r}: the log has no stream {sc.stream!r}; "
                                "running without it")
    # the sensors beyond the inertial ones (wheels, GNSS, ranges …): without any of them the
    # run is dead reckoning on the IMU alone, not what the config is for
    measured = [n for n, sc in cfg.sensors.items()
                if sc.role != "input" and sc.stream not in ("acc", "gyr", "mag", "ori")]
    if measured and not any(n in keep for n in measured):
        raise ConfigError(
            f"none of the config's measurement sensors ({', '.join(measured)}) is in the log "
            f"(they read {', '.join(sorted({cfg.sensors[n].stream for n in measured}))}); "
            f"streams in the log: {', '.join(cal_log) or 'none'}", where="sensors",
            hint="pass the log this config is for, or map its columns to those streams")
    return dataclasses.replace(cfg, sensors=keep) if len(keep) != len(cfg.sensors) else cfg


def compare_with_reference(result: RunResult, log: SensorLog) -> dict[str, Any] | None:
    """RMS attitude difference to the log's own orientation stream ``ori`` (a device's estimate,
    a loose reference, not truth), or None when there is none."""
    if result.quaternion is None or "ori" not in log or len(log["ori"]) < 2:
        return None
    from fusecli.evaluate import score

    ori = log["ori"]
    s = score(result.t_ns, result.quaternion, None, ori.t_ns, ori.values, None)
    out: dict[str, Any] = {
        "stream": "ori", "samples": s.samples, "rms_total_deg": s.attitude_total_deg,
        "rms_heading_deg": s.attitude_heading_deg,
        "rms_inclination_deg": s.attitude_inclination_deg,
        "note": "difference to the device's own estimate, not an error against truth"}
    if result.filtered_x is not None and result.state_names[:4] == ("qw", "qx", "qy", "qz"):
        # the smoothed estimate above; the online (forward-filter) one beside it
        o = score(result.t_ns, result.filtered_x[:, :4], None, ori.t_ns, ori.values, None)
        out["online"] = {"rms_total_deg": o.attitude_total_deg,
                         "rms_heading_deg": o.attitude_heading_deg,
                         "rms_inclination_deg": o.attitude_inclination_deg}
    return out


def _calibration_summary(calib: Any) -> dict[str, Any]:
    from fusecli.calibration.result import to_dict

    return to_dict(calib)


#: rotation taking ENU coordinates to NED: (e, n, u) → (n, e, −d)
_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: the same rotation as a quaternion (w x y z): 180° about (1, 1, 0)/√2
_Q_ENU_TO_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def to_ned(result: RunResult) -> RunResult:
    """The result with world-frame positions and attitudes expressed in NED instead of ENU.

    World-frame positions, velocities and accelerations v_ned = C v_enu (planar pairs: x and y
    swapped; so are the attitude engine's tilt σ about world x and y); body-to-world attitudes
    q_ned = q_c ⊗ q_enu (the body frame stays the sensor's); the corresponding state columns,
    their std, the forward filter's states (``filtered_x``) and the log's reference
    orientation/position (``truth``, e.g. a phone's ORI) are rewritten. A planar heading
    (``h``, ``psi``: counter-clockwise from east) becomes ψ = π/2 − h (clockwise from north,
    not wrapped, like the ENU one), and the yaw rate and curvature (``omega``, ``curv``)
    change sign; Euler angles ``phi theta psi`` are those of the NED quaternion (their stds
    stay the ENU ones). Sensor-frame states (biases, scale factors, pitch) do not change.
    """
    import dataclasses

    from fusecli.evaluate import quat_multiply
    from fusecli.io.series import is_position_truth

    x, std = result.x.copy(), result.std.copy()
    fx = None if result.filtered_x is None else np.array(result.filtered_x, dtype=float)
    names = result.state_names
    pos = None if result.position is None else result.position @ _ENU_TO_NED.T
    quat = None
    if result.quaternion is not None:
        quat = quat_multiply(np.tile(_Q_ENU_TO_NED, (result.n, 1)), result.quaternion)
    # world-frame vectors: position, velocity, acceleration (each its first matching set)
    for family in ((("px", "py", "pz"), ("x", "y", "z"), ("px", "py"), ("x", "y")),
                   (("vx", "vy", "vz"), ("vx", "vy")), (("ax", "ay", "az"), ("ax", "ay"))):
        for cols in family:
            if all(c in names for c in cols):
                idx = [names.index(c) for c in cols]
                for a in (x, fx):
                    if a is not None:
                        a[:, idx] = (a[:, idx] @ _ENU_TO_NED.T if len(idx) == 3
                                     else a[:, idx[::-1]])
                std[:, idx] = (np.abs(std[:, idx] @ _ENU_TO_NED.T) if len(idx) == 3
                               else std[:, idx[::-1]])
                break
    euler = all(c in names for c in ("phi", "theta", "psi"))
    if not euler and "qw" not in names:  # planar: heading about up → about down
        for col, turn in (("h", True), ("psi", True), ("omega", False), ("curv", False)):
            if col in names:
                j = names.index(col)
                for a in (x, fx):
                    if a is not None:
                        a[:, j] = 0.5 * np.pi - a[:, j] if turn else -a[:, j]
    extra = dict(result.extra)
    if "std_tilt_x" in extra and "std_tilt_y" in extra:  # world x/y axes swap (east/north)
        extra["std_tilt_x"], extra["std_tilt_y"] = extra["std_tilt_y"], extra["std_tilt_x"]
    truth = {}
    for name, (t, v) in result.truth.items():  # the log's references, shown beside the estimate
        v = np.asarray(v, np.float64).reshape(len(t), -1)
        if v.shape[1] == 4 and not is_position_truth(name, v):
            v = quat_multiply(np.tile(_Q_ENU_TO_NED, (len(v), 1)), v)
        elif is_position_truth(name, v):
            v = v @ _ENU_TO_NED.T
        truth[name] = (t, v)
    q_cols = ("qw", "qx", "qy", "qz")
    if quat is not None and all(c in names for c in q_cols):
        qi = [names.index(c) for c in q_cols]
        x[:, qi] = quat
        if fx is not None:
            fx[:, qi] = quat_multiply(np.tile(_Q_ENU_TO_NED, (len(fx), 1)), fx[:, qi])
    tilt = ("std_tilt_x", "std_tilt_y", "std_heading")
    if quat is not None and all(c in names for c in q_cols) and all(k in extra for k in tilt):
        from fusecli.engines.attitude import quaternion_std  # the world-frame σ, now NED's

        std[:, [names.index(c) for c in q_cols]] = quaternion_std(
            quat, np.column_stack([extra[k] for k in tilt]))
    if euler and quat is not None:
        from scipy.spatial.transform import Rotation

        from fusecli.heading import roll_pitch_yaw

        ei = [names.index(c) for c in ("phi", "theta", "psi")]
        x[:, ei] = roll_pitch_yaw(quat)
        if fx is not None:
            fx[:, ei] = roll_pitch_yaw(quat_multiply(
                np.tile(_Q_ENU_TO_NED, (len(fx), 1)),
                Rotation.from_euler("xyz", fx[:, ei]).as_quat()[:, [3, 0, 1, 2]]))
    result = dataclasses.replace(result, x=x, std=std, position=pos, quaternion=quat,
                                 extra=extra, filtered_x=fx, truth=truth)
    result.report["frame"] = "NED"
    return result


def write_outputs(result: RunResult, cfg: Config, outdir: str | Path, *,
                  rerun: bool = True, say: Say = _quiet, inputs: Iterable[str | Path] = (),
                  command: str | None = None) -> dict[str, str]:
    """Write the run's files into outdir, all or nothing (staged, then committed together).

    The folder's ``manifest.json`` names the run (``report.json``'s ``run``) of every file;
    files of an earlier run that this one does not write are removed; ``inputs`` are never
    replaced or removed.
    """
    from fusecli.io.outputs import input_files

    out = Path(outdir)
    enu_result = result  # trajectory.mcap is ENU (REP 103) whatever output.frame says
    if cfg.output.frame == "NED":
        result = to_ned(result)
    written: dict[str, str] = {}
    t0 = time.perf_counter()
    with Staging(out, inputs=input_files(inputs), command=command) as stage, \
            ThreadPoolExecutor(max_workers=2) as pool, \
            progress.task("writing", unit="file") as bar:
        # text files are formatted by a compiled kernel that releases the GIL: write them in
        # a thread while the recording is logged (two cores: ~the time of the slower one)
        def text_files() -> None:
            if cfg.output.csv:
                write_trajectory_csv(result, stage.path("trajectory.csv"))
            if has_pose:
                write_tum(result, stage.path("trajectory.tum"))

        def report_page() -> None:  # report.html (output.plots): matplotlib, a thread of its own
            from fusecli.io.report_html import write_report_html

            t_plots = time.perf_counter()
            write_report_html(result, stage.path("report.html"), title=cfg.source,
                              world=cfg.output.frame)
            result.report["timings"]["plots_s"] = time.perf_counter() - t_plots

        has_pose = cfg.output.tum and (result.quaternion is not None
                                       or result.position is not None)
        plots = cfg.output.plots and result.n > 0
        for name in ("trajectory.csv",) * cfg.output.csv + ("trajectory.tum",) * has_pose \
                + ("report.html",) * plots:
            stage.path(name)  # create the staged names before the thread uses them
        text = pool.submit(text_files)
        page = pool.submit(report_page) if plots else None
        if rerun and cfg.output.rerun:
            from fusecli.io.rerun_writer import write_recording

            t_rrd = time.perf_counter()
            if write_recording(result, stage.path("recording.rrd"), title=cfg.source,
                               max_rate_hz=cfg.output.rerun_rate,
                               signals=cfg.output.rerun_signals):
                result.report["timings"]["rerun_s"] = time.perf_counter() - t_rrd
                written["recording"] = str(out / "recording.rrd")
            else:
                stage.discard("recording.rrd")
                result.warnings.append("RERUN=off is set: no recording.rrd written")
            bar.update()
        if cfg.output.mcap and result.n:
            t_mcap = time.perf_counter()
            written["mcap"] = str(out / "trajectory.mcap")
            result.report["mcap"] = _write_mcap(enu_result, cfg, stage.path("trajectory.mcap"))
            result.report["timings"]["mcap_s"] = time.perf_counter() - t_mcap
            bar.update()
        text.result()
        if page is not None:
            page.result()
        bar.update(cfg.output.csv + has_pose)
        if cfg.output.csv:
            written["trajectory"] = str(out / "trajectory.csv")
        if has_pose:
            written["tum"] = str(out / "trajectory.tum")
        if plots:
            written["plots"] = str(out / "report.html")
        result.report["timings"]["write_s"] = time.perf_counter() - t0
        result.report["run"] = stage.run_id
        result.report["warnings"] = list(result.warnings)
        result.report["outputs"] = dict(written)
        if cfg.output.csv:  # unit, frame and meaning of each trajectory.csv column
            result.report["columns"] = column_descriptions(
                result, model=cfg.model_name, params=cfg.model_params, world=cfg.output.frame)
        stage.path("report.json").write_text(json.dumps(_jsonable(result.report), indent=2))
        written["report"] = str(out / "report.json")
        bar.update()
    written["manifest"] = str(out / MANIFEST)
    if stage.removed:
        say(f"removed the earlier run's {', '.join(stage.removed)} (not written by this run)")
    for name, path in written.items():
        say(f"wrote {name}: {path}")
    return written


def _write_mcap(result: RunResult, cfg: Config, path: Path) -> dict[str, Any]:
    """Write trajectory.mcap as output.mcap_* say; what it holds, for report.json."""
    from fusecli.io.trajectory_mcap import write_trajectory_mcap

    counts = write_trajectory_mcap(
        result, path, frame_id=cfg.output.mcap_frame_id,
        child_frame_id=cfg.output.mcap_child_frame_id, rate_hz=cfg.output.mcap_rate,
        inputs=cfg.output.mcap_inputs, enu_reference=result.report.get("enu_reference"))
    return {"topics": counts, "rate_hz": cfg.output.mcap_rate,
            "frame_id": cfg.output.mcap_frame_id,
            "child_frame_id": cfg.output.mcap_child_frame_id, "inputs": cfg.output.mcap_inputs}


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
