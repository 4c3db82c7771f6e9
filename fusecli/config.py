"""One typed schema for every YAML fuse reads: run configs, calibrate configs, input mappings.

Each section becomes a frozen dataclass, built once from the YAML tree (``fusecli.yamlio``,
which keeps the line of every key). Every key is known or refused with ``file:line``, the
valid keys and the nearest name (difflib); every value is type-, range- and finiteness-checked
(quoted strings are never booleans, ``.inf``/``.nan`` are refused where a finite number is
meant); engines read these dataclasses, never the raw tree. ``SCHEMA`` lists every key of
every section (``tests/run/test_schema.py`` checks that each one has an effect or is refused).

Run config sections (all optional except ``model``; defaults make short configs work)::

    input:        how to read the log: format + mapping (see fusecli.io.csv_reader)
    calibration:  file: calib.yaml | auto: true | inline sections of the calibration document
                  (gyr: {offset}, acc: {offset, sensitivity, misalignment}, mag: {hard_iron,
                  soft_iron}, wheels: {nominal_radius, radius: {rl, rr}}) — one of the three
    model:        name: <registry motion model or 'attitude'>, params: {...}
    sensors:      <name>: {role: input|measurement, stream: <log stream>, model: <sensor
                  model>, std: …, noise: …, gate: p|false, gate_timeout: s|false,
                  components: [z], params: {...}}
    filter:       type: ekf|ukf|pf, smoother: none|rts, gate: p (default of the sensors),
                  init: {x0: {...}, std: {...}}, max_dt, attitude, ukf: {alpha, beta, kappa,
                  points: unscented|cubature}, pf: {particles, resampling, ess_threshold, seed},
                  memory_budget: bytes or "512 MB" (RAM of the generic RTS smoother's pass)
    output:       rate: null|Hz, frame: ENU|NED, rerun: true, rerun_rate: null|Hz (thin the
                  recording's time series), tum: true, csv: true, covariance: diag|full,
                  mcap: true (trajectory.mcap), mcap_rate: 10|null Hz, mcap_inputs: false,
                  mcap_frame_id: map, mcap_child_frame_id: base_link,
                  plots: false (true: report.html), rerun_signals: display|full|off

A calibrate config (``fuse calibrate --config``) has the sections ``calibrate`` and ``input``.
``--set filter.type=ukf`` overrides any key of a run config (the value is YAML).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from fusecli.errors import ConfigError
from fusecli.yamlio import (
    OVERRIDDEN,
    YDict,
    YList,
    check_keys,
    load_yaml,
    load_yaml_text,
    where,
)

SECTIONS = ("input", "calibration", "model", "sensors", "filter", "output")
FILTER_TYPES = ("ekf", "ukf", "pf")
SMOOTHERS = ("none", "rts")
ROLES = ("input", "measurement")
FRAMES = ("ENU", "NED")
ATTITUDE_FORMS = ("multiplicative", "additive_projection", "additive_virtual")
UKF_POINTS = ("unscented", "cubature")
RESAMPLING = ("systematic", "stratified", "residual", "multinomial")
COVARIANCE = ("diag", "full")
RERUN_SIGNALS = ("display", "full", "off")
#: default rate [Hz] of the recording's time series: 1 h of a 400 Hz log stays ~150 MB
#: (every sample: 620 MB); ``output.rerun_rate: full`` keeps every sample
DISPLAY_RATE_HZ = 100.0
INPUT_FORMATS = ("auto", "canonical", "csv", "sfapp", "mcap")
#: engines that are not registry models
ENGINE_MODELS = ("attitude",)
#: bounds of counts and rates (beyond them a run cannot fit in memory or time)
MAX_PARTICLES = 1_000_000
MAX_RATE_HZ = 1e5
MAX_SEED = 2**63 - 1
#: bounds of filter.memory_budget [bytes]
MIN_BUDGET = 2**20
MAX_BUDGET = 2**50
#: unit suffixes of a memory size
_SIZE_UNITS = {"b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12, "kib": 2**10,
               "mib": 2**20, "gib": 2**30, "tib": 2**40}

#: every key of every section: section path → {key: what it sets}; ``<name>`` stands for
#: any user-chosen name (a sensor, a stream)
SCHEMA: dict[str, dict[str, str]] = {
    "": {s: f"the {s} section" for s in SECTIONS},
    "calibration": {"file": "calibration YAML from `fuse calibrate`",
                    "auto": "calibrate on this log first (true/false)",
                    "gyr": "inline gyro calibration", "acc": "inline accelerometer calibration",
                    "mag": "inline magnetometer calibration", "wheels": "inline wheel radii"},
    "model": {"name": "motion model of the registry, or 'attitude'",
              "params": "parameters of the model (`fuse models NAME`)"},
    "sensors.<name>": {
        "role": "input (drives the motion model) or measurement",
        "stream": "log stream it reads (default: the sensor's name)",
        "model": "sensor model (measurements) or derived input model (wheel_odometry)",
        "std": "measurement noise standard deviation, one value or one per component",
        "noise": "gyro noise density of the attitude engine's gyr input [rad/s/√Hz]",
        "gate": "probability of the NIS gate in (0, 1), false: no gating",
        "gate_timeout": "seconds of continuous rejection after which updates are applied "
                        "again (false: never)",
        "components": "stream components that form the measurement/input, in order",
        "params": "parameters of the sensor model",
    },
    "filter": {"type": "ekf, ukf or pf", "smoother": "none or rts",
               "gate": "default gate of every measurement sensor",
               "init": "initial state and standard deviations by state name",
               "max_dt": "longest step [s]; longer ones are gaps, integrated in sub-steps",
               "attitude": "quaternion handling: multiplicative or additive_*",
               "ukf": "unscented filter options", "pf": "particle filter options",
               "memory_budget": "RAM of the RTS smoother's stored pass (bytes or '512 MB')"},
    "filter.init": {"x0": "initial state by name", "std": "initial std by (error-)state name"},
    "filter.ukf": {"alpha": "spread of the sigma points (1e-4 … 10)", "beta": "prior knowledge (2)",
                   "kappa": "secondary scaling", "points": "unscented or cubature"},
    "filter.pf": {"particles": f"number of particles (1 … {MAX_PARTICLES})",
                  "resampling": ", ".join(RESAMPLING),
                  "ess_threshold": "resample when ESS < threshold·N, in (0, 1]",
                  "seed": "random seed (≥ 0)"},
    "output": {"rate": "output rate [Hz] (null: every estimate)", "frame": "ENU or NED",
               "rerun": "write recording.rrd",
               "rerun_rate": f"display rate of the recording's series [Hz] (default "
                             f"{DISPLAY_RATE_HZ:g}; full or null: every sample)",
               "tum": "write trajectory.tum", "csv": "write trajectory.csv",
               "covariance": "diag or full covariance per output row",
               "mcap": "write trajectory.mcap (ROS 2 Odometry, /tf, NavSatFix)",
               "mcap_rate": "Odometry and /tf rate of trajectory.mcap [Hz] (default 10; "
                            "null: every estimate)",
               "mcap_inputs": "copy the log's streams into trajectory.mcap",
               "mcap_frame_id": "world frame id in trajectory.mcap",
               "mcap_child_frame_id": "body frame id in trajectory.mcap",
               "plots": "write report.html (static plots, matplotlib; off by default: ~1 s "
                        "more a run)",
               "rerun_signals": "raw/calibrated signals in the recording: display (at "
                                "rerun_rate), full (every sample) or off"},
    "calibrate": {"standstill": "rest detector options", "noise": "known sensor noise",
                  "gravity": "local gravity [m/s²]", "mag_field": "field magnitude [µT]",
                  "vehicle": "wheel geometry", "allan_min_s": "shortest rest for Allan [s]"},
    "calibrate.standstill": {"window_s": "window [s]", "false_alarm": "test false alarm",
                             "min_duration_s": "shortest rest [s]",
                             "max_gap_s": "longest gap inside a rest [s]",
                             "gyro_bias_tol": "gyro bias tolerance [rad/s]",
                             "acc_norm_tol": "|a| − g tolerance [m/s²]"},
    "calibrate.noise": {"sigma_gyr": "gyro std [rad/s]", "sigma_acc": "acc std [m/s²]",
                        "gyro_bias": "known gyro bias [rad/s]", "g_ref": "gravity [m/s²]"},
    "calibrate.vehicle": {"track": "rear track [m]", "nominal_radius": "nominal radius [m]",
                          "left": "left wheel's component", "right": "right wheel's component"},
    "input": {"format": ", ".join(INPUT_FORMATS), "files": "one entry per file of a folder",
              "delimiter": "field delimiter (one character)", "header": "header line index",
              "skip_rows": "lines to skip", "comment": "comment prefix", "time": "time column",
              "streams": "streams to read"},
    "input.files[]": {"match": "glob on the file name", "delimiter": "", "header": "",
                      "skip_rows": "", "comment": "", "time": "", "streams": ""},
    "input.time": {"column": "time column (name, or index without header)",
                   "unit": "s, ms, us or ns (CSV); header or log (MCAP)"},
    "input.streams.<name>": {"columns": "list, or component → column", "unit": "unit in file",
                             "axes": "remap like [y, -x, z]", "scale": "extra factor(s)",
                             "radius": "wheel radius [m] for linear wheel speeds",
                             "drop_repeats": "drop samples equal to the previous one",
                             "frame": "body or world", "topic": "MCAP topic",
                             "fields": "MCAP message fields", "components": "component names"},
}
#: keys of the inline calibration sections (values are checked by calibration.result)
_CAL_INLINE = {"gyr": ("offset", "sensitivity", "misalignment", "offset_std", "noise_std",
                       "bias_track"),
               "acc": ("offset", "sensitivity", "misalignment", "offset_std", "noise_std",
                       "bias_track"),
               "mag": ("hard_iron", "soft_iron", "field_magnitude", "nonlinear"),
               "wheels": ("nominal_radius", "radius")}
#: keys of the wheel_odometry derived input's params: name → (default, positive number?)
WHEEL_ODOMETRY_PARAMS: dict[str, Any] = {"track": 1.62, "radius": 0.31, "radius_left": None,
                                         "radius_right": None, "left": "rl", "right": "rr"}

DEFAULTS: dict[str, Any] = {
    "calibration": {"file": None, "auto": False},
    "filter": {"type": "ekf", "smoother": "none", "max_dt": 1.0, "init": {},
               "attitude": "multiplicative", "ukf": {}, "pf": {}},
    "output": {"rate": None, "frame": "ENU", "rerun": True, "rerun_rate": DISPLAY_RATE_HZ,
               "tum": True,
               "csv": True, "covariance": "diag", "mcap": True, "mcap_rate": 10.0,
               "mcap_inputs": False, "mcap_frame_id": "map",
               "mcap_child_frame_id": "base_link", "plots": False, "rerun_signals": "display"},
}


# --------------------------------------------------------------------------- value checks


def _fail(node: Any, key: Any, message: str, hint: str | None = None) -> ConfigError:
    return ConfigError(message, where=where(node, key), hint=hint)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _unquote_hint(text: str) -> str | None:
    try:
        float(text)
    except ValueError:
        return None
    return "write the number without quotes"


def real(node: Any, key: Any, value: Any, *, lo: float | None = None,
         hi: float | None = None, lo_open: bool = True, hi_open: bool = False,
         finite: bool = True, what: str = "a number") -> float:
    """A float from a YAML value: no bools or strings, finite, within [lo, hi] (open ends)."""
    if isinstance(value, str):
        raise _fail(node, key, f"'{key}' must be {what}, got the string {_show(value)}",
                    _unquote_hint(value))
    if not _is_number(value):
        raise _fail(node, key, f"'{key}' must be {what}, got {_show(value)}")
    v = float(value)
    if finite and not math.isfinite(v):
        raise _fail(node, key, f"'{key}' must be a finite number, got {_show(value)}")
    low_bad = lo is not None and (v <= lo if lo_open else v < lo)
    high_bad = hi is not None and (v >= hi if hi_open else v > hi)
    if low_bad or high_bad:
        lo_s = "" if lo is None else f"{'>' if lo_open else '≥'} {lo:g}"
        hi_s = "" if hi is None else f"{'<' if hi_open else '≤'} {hi:g}"
        raise _fail(node, key, f"'{key}' must be {' and '.join(s for s in (lo_s, hi_s) if s)}"
                               f", got {_show(value)}")
    return v


def integer(node: Any, key: Any, value: Any, *, lo: int = 0, hi: int = 2**31) -> int:
    """An int from a YAML value (1000 or 1.0e3, not 1.5, "3" or true), within [lo, hi]."""
    if isinstance(value, str):
        raise _fail(node, key, f"'{key}' must be a whole number, got the string "
                               f"{_show(value)}", _unquote_hint(value))
    if not _is_number(value) or not math.isfinite(value) or float(value) != int(value):
        raise _fail(node, key, f"'{key}' must be a whole number, got {_show(value)}")
    v = int(value)
    if not lo <= v <= hi:
        raise _fail(node, key, f"'{key}' must be between {lo} and {hi}, got {v}")
    return v


def boolean(node: Any, key: Any, value: Any) -> bool:
    """A bool from a YAML value: true or false only (a quoted "false" is refused)."""
    if isinstance(value, bool):
        return value
    hint = ("write true or false without quotes" if isinstance(value, str)
            and value.strip().lower() in ("true", "false", "yes", "no", "on", "off", "1", "0")
            else None)
    raise _fail(node, key, f"'{key}' must be true or false, got {_show(value)}", hint)


def choice(node: Any, key: Any, value: Any, choices: Iterable[str]) -> str:
    """One of ``choices`` (exact), with the nearest name suggested for a typo."""
    options = list(choices)
    if not isinstance(value, str) or value not in options:
        near = difflib.get_close_matches(str(value), options, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise _fail(node, key, f"invalid value {_show(value)} for '{key}'",
                    f"{hint}valid choices: {', '.join(options)}")
    return value


def reals(node: Any, key: Any, value: Any, *, lo: float | None = None,
          lo_open: bool = True) -> float | tuple[float, ...]:
    """One finite number or a non-empty list of them (each ≥/> lo)."""
    if isinstance(value, list):
        if not value:
            raise _fail(node, key, f"'{key}' must be a number or a list of numbers, got []")
        return tuple(real(value, i, v, lo=lo, lo_open=lo_open) for i, v in enumerate(value))
    return real(node, key, value, lo=lo, lo_open=lo_open)


#: magnitudes a noise, std or positive model parameter may take: beyond them the filter's
#: squares under- or overflow (std 1e-300 or an initial std 1e300 gave exit 3, "non-finite")
PHYSICAL_RANGE = (1e-15, 1e9)


def physical(node: Any, key: Any, value: float | tuple[float, ...], *, positive: bool = True
             ) -> float | tuple[float, ...]:
    """``value`` (a number or numbers) if each lies in ``PHYSICAL_RANGE`` (0 allowed unless
    ``positive``), else a ConfigError at ``key``."""
    lo, hi = PHYSICAL_RANGE
    for v in value if isinstance(value, tuple) else (value,):
        if abs(v) > hi or ((v != 0 or positive) and abs(v) < lo):
            raise _fail(node, key, f"'{key}' = {v:g} is beyond any physical value "
                                   f"({lo:g} … {hi:g})", "check the unit and the exponent")
    return value


def name(node: Any, key: Any, value: Any) -> str:
    """A name (a string; numbers are taken as written)."""
    if isinstance(value, bool) or value is None or isinstance(value, dict | list):
        raise _fail(node, key, f"'{key}' must be a name, got {_show(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise _fail(node, key, f"'{key}' must be a name, got {_show(value)}")
    text = str(value)
    if not text.strip():
        raise _fail(node, key, f"'{key}' must not be empty")
    return text


def names(node: Any, key: Any, value: Any) -> tuple[str, ...]:
    """A non-empty list of distinct names (a single name counts as a list of one)."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _fail(node, key, f"'{key}' must list at least one name, got []")
    out = tuple(name(items if isinstance(value, list) else node,
                     i if isinstance(value, list) else key, v) for i, v in enumerate(items))
    if len(set(out)) != len(out):
        dup = next(n for n in out if out.count(n) > 1)
        raise _fail(node, key, f"'{key}' names {dup!r} twice")
    return out


