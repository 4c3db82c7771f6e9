"""The ``fuse run`` configuration: YAML → validated, frozen, typed config.

Sections (all optional except ``model``; defaults make short configs work)::

    input:        how to read the log: format + mapping (see fusecli.io.csv_reader)
    calibration:  file: calib.yaml | auto: true | inline sections of the calibration document
                  (gyr: {offset}, acc: {offset, sensitivity, misalignment}, mag: {hard_iron,
                  soft_iron}, wheels: {nominal_radius, radius: {rl, rr}})
    model:        name: <registry name or 'attitude'>, params: {...}
    sensors:      <stream>: {role: input|measurement, model: <sensor model>, std: …, gate: …,
                             gate_timeout: s|false, params: {...}}
    filter:       type: ekf|ukf|pf, smoother: none|rts, init: {...}, max_dt, ukf: {...}, pf: {...}
    output:       rate: null|Hz, frame: ENU|NED, rerun: true, rerun_rate: null|Hz (thin the
                  recording's time series), tum: true, csv: true, covariance: diag|full

Every error names the file, the line and the key, lists the valid choices and suggests the
nearest name for a typo. ``--set filter.type=ukf`` overrides any key (the value is YAML).
"""

from __future__ import annotations

import copy
import difflib
from dataclasses import dataclass, field
from pathlib import Path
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

DEFAULTS: dict[str, Any] = {
    "calibration": {"file": None, "auto": False},
    "filter": {"type": "ekf", "smoother": "none", "max_dt": 1.0, "init": {},
               "attitude": "multiplicative", "ukf": {}, "pf": {}},
    "output": {"rate": None, "frame": "ENU", "rerun": True, "rerun_rate": None, "tum": True,
               "csv": True, "covariance": "diag"},
}
_CAL_KEYS = {"file", "auto", "gyr", "acc", "mag", "wheels"}
_MODEL_KEYS = {"name", "params"}
_SENSOR_KEYS = {"role", "model", "stream", "std", "noise", "gate", "gate_timeout", "params",
                "components"}
_FILTER_KEYS = {"type", "smoother", "max_dt", "init", "attitude", "ukf", "pf", "gate"}
_UKF_KEYS = {"alpha", "beta", "kappa", "points"}
_PF_KEYS = {"particles", "resampling", "ess_threshold", "seed"}
_OUTPUT_KEYS = {"rate", "frame", "rerun", "rerun_rate", "tum", "csv", "covariance"}


@dataclass(frozen=True)
class SensorConfig:
    """How one log stream enters the estimator."""

    stream: str
    role: str
    model: str | None
    std: Any = None
    noise: Any = None
    gate: float | None = None
    gate_timeout: float | None = None  # None: the estimator's default; inf: never
    params: dict[str, Any] = field(default_factory=dict)
    where: str = ""


@dataclass(frozen=True)
class FilterConfig:
    """Filter type, smoother, initialisation and numerical options."""

    type: str = "ekf"
    smoother: str = "none"
    max_dt: float = 1.0
    attitude: str = "multiplicative"
    gate: float | None = None
    init: dict[str, Any] = field(default_factory=dict)
    ukf: dict[str, Any] = field(default_factory=dict)
    pf: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OutputConfig:
    """What ``fuse run`` writes."""

    rate: float | None = None
    frame: str = "ENU"
    rerun: bool = True
    rerun_rate: float | None = None  # thin the recording's time series to this rate [Hz]
    tum: bool = True
    csv: bool = True
    covariance: str = "diag"


@dataclass(frozen=True)
class Config:
    """A validated run configuration; ``tree`` keeps the resolved YAML for --print-config."""

    source: str
    input: YDict | None
    calibration: YDict
    model_name: str
    model_params: YDict
    model_where: str
    sensors: dict[str, SensorConfig]
    filter: FilterConfig
    output: OutputConfig
    tree: dict[str, Any]

    def to_yaml(self) -> str:
        """The fully resolved configuration as YAML text."""
        return yaml.safe_dump(_plain(self.tree), sort_keys=False, default_flow_style=None)


def _plain(node: Any) -> Any:
    if isinstance(node, dict):
        return {str(k): _plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_plain(v) for v in node]
    return node


