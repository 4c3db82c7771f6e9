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
      gyr:   {model: yaw_rate_gyro, components: [z]}
    filter:
      type: ekf | ukf | pf
      smoother: rts
      init:  {x0: {px: 0, v: 10}, std: {px: 5, v: 3}}           # by state name

Measurement streams pick their components with ``components`` (default: all, in the stream's
order). A GNSS stream in latitude/longitude is converted once to a local ENU frame whose
reference point is the first fix (WGS-84, exact); the reference is written to report.json.
Initial state: ``filter.init.x0`` by state name; otherwise positions start at the first
position measurement and everything else at the model's default state. ``filter.init.std``
sets the initial standard deviations (default: 10 in SI units, 0.5 rad for attitude errors).
"""

from __future__ import annotations

import difflib
from typing import Any

import numpy as np

from fusecli.config import Config, SensorConfig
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


def _motion(cfg: Config) -> MotionModel:
    spec = MODELS.get(cfg.model_name)
    if spec is not None and spec.kind != "motion":
        raise ModelError(f"'{cfg.model_name}' is a sensor model, not a motion model",
                         where=cfg.model_where, hint="`fuse models` lists the motion models")
    model = create_model(cfg.model_name, dict(cfg.model_params), where=cfg.model_where)
    if not isinstance(model, MotionModel):
        raise ModelError(f"'{cfg.model_name}' is not a motion model", where=cfg.model_where)
    return model


def _gnss_to_enu(stream: Stream, report: dict[str, Any]) -> Stream:
    """A lat/lon[/alt] stream as local ENU metres (x y [z]) about its first fix."""
    if "lat" not in stream.components or "lon" not in stream.components:
        return stream
    from fusecli.models.sensors.gnss import LocalENU

    lat, lon = stream.column("lat"), stream.column("lon")
    alt = stream.column("alt") if "alt" in stream.components else np.zeros(len(stream))
    ref = LocalENU(float(lat[0]), float(lon[0]), float(alt[0]))
    enu = ref.to_enu(lat, lon, alt)
    report["enu_reference"] = {"lat_deg": ref.lat0_deg, "lon_deg": ref.lon0_deg,
                               "alt_m": ref.alt0}
    comps = ("x", "y", "z") if "alt" in stream.components else ("x", "y")
    return Stream(stream.t_ns, enu[:, : len(comps)], comps, "m", "world")


def _wheel_odometry(stream: Stream, sc: SensorConfig) -> Stream:
    """(vx, yaw_rate) from the rear wheels: vx = (ω_l r + ω_r r)/2, ψ̇ = (ω_r r − ω_l r)/B."""
    p = dict(sc.params)
    unknown = set(p) - {"track", "radius", "left", "right", "radius_left", "radius_right"}
    if unknown:
        raise ConfigError(f"unknown parameter {sorted(unknown)[0]!r} of wheel_odometry",
                          where=sc.where, hint="valid: track, radius, radius_left, "
                                               "radius_right, left, right")
    left, right = str(p.get("left", "rl")), str(p.get("right", "rr"))
    for w in (left, right):
        if w not in stream.components:
            raise ConfigError(f"wheel {w!r} not in stream {sc.stream!r} "
                              f"(wheels: {', '.join(stream.components)})", where=sc.where)
    r = float(p.get("radius", 0.31))
    rl, rr = float(p.get("radius_left", r)), float(p.get("radius_right", r))
    track = float(p.get("track", 1.62))
    vl, vr = stream.column(left) * rl, stream.column(right) * rr
    return Stream(stream.t_ns, np.column_stack([(vl + vr) / 2, (vr - vl) / track]),
                  ("vx", "yaw_rate"), "mixed", "body")


def _sensor(name: str, sc: SensorConfig, motion: MotionModel) -> SensorModel:
    model_name = sc.model or DEFAULT_SENSOR.get(name)
    if model_name is None:
        sensors = ", ".join(n for n, s in MODELS.items() if s.kind == "sensor")
        raise ConfigError(f"sensor {name!r} needs a 'model'", where=sc.where,
                          hint=f"sensor models: {sensors}")
    params = {k: v for k, v in sc.params.items() if k != "components"}
    if sc.std is not None:
        params["std"] = sc.std
    spec = MODELS.get(model_name)
    if spec is not None and spec.kind != "sensor":
        raise ModelError(f"'{model_name}' is a motion model, not a sensor model",
                         where=f"{sc.where}.model")
    sensor = create_model(model_name, params, where=f"{sc.where}.model")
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
    unknown = set(init) - {"x0", "std"}
    if unknown:
        raise ConfigError(f"unknown key {sorted(unknown)[0]!r} in filter.init",
                          where=cfg.source, hint="valid keys: x0, std")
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
    given = dict(init.get("x0") or {})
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
    for key, value in dict(init.get("x0") or {}).items():
        if key not in names:
            near = difflib.get_close_matches(str(key), names, n=1)
            raise ConfigError(f"filter.init.x0 names state {key!r}, which model "
                              f"'{motion.name}' does not have", where=cfg.source,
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
    for key, value in dict(init.get("std") or {}).items():
        if key not in err_names:
            raise ConfigError(f"filter.init.std names state {key!r}, not one of the error "
                              f"states", where=cfg.source, hint=f"states: {', '.join(err_names)}")
        std[err_names.index(key)] = float(value)
    return x0, np.diag(std**2)


def run_engine(cfg: Config, log: SensorLog) -> RunResult:
    """Run a registry motion model with its sensors through the configured generic filter."""
    from fusecli.filters.runner import run_filter
    from fusecli.filters.spec import FilterSpec, PFParams, SensorBinding, UKFParams

    motion = _motion(cfg)
    report: dict[str, Any] = {}
    work = SensorLog(dict(log.streams), list(log.sources))
    bindings = []
    names: list[str] = []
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
                    raise ConfigError(f"unknown input model {sc.model!r}", where=sc.where,
                                      hint=f"valid: {', '.join(DERIVED_INPUTS)} (or none)")
                cols = tuple(sc.params.get("components", ())) or None
                bindings.append(SensorBinding(sc.stream, role="input", columns=cols))
            names.append(name)
            continue
        if name == "gnss" or sc.stream == "gnss":
            stream = _gnss_to_enu(stream, report)
            work.streams[sc.stream] = stream
        sensor = _sensor(name, sc, motion)
        comps = sc.params.get("components")
        if comps is None and len(stream.components) != len(sensor.meas_names):
            comps = list(stream.components[: len(sensor.meas_names)])
        gate = None if not sc.gate else 1.0 - sc.gate
        timeout = GATE_TIMEOUT_S if sc.gate_timeout is None else sc.gate_timeout
        bindings.append(SensorBinding(sc.stream, role="measurement", sensor=sensor,
                                      columns=None if comps is None else tuple(comps), gate=gate,
                                      gate_timeout=timeout if gate is not None else None))
        names.append(name)
    ukf = cfg.filter.ukf
    pf = cfg.filter.pf
    spec = FilterSpec(
        type=cfg.filter.type,
        ukf=UKFParams(alpha=float(ukf.get("alpha", 1.0)), beta=float(ukf.get("beta", 2.0)),
                      kappa=float(ukf.get("kappa", 0.0)),
                      cubature=str(ukf.get("points", "unscented")) == "cubature"),
        pf=PFParams(n_particles=int(pf.get("particles", 1000)),
                    resampling=str(pf.get("resampling", "systematic")),
                    ess_threshold=float(pf.get("ess_threshold", 0.5)),
                    seed=int(pf.get("seed", 0))),
        smoother=cfg.filter.smoother,
        attitude="additive" if cfg.filter.attitude.startswith("additive") else "multiplicative",
        max_dt=cfg.filter.max_dt,
        output_rate=cfg.output.rate,
        covariance=cfg.output.covariance,
    )
    x0, P0 = _initial(cfg, motion, work, {b.stream: work[b.stream] for b in bindings
                                          if b.role == "measurement"})
    res = run_filter(work, motion, bindings, spec, x0, P0)
    x = res.x_smooth if res.x_smooth is not None else res.x
    P = res.P_smooth if res.P_smooth is not None else res.P
    err_std = np.sqrt(np.maximum(P[:, :, 0] if P.shape[2] == 1 else np.einsum("nii->ni", P),
                                 0.0))
    std, quat = _state_std(motion, x, err_std, res.error_names)
    sensors = {}
    for name, b in zip(names, bindings, strict=True):
        if b.role != "measurement":
            continue
        t, nis = res.nis_of(b.stream)
        m = len(b.sensor.meas_names) if b.sensor is not None else 1
        from scipy.special import chdtri

        gate = float(chdtri(m, b.gate)) if b.gate else float("nan")
        sensors[name] = SensorStats(name, t, nis, res.rejected(b.stream), gate, m)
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
    return result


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