def gate(node: Any, key: Any, value: Any) -> float | None:
    """A gate: probability in (0, 1) (χ² quantile of the NIS test); false → 0.0 (gating off);
    absent → None (the estimator's default)."""
    if value is None:
        return None
    if value is False:
        return 0.0
    if value is True:
        raise _fail(node, key, f"'{key}' is the gate's probability (e.g. 0.999); true is not "
                               "one", "false turns gating off")
    p = real(node, key, value, what="the gate's probability (e.g. 0.999)")
    if not 0.0 < p < 1.0:
        raise _fail(node, key, f"'{key}' is the gate's probability (e.g. 0.999), in (0, 1); "
                               f"got {_show(value)} (false turns gating off)")
    return p


def timeout(node: Any, key: Any, value: Any) -> float | None:
    """A gate timeout [s] > 0; false → inf (never re-accept); absent → None (the default)."""
    if value is None:
        return None
    if value is False:
        return float("inf")
    if _is_number(value) and float(value) > 0 and math.isfinite(value):
        return float(value)
    raise _fail(node, key, f"'{key}' is a time in seconds (> 0) after which a rejected sensor "
                           f"is accepted again; got {_show(value)} (false: never)")


def memory_size(node: Any, key: Any, value: Any) -> int:
    """A memory size in bytes: a whole number, or a string like ``512 MB`` / ``2 GiB``."""
    hint = "e.g. 512 MB, 2 GB, 1 GiB or a number of bytes"
    if isinstance(value, str):
        text = value.strip().lower().replace(" ", "")
        num = text.rstrip("kmgtib")
        unit = text[len(num):] or "b"
        try:
            v = float(num)
        except ValueError:
            v = math.nan
        if unit not in _SIZE_UNITS or not math.isfinite(v):
            raise _fail(node, key, f"'{key}' must be a memory size, got {_show(value)}", hint)
        size = int(v * _SIZE_UNITS[unit])
    else:
        size = integer(node, key, value, lo=0, hi=MAX_BUDGET)
    if not MIN_BUDGET <= size <= MAX_BUDGET:
        raise _fail(node, key, f"'{key}' must be between 1 MiB and 1 PiB, got {_show(value)}",
                    hint)
    return size