def _choice(node: YDict, key: str, value: Any, choices: tuple[str, ...]) -> str:
    if str(value) not in choices:
        near = difflib.get_close_matches(str(value), choices, n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ConfigError(f"invalid value {value!r} for '{key}'", where=where(node, key),
                          hint=f"{hint}valid choices: {', '.join(choices)}")
    return str(value)


def _number(node: YDict, key: str, value: Any, *, positive: bool = False,
            allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"'{key}' must be a number, got {value!r}", where=where(node, key))
    if positive and not value > 0:
        raise ConfigError(f"'{key}' must be positive, got {value!r}", where=where(node, key))
    return float(value)


def _gate(node: YDict, key: str, value: Any) -> float | None:
    """A gate: probability in (0, 1) (χ² quantile of the NIS test); false → 0.0 (gating off);
    absent → None (the estimator's default)."""
    if value is None:
        return None
    if value is False:
        return 0.0
    p = _number(node, key, value)
    if not 0.0 < p < 1.0:
        raise ConfigError(f"'{key}' is the gate's probability (e.g. 0.999), in (0, 1); "
                          f"got {value!r} (false turns gating off)", where=where(node, key))
    return p


def _timeout(node: YDict, key: str, value: Any) -> float | None:
    """A gate timeout [s] > 0; false → inf (never re-accept); absent → None (the default)."""
    if value is None:
        return None
    if value is False:
        return float("inf")
    t = _number(node, key, value)
    if not t > 0.0:
        raise ConfigError(f"'{key}' is a time in seconds (> 0) after which a rejected sensor "
                          f"is accepted again; got {value!r} (false: never)",
                          where=where(node, key))
    return t


def _mapping(parent: YDict, key: str) -> YDict:
    value = parent.get(key)
    if value is None:
        y = YDict()
        y.source, y.path, y.line = parent.source, f"{parent.path}.{key}".lstrip("."), parent.line
        return y
    if not isinstance(value, dict):
        raise ConfigError(f"'{key}' must be a mapping (key: value), got {value!r}",
                          where=where(parent, key))
    return value  # type: ignore[return-value]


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
    node = tree
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = YDict()
            nxt.source, nxt.path = "--set", ".".join(parts[: i + 1])
            node[part] = nxt
            if isinstance(node, YDict):
                node.key_lines[part] = OVERRIDDEN
        elif not isinstance(nxt, dict):
            raise ConfigError(f"cannot set {key!r}: '{'.'.join(parts[: i + 1])}' is not a "
                              "mapping", where="--set")
        node = nxt
    node[parts[-1]] = value
    if isinstance(node, YDict):
        node.key_lines[parts[-1]] = OVERRIDDEN


def _merge_defaults(tree: YDict) -> YDict:
    for section, defaults in DEFAULTS.items():
        node = tree.get(section)
        if node is None:
            node = YDict()
            node.source, node.path = tree.source, section
            tree[section] = node
        if isinstance(node, dict):
            for k, v in defaults.items():
                if k not in node:
                    node[k] = copy.deepcopy(v)
    return tree


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = (),
                *, text: str | None = None) -> Config:
    """Load, override, default and validate a run configuration."""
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
    check_keys(tree, set(SECTIONS), "the configuration")
    tree = _merge_defaults(tree)
    return _validate(tree, str(path or "<config>"))


def _validate(tree: YDict, source: str) -> Config:
    if "model" not in tree:
        raise ConfigError("the configuration has no 'model' section", where=source,
                          hint="e.g. model: {name: attitude}; `fuse models` lists the names")
    model = _mapping(tree, "model")
    check_keys(model, _MODEL_KEYS, "model")
    if "name" not in model:
        raise ConfigError("model has no 'name'", where=where(model),
                          hint="`fuse models` lists the model names")
    params = _mapping(model, "params")

    cal = _mapping(tree, "calibration")
    check_keys(cal, _CAL_KEYS, "calibration")

    sensors_node = _mapping(tree, "sensors")
    sensors: dict[str, SensorConfig] = {}
    for name in sensors_node:
        s = _mapping(sensors_node, name)
        check_keys(s, _SENSOR_KEYS, f"sensors.{name}")
        role = _choice(s, "role", s.get("role", "measurement"), ROLES)
        sensors[str(name)] = SensorConfig(
            stream=str(s.get("stream", name)),
            role=role,
            model=None if s.get("model") is None else str(s["model"]),
            std=s.get("std"),
            noise=s.get("noise"),
            gate=_gate(s, "gate", s.get("gate")),
            gate_timeout=_timeout(s, "gate_timeout", s.get("gate_timeout")),
            params=dict(_mapping(s, "params")),
            where=where(sensors_node, name),
        )

    f = _mapping(tree, "filter")
    check_keys(f, _FILTER_KEYS, "filter")
    for sub, keys in (("ukf", _UKF_KEYS), ("pf", _PF_KEYS)):
        check_keys(_mapping(f, sub), keys, f"filter.{sub}")
    filt = FilterConfig(
        type=_choice(f, "type", f["type"], FILTER_TYPES),
        smoother=_choice(f, "smoother", "none" if f["smoother"] in (None, False)
                         else f["smoother"], SMOOTHERS),
        max_dt=float(_number(f, "max_dt", f["max_dt"], positive=True) or 1.0),
        attitude=_choice(f, "attitude", f["attitude"], ATTITUDE_FORMS),
        gate=_gate(f, "gate", f.get("gate")),
        init=dict(_mapping(f, "init")),
        ukf=dict(_mapping(f, "ukf")),
        pf=dict(_mapping(f, "pf")),
    )

    o = _mapping(tree, "output")
    check_keys(o, _OUTPUT_KEYS, "output")
    out = OutputConfig(
        rate=_number(o, "rate", o["rate"], positive=True, allow_none=True),
        frame=_choice(o, "frame", o["frame"], FRAMES),
        rerun=bool(o["rerun"]),
        rerun_rate=_number(o, "rerun_rate", o["rerun_rate"], positive=True, allow_none=True),
        tum=bool(o["tum"]),
        csv=bool(o["csv"]),
        covariance=_choice(o, "covariance", o["covariance"], ("diag", "full")),
    )
    inp = tree.get("input")
    if inp is not None and not isinstance(inp, dict):
        raise ConfigError("'input' must be a mapping", where=where(tree, "input"))
    return Config(source=source, input=inp, calibration=cal, model_name=str(model["name"]),
                  model_params=params, model_where=where(model, "name"), sensors=sensors,
                  filter=filt, output=out, tree=tree)


__all__ = ["Config", "FilterConfig", "OutputConfig", "SensorConfig", "YList", "apply_override",
           "load_config"]
