"""Engine for every registry model: config → motion model + sensor bindings → generic filter.

Config::

    model:   {name: ct_polar, params: {noise: [1.0, 0.01]}}
    sensors:
      gnss:  {model: gnss_position, std: 2.0, gate: 0.999}       # measurement (default role)
             # gate_timeout: 5  (default) after 5 s of continuous rejection the updates are
             #   applied ungated until one passes the test again (false: never)
      wheels:
        role: input                      # drives the motion model's inputs
        model: wheel_odometry            # derived input: (vx, yaw_rate) from the rear wheels
        params: {track: 1.62, radius: 0.31, left: rl, right: rr}
      gyr:   {model: yaw_rate_gyro, components: [z]}           # the stream's z axis
    filter:
      type: ekf | ukf | pf
      smoother: rts
      memory_budget: 64 MB             # RAM of the smoother's stored pass (default 64 MiB)
      init:  {x0: {px: 0, v: 10}, std: {px: 5, v: 3}}           # by state name

Measurement streams pick their components with ``components`` (default: all, in the stream's
order). A GNSS stream in latitude/longitude is converted once to a local ENU frame whose
reference point is the first fix (WGS-84, exact); the reference is written to report.json.
Initial state: ``filter.init.x0`` by state name; otherwise positions start at the first
position measurement and everything else at the model's default state. ``filter.init.std``
sets the initial standard deviations (default: 10 in SI units, 0.5 rad for attitude errors).
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any

import numpy as np

from fusecli.config import WHEEL_ODOMETRY_PARAMS, Config, SensorConfig
from fusecli.engines import ground
from fusecli.errors import ConfigError, ModelError
from fusecli.log import SensorLog, Stream
from fusecli.models.base import MotionModel, SensorModel
from fusecli.models.registry import MODELS, create_model
from fusecli.results import RunResult, SensorStats

#: default sensor model for a stream name
DEFAULT_SENSOR = {"acc": "accelerometer", "gyr": "gyroscope", "mag": "magnetometer",
                  "gnss": "gnss_position"}
#: derived-input models: name → function building the input stream
DERIVED_INPUTS = ("wheel_odometry",)
#: a gated sensor rejected continuously this long is applied ungated again [s]
GATE_TIMEOUT_S = 5.0
POSITION_NAMES = (("px", "py", "pz"), ("x", "y", "z"), ("px", "py"), ("x", "y"))


def check_config(cfg: Config) -> None:
    """Refuse keys of a (schema-valid) config that this engine would not honour."""
    from fusecli.config import PFConfig, UKFConfig

    for name, sc in cfg.sensors.items():
        if sc.noise is not None:
            raise ConfigError(f"sensor {name!r}: 'noise' is read only by the attitude engine "
                              "(its gyro input)", where=sc.at("noise"),
                              hint="a measurement's noise is 'std'; the process noise of "
                                   "inputs is model.params.noise")
        if sc.gate_timeout is not None and sc.role == "measurement" and not sc.gate:
            raise ConfigError(f"sensor {name!r}: gate_timeout without a gate would be ignored",
                              where=sc.at("gate_timeout"),
                              hint="set gate: 0.999 (or filter.gate), or remove gate_timeout")
    f = cfg.filter
    for sub, default, ftype in (("ukf", UKFConfig(), "ukf"), ("pf", PFConfig(), "pf")):
        if getattr(f, sub) != default and f.type != ftype:
            raise ConfigError(f"filter.{sub} is set but filter.type is {f.type!r}: it would "
                              "be ignored", where=f.at(sub),
                              hint=f"set filter.type: {ftype} or remove filter.{sub}")


def _motion(cfg: Config) -> MotionModel:
    spec = MODELS.get(cfg.model_name)
    if spec is not None and spec.kind != "motion":
        raise ModelError(f"'{cfg.model_name}' is a sensor model, not a motion model",
                         where=cfg.model_where, hint="`fuse models` lists the motion models")
    at = cfg.model.param_where.get("noise", cfg.model_where)
    model = create_model(cfg.model_name, dict(cfg.model_params), where=at)
    if not isinstance(model, MotionModel):
        raise ModelError(f"'{cfg.model_name}' is not a motion model", where=cfg.model_where)
    return model


def _check_sigma_spread(cfg: Config, n: int, quaternion: bool) -> None:
    """Refuse UKF α, κ whose sigma-point scale α²(n+κ) is ≤ 0 or cancels in float64 (the
    weights divide by it: κ = −n gave a ZeroDivisionError, exit 1)."""
    ukf = cfg.filter.ukf
    if cfg.filter.type != "ukf" or ukf.points == "cubature":
        return
    for dim in sorted({n - 1, n} if quaternion else {n}):  # error states: n − 1 with a quaternion
        if not ukf.alpha ** 2 * (dim + ukf.kappa) > 1e-8 * dim:
            raise ConfigError(
                f"filter.ukf: alpha = {ukf.alpha:g}, kappa = {ukf.kappa:g} give the sigma points "
                f"no spread for this model's {dim} error states (alpha²·(n + kappa) must be > 0)",
                where=cfg.filter.at("ukf.kappa"), hint=f"use kappa > {-dim} (e.g. 0 or 3 − n)")


def _gnss_to_enu(stream: Stream, report: dict[str, Any], sc: SensorConfig) -> Stream:
    """A lat/lon[/alt] stream as local ENU metres (x y [z]) about the sensor's reference
    (``params: {ref_lat_deg, ref_lon_deg[, ref_alt]}``) or else its first fix."""
    given = [k for k in ("ref_lat_deg", "ref_lon_deg", "ref_alt") if k in sc.params]
    if "lat" not in stream.components or "lon" not in stream.components:
        if given:
            raise ConfigError(f"{given[0]} is set but stream {sc.stream!r} is not in "
                              f"latitude/longitude (components: {', '.join(stream.components)})",
                              where=sc.at(f"params.{given[0]}"),
                              hint="the reference only applies to lat/lon fixes; remove it")
        return stream
    from fusecli.models.sensors.gnss import LocalENU

    lat, lon = stream.column("lat"), stream.column("lon")
    alt = stream.column("alt") if "alt" in stream.components else np.zeros(len(stream))
    if given and not {"ref_lat_deg", "ref_lon_deg"} <= set(given):
        missing = "ref_lon_deg" if "ref_lat_deg" in given else "ref_lat_deg"
        raise ConfigError(f"the ENU reference needs ref_lat_deg and ref_lon_deg; {missing} is "
                          "missing", where=sc.at(f"params.{given[0]}"))
    if given:
        ref = LocalENU(float(sc.params["ref_lat_deg"]), float(sc.params["ref_lon_deg"]),
                       float(sc.params.get("ref_alt", 0.0)))
    else:
        ref = LocalENU(float(lat[0]), float(lon[0]), float(alt[0]))
    enu = ref.to_enu(lat, lon, alt)
    report["enu_reference"] = {"lat_deg": ref.lat0_deg, "lon_deg": ref.lon0_deg,
                               "alt_m": ref.alt0}
    comps = ("x", "y", "z") if "alt" in stream.components else ("x", "y")
    return Stream(stream.t_ns, enu[:, : len(comps)], comps, "m", "world")


def _wheel_odometry(stream: Stream, sc: SensorConfig) -> Stream:
    """(vx, yaw_rate) from the rear wheels: vx = (ω_l r + ω_r r)/2, ψ̇ = (ω_r r − ω_l r)/B."""
    p = {**WHEEL_ODOMETRY_PARAMS, **sc.params}  # checked by the config schema
    left, right = str(p["left"]), str(p["right"])
    for w in (left, right):
        if w not in stream.components:
            raise ConfigError(f"wheel {w!r} not in stream {sc.stream!r} "
                              f"(wheels: {', '.join(stream.components)})", where=sc.where)
    r = float(p["radius"])
    rl = r if p["radius_left"] is None else float(p["radius_left"])
    rr = r if p["radius_right"] is None else float(p["radius_right"])
    track = float(p["track"])
    vl, vr = stream.column(left) * rl, stream.column(right) * rr
    return Stream(stream.t_ns, np.column_stack([(vl + vr) / 2, (vr - vl) / track]),
                  ("vx", "yaw_rate"), "mixed", "body")


def _sensor(name: str, sc: SensorConfig, motion: MotionModel) -> SensorModel:
    model_name = sc.model or DEFAULT_SENSOR.get(name)
    if model_name is None:
        sensors = ", ".join(n for n, s in MODELS.items() if s.kind == "sensor")
        raise ConfigError(f"sensor {name!r} needs a 'model'", where=sc.where,
                          hint=f"sensor models: {sensors}")
    params = dict(sc.params)
    if sc.std is not None:
        params["std"] = sc.std
    spec = MODELS.get(model_name)
    if spec is not None and spec.kind != "sensor":
        raise ModelError(f"'{model_name}' is a motion model, not a sensor model",
                         where=sc.at("model"))
    at = sc.at("std") if sc.std is not None else sc.at("params.std") if "std" in params \
        else sc.at("model")
    sensor = create_model(model_name, params, where=at)
    assert isinstance(sensor, SensorModel)
    return sensor.bind(motion.state_names)


def _initial_attitude(log: SensorLog, window_s: float = 0.05) -> np.ndarray:
    """Body-to-world quaternion from the first accelerometer (and magnetometer) samples."""
    from fusecli.filters.attitude import initial_quaternion

    acc = log["acc"]
    a = acc.values[acc.t_ns <= acc.t_ns[0] + int(window_s * 1e9)].mean(axis=0)
    m = None
    if "mag" in log:
        mag = log["mag"]
        m = mag.values[mag.t_ns <= mag.t_ns[0] + int(window_s * 1e9)].mean(axis=0)
    return initial_quaternion(a, m)


def _heading_from_track(streams: dict[str, Stream], min_dist: float = 20.0) -> float | None:
    """Direction (rad, counter-clockwise from east) of the first displacement ≥ ``min_dist`` m
    (well beyond GNSS noise, so two fixes of a standing car cannot fake it)
    of a position stream — the heading of a vehicle that starts by driving forward."""
    for s in streams.values():
        if s.unit != "m" or s.components[:2] != ("x", "y") or len(s) < 2:
            continue
        d = s.values[:, :2] - s.values[0, :2]
        far = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= min_dist)
        if far.size:
            return float(np.arctan2(d[far[0], 1], d[far[0], 0]))
    return None


def _initial(cfg: Config, motion: MotionModel, log: SensorLog,
             streams: dict[str, Stream]) -> tuple[np.ndarray, np.ndarray]:
    init = cfg.filter.init
    x0 = motion.default_state()
    names = motion.state_names
    for pos in POSITION_NAMES:
        if all(p in names for p in pos):
            for s in streams.values():
                if s.unit == "m" and s.components[: len(pos)] in (("x", "y", "z")[: len(pos)],):
                    for j, p in enumerate(pos):
                        x0[names.index(p)] = s.values[0, j]
                    break
            break
    given = dict(init.x0)
    heading = next((h for h in ("h", "psi") if h in names and h not in given), None)
    track_heading = None
    if heading is not None and any(p in names for p in ("px", "x")):
        track_heading = _heading_from_track(streams)
        if track_heading is not None:
            x0[names.index(heading)] = track_heading
    qs0 = motion.quaternion_slice
    if qs0 is not None and "acc" in log:
        x0[qs0] = _initial_attitude(log)
    if "omega_x" in names and "gyr" in log:
        j = names.index("omega_x")
        x0[j:j + 3] = log["gyr"].values[0]
    for key, value in init.x0.items():
        if key not in names:
            near = difflib.get_close_matches(str(key), names, n=1)
            raise ConfigError(f"filter.init.x0 names state {key!r}, which model "
                              f"'{motion.name}' does not have", where=init.at(f"x0.{key}"),
                              hint=(f"did you mean {near[0]!r}? " if near else "")
                              + f"states: {', '.join(names)}")
        x0[names.index(key)] = float(value)
    qs = motion.quaternion_slice
    err_names = list(names)
    if qs is not None and cfg.filter.attitude == "multiplicative":
        err_names[qs.start:qs.stop] = ["dtheta_x", "dtheta_y", "dtheta_z"]
    std = np.array([0.5 if n.startswith("dtheta") or n.startswith("q") else 10.0
                    for n in err_names])
    if track_heading is not None and heading is not None:
        std[err_names.index(heading)] = 0.3  # the first displacement's direction, not exact
    for key, value in init.std.items():
        if key not in err_names:
            near = difflib.get_close_matches(str(key), err_names, n=1)
            raise ConfigError(f"filter.init.std names state {key!r}, not one of the error "
                              f"states", where=init.at(f"std.{key}"),
                              hint=(f"did you mean {near[0]!r}? " if near else "")
                              + f"states: {', '.join(err_names)}")
        std[err_names.index(key)] = float(value)
    return x0, np.diag(std**2)


def run_engine(cfg: Config, log: SensorLog) -> RunResult:
    """Run a registry motion model with its sensors through the configured generic filter."""
    from fusecli.filters.runner import run_filter
    from fusecli.filters.spec import FilterSpec, PFParams, SensorBinding, UKFParams

    check_config(cfg)
    motion = _motion(cfg)
    if motion.quaternion_slice is None and cfg.filter.attitude != "multiplicative":
        raise ConfigError(f"filter.attitude applies to models with a quaternion; "
                          f"'{motion.name}' has none", where=cfg.filter.at("attitude"),
                          hint="remove filter.attitude")
    report: dict[str, Any] = {}
    work = SensorLog(dict(log.streams), list(log.sources))
    bindings = []
    names: list[str] = []
    n_in = 0  # inputs fed so far: several input streams feed the model's inputs in order
    axis_uses: list[tuple[str, str, str, str, str]] = []  # for the mounting check
    init_streams: dict[str, Stream] = {}
    for name, sc in cfg.sensors.items():
        stream = log[sc.stream]
        if sc.role == "input":
            if sc.model == "wheel_odometry":
                derived = _wheel_odometry(stream, sc)
                key = f"{name}_odometry"
                work.streams[key] = derived
                bindings.append(SensorBinding(key, role="input",
                                              columns=("vx", "yaw_rate")))
            else:
                if sc.model is not None:
                    raise ConfigError(f"unknown input model {sc.model!r}", where=sc.at("model"),
                                      hint=f"valid: {', '.join(DERIVED_INPUTS)} (or none)")
                cols = sc.components
                ins = None
                nu = len(motion.input_names)
                if cols is not None and len(cols) < nu and n_in + len(cols) <= nu:
                    ins = motion.input_names[n_in:n_in + len(cols)]
                n_in += len(cols) if cols is not None else nu
                for comp, inp in zip(cols or (), ins or (), strict=False):
                    kind = ("vertical" if inp in ground.VERTICAL_INPUTS else "horizontal"
                            if inp in ground.HORIZONTAL_INPUTS else None)
                    if kind is not None:
                        axis_uses.append((name, sc.stream, comp, kind, sc.at("components")))
                bindings.append(SensorBinding(sc.stream, role="input", columns=cols,
                                              inputs=ins))
            names.append(name)
            continue
        msg_var = None
        if name == "gnss" or sc.stream == "gnss":
            msg_var = ground.message_variances(stream, 3 if "alt" in stream.components else 2)
            stream = _gnss_to_enu(stream, report, sc)
            work.streams[sc.stream] = stream
        sensor = _sensor(name, sc, motion)
        if sensor.name in ground.VERTICAL_SENSORS and sc.components:
            axis_uses.append((name, sc.stream, sc.components[0], "vertical",
                              sc.at("components")))
        comps: Any = sc.components
        if comps is not None:
            missing = [c for c in comps if c not in stream.components]
            if missing:
                raise ConfigError(f"sensor {name!r}: stream {sc.stream!r} has no component "
                                  f"{missing[0]!r}", where=sc.at("components"),
                                  hint=f"components: {', '.join(stream.components)}")
            if len(comps) != len(sensor.meas_names):
                raise ConfigError(f"sensor {name!r} ({sensor.name}) measures "
                                  f"{len(sensor.meas_names)} value(s) "
                                  f"({', '.join(sensor.meas_names)}), but components lists "
                                  f"{len(comps)}", where=sc.at("components"))
        elif len(stream.components) != len(sensor.meas_names):
            k = len(sensor.meas_names)
            if stream.unit != "m" or stream.components[:k] != ("x", "y", "z")[:k]:
                raise ConfigError(
                    f"sensor {name!r} ({sensor.name}) measures {k} value(s) "
                    f"({', '.join(sensor.meas_names)}) but stream {sc.stream!r} has "
                    f"{len(stream.components)} ({', '.join(stream.components)}): say which",
                    where=sc.where, hint=f"e.g. components: [{stream.components[-1]}]")
            comps = list(stream.components[:k])  # positions x y (z): the first k axes
        gate = None if not sc.gate else 1.0 - sc.gate
        timeout = GATE_TIMEOUT_S if sc.gate_timeout is None else sc.gate_timeout
        init_streams[sc.stream] = stream
        parts = [(sc.stream, sensor)]
        if msg_var is not None:  # per-sample R from the fixes' own covariance (ground.py)
            parts = _split_by_covariance(sc.stream, stream, sensor, msg_var, work, report)
        for key, sens in parts:
            bindings.append(SensorBinding(key, role="measurement", sensor=sens,
                                          columns=None if comps is None else tuple(comps),
                                          gate=gate,
                                          gate_timeout=timeout if gate is not None else None))
            names.append(name)
    result_warnings = ground.check_mounting(axis_uses, log.streams)
    ukf = cfg.filter.ukf
    pf = cfg.filter.pf
    _check_sigma_spread(cfg, len(motion.state_names), "qw" in motion.state_names)
    spec = FilterSpec(
        type=cfg.filter.type,
        ukf=UKFParams(alpha=ukf.alpha, beta=ukf.beta, kappa=ukf.kappa,
                      cubature=ukf.points == "cubature"),
        pf=PFParams(n_particles=pf.particles, resampling=pf.resampling,
                    ess_threshold=pf.ess_threshold, seed=pf.seed),
        smoother=cfg.filter.smoother,
        attitude="additive" if cfg.filter.attitude.startswith("additive") else "multiplicative",
        max_dt=cfg.filter.max_dt,
        output_rate=cfg.output.rate,
        covariance=cfg.output.covariance,
        **({} if cfg.filter.memory_budget is None
           else {"memory_budget": cfg.filter.memory_budget}),
    )
    result_warnings += ground.crop_to_inputs(
        work.streams, [b.stream for b in bindings if b.role == "input"],
        sorted({b.stream for b in bindings if b.role == "measurement"} | set(init_streams)))
    x0, P0 = _initial(cfg, motion, work, {k: work[k] for k in init_streams})
    # only the smoothed covariance rows are used: the smoother writes them over the filtered
    # ones (one N × n_e array less on a long log, issue 13)
    res = run_filter(work, motion, bindings, spec, x0, P0, filtered_cov=False)
    x = res.x_smooth if res.x_smooth is not None else res.x
    P = res.P_smooth if res.P_smooth is not None else res.P
    # diagonal rows become the standard deviations in place (P is not used after this): one
    # (N, n_e) array less at a long log's peak
    var = P[:, :, 0] if P.shape[2] == 1 else np.einsum("nii->ni", P)
    err_std = np.maximum(var, 0.0, out=var if P.shape[2] == 1 else None)
    np.sqrt(err_std, out=err_std)
    # the covariance rows are not needed any more: free them before the next arrays (a long
    # log's peak memory, issue 13)
    del P
    res = dataclasses.replace(res, P=res.P[:0], P_smooth=None)
    std, quat = _state_std(motion, x, err_std, res.error_names)
    if quat is None:  # planar or Euler states: the yaw (or Euler) quaternion, for TUM and Rerun
        from fusecli.heading import state_orientation

        quat = state_orientation({n: x[:, i] for i, n in enumerate(motion.state_names)})
    sensors = {}
    per_name: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for name, b in zip(names, bindings, strict=True):
        if b.role != "measurement":
            continue
        t, nis = res.nis_of(b.stream)
        per_name.setdefault(name, []).append((t, nis, res.rejected(b.stream)))
        m = len(b.sensor.meas_names) if b.sensor is not None else 1
        from scipy.special import chdtri

        gate = float(chdtri(m, b.gate)) if b.gate else float("nan")
        t, nis, rej = (np.concatenate(a) for a in zip(*per_name[name], strict=True))
        order = np.argsort(t, kind="stable")  # a stream split by covariance: one series
        sensors[name] = SensorStats(name, t[order], nis[order], rej[order], gate, m)
    position = None
    for pos in POSITION_NAMES:
        if all(p in motion.state_names for p in pos):
            cols = [x[:, motion.state_names.index(p)] for p in pos]
            if len(cols) == 2:
                cols.append(np.zeros(len(x)))
            position = np.column_stack(cols)
            break
    result = RunResult(t_ns=res.t_ns, state_names=motion.state_names, x=x, std=std,
                       quaternion=quat, position=position, sensors=sensors,
                       filtered_x=res.x if res.x_smooth is not None else None)
    for name in cfg.sensors:
        if name == "gnss" and "gnss" in work:
            g = work["gnss"]
            pts = g.values if g.values.shape[1] == 3 else np.column_stack(
                [g.values, np.zeros(len(g))])
            result.gnss_enu = (g.t_ns, pts)
    for bias in ("bgz", "bacc_x", "bgyro_x"):
        if bias in motion.state_names:
            j = motion.state_names.index(bias)
            k = 1 if bias == "bgz" else 3
            result.biases[bias.removesuffix("_x")] = (x[:, j:j + k], std[:, j:j + k])
    report.update({"gaps": len(res.gaps), "counts": res.counts,
                   "motion_model": motion.name, "states": list(motion.state_names)})
    result.report.update(report)
    result.warnings.extend(result_warnings)
    return result


def _split_by_covariance(key: str, stream: Stream, sensor: SensorModel, var: np.ndarray,
                         work: SensorLog, report: dict[str, Any]
                         ) -> list[tuple[str, SensorModel]]:
    """One (stream key, sensor with that R) per group of equal message variances."""
    import copy

    m = len(sensor.meas_names)
    gid, vals = ground.covariance_groups(var[:, :m])
    parts = []
    for k in range(-1, len(vals)):
        sub = ground.split_stream(stream, gid, k)
        if len(sub) == 0:
            continue
        sens = sensor
        if k >= 0:
            sens = copy.copy(sensor)
            sens.R = np.diag(vals[k])
        name = f"{key}#cov{k}" if k >= 0 else key if len(vals) == 0 else f"{key}#std"
        work.streams[name] = sub
        parts.append((name, sens))
    report.setdefault("message_covariance", {})[key] = {
        "fixes": int((gid >= 0).sum()), "without": int((gid < 0).sum()),
        "groups": len(vals), "std_m": [[round(float(s), 4) for s in np.sqrt(v)] for v in vals]}
    return parts


def _state_std(motion: MotionModel, x: np.ndarray, err_std: np.ndarray,
               err_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
    """Standard deviations per state column, and the quaternion (if any)."""
    qs = motion.quaternion_slice
    if qs is None or err_std.shape[1] == motion.n:
        quat = None if qs is None else x[:, qs] / np.linalg.norm(x[:, qs], axis=1,
                                                                    keepdims=True)
        return err_std, quat
    from fusecli.engines.attitude import quaternion_std

    quat = x[:, qs] / np.linalg.norm(x[:, qs], axis=1, keepdims=True)
    std = np.empty((x.shape[0], motion.n))
    std[:, : qs.start] = err_std[:, : qs.start]
    std[:, qs] = quaternion_std(quat, err_std[:, qs.start:qs.start + 3])
    std[:, qs.stop:] = err_std[:, qs.start + 3:]
    return std, quat
