"""The config schema: every key known or refused (file:line, nearest name), every value checked,
and every key of ``fusecli.config.SCHEMA`` either has an effect on what the engine receives or
is refused — nothing silently ignored."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fusecli.config import SCHEMA, load_calibrate_config, load_config, load_input_mapping
from fusecli.engines import generic
from fusecli.engines.attitude import attitude_params
from fusecli.errors import FuseError
from fusecli.log import SensorLog, Stream

ATT = """\
model:
  name: attitude
sensors:
  gyr: {role: input}
  acc: {gate: 0.99}
  mag: {gate: 0.9999}
filter:
  type: ekf
  smoother: rts
"""
GEN = """\
model:
  name: kinematic
  params: {dim: 2, order: 2, noise: 1.0}
sensors:
  gnss: {model: gnss_position, std: 2.0, gate: 0.99, params: {dim: 2}}
filter:
  type: ekf
output:
  rerun: false
"""

VEH = GEN.replace("model:\n  name: kinematic\n  params: {dim: 2, order: 2, noise: 1.0}",
                  "model:\n  name: vehicle_ct")


def _log(n: int = 30) -> SensorLog:
    t = np.arange(n, dtype=np.int64) * 100_000_000
    rng = np.random.default_rng(0)
    log = SensorLog()
    log.add("gyr", Stream(t, rng.normal(0, 0.01, (n, 3)), ("x", "y", "z"), "rad/s", "body"))
    log.add("acc", Stream(t, np.tile([0, 0, 9.81], (n, 1)) + rng.normal(0, .1, (n, 3)),
                          ("x", "y", "z"), "m/s^2", "body"))
    log.add("mag", Stream(t, np.tile([20.0, 0, -40], (n, 1)), ("x", "y", "z"), "uT", "body"))
    log.add("gnss", Stream(t, np.column_stack([np.arange(n) * 1.0, np.arange(n) * 0.5]),
                           ("x", "y"), "m", "world"))
    return log


class CapturedError(Exception):
    """Raised by the stubbed filter runner with what the engine handed it."""

    def __init__(self, *args: Any) -> None:
        super().__init__("captured")
        self.args_ = args


def _engine_input(cfg: Any, monkeypatch: pytest.MonkeyPatch) -> Any:
    """What the engine passes on: AttitudeParams (+ smoother) or the generic runner's args."""
    log = _log()
    if cfg.model_name == "attitude":
        return attitude_params(cfg, log), cfg.filter.smoother, cfg.output
    import fusecli.filters.runner as runner

    def fake(work: SensorLog, motion: Any, bindings: Any, spec: Any, x0: Any, P0: Any,
             **_kw: Any) -> Any:
        bound = [(b.stream, b.role, b.columns, b.inputs, b.gate, b.gate_timeout,
                  None if b.sensor is None else (b.sensor.name, repr(b.sensor.params),
                                                 b.sensor.R.tolist()))
                 for b in bindings]
        raise CapturedError(motion.name, repr(motion.params), bound, repr(spec), x0.tolist(),
                       P0.tolist(), {k: (s.components, s.values.tolist())
                                     for k, s in work.items()})

    monkeypatch.setattr(runner, "run_filter", fake)
    with pytest.raises(CapturedError) as cap:
        generic.run_engine(cfg, log)
    return repr(cap.value.args_), cfg.output


def _check(base: str, overrides: list[str], monkeypatch: pytest.MonkeyPatch) -> Any:
    cfg = load_config("c.yaml", overrides, text=base)
    return _engine_input(cfg, monkeypatch)


# --------------------------------------------------------------------------- refusals