def section(parent: YDict, key: str, allowed: Mapping[str, Any] | None = None,
            what: str | None = None) -> YDict:
    """The mapping under ``key`` (an empty one when absent), its keys checked."""
    value = parent.get(key)
    if value is None:
        y = YDict()
        y.source, y.path, y.line = parent.source, f"{parent.path}.{key}".lstrip("."), parent.line
        if parent.key_lines.get(key) == OVERRIDDEN:
            y.line = OVERRIDDEN
        return y
    if not isinstance(value, YDict):
        raise _fail(parent, key, f"'{key}' must be a mapping (key: value), got {_show(value)}")
    if allowed is not None:
        check_keys(value, allowed, what or value.path)
    return value


def _frozen(d: Mapping[Any, Any]) -> Mapping[Any, Any]:
    return MappingProxyType(dict(d))


def key_wheres(node: YDict) -> Mapping[str, str]:
    """``where`` of every key of a node (for errors raised later, by the engines)."""
    return _frozen({str(k): where(node, k) for k in node})


# --------------------------------------------------------------------------- typed params


def check_params(node: YDict, spec: Mapping[str, tuple[Any, tuple[str, ...] | None]],
                 what: str, *, nonnegative: Iterable[str] = (),
                 positive: Iterable[str] = ()) -> dict[str, Any]:
    """Values of a ``params`` mapping typed by each parameter's default (float, tuple of floats,
    int, bool, str with choices); unknown names refused with the nearest one; every number
    finite; names in ``nonnegative``/``positive`` range-checked."""
    check_keys(node, spec, what)
    out: dict[str, Any] = {}
    nonneg, pos = set(nonnegative), set(positive)
    for key, value in node.items():
        default, choices = spec[key]
        lo = 0.0 if key in nonneg or key in pos else None
        lo_open = key in pos
        if isinstance(default, bool):
            v: Any = boolean(node, key, value)
        elif isinstance(default, int):
            v = integer(node, key, value, lo=0 if choices is None else -(2**31))
        elif isinstance(default, float) and isinstance(value, list):
            v = reals(node, key, value, lo=lo, lo_open=lo_open)
            v = physical(node, key, v, positive=lo_open) if lo is not None else v
        elif isinstance(default, float) or default is None:
            v = real(node, key, value, lo=lo, lo_open=lo_open)
            v = physical(node, key, v, positive=lo_open) if lo is not None else v
        elif isinstance(default, tuple):
            v = reals(node, key, value, lo=lo, lo_open=lo_open)
        elif isinstance(default, str):
            v = name(node, key, value)
        else:
            v = value
        if choices is not None and str(v) not in choices:
            near = difflib.get_close_matches(str(v), list(choices), n=1)
            raise _fail(node, key, f"invalid value {_show(value)} for '{key}'",
                        (f"did you mean {near[0]!r}? " if near else "")
                        + f"valid choices: {', '.join(choices)}")
        out[str(key)] = v
    return out


