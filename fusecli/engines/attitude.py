"""Engine ``attitude``: the compiled error-state EKF (+ RTS smoother) for orientation.

Config (``model.name: attitude``)::

    model:
      name: attitude
      params: {gyro_noise: 3e-3, gyro_bias_rw: 1e-4, …}   # any AttitudeParams field
    sensors:
      gyr: {role: input}                                  # required: drives the quaternion
      acc: {std: 0.5, gate: 0.999}                        # gravity direction, NIS-gated
      mag: {std: 2.0, gate: 0.9999}                       # heading only; omit for 6-D (imu)
    filter: {type: ekf, smoother: rts}

State columns written: ``qw qx qy qz`` (body-to-world) and the gyro bias ``bgx bgy bgz``
(rad/s); ``std_q*`` are first-order standard deviations of the quaternion components from the
3-D attitude error covariance, and ``std_tilt_x std_tilt_y std_heading`` (rad) that covariance
itself (world-frame error angles).
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any

import numpy as np

from fusecli.config import Config
from fusecli.errors import ConfigError
from fusecli.filters.attitude import (
    POSITIVE_PARAMS,
    AttitudeParams,
    gate_threshold,
    run_attitude,
)
from fusecli.log import SensorLog
from fusecli.results import RunResult, SensorStats

STATE_NAMES = ("qw", "qx", "qy", "qz", "bgx", "bgy", "bgz")
_ALLOWED_SENSORS = {"gyr": "input", "acc": "measurement", "mag": "measurement"}


#: what the attitude engine offers instead of a key it does not honour
_UNHONOURED_HINT = {
    "type": "the attitude engine runs an error-state EKF; use model.name: quaternion for the "
            "generic UKF/PF",
    "max_dt": "the attitude engine integrates every gyro sample; remove filter.max_dt",
    "init": "the attitude engine starts from the first accelerometer (and magnetometer) "
            "samples; tune model.params init_tilt_std, init_heading_std, init_bias_std",
    "attitude": "the attitude engine is multiplicative (error-state); use model.name: "
                "quaternion for the additive forms",
    "ukf": "the attitude engine runs an error-state EKF; remove filter.ukf",
    "pf": "the attitude engine runs an error-state EKF; remove filter.pf",
}
_DEFAULT_SENSOR_MODEL = {"acc": "accelerometer", "mag": "magnetometer", "gyr": "gyroscope"}


def refuse_unhonoured(cfg: Config) -> dict[str, Any]:
    """Refuse config keys the attitude engine does not honour; return the typed model.params.

    Honoured: model.params (AttitudeParams fields), sensors gyr (stream, noise), acc and mag
    (stream, std, gate, gate_timeout), filter.type ekf, filter.smoother, filter.gate, output.*
    except covariance: full.
    """
    from fusecli.config import FilterConfig, check_params

    f, d = cfg.filter, FilterConfig()
    for key in ("type", "max_dt", "init", "attitude", "ukf", "pf"):
        if getattr(f, key) != getattr(d, key):
            raise ConfigError(f"filter.{key} is not used by model 'attitude'",
                              where=f.at(key), hint=_UNHONOURED_HINT[key])
    if cfg.output.covariance != "diag":
        raise ConfigError("output.covariance: full is not available for model 'attitude' (it "
                          "writes the standard deviations)",
                          where=cfg.output.where.get("covariance", cfg.source),
                          hint="remove output.covariance or use model.name: quaternion")
    for name, sc in cfg.sensors.items():
        if sc.params:
            key = next(iter(sc.params))
            raise ConfigError(f"sensors.{name}.params is not used by model 'attitude'",
                              where=sc.at(f"params.{key}"),
                              hint="its parameters are model.params (see `fuse models "
                                   "attitude`); sensors take std, gate, gate_timeout")
        if sc.components is not None:
            raise ConfigError(f"sensors.{name}.components is not used by model 'attitude' "
                              "(it reads all three axes)", where=sc.at("components"),
                              hint="remap axes in the input mapping (axes: [y, -x, z])")
        if sc.model is not None and sc.model != _DEFAULT_SENSOR_MODEL.get(name):
            raise ConfigError(f"sensors.{name}.model {sc.model!r} is not used by model "
                              "'attitude'", where=sc.at("model"),
                              hint="remove it (acc is an accelerometer, mag a magnetometer)")
        if name in ("acc", "mag") and sc.noise is not None:
            raise ConfigError(f"sensors.{name}.noise is not used by model 'attitude'",
                              where=sc.at("noise"), hint=f"its noise is sensors.{name}.std")
        for key in ("std", "noise"):
            if isinstance(getattr(sc, key), tuple):
                raise ConfigError(f"sensors.{name}.{key} must be one number for model "
                                  "'attitude'", where=sc.at(key))
    node = cfg.model.node
    if node is None:
        return dict(cfg.model_params)
    spec = {fl.name: (fl.default, None) for fl in dataclasses.fields(AttitudeParams)}
    typed = check_params(node, spec, "the parameters of model 'attitude'",
                         nonnegative=[k for k, (v, _) in spec.items()
                                      if isinstance(v, float) and v >= 0],
                         positive=POSITIVE_PARAMS)
    for key, value in typed.items():
        if key.endswith("_gate_alpha") and not value < 1.0:
            raise ConfigError(f"'{key}' is a false-alarm probability in [0, 1), got {value!r}",
                              where=cfg.model.param_where.get(key, cfg.model_where))
    return typed


def attitude_params(cfg: Config, log: SensorLog) -> AttitudeParams:
    """AttitudeParams from model.params and the sensors' std/gate, with errors naming keys."""
    typed = refuse_unhonoured(cfg)
    fields = {f.name for f in dataclasses.fields(AttitudeParams)}
    values: dict[str, Any] = {}
    for key, value in cfg.model_params.items():
        if key not in fields:
            near = difflib.get_close_matches(str(key), sorted(fields), n=1)
            raise ConfigError(
                f"unknown parameter {key!r} of model 'attitude'",
                where=f"{cfg.source} (model.params.{key})",
                hint=(f"did you mean {near[0]!r}? " if near else "")
                + f"valid: {', '.join(sorted(fields))}",
            )
        values[str(key)] = typed.get(str(key), value)
    for name, sc in cfg.sensors.items():
        if name not in _ALLOWED_SENSORS:
            raise ConfigError(f"model 'attitude' takes sensors {', '.join(_ALLOWED_SENSORS)}, "
                              f"not {name!r}", where=sc.where)
        if sc.role != _ALLOWED_SENSORS[name]:
            raise ConfigError(f"sensor {name!r} must have role {_ALLOWED_SENSORS[name]} for model "
                              "'attitude'", where=sc.where)
    if "gyr" not in cfg.sensors:
        raise ConfigError("model 'attitude' needs 'sensors: {gyr: {role: input}}'",
                          where=cfg.source)
    acc, mag = cfg.sensors.get("acc"), cfg.sensors.get("mag")
    if acc is None:
        raise ConfigError("model 'attitude' needs the accelerometer ('sensors: acc')",
                          where=cfg.source)
    if acc.std is not None:
        values["acc_noise"] = float(acc.std)
    if acc.gate is not None:
        values["acc_gate_alpha"] = 1.0 - acc.gate if acc.gate > 0 else 0.0
    if acc.gate_timeout is not None:
        values["acc_max_reject_s"] = acc.gate_timeout
    values["use_mag"] = mag is not None and mag.stream in log
    if mag is not None:
        if mag.std is not None:
            values["mag_noise"] = float(mag.std)
        if mag.gate is not None:
            values["mag_gate_alpha"] = 1.0 - mag.gate if mag.gate > 0 else 0.0
        if mag.gate_timeout is not None:
            values["mag_max_reject_s"] = mag.gate_timeout
    gyr = cfg.sensors["gyr"]
    if gyr.noise is not None:
        values["gyro_noise"] = float(gyr.noise)
    _bounded(values, cfg)
    try:
        return AttitudeParams(**values)
    except (TypeError, ValueError) as err:
        import re

        m = re.match(r"AttitudeParams\.(\w+)", str(err))
        key = m.group(1) if m else None
        where = cfg.model.param_where.get(key, cfg.model_where) if key else cfg.model_where
        raise ConfigError(f"invalid attitude parameters: {err}", where=where) from None