REFUSED = [
    # (base, overrides, message regex, where it must point)
    (GEN, ["filter.ukf.points=cubatur"], r"did you mean 'cubature'", "filter.ukf.points"),
    (GEN, ["sensors.gnss.noise=0.1"], r"'noise' is read only by the attitude", "gnss.noise"),
    (GEN, ["output.rate=.inf"], r"finite", "output.rate"),
    (GEN, ["output.rate=.nan"], r"finite", "output.rate"),
    (GEN, ["output.rerun=\"false\""], r"true or false.*without quotes", "output.rerun"),
    (GEN, ["output.tum=yes please"], r"true or false", "output.tum"),
    (GEN, ["model.params.noise=-1"], r"'noise' must be ≥ 0", "model.params.noise"),
    (GEN, ["model.params.noise=.nan"], r"finite", "model.params.noise"),
    (GEN, ["model.params.noise=abc"], r"must be a number", "model.params.noise"),
    (GEN, ["model.params.nois=1"], r"did you mean 'noise'", "model.params.nois"),
    (GEN, ["model.name=atitude"], r"did you mean 'attitude'\? valid models: attitude,",
     "model.name"),
    (GEN, ["model.name=curvature"], r"sensor model, not a motion model", "model.name"),
    (GEN, ["filter.ukf.alpha=0", "filter.type=ukf"], r"'alpha' must be ≥ 0.0001", "ukf.alpha"),
    (GEN, ["filter.ukf.alpha=0.5"], r"filter.ukf is set but filter.type is 'ekf'",
     "filter.ukf"),
    (GEN, ["filter.pf.particles=lots"], r"whole number", "filter.pf.particles"),
    (GEN, ["filter.pf.particles=1e9"], r"between 1 and 1000000", "filter.pf.particles"),
    (GEN, ["filter.pf.particles=10.5"], r"whole number", "filter.pf.particles"),
    (GEN, ["filter.pf.seed=-1"], r"between 0 and", "filter.pf.seed"),
    (GEN, ["filter.init.x0.px=abc"], r"must be a number", "filter.init.x0.px"),
    (GEN, ["filter.init.std.px=0"], r"must be > 0", "filter.init.std.px"),
    (GEN, ["filter.init.x0.pz=1"], r"state 'pz'", "filter.init.x0.pz"),
    (GEN, ["filter.gate=0.5"], r"every measurement sensor sets its own", "filter.gate"),
    (GEN, ["filter.gate=1.5"], r"in \(0, 1\)", "filter.gate"),
    (GEN, ["filter.max_dt=0"], r"must be > 0", "filter.max_dt"),
    (GEN, ["filter.memory_budget=1 GB"], r"filter.smoother is 'none'", "memory_budget"),
    (GEN, ["filter.smoother=rts", "filter.memory_budget=lots"], r"memory size",
     "filter.memory_budget"),
    (GEN, ["filter.smoother=rts", "filter.memory_budget=1000"], r"between 1 MiB",
     "filter.memory_budget"),
    (GEN, ["filter.smoother=rts", "filter.memory_budget=.inf"], r"whole number",
     "filter.memory_budget"),
    (ATT, ["filter.memory_budget=1 GB"], r"own smoother", "filter.memory_budget"),
    (GEN, ["filter.attitude=additive_virtual"], r"has none", "filter.attitude"),
    (GEN, ["sensors.gnss.std=-2"], r"must be > 0", "sensors.gnss.std"),
    (GEN, ["sensors.gnss.std=[]"], r"list of numbers", "sensors.gnss.std"),
    (GEN, ["sensors.gnss.gate=true"], r"probability", "sensors.gnss.gate"),
    (GEN, ["sensors.gnss.gate=null", "sensors.gnss.gate_timeout=3"],
     r"gate_timeout without a gate", "gnss.gate_timeout"),
    (GEN, ["sensors.gnss.params.ref_lat_deg=58"], r"not in latitude/longitude",
     "params.ref_lat_deg"),
    (GEN, ["sensors.gnss.model=gnss_positon"], r"did you mean 'gnss_position'",
     "sensors.gnss.model"),
    (GEN, ["sensors.gnss.params.dimm=2"], r"did you mean 'dim'", "params.dimm"),
    (GEN, ["sensors.gnss.params.dim=4"], r"valid choices: 2, 3", "params.dim"),
    (GEN, ["sensors.gnss.components=[y, q]"], r"no component 'q'", "gnss.components"),
    (GEN, ["sensors.gnss.components=[x]"], r"components lists 1", "gnss.components"),
    (GEN, ["sensors.gnss.colour=red"], r"unknown key 'colour'", "sensors.gnss.colour"),
    (VEH, ["sensors.gyr.model=yaw_rate_gyro"], r"say which.*components: \[z\]", "sensors.gyr"),
    (GEN, ["output.rerun_rate=10"], r"rerun is false", "output.rerun_rate"),
    (GEN, ["output.rerun_signals=full"], r"rerun is false", "output.rerun_signals"),
    (GEN, ["output.rerun=true", "output.rerun_signals=all"], r"display, full, off|one of",
     "output.rerun_signals"),
    (GEN, ["output.rerun=true", "output.rerun_rate=fast"], r"rate|number",
     "output.rerun_rate"),
    (GEN, ["output.covariance=full"], r"not written by any output", "output.covariance"),
    (GEN, ["output.mcap=false", "output.mcap_inputs=true"], r"output.mcap is false",
     "output.mcap_inputs"),
    (GEN, ["output.mcap_frame_id=my map"], r"frame id without spaces", "output.mcap_frame_id"),
    (GEN, ["output.mcap_rate=0"], r"> 0", "output.mcap_rate"),
    (GEN, ["calibration.auto=true", "calibration.file=c.yaml"], r"both file and auto",
     "calibration"),
    (GEN, ["calibration.gyr.ofset=[0,0,0]"], r"did you mean 'offset'", "calibration.gyr"),
    (ATT, ["filter.type=ukf"], r"error-state EKF; use model.name: quaternion", "filter.type"),
    (ATT, ["filter.type=pf", "filter.smoother=none"], r"error-state EKF", "filter.type"),
    (ATT, ["filter.max_dt=0.1"], r"filter.max_dt is not used", "filter.max_dt"),
    (ATT, ["filter.init.std.qw=1"], r"filter.init is not used", "filter"),
    (ATT, ["filter.attitude=additive_virtual"], r"multiplicative", "filter.attitude"),
    (ATT, ["sensors.acc.params.std=1"], r"params is not used", "acc.params.std"),
    (ATT, ["sensors.gyr.components=[z]"], r"components is not used", "gyr.components"),
    (ATT, ["sensors.acc.noise=1"], r"acc.noise is not used", "acc.noise"),
    (ATT, ["sensors.acc.model=gyroscope"], r"model 'gyroscope' is not used", "acc.model"),
    (ATT, ["sensors.gyr.std=0.1"], r"applies to measurements.*sensors.gyr.noise",
     "sensors.gyr.std"),
    (ATT, ["model.params.gyro_noise=-1"], r"must be > 0", "model.params.gyro_noise"),
    (ATT, ["model.params.acc_noise=.nan"], r"finite", "model.params.acc_noise"),
    (ATT, ["model.params.gyro_nois=1"], r"did you mean 'gyro_noise'", "gyro_nois"),
    (ATT, ["model.params.use_mag=\"false\""], r"true or false", "model.params.use_mag"),
    (ATT, ["model.params.acc_gate_alpha=1"], r"\[0, 1\)", "acc_gate_alpha"),
    (ATT, ["sensors.gyr.noise=[1, 2]"], r"one number", "gyr.noise"),
]