def _registry_params(model: str) -> dict[str, tuple[Any, tuple[str, ...] | None]]:
    from fusecli.models.registry import MODELS

    return {k: (p.default, p.choices) for k, p in MODELS[model].params.items()}


def _model_names(kind: str) -> list[str]:
    from fusecli.models.registry import MODELS

    return [n for n, s in MODELS.items() if s.kind == kind]


#: parameter names whose values are noise PSDs (≥ 0) or standard deviations (> 0)
_NONNEG = ("noise",)
_POSITIVE = ("std", "track", "radius", "nominal_radius", "wheelbase", "radii", "gravity")


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class ModelConfig:
    """``model``: the engine/motion model and its parameters (typed by the registry; the
    attitude engine checks its own, see ``fusecli.engines.attitude``)."""

    name: str
    params: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    where: str = ""
    param_where: Mapping[str, str] = field(default_factory=lambda: _frozen({}), compare=False)
    #: the ``params`` node with its lines, for engines that type their own parameters
    node: YDict | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class SensorConfig:
    """How one log stream enters the estimator."""

    stream: str
    role: str
    model: str | None
    std: float | tuple[float, ...] | None = None
    noise: float | tuple[float, ...] | None = None
    gate: float | None = None  # None: the estimator's default; 0.0: gating off
    gate_timeout: float | None = None  # None: the estimator's default; inf: never
    params: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    components: tuple[str, ...] | None = None
    where: str = ""
    key_where: Mapping[str, str] = field(default_factory=lambda: _frozen({}), compare=False)

    def at(self, key: str) -> str:
        """``file:line (sensors.NAME.key)`` of one of its keys (the sensor's line if absent)."""
        return self.key_where.get(key, self.where)


@dataclass(frozen=True)
class InitConfig:
    """``filter.init``: initial state values and standard deviations by state name."""

    x0: Mapping[str, float] = field(default_factory=lambda: _frozen({}))
    std: Mapping[str, float] = field(default_factory=lambda: _frozen({}))
    where: Mapping[str, str] = field(default_factory=lambda: _frozen({}), compare=False)

    def at(self, key: str) -> str:
        """Where ``x0.NAME`` or ``std.NAME`` stands in the file."""
        return self.where.get(key, self.where.get("", "filter.init"))


@dataclass(frozen=True)
class UKFConfig:
    """``filter.ukf``: scaled unscented transform (α, β, κ) or the cubature rule."""

    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    points: str = "unscented"


@dataclass(frozen=True)
class PFConfig:
    """``filter.pf``: particle filter options."""

    particles: int = 1000
    resampling: str = "systematic"
    ess_threshold: float = 0.5
    seed: int = 0


@dataclass(frozen=True)
class FilterConfig:
    """Filter type, smoother, initialisation and numerical options."""

    type: str = "ekf"
    smoother: str = "none"
    max_dt: float = 1.0
    attitude: str = "multiplicative"
    gate: float | None = None
    init: InitConfig = field(default_factory=InitConfig)
    ukf: UKFConfig = field(default_factory=UKFConfig)
    pf: PFConfig = field(default_factory=PFConfig)
    memory_budget: int | None = None  # None: the runner's default (spec.MEMORY_BUDGET)
    where: Mapping[str, str] = field(default_factory=lambda: _frozen({}), compare=False)

    def at(self, key: str) -> str:
        """Where ``filter.<key>`` (e.g. ``ukf.alpha``) stands in the file."""
        return self.where.get(key, self.where.get("", "filter"))


@dataclass(frozen=True)
class OutputConfig:
    """What ``fuse run`` writes."""

    rate: float | None = None
    frame: str = "ENU"
    rerun: bool = True
    rerun_rate: float | None = DISPLAY_RATE_HZ  # recording's series rate [Hz]; None: full
    tum: bool = True
    csv: bool = True
    covariance: str = "diag"
    mcap: bool = True  # trajectory.mcap (fusecli.io.trajectory_mcap)
    mcap_rate: float | None = 10.0  # Odometry and /tf rate [Hz]; None: every estimate
    mcap_inputs: bool = False
    mcap_frame_id: str = "map"
    mcap_child_frame_id: str = "base_link"
    plots: bool = False  # report.html (fusecli.io.report_html); off: ~1 s of matplotlib a run
    rerun_signals: str = "display"  # raw/calibrated signals: display rate, full or off
    where: Mapping[str, str] = field(default_factory=lambda: _frozen({}), compare=False)


@dataclass(frozen=True)
class CalibrationConfig:
    """``calibration``: a file, auto-calibration, or inline values (at most one)."""

    file: str | None = None
    auto: bool = False
    inline: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    where: str = ""

    def get(self, key: str, default: Any = None) -> Any:
        """Dict-style access (``file``, ``auto`` or an inline section) for older callers."""
        if key in ("file", "auto"):
            return getattr(self, key)
        return self.inline.get(key, default)

    def items(self) -> Iterable[tuple[str, Any]]:
        """The inline sections (and file/auto when set), dict-style."""
        out: dict[str, Any] = {"file": self.file, "auto": self.auto}
        out.update(self.inline)
        return out.items()


@dataclass(frozen=True)
class Config:
    """A validated run configuration; ``tree`` keeps the resolved YAML for --print-config."""

    source: str
    input: YDict | None
    calibration: CalibrationConfig
    model: ModelConfig
    sensors: dict[str, SensorConfig]
    filter: FilterConfig
    output: OutputConfig
    tree: dict[str, Any]

    @property
    def model_name(self) -> str:
        """``model.name``."""
        return self.model.name

    @property
    def model_params(self) -> Mapping[str, Any]:
        """``model.params`` (typed values; read-only)."""
        return self.model.params

    @property
    def model_where(self) -> str:
        """``file:line (model.name)``."""
        return self.model.where

    def to_yaml(self) -> str:
        """The fully resolved configuration as YAML text."""
        return yaml.safe_dump(_plain(self.tree), sort_keys=False, default_flow_style=None)


def _plain(node: Any) -> Any:
    if isinstance(node, dict):
        return {str(k): _plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_plain(v) for v in node]
    return node


# --------------------------------------------------------------------------- overrides


def apply_override(tree: YDict, assignment: str) -> None:
    """Apply one ``--set a.b.c=value`` to the tree (value parsed as YAML)."""
    if "=" not in assignment:
        raise ConfigError(f"--set needs key=value, got {assignment!r}", where="--set",
                          hint="e.g. --set filter.type=ukf")
    key, text = assignment.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"--set has an empty key in {assignment!r}", where="--set")
    try:
        value = load_yaml_text(text, f"--set {key}") if text.strip() else None
    except ConfigError:
        value = text
    if isinstance(value, YDict) and not value and text.strip() not in ("{}",):
        value = text
    if isinstance(value, YDict | YList):
        _mark_overridden(value)
    node = tree
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = YDict()
            nxt.source, nxt.path, nxt.line = "--set", ".".join(parts[: i + 1]), OVERRIDDEN
            node[part] = nxt
            if isinstance(node, YDict):
                node.key_lines[part] = OVERRIDDEN
        elif not isinstance(nxt, dict):
            raise ConfigError(f"cannot set {key!r}: '{'.'.join(parts[: i + 1])}' is not a "
                              "mapping", where="--set")
        node = nxt
    if isinstance(value, YDict | YList):
        _reroot(value, ".".join(parts))
    node[parts[-1]] = value
    if isinstance(node, YDict):
        node.key_lines[parts[-1]] = OVERRIDDEN