#: largest magnitude of an attitude parameter: beyond any physical noise, std or time constant
#: (and their squares stay finite in float64)
MAX_PARAM = 1e9

#: which config key sets each AttitudeParams field taken from the sensors section
_FROM_SENSOR = {"acc_noise": ("acc", "std"), "mag_noise": ("mag", "std"),
                "gyro_noise": ("gyr", "noise"), "acc_max_reject_s": ("acc", "gate_timeout"),
                "mag_max_reject_s": ("mag", "gate_timeout")}


def _bounded(values: dict[str, Any], cfg: Config) -> None:
    """Refuse a parameter of absurd magnitude (1e300 overflows when squared: was exit 1)."""
    for key, value in values.items():
        if isinstance(value, int | float) and not isinstance(value, bool) \
                and abs(value) > MAX_PARAM:
            sensor, field = _FROM_SENSOR.get(key, ("", ""))
            if getattr(cfg.sensors.get(sensor), field, None) is not None:
                where, shown = cfg.sensors[sensor].at(field), f"sensors.{sensor}.{field}"
            else:
                where = cfg.model.param_where.get(key, cfg.model_where)
                shown = f"model.params.{key}"
            raise ConfigError(f"{shown} = {value:g} is beyond any physical value (at most "
                              f"{MAX_PARAM:g})", where=where,
                              hint="check the unit and the exponent")