@pytest.mark.parametrize(("base", "overrides", "match", "at"), REFUSED,
                         ids=[" ".join(c[1]) for c in REFUSED])
def test_refused(base, overrides, match, at, monkeypatch):
    with pytest.raises(FuseError) as err:
        _check(base, overrides, monkeypatch)
    text = str(err.value)
    assert re.search(match, text), text
    assert at in text, text
    assert "\n" not in text


def test_errors_name_the_line_of_the_key():
    text = GEN.replace("noise: 1.0}", "noise: -1.0}")
    with pytest.raises(FuseError, match=r"c.yaml:3 \(model.params.noise\)"):
        load_config("c.yaml", text=text)
    with pytest.raises(FuseError, match=r"c.yaml:9 \(output.rerun\).*without quotes"):
        load_config("c.yaml", text=GEN.replace("rerun: false", 'rerun: "false"'))


def test_unknown_model_lists_attitude_not_curvature():
    with pytest.raises(FuseError) as err:
        load_config("c.yaml", ["model.name=atitude"], text=GEN)
    assert "'attitude'" in str(err.value) and "curvature" not in str(err.value)


# --------------------------------------------------------------------------- honoured keys


def test_top_level_components_pick_the_axis(monkeypatch):
    """A yaw-rate sensor with components: [z] reads the gyro z axis (was: x, silently)."""
    base = VEH
    args, _ = _check(base, ["sensors.gyr.model=yaw_rate_gyro", "sensors.gyr.components=[z]"],
                     monkeypatch)
    assert "('gyr', 'measurement', ('z',)" in args
    old, _ = _check(base, ["sensors.gyr.model=yaw_rate_gyro",
                           "sensors.gyr.params.components=[z]"], monkeypatch)
    assert old == args


def test_filter_gate_is_the_default_gate():
    cfg = load_config("c.yaml", ["filter.gate=0.9", "sensors.acc.gate=null"], text=ATT)
    assert cfg.sensors["acc"].gate == 0.9 and cfg.sensors["mag"].gate == 0.9999
    assert cfg.sensors["gyr"].gate is None