def _mark_overridden(node: Any) -> None:
    if isinstance(node, YDict):
        node.line = OVERRIDDEN
        for k in node:
            node.key_lines[k] = OVERRIDDEN
            _mark_overridden(node[k])
    elif isinstance(node, YList):
        node.line = OVERRIDDEN
        node.item_lines = [OVERRIDDEN] * len(node)
        for v in node:
            _mark_overridden(v)


def _reroot(node: Any, path: str) -> None:
    """Give a --set value's nodes their paths inside the config."""
    if isinstance(node, YDict):
        node.path = path
        for k, v in node.items():
            _reroot(v, f"{path}.{k}")
    elif isinstance(node, YList):
        node.path = path
        for i, v in enumerate(node):
            _reroot(v, f"{path}[{i}]")


def _merge_defaults(tree: YDict) -> YDict:
    for sec, defaults in DEFAULTS.items():
        node = tree.get(sec)
        if node is None:
            node = YDict()
            node.source, node.path = tree.source, sec
            tree[sec] = node
        if isinstance(node, dict):
            for k, v in defaults.items():
                if k not in node:
                    node[k] = copy.deepcopy(v)
    return tree


# --------------------------------------------------------------------------- run config


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = (),
                *, text: str | None = None) -> Config:
    """Load, override and validate a run configuration (every key, every value)."""
    if text is not None:
        tree = load_yaml_text(text, str(path or "<config>"))
    elif path is None:
        raise ConfigError("no configuration given", hint="see configs/ for examples")
    else:
        tree = load_yaml(path)
    if not isinstance(tree, YDict):
        raise ConfigError("the configuration must be a mapping of sections",
                          where=str(path), hint=f"sections: {', '.join(SECTIONS)}")
    for item in overrides:
        apply_override(tree, item)
    check_keys(tree, SCHEMA[""], "the configuration")
    config = _validate(tree, str(path or "<config>"))
    _merge_defaults(tree)
    return config


def _model(tree: YDict, source: str) -> ModelConfig:
    if "model" not in tree:
        raise ConfigError("the configuration has no 'model' section", where=source,
                          hint="e.g. model: {name: attitude}; `fuse models` lists the names")
    node = section(tree, "model", SCHEMA["model"], "model")
    if "name" not in node:
        raise ConfigError("model has no 'name'", where=where(node),
                          hint="`fuse models` lists the model names")
    motion = _model_names("motion")
    valid = [*ENGINE_MODELS, *motion]
    raw = node["name"]
    if not isinstance(raw, str) or raw not in valid:
        sensors = _model_names("sensor")
        if isinstance(raw, str) and raw in sensors:
            raise _fail(node, "name", f"'{raw}' is a sensor model, not a motion model",
                        f"motion models: {', '.join(valid)}")
        near = difflib.get_close_matches(str(raw), valid, n=1, cutoff=0.6)
        raise _fail(node, "name", f"unknown model {_show(raw)}",
                    (f"did you mean {near[0]!r}? " if near else "")
                    + f"valid models: {', '.join(valid)}")
    params = section(node, "params")
    if raw in ENGINE_MODELS:
        values = {str(k): v for k, v in params.items()}  # the engine checks its own params
    else:
        values = check_params(params, _registry_params(raw), f"the parameters of model "
                              f"'{raw}'", nonnegative=_NONNEG, positive=_POSITIVE)
    return ModelConfig(raw, _frozen(values), where(node, "name"), key_wheres(params), params)


def _sensor(sensors: YDict, sname: Any, engine_is_attitude: bool,
            default_gate: float | None) -> SensorConfig:
    node = section(sensors, sname, SCHEMA["sensors.<name>"], f"sensors.{sname}")
    role = choice(node, "role", node.get("role", "measurement"), ROLES)
    stream = name(node, "stream", node.get("stream", sname))
    model = None if node.get("model") is None else name(node, "model", node["model"])
    params = section(node, "params")
    std = None if node.get("std") is None else physical(
        node, "std", reals(node, "std", node["std"], lo=0.0))
    noise = None if node.get("noise") is None else physical(
        node, "noise", reals(node, "noise", node["noise"], lo=0.0))
    comps = None if node.get("components") is None else names(node, "components",
                                                              node["components"])
    values = dict(params)
    if "components" in params:  # the older form: params: {components: [...]}
        if comps is not None:
            raise _fail(params, "components", "components given twice (sensor and params)",
                        "keep the sensor's top-level 'components'")
        comps = names(params, "components", values.pop("components"))
    where_keys = dict(key_wheres(node))
    where_keys.update({f"params.{k}": w for k, w in key_wheres(params).items()})
    if role == "input":
        for key in ("gate", "gate_timeout", "std"):
            if node.get(key) is not None:
                raise _fail(node, key, f"'{key}' applies to measurements; {sname!r} is an "
                                       "input", "the attitude engine's gyro noise is "
                                                "sensors.gyr.noise" if engine_is_attitude else
                            "the process noise of inputs is model.params.noise")
    if not engine_is_attitude:
        if role == "input" and model == "wheel_odometry":
            values = check_params(params, {k: (v, None) for k, v in
                                           WHEEL_ODOMETRY_PARAMS.items()
                                           if k != "components"} | {"components": ([], None)},
                                  "the params of wheel_odometry",
                                  positive=("track", "radius", "radius_left", "radius_right"))
            values.pop("components", None)
        elif role == "input" and model is not None:
            raise _fail(node, "model", f"unknown input model {model!r}",
                        "valid: wheel_odometry (or no model: the stream's components are "
                        "the motion model's inputs)")
        elif role == "input" and values:
            raise _fail(params, next(iter(values)), f"an input without a model takes no "
                                                    f"params (got {next(iter(values))!r})")
        elif role == "measurement":
            sensor_models = _model_names("sensor")
            if model is not None and model not in sensor_models:
                motion = _model_names("motion")
                if model in motion:
                    raise _fail(node, "model", f"'{model}' is a motion model, not a sensor "
                                               "model", f"sensor models: "
                                                        f"{', '.join(sensor_models)}")
                near = difflib.get_close_matches(model, sensor_models, n=1)
                raise _fail(node, "model", f"unknown sensor model {model!r}",
                            (f"did you mean {near[0]!r}? " if near else "")
                            + f"sensor models: {', '.join(sensor_models)}")
            if model is not None:
                params_only = YDict({k: v for k, v in params.items() if k != "components"})
                params_only.source, params_only.path = params.source, params.path
                params_only.key_lines = dict(params.key_lines)
                values = check_params(params_only, _registry_params(model),
                                      f"the params of sensor model '{model}'",
                                      nonnegative=_NONNEG, positive=_POSITIVE)
                if "std" in values and std is not None:
                    raise _fail(params, "std", "std given twice (sensor and params)",
                                "keep the sensor's 'std'")
    own_gate = gate(node, "gate", node.get("gate"))
    return SensorConfig(
        stream=stream, role=role, model=model, std=std, noise=noise,
        gate=own_gate if own_gate is not None or role == "input" else default_gate,
        gate_timeout=timeout(node, "gate_timeout", node.get("gate_timeout")),
        params=_frozen(values), components=comps, where=where(sensors, sname),
        key_where=_frozen(where_keys),
    )