def quaternion_std(q: np.ndarray, att_std: np.ndarray) -> np.ndarray:
    """First-order std of quaternion components from world-frame attitude-error stds.

    q_true = Exp(δθ) ⊗ q ⇒ δq = ½ (0, δθ) ⊗ q = M(q) δθ, std_i = √(Σ_j M_ij² σ_j²).
    """
    w, x, y, z = (q[:, i] ** 2 for i in range(4))
    v0, v1, v2 = (att_std[:, i] ** 2 for i in range(3))
    out = np.empty((q.shape[0], 4))
    out[:, 0] = x * v0 + y * v1 + z * v2  # rows of M²: (x y z), (w z y), (z w x), (y x w)
    out[:, 1] = w * v0 + z * v1 + y * v2
    out[:, 2] = z * v0 + w * v1 + x * v2
    out[:, 3] = y * v0 + x * v1 + w * v2
    np.sqrt(out, out=out)
    out *= 0.5
    return out


def output_indices(t_ns: np.ndarray, rate: float | None) -> np.ndarray | slice:
    """Indices of the samples kept for an output rate (a whole slice when rate is None)."""
    if rate is None:
        return slice(None)
    tick = np.floor((t_ns - t_ns[0]) * 1e-9 * rate).astype(np.int64)
    return np.flatnonzero(np.concatenate(([True], np.diff(tick) > 0)))


_SI_UNIT = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}


def _three_axis(log: SensorLog, stream: str, sensor: str) -> Any:
    """The log's stream for a 3-axis sensor; an InputError naming what it has otherwise."""
    from fusecli.errors import InputError

    s = log[stream]
    unit = _SI_UNIT[sensor]
    if s.unit != unit:
        kind = {"m/s^2": "an accelerometer", "rad/s": "a gyroscope", "uT": "a magnetometer"}
        raise InputError(
            f"sensor {sensor!r} reads stream {stream!r}, whose unit is {s.unit!r}, not {unit!r}"
            f" ({kind[unit]}'s)", where=", ".join(log.sources) or None,
            hint=f"set sensors.{sensor}.stream to the log's {sensor} stream (streams: "
                 f"{', '.join(n for n, _ in log.items())})")
    if tuple(s.components) == ("x", "y", "z"):
        return s
    others = [n for n, _ in log.items() if n != stream]
    near = difflib.get_close_matches(stream, others, n=1, cutoff=0.5)
    hint = (f"the log also has a stream {near[0]!r} (columns {near[0]}_…): a misspelt "
            "header? " if near else "")
    raise InputError(
        f"sensor {sensor!r} needs a 3-axis stream (x, y, z); stream {stream!r} of the log has "
        f"components {', '.join(s.components)}", where=", ".join(log.sources) or None,
        hint=hint + f"give it 3 columns ({stream}_x, {stream}_y, {stream}_z, or in a mapping "
                    f"input.streams.{stream}.columns: [X, Y, Z])")