def test_gnss_reference_sets_the_enu_origin():
    from fusecli.engines.generic import _gnss_to_enu

    lat, lon = np.array([58.0, 58.0001]), np.array([15.0, 15.0001])
    s = Stream(np.array([0, 1], dtype=np.int64), np.column_stack([lat, lon]), ("lat", "lon"),
               "deg", "world")
    cfg = load_config("c.yaml", ["sensors.gnss.params.ref_lat_deg=58",
                                 "sensors.gnss.params.ref_lon_deg=14.99"], text=GEN)
    report: dict[str, Any] = {}
    enu = _gnss_to_enu(s, report, cfg.sensors["gnss"])
    assert report["enu_reference"]["lon_deg"] == 14.99
    assert 500 < enu.values[0, 0] < 700  # 0.01° of longitude at 58° N ≈ 590 m
    first = _gnss_to_enu(s, {}, load_config("c.yaml", text=GEN).sensors["gnss"])
    assert first.values[0, 0] == 0.0


def test_numbers_as_yaml_writes_them():
    cfg = load_config("c.yaml", ["model.params.noise=1e-3", "filter.pf.particles=1.0e3"],
                      text=GEN)
    assert cfg.model_params["noise"] == 1e-3 and cfg.filter.pf.particles == 1000


# --------------------------------------------------------------------------- the schema walk

#: one change per key of the run config: (overrides, base); the key must change what the
#: engine receives (or, for output/calibration/input keys, what their consumer receives) or be
#: refused. A new key in SCHEMA without an entry here fails test_walk_covers_every_key.
WALK: dict[str, tuple[list[str], str]] = {
    "calibration.file": (["calibration.file=missing.yaml"], GEN),
    "calibration.auto": (["calibration.auto=true"], GEN),
    "calibration.gyr": (["calibration.gyr.offset=[0.1, 0, 0]"], GEN),
    "calibration.acc": (["calibration.acc.offset=[0.1, 0, 0]"], GEN),
    "calibration.mag": (["calibration.mag.hard_iron=[1, 0, 0]"], GEN),
    "calibration.wheels": (["calibration.wheels.nominal_radius=0.3",
                            "calibration.wheels.radius.rl=0.31"], GEN),
    "model.name": (["model.name=ct_cartesian", "model.params={}"], GEN),
    "model.params": (["model.params.noise=5"], GEN),
    "sensors.<name>.role": (["sensors.gnss.role=input", "sensors.gnss.gate=null",
                             "sensors.gnss.std=null", "sensors.gnss.model=null",
                             "sensors.gnss.params={}"], GEN),
    "sensors.<name>.stream": (["sensors.gnss.stream=acc", "sensors.gnss.components=[x, y]"],
                              GEN),
    "sensors.<name>.model": (["sensors.gnss.model=accelerometer"], GEN),
    "sensors.<name>.std": (["sensors.gnss.std=5"], GEN),
    "sensors.<name>.noise": (["sensors.gyr.noise=0.01"], ATT),
    "sensors.<name>.gate": (["sensors.gnss.gate=0.5"], GEN),
    "sensors.<name>.gate_timeout": (["sensors.gnss.gate_timeout=1"], GEN),
    "sensors.<name>.components": (["sensors.gnss.components=[y, x]"], GEN),
    "sensors.<name>.params": (["sensors.gnss.params.dim=3"], GEN),
    "filter.type": (["filter.type=ukf"], GEN),
    "filter.smoother": (["filter.smoother=rts"], GEN),
    "filter.gate": (["filter.gate=0.5", "sensors.gnss.gate=null"], GEN),
    "filter.init": (["filter.init.x0.px=5"], GEN),
    "filter.max_dt": (["filter.max_dt=0.05"], GEN),
    "filter.attitude": (["filter.attitude=additive_projection"], GEN),
    "filter.ukf": (["filter.type=ukf", "filter.ukf.alpha=0.5"], GEN),
    "filter.pf": (["filter.type=pf", "filter.pf.particles=50"], GEN),
    "filter.memory_budget": (["filter.smoother=rts", "filter.memory_budget=64 MB"], GEN),
    "filter.init.x0": (["filter.init.x0.vx=3"], GEN),
    "filter.init.std": (["filter.init.std.vx=3"], GEN),
    "filter.ukf.alpha": (["filter.type=ukf", "filter.ukf.alpha=0.5"], GEN),
    "filter.ukf.beta": (["filter.type=ukf", "filter.ukf.beta=0"], GEN),
    "filter.ukf.kappa": (["filter.type=ukf", "filter.ukf.kappa=1"], GEN),
    "filter.ukf.points": (["filter.type=ukf", "filter.ukf.points=cubature"], GEN),
    "filter.pf.particles": (["filter.type=pf", "filter.pf.particles=50"], GEN),
    "filter.pf.resampling": (["filter.type=pf", "filter.pf.resampling=residual"], GEN),
    "filter.pf.ess_threshold": (["filter.type=pf", "filter.pf.ess_threshold=0.9"], GEN),
    "filter.pf.seed": (["filter.type=pf", "filter.pf.seed=3"], GEN),
    "output.rate": (["output.rate=5"], GEN),
    "output.frame": (["output.frame=NED"], GEN),
    "output.rerun": (["output.rerun=true"], GEN),
    "output.rerun_rate": (["output.rerun=true", "output.rerun_rate=5"], GEN),
    "output.tum": (["output.tum=false"], GEN),
    "output.csv": (["output.csv=false"], GEN),
    "output.covariance": (["output.covariance=full"], GEN),
    "output.mcap": (["output.mcap=false"], GEN),
    "output.mcap_rate": (["output.mcap_rate=5"], GEN),
    "output.mcap_inputs": (["output.mcap_inputs=true"], GEN),
    "output.mcap_frame_id": (["output.mcap_frame_id=odom"], GEN),
    "output.mcap_child_frame_id": (["output.mcap_child_frame_id=imu_link"], GEN),
    "output.plots": (["output.plots=true"], GEN),
    "output.rerun_signals": (["output.rerun=true", "output.rerun_signals=off"], GEN),
}
#: filter.ukf/pf options need their filter type: relative to that base, not to GEN
_BASE_OVERRIDES = {"filter.ukf.": ["filter.type=ukf"], "filter.pf.": ["filter.type=pf"],
                   "filter.ukf": ["filter.type=ukf"], "filter.pf": ["filter.type=pf"],
                   "filter.memory_budget": ["filter.smoother=rts"],
                   "output.rerun_rate": ["output.rerun=true"],
                   "output.rerun_signals": ["output.rerun=true"]}