def _init(f: YDict) -> InitConfig:
    node = section(f, "init", SCHEMA["filter.init"], "filter.init")
    out: dict[str, dict[str, float]] = {"x0": {}, "std": {}}
    wheres: dict[str, str] = {"": where(f, "init")}
    for part in ("x0", "std"):
        sub = section(node, part)
        for k, v in sub.items():
            out[part][str(k)] = (real(sub, k, v) if part == "x0"
                                 else physical(sub, k, real(sub, k, v, lo=0.0, lo_open=True)))
            wheres[f"{part}.{k}"] = where(sub, k)
    return InitConfig(_frozen(out["x0"]), _frozen(out["std"]), _frozen(wheres))


#: smallest UKF α (the usual range is 1e-4 … 1, Wan & van der Merwe 2000)
UKF_MIN_ALPHA = 1e-4


def _filter(tree: YDict, *, engine: bool = False) -> FilterConfig:
    f = section(tree, "filter", SCHEMA["filter"], "filter")
    ukf = section(f, "ukf", SCHEMA["filter.ukf"], "filter.ukf")
    pf = section(f, "pf", SCHEMA["filter.pf"], "filter.pf")
    d = UKFConfig()
    u = UKFConfig(
        # below ~1e-4 the weights α²(n+κ) − n cancel to 0 in float64 (α = 1e-9: exit 1)
        alpha=real(ukf, "alpha", ukf.get("alpha", d.alpha), lo=UKF_MIN_ALPHA, lo_open=False,
                   hi=10.0),
        beta=real(ukf, "beta", ukf.get("beta", d.beta)),
        kappa=real(ukf, "kappa", ukf.get("kappa", d.kappa)),
        points=choice(ukf, "points", ukf.get("points", d.points), UKF_POINTS),
    )
    dp = PFConfig()
    p = PFConfig(
        particles=integer(pf, "particles", pf.get("particles", dp.particles), lo=1,
                          hi=MAX_PARTICLES),
        resampling=choice(pf, "resampling", pf.get("resampling", dp.resampling), RESAMPLING),
        ess_threshold=real(pf, "ess_threshold", pf.get("ess_threshold", dp.ess_threshold),
                           lo=0.0, hi=1.0),
        seed=integer(pf, "seed", pf.get("seed", dp.seed), lo=0, hi=MAX_SEED),
    )
    smoother = f.get("smoother", "none")
    wheres = {"": where(tree, "filter"), **key_wheres(f)}
    wheres.update({f"ukf.{k}": w for k, w in key_wheres(ukf).items()})
    wheres.update({f"pf.{k}": w for k, w in key_wheres(pf).items()})
    ftype = choice(f, "type", f.get("type", "ekf"), FILTER_TYPES)
    smoother = choice(f, "smoother", "none" if smoother is False else smoother, SMOOTHERS)
    if smoother == "rts" and ftype == "pf" and not engine:  # (the attitude engine says more)
        raise ConfigError("the RTS smoother needs an ekf or ukf filter, not pf",
                          where=wheres.get("smoother", wheres[""]),
                          hint="use filter.type: ekf or ukf, or filter.smoother: none")
    return FilterConfig(
        type=ftype,
        smoother=smoother,
        max_dt=real(f, "max_dt", f.get("max_dt", 1.0), lo=0.0),
        attitude=choice(f, "attitude", f.get("attitude", "multiplicative"), ATTITUDE_FORMS),
        gate=gate(f, "gate", f.get("gate")),
        init=_init(f), ukf=u, pf=p,
        memory_budget=(None if f.get("memory_budget") is None
                       else memory_size(f, "memory_budget", f["memory_budget"])),
        where=_frozen(wheres),
    )


def _rate(node: YDict, key: str) -> float | None:
    value = node.get(key)
    if value is None:
        return None
    return real(node, key, value, lo=0.0, hi=MAX_RATE_HZ, what="a rate in Hz (or null)")


def _output(tree: YDict) -> OutputConfig:
    o = section(tree, "output", SCHEMA["output"], "output")
    d = OutputConfig()
    return OutputConfig(
        rate=_rate(o, "rate"),
        frame=choice(o, "frame", o.get("frame", d.frame), FRAMES),
        rerun=boolean(o, "rerun", o.get("rerun", d.rerun)),
        rerun_rate=_rerun_rate(o),
        tum=boolean(o, "tum", o.get("tum", d.tum)),
        csv=boolean(o, "csv", o.get("csv", d.csv)),
        covariance=choice(o, "covariance", o.get("covariance", d.covariance), COVARIANCE),
        mcap=boolean(o, "mcap", o.get("mcap", d.mcap)),
        mcap_rate=_rate(o, "mcap_rate") if "mcap_rate" in o else d.mcap_rate,
        mcap_inputs=boolean(o, "mcap_inputs", o.get("mcap_inputs", d.mcap_inputs)),
        mcap_frame_id=_frame_id(o, "mcap_frame_id", d.mcap_frame_id),
        mcap_child_frame_id=_frame_id(o, "mcap_child_frame_id", d.mcap_child_frame_id),
        plots=boolean(o, "plots", o.get("plots", d.plots)),
        rerun_signals=choice(o, "rerun_signals", o.get("rerun_signals", d.rerun_signals),
                             RERUN_SIGNALS),
        where=key_wheres(o),
    )


def _rerun_rate(o: YDict) -> float | None:
    """``output.rerun_rate``: Hz, or ``full``/null for every sample (absent: the default)."""
    if "rerun_rate" not in o:
        return DISPLAY_RATE_HZ
    if isinstance(o["rerun_rate"], str) and o["rerun_rate"].strip().lower() == "full":
        return None
    return _rate(o, "rerun_rate")


def _frame_id(o: YDict, key: str, default: str) -> str:
    """A ROS frame id: a name without spaces."""
    value = name(o, key, o.get(key, default))
    if any(c.isspace() for c in value):
        raise _fail(o, key, f"'{key}' must be a frame id without spaces, got {value!r}",
                    "e.g. map, odom, base_link")
    return value


def _calibration(tree: YDict) -> CalibrationConfig:
    cal = section(tree, "calibration", SCHEMA["calibration"], "calibration")
    file = None if cal.get("file") is None else name(cal, "file", cal["file"])
    auto = boolean(cal, "auto", cal.get("auto", False))
    inline: dict[str, Any] = {}
    for key, keys in _CAL_INLINE.items():
        if cal.get(key) is not None:
            inline[key] = section(cal, key, dict.fromkeys(keys), f"calibration.{key}")
    given = [k for k, on in (("file", file is not None), ("auto", auto),
                             ("inline values", bool(inline))) if on]
    if len(given) > 1:
        raise ConfigError(f"calibration has both {given[0]} and {given[1]}: one would be "
                          "ignored", where=where(tree, "calibration"),
                          hint="keep one of file, auto: true or the inline sections")
    if inline:
        from fusecli.calibration.result import from_dict

        from_dict({"fuse_calibration": 1, **inline}, where(tree, "calibration"))
    return CalibrationConfig(file, auto, _frozen(inline), where(tree, "calibration"))