#: median accelerometer norm [m/s²] the attitude filter accepts: gravity is its reference, so
#: a log in g (≈ 1) or mg (≈ 1000) is a unit error (mg made the filter diverge: exit 3)
ACC_NORM_RANGE = (2.0, 50.0)


def _plausible(gyr: Any, acc: Any, mag: Any, where: str | None) -> list[str]:
    """Refuse an accelerometer far from gravity; warnings for other likely unit mistakes
    (the checks of ``fuse inspect``)."""
    from fusecli.errors import InputError
    from fusecli.inspect import unit_flags

    norm = np.linalg.norm(acc.values, axis=1) if len(acc) else np.zeros(1)
    med = float(np.median(norm))
    if not ACC_NORM_RANGE[0] < med < ACC_NORM_RANGE[1]:
        flags = unit_flags("acc", acc)
        raise InputError(
            f"the accelerometer's median norm is {med:.3g} m/s², far from gravity (9.81): "
            + (flags[0] if flags else "not m/s²"),
            where=where,
            hint="give the unit: a header suffix (acc_x [g]) or unit: g|mg in the mapping")
    out = []
    for name, stream in (("gyr", gyr), ("acc", acc), ("mag", mag)):
        if stream is not None:
            out.extend(unit_flags(name, stream))
    return out


def run_engine(cfg: Config, log: SensorLog) -> RunResult:
    """Run the attitude EKF (and smoother) on a calibrated log; return a RunResult."""
    p = attitude_params(cfg, log)
    gyr = _three_axis(log, cfg.sensors["gyr"].stream, "gyr")
    acc = _three_axis(log, cfg.sensors["acc"].stream, "acc")
    mag = _three_axis(log, cfg.sensors["mag"].stream, "mag") if p.use_mag else None
    unit_warnings = _plausible(gyr, acc, mag, ", ".join(log.sources) or None)
    smooth = cfg.filter.smoother == "rts"
    res = run_attitude(gyr.t_ns, gyr.values, acc.t_ns, acc.values,
                       None if mag is None else mag.t_ns, None if mag is None else mag.values,
                       params=p, smoother=smooth)
    q, b, pd = (res.q_smooth, res.bias_smooth, res.P_diag_smooth) if smooth else (
        res.q, res.bias, res.P_diag)
    keep = output_indices(res.t_ns, cfg.output.rate)
    q, b, pd = q[keep], b[keep], pd[keep]
    std = np.empty((q.shape[0], 7))
    np.sqrt(pd[:, :6], out=std[:, 1:7])  # attitude-error σ (temporarily), then bias σ
    att_std = std[:, 1:4].copy()
    bias_std = std[:, 4:7]
    std[:, :4] = quaternion_std(q, att_std)
    sensors = {
        "acc": SensorStats("acc", res.t_acc_ns, res.nis_acc, res.acc_rejected,
                           gate_threshold(p.acc_gate_alpha, 3, np.nan),
                           3),
    }
    if mag is not None:
        sensors["mag"] = SensorStats(
            "mag", res.t_mag_ns, res.nis_mag, res.mag_rejected,
            gate_threshold(p.mag_gate_alpha, 2, np.nan), 2)
    result = RunResult(
        t_ns=res.t_ns[keep], state_names=STATE_NAMES, x=np.column_stack([q, b]), std=std,
        quaternion=q, sensors=sensors, biases={"gyr": (b, bias_std)},
        filtered_x=np.column_stack([res.q[keep], res.bias[keep]]) if smooth else None,
        extra={"std_tilt_x": att_std[:, 0], "std_tilt_y": att_std[:, 1],
               "std_heading": att_std[:, 2]},
    )
    result.warnings.extend(unit_warnings)
    result.report["attitude_params"] = dataclasses.asdict(p)
    ev = res.events
    result.report["attitude_events"] = {
        "acc_rejected": ev["n_acc_rej"],
        "acc_covariance_matched": ev["n_acc_forced"],  # gate timeout: tilt P matched, applied
        "mag_rejected": ev["n_mag_rej"],
        "mag_new_reference": ev["n_mag_newref"],  # field changed for longer than the timeout
        "mag_heading_recovered": ev["n_mag_recover"],  # heading P matched to the residual
        "rest_updates": ev["n_rest"],
    }
    return result