_RUN_SECTIONS = ("calibration", "model", "sensors.<name>", "filter", "output")


def _run_keys() -> list[str]:
    return [f"{sec}.{k}" for sec in SCHEMA if sec.startswith(_RUN_SECTIONS)
            for k in SCHEMA[sec] if not sec.startswith("calibrate")]


def test_walk_covers_every_key():
    assert sorted(set(_run_keys()) - set(WALK)) == []


@pytest.mark.parametrize("key", sorted(WALK))
def test_every_key_has_an_effect_or_is_refused(key, monkeypatch, tmp_path_factory):
    overrides, base = WALK[key]
    pre = next((v for p, v in _BASE_OVERRIDES.items() if key.startswith(p)), [])
    if base is ATT and key == "sensors.<name>.noise":
        pre = []
    reference = _check(base, pre, monkeypatch)
    try:
        changed = _check(base, overrides, monkeypatch)
    except FuseError as err:
        assert "\n" not in str(err)
        return  # refused
    if key.startswith("calibration."):
        from fusecli.pipeline import load_calibration_for

        cfg = load_config("c.yaml", overrides, text=base)
        try:
            calib = load_calibration_for(cfg, _log(), None, lambda _m: None)
        except FuseError:
            return  # refused by the calibration reader
        assert calib is not None, key
        return
    if key.startswith("output.") and changed[0] == reference[0]:
        # not seen by the engine: it must change the files the run writes
        tmp = tmp_path_factory.mktemp("out")
        before = _written(load_config("c.yaml", pre, text=base), tmp / "ref")
        after = _written(load_config("c.yaml", overrides, text=base), tmp / "new")
        assert after != before, f"{key} changed neither the engine's input nor the files"
        return
    assert changed != reference, f"{key} changed nothing the engine receives"


def _result() -> Any:
    """A small planar RunResult (positions, a heading quaternion, std) to write out."""
    from fusecli.results import RunResult

    n = 40
    t = np.arange(n, dtype=np.int64) * 50_000_000
    x = np.column_stack([np.arange(n) * 1.0, np.arange(n) * 0.5, np.ones(n), np.full(n, .5)])
    yaw = np.full(n, np.arctan2(0.5, 1.0))
    q = np.column_stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)])
    pos = np.column_stack([x[:, :2], np.zeros(n)])
    return RunResult(t_ns=t, state_names=("px", "py", "vx", "vy"), x=x,
                     std=np.full((n, 4), 0.1), quaternion=q, position=pos,
                     report={"timings": {}})