def _validate(tree: YDict, source: str) -> Config:
    model = _model(tree, source)
    filt = _filter(tree, engine=model.name in ENGINE_MODELS)
    sensors_node = section(tree, "sensors")
    sensors = {str(n): _sensor(sensors_node, n, model.name in ENGINE_MODELS, filt.gate)
               for n in sensors_node}
    inp = tree.get("input")
    if inp is not None:
        if not isinstance(inp, YDict):
            raise _fail(tree, "input", "'input' must be a mapping")
        inp = check_input(inp)
    if filt.gate is not None and not any(
            sc.role == "measurement" and sensors_node[n].get("gate") is None
            for n, sc in zip(sensors_node, sensors.values(), strict=True)):
        raise ConfigError("filter.gate is the default gate of sensors without one, but every "
                          "measurement sensor sets its own: it would be ignored",
                          where=filt.at("gate"), hint="remove filter.gate")
    if filt.memory_budget is not None and (filt.smoother != "rts"
                                           or model.name in ENGINE_MODELS):
        why = (f"model {model.name!r} has its own smoother" if model.name in ENGINE_MODELS
               else f"filter.smoother is {filt.smoother!r}")
        raise ConfigError(f"filter.memory_budget bounds the generic RTS smoother, but {why}: "
                          "it would be ignored", where=filt.at("memory_budget"),
                          hint="remove filter.memory_budget")
    out = _output(tree)
    for key in ("rerun_rate", "rerun_signals"):  # set by the user, for no recording
        if key in out.where and not out.rerun:
            raise ConfigError(f"output.{key} shapes the recording, but output.rerun is false",
                              where=out.where[key], hint=f"remove {key} or set rerun: true")
    mcap_keys = [k for k in ("mcap_inputs", "mcap_rate", "mcap_frame_id", "mcap_child_frame_id")
                 if k in out.where]  # set by the user, for no trajectory.mcap
    if not out.mcap and mcap_keys:
        raise ConfigError(f"output.{mcap_keys[0]} shapes trajectory.mcap, but output.mcap is "
                          "false", where=out.where[mcap_keys[0]],
                          hint=f"remove {mcap_keys[0]} or set mcap: true")
    if out.covariance != "diag":
        raise ConfigError("output.covariance: full is not written by any output yet (the "
                          "trajectory files hold standard deviations)",
                          where=out.where.get("covariance", source),
                          hint="remove output.covariance (diag)")
    return Config(source=source, input=inp, calibration=_calibration(tree), model=model,
                  sensors=sensors, filter=filt, output=out, tree=tree)


# --------------------------------------------------------------------------- input mappings


def _mapping_entry(node: YDict, what: str, *, top: bool) -> None:
    """Check the per-file keys of an input mapping (top level or one ``files`` entry)."""
    if node.get("delimiter") is not None:
        d = node["delimiter"]
        if not isinstance(d, str) or len(d.replace("\\t", "\t")) != 1:
            raise _fail(node, "delimiter", f"'delimiter' must be one character, got "
                                           f"{_show(d)}", 'e.g. ";" or "\\t"')
    if node.get("header") is not None:
        integer(node, "header", node["header"], lo=0, hi=10_000)
    if "skip_rows" in node and node["skip_rows"] is not None:
        integer(node, "skip_rows", node["skip_rows"], lo=0, hi=10_000_000)
    if node.get("comment") is not None:
        c = node["comment"]
        if not isinstance(c, str) or not c or len(c) > 8:
            raise _fail(node, "comment", f"'comment' must be a short prefix like '#', got "
                                         f"{_show(c)}")
    if node.get("match") is not None:
        name(node, "match", node["match"])
    time = node.get("time")
    if isinstance(time, YDict):
        check_keys(time, SCHEMA["input.time"], f"{what}.time")
        if "column" in time:
            col = time["column"]
            if isinstance(col, bool) or col is None or isinstance(col, dict | list | float):
                raise _fail(time, "column", f"'column' must be a column name or index, got "
                                            f"{_show(col)}")
        if "unit" in time:
            name(time, "unit", time["unit"])
    elif (time is not None and not isinstance(time, str | int)) or isinstance(time, bool):
        raise _fail(node, "time", f"'time' must be a column name or {{column, unit}}, got "
                                  f"{_show(time)}")
    streams = node.get("streams")
    if streams is None:
        return
    if not isinstance(streams, YDict):
        raise _fail(node, "streams", f"'streams' must map stream names to their columns, got "
                                     f"{_show(streams)}")
    for sname, spec in streams.items():
        if not isinstance(spec, YDict):
            raise _fail(streams, sname, f"stream {sname!r} must be a mapping like "
                                        "{columns: [...]}", f"got {_show(spec)}")
        check_keys(spec, SCHEMA["input.streams.<name>"], f"{what}.streams.{sname}")
        _mapping_stream(spec)
    del top


def _mapping_stream(spec: YDict) -> None:
    cols = spec.get("columns")
    if "columns" in spec:
        if isinstance(cols, list | dict) and not cols:
            raise _fail(spec, "columns", "'columns' is empty", "name at least one column")
        items = cols.values() if isinstance(cols, dict) else cols if isinstance(
            cols, list) else [cols]
        for v in items:
            if isinstance(v, bool) or v is None or isinstance(v, dict | list | float):
                raise _fail(spec, "columns", f"'columns' holds {_show(v)}, not a column name "
                                             "or index")
    if spec.get("unit") is not None:
        name(spec, "unit", spec["unit"])
    if spec.get("scale") is not None:
        s = reals(spec, "scale", spec["scale"])
        if 0.0 in (s if isinstance(s, tuple) else (s,)):
            raise _fail(spec, "scale", "'scale' of 0 would erase the stream")
    if spec.get("radius") is not None:
        real(spec, "radius", spec["radius"], lo=0.0)
    if "drop_repeats" in spec:
        boolean(spec, "drop_repeats", spec["drop_repeats"])
    if spec.get("frame") is not None:
        choice(spec, "frame", spec["frame"], ("body", "world"))
    if spec.get("axes") is not None:
        names(spec, "axes", spec["axes"])
    if spec.get("topic") is not None:
        name(spec, "topic", spec["topic"])
    if spec.get("components") is not None:
        names(spec, "components", spec["components"])
    fields = spec.get("fields")
    if fields is not None and not (isinstance(fields, list | dict) and fields):
        raise _fail(spec, "fields", f"'fields' must be a non-empty list or mapping, got "
                                    f"{_show(fields)}")