def _written(cfg: Any, outdir: Path) -> dict[str, Any]:
    """What a run writes with ``cfg``: the files and their contents (report.json left out: it
    echoes every option, so it would differ for an option without effect; a recording by its
    size: it carries a fresh recording id)."""
    import json

    from fusecli.pipeline import write_outputs

    result = _result()
    result.raw = _log()
    write_outputs(result, cfg, outdir, rerun=True)
    files: dict[str, Any] = {}
    for f in sorted(outdir.iterdir()):
        if f.name == "manifest.json":
            files[f.name] = sorted(json.loads(f.read_text()).get("files", {}))
        elif f.name == "report.json":
            continue
        elif f.suffix in (".rrd", ".mcap"):
            files[f.name] = f.stat().st_size
        else:
            files[f.name] = f.read_bytes().replace(str(outdir).encode(), b"OUT")
    return files


# --------------------------------------------------------------------------- other schemas


@pytest.mark.parametrize(("text", "match"), [
    ("calibrate: {vehicle: {track: -1}}", r"calibrate.vehicle.track.*> 0"),
    ("calibrate: {standstil: {}}", r"did you mean 'standstill'"),
    ("calibrate: {standstill: {false_alarm: 1}}", r"false_alarm.*< 1"),
    ("calibrate: {noise: {sigma_gyr: [1, 2]}}", r"one value or 3"),
    ("calibrate: {allan_min_s: .inf}", r"finite"),
    ("model: {name: attitude}", r"unknown key 'model' in the calibrate config"),
    ("calibrate: {vehicle: {left: [a]}}", r"must be a name"),
])
def test_calibrate_config_refused(text, match, tmp_path):
    p = tmp_path / "cal.yaml"
    p.write_text(text)
    with pytest.raises(FuseError, match=match):
        load_calibrate_config(p)


def test_calibrate_config_options():
    cfg = load_calibrate_config(Path("configs/calibrate_car.yaml"))
    assert cfg.vehicle.track == 1.62 and cfg.options()["vehicle"]["left"] == "rl"


MAPPING = """\
input:
  format: csv
  time: {column: t_s, unit: s}
  streams:
    acc: {columns: [ax, ay, az], unit: g}
"""


@pytest.mark.parametrize(("change", "match"), [
    (("unit: g}", "unit: g, scale: x}"), r":5 \(input.streams.acc.scale\).*number"),
    (("unit: g}", "unit: g, scale: 0}"), r"erase"),
    (("  time:", "  skip_rows: x\n  time:"), r"skip_rows.*whole number"),
    (("  time:", "  skip_rows: -1\n  time:"), r"skip_rows.*between 0"),
    (("  time:", "  delimiter: ''\n  time:"), r"one character"),
    (("  time:", "  delimiter: ';;'\n  time:"), r"one character"),
    (("[ax, ay, az]", "[]"), r"'columns' is empty"),
    (("unit: g}", "unit: g, colums: [a]}"), r"did you mean 'columns'"),
    (("format: csv", "format: cvs"), r"did you mean 'csv'"),
    (("unit: g}", "unit: g, drop_repeats: 'no'}"), r"true or false"),
    (("unit: g}", "unit: g, radius: -1}"), r"> 0"),
    (("{column: t_s, unit: s}", "{column: t_s, unit: s, units: s}"), r"did you mean 'unit'"),
    (("  streams:\n    acc: {columns: [ax, ay, az], unit: g}\n", "  delimiter: ';'\n"),
     r"no 'streams'"),
    (("input:", "mcap: {}\ninput:"), r"unknown key 'mcap'"),
])
def test_mapping_refused(change, match, tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(MAPPING.replace(*change))
    with pytest.raises(FuseError, match=match):
        load_input_mapping(p)


def test_shipped_mappings_and_configs_pass():
    for p in sorted(Path("configs/inputs").glob("*.yaml")):
        assert load_input_mapping(p) is not None
    for p in sorted(Path("configs").glob("*.yaml")):
        if not p.name.startswith("calibrate_"):
            cfg = load_config(p)
            assert dataclasses.is_dataclass(cfg.filter)