def check_input(node: YDict) -> YDict:
    """Validate an input mapping (the ``input:`` section or a mapping file) and return it.

    Keys are checked against ``SCHEMA['input']`` (and the per-file and per-stream keys), and
    the values' types and ranges: format, delimiter (one character), header/skip_rows (whole
    numbers ≥ 0), time, columns (non-empty names), scale (finite, non-zero), radius (> 0),
    booleans. The readers (``fusecli.io``) then interpret the checked mapping.
    """
    if "input" in node:  # a whole config: its input section is the mapping
        check_keys(node, {*SECTIONS, "calibrate"}, "the mapping file")
        node = section(node, "input")
    check_keys(node, SCHEMA["input"], "input")
    if node.get("format") is not None:
        choice(node, "format", node["format"], INPUT_FORMATS)
    _mapping_entry(node, "input", top=True)
    if "files" in node:
        files = node["files"]
        if not isinstance(files, YList) or not files:
            raise _fail(node, "files", "'files' must be a non-empty list of entries like "
                                       "{match: '*.csv', streams: {...}}")
        for i, entry in enumerate(files):
            if not isinstance(entry, YDict):
                raise _fail(files, i, f"files[{i}] must be a mapping, got {_show(entry)}")
            check_keys(entry, SCHEMA["input.files[]"], f"input.files[{i}]")
            _mapping_entry(entry, f"input.files[{i}]", top=False)
    if "streams" not in node and "files" not in node:
        for key in ("delimiter", "header", "skip_rows", "comment", "time"):
            if key in node:
                raise _fail(node, key, f"'{key}' describes a mapped CSV, but the mapping has "
                                       "no 'streams' (or 'files')", "add streams: {...}, or "
                                                                    f"remove '{key}'")
    return node


def load_input_mapping(path: str | Path) -> YDict | None:
    """Read and validate a mapping file (``--input``); None for an empty one."""
    node = load_yaml(path)
    if not isinstance(node, YDict):
        raise ConfigError("a mapping file must be a YAML mapping", where=str(path),
                          hint="see configs/inputs/ for examples")
    if not node:
        return None
    return check_input(node)


# --------------------------------------------------------------------------- calibrate config


@dataclass(frozen=True)
class StandstillConfig:
    """``calibrate.standstill``: options of the rest detector."""

    window_s: float = 0.25
    false_alarm: float = 1e-6
    min_duration_s: float = 0.5
    max_gap_s: float | None = None
    gyro_bias_tol: float = 0.005
    acc_norm_tol: float | None = None


@dataclass(frozen=True)
class NoiseConfig:
    """``calibrate.noise``: known sensor noise (None: estimated from the rests)."""

    sigma_gyr: float | tuple[float, ...] | None = None
    sigma_acc: float | tuple[float, ...] | None = None
    gyro_bias: tuple[float, ...] | None = None
    g_ref: float | None = None


@dataclass(frozen=True)
class VehicleConfig:
    """``calibrate.vehicle``: the wheel geometry (radii need it; it is not guessed)."""

    track: float | None = None
    nominal_radius: float | None = None
    left: str = "rl"
    right: str = "rr"


@dataclass(frozen=True)
class CalibrateConfig:
    """A ``fuse calibrate --config`` file: the ``calibrate`` section and an optional input."""

    standstill: StandstillConfig = field(default_factory=StandstillConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    gravity: float = 9.80665
    mag_field: float | None = None
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    allan_min_s: float = 300.0
    input: YDict | None = None

    def options(self) -> dict[str, Any]:
        """The options dict ``fusecli.calibration.pipeline.calibrate_log`` takes."""
        noise = {k: v for k, v in dataclasses.asdict(self.noise).items() if v is not None}
        st = {k: v for k, v in dataclasses.asdict(self.standstill).items() if v is not None}
        return {"standstill": st, "noise": noise, "gravity": self.gravity,
                "mag_field": self.mag_field, "vehicle": dataclasses.asdict(self.vehicle),
                "allan_min_s": self.allan_min_s}


def _opt_real(node: YDict, key: str, **kw: Any) -> float | None:
    return None if node.get(key) is None else real(node, key, node[key], **kw)


def calibrate_config(tree: YDict) -> CalibrateConfig:
    """A validated CalibrateConfig from a parsed ``fuse calibrate --config`` document."""
    check_keys(tree, {"calibrate": "", "input": ""}, "the calibrate config")
    c = section(tree, "calibrate", SCHEMA["calibrate"], "calibrate")
    st = section(c, "standstill", SCHEMA["calibrate.standstill"], "calibrate.standstill")
    nz = section(c, "noise", SCHEMA["calibrate.noise"], "calibrate.noise")
    vh = section(c, "vehicle", SCHEMA["calibrate.vehicle"], "calibrate.vehicle")
    ds, dv = StandstillConfig(), VehicleConfig()

    def three(node: YDict, key: str, *, lo: float | None) -> Any:
        if node.get(key) is None:
            return None
        v = reals(node, key, node[key], lo=lo)
        if isinstance(v, tuple) and len(v) != 3:
            raise _fail(node, key, f"'{key}' needs one value or 3 (x, y, z), got {len(v)}")
        return v

    bias = three(nz, "gyro_bias", lo=None)
    inp = tree.get("input")
    if inp is not None:
        if not isinstance(inp, YDict):
            raise _fail(tree, "input", "'input' must be a mapping")
        inp = check_input(inp)
    return CalibrateConfig(
        standstill=StandstillConfig(
            window_s=real(st, "window_s", st.get("window_s", ds.window_s), lo=0.0, hi=3600.0),
            false_alarm=real(st, "false_alarm", st.get("false_alarm", ds.false_alarm),
                             lo=0.0, hi=1.0, hi_open=True),
            min_duration_s=real(st, "min_duration_s", st.get("min_duration_s",
                                                             ds.min_duration_s), lo=0.0),
            max_gap_s=_opt_real(st, "max_gap_s", lo=0.0),
            gyro_bias_tol=real(st, "gyro_bias_tol", st.get("gyro_bias_tol", ds.gyro_bias_tol),
                               lo=0.0),
            acc_norm_tol=_opt_real(st, "acc_norm_tol", lo=0.0)),
        noise=NoiseConfig(
            sigma_gyr=three(nz, "sigma_gyr", lo=0.0), sigma_acc=three(nz, "sigma_acc", lo=0.0),
            gyro_bias=None if bias is None else (bias if isinstance(bias, tuple)
                                                 else (bias,) * 3),
            g_ref=_opt_real(nz, "g_ref", lo=0.0)),
        gravity=real(c, "gravity", c.get("gravity", 9.80665), lo=0.0),
        mag_field=_opt_real(c, "mag_field", lo=0.0),
        vehicle=VehicleConfig(
            track=_opt_real(vh, "track", lo=0.0),
            nominal_radius=_opt_real(vh, "nominal_radius", lo=0.0),
            left=name(vh, "left", vh.get("left", dv.left)),
            right=name(vh, "right", vh.get("right", dv.right))),
        allan_min_s=real(c, "allan_min_s", c.get("allan_min_s", 300.0), lo=0.0),
        input=inp,
    )


def load_calibrate_config(path: str | Path) -> CalibrateConfig:
    """Read and validate a ``fuse calibrate --config`` file."""
    tree = load_yaml(path)
    if not isinstance(tree, YDict):
        raise ConfigError("a calibrate config must be a YAML mapping", where=str(path),
                          hint="e.g. calibrate: {vehicle: {track: 1.62, nominal_radius: 0.31}}")
    return calibrate_config(tree)


__all__ = ["SCHEMA", "CalibrateConfig", "CalibrationConfig", "Config", "FilterConfig",
           "InitConfig", "ModelConfig", "OutputConfig", "PFConfig", "SensorConfig",
           "UKFConfig", "YList", "apply_override", "check_input", "load_calibrate_config",
           "load_config", "load_input_mapping"]
