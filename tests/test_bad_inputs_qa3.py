"""Regression tests of the third QA sweep over bad inputs (issue 11): each failure mode found
is one parametrised mechanism — exit 2 with a message naming the file/key and the fix, never
exit 1, no silent wrong result, no partial output."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[1]
AHRS = str(REPO / "configs" / "ahrs.yaml")
IMU = str(REPO / "configs" / "imu.yaml")
PHONE_ROWS = (REPO / "sample_logs" / "phone.csv").read_text().splitlines()[:301]
HEADER = PHONE_ROWS[0]  # t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z,mag_x,mag_y,mag_z


def _write(tmp: Path, name: str, text: str | bytes) -> str:
    p = tmp / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(p)


def _phone(tmp: Path, header: str = HEADER, *, sub: tuple[str, str] | None = None,
           name: str = "log.csv") -> str:
    rows = PHONE_ROWS[1:]
    if sub is not None:
        rows = [r.replace(*sub) for r in rows]
    return _write(tmp, name, "\n".join([header, *rows]) + "\n")


def _mapping(tmp: Path, streams: str, time: str = "{column: t, unit: s}", extra: str = "") -> str:
    return _write(tmp, "map.yaml", f"input: {{format: csv, time: {time}, {extra}"
                                   f"streams: {{{streams}}}}}\n")


# --------------------------------------------------------------------------- unclear messages

def _case_unicode_digits(tmp):
    log = _phone(tmp)
    text = Path(log).read_text().splitlines()
    cells = text[5].split(",")
    cells[1] = "\uff11.\uff15"  # full-width '1.5': Python's float() reads it, pyarrow does not
    text[5] = ",".join(cells)
    Path(log).write_text("\n".join(text) + "\n")
    return ["inspect", log]


def _case_no_time(tmp):
    return ["inspect", _phone(tmp, HEADER.replace("t,", "", 1),
                              sub=None, name="no_t.csv")]


def _case_time_second(tmp):
    return ["inspect", _write(tmp, "t2.csv", "acc_x,t,acc_y\n1,0,2\n1,0.01,2\n1,0.02,2\n")]


def _case_index_with_header(tmp):
    return ["inspect", _phone(tmp), "-i",
            _mapping(tmp, "acc: {columns: [1, 2, 3]}", time="{column: 0, unit: s}")]


def _case_two_columns(tmp):
    return ["inspect", _phone(tmp), "-i", _mapping(tmp, "acc: {columns: [acc_x, acc_y]}")]


def _case_one_column(tmp):
    return ["inspect", _phone(tmp), "-i", _mapping(tmp, "gyr: {columns: gyr_z}")]


def _case_same_column(tmp):
    return ["inspect", _phone(tmp), "-i",
            _mapping(tmp, "acc: {columns: [acc_x, acc_x, acc_x]}")]


def _case_bad_axes_names(tmp):
    return ["inspect", _phone(tmp), "-i",
            _mapping(tmp, "acc: {columns: {a: acc_x, b: acc_y, c: acc_z}}")]


def _case_unicode_header_run(tmp):
    return ["run", IMU, _phone(tmp, HEADER.replace("acc_x", "\u00e1cc_x")), "-o",
            str(tmp / "o"), "--no-rerun", "-q"]


def _case_null_key(tmp):
    return ["run", _write(tmp, "c.yaml", "model: {name: attitude}\nsensors: {~: {role: input}, "
                                         "acc: {}}\n"), "--print-config"]


def _case_bool_key(tmp):
    return ["run", _write(tmp, "c.yaml", "model: {name: attitude}\nsensors:\n  on: {}\n"),
            "--print-config"]


def _case_evaluate_binary(tmp):
    est = _write(tmp, "est.csv", "t,qw,qx,qy,qz\n0,1,0,0,0\n1,1,0,0,0\n")
    return ["evaluate", est, _write(tmp, "junk.bin", bytes(range(256)) * 40)]


def _case_evaluate_binary_stdin(tmp):
    est = _write(tmp, "est.csv", "t,qw,qx,qy,qz\n0,1,0,0,0\n1,1,0,0,0\n")
    return ["evaluate", "-", est]


UNCLEAR = [
    ("unicode digits", _case_unicode_digits, r"log\.csv:6: column 'acc_x'.*non-ASCII"),
    ("no time column", _case_no_time, r"no time column.*'acc_x'.*'t_ns'"),
    ("time column not first", _case_time_second, r"'t' must be the first column"),
    ("index with header", _case_index_with_header, r"not by index \('0'\).*header: null"),
    ("two acc columns", _case_two_columns,
     r"map\.yaml:1 \(input\.streams\.acc\.columns\).*3-axis.*2 entries.*\{x: acc_x, y: acc_y\}"),
    ("one gyr column", _case_one_column, r"3-axis.*one column \(gyr_z\).*\{z: gyr_z\}"),
    ("same column thrice", _case_same_column, r"reads column 'acc_x' for components x, y, z"),
    ("axes not x y z", _case_bad_axes_names, r"components \['a', 'b', 'c'\] are not axes"),
    ("unicode header", _case_unicode_header_run,
     r"sensor 'acc' needs a 3-axis stream.*components y, z.*also has a stream '\u00e1cc'"),
    ("null sensor key", _case_null_key, r"c\.yaml:2: key '~' in sensors reads as null"),
    ("yes/on key", _case_bool_key, r"c\.yaml:3: key 'on' in sensors reads as true.*quote"),
    ("evaluate binary truth", _case_evaluate_binary, r"junk\.bin: binary data, not a text"),
    ("evaluate binary stdin", _case_evaluate_binary_stdin, r"<stdin>: binary data"),
]


@pytest.mark.parametrize(("name", "make", "match"), UNCLEAR, ids=[c[0] for c in UNCLEAR])
def test_message_names_the_problem(name, make, match, tmp_path):
    args = make(tmp_path)
    r = run_cli(args, stdin=bytes(range(256)) * 40 if "-" in args else b"")
    assert r.code == 2, (name, r.code, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) < 700, r.err  # one bounded line
    assert re.search(match, lines[0]), lines[0]
    assert "\\x" not in lines[0] or "binary" in lines[0]


def test_utf16_yaml_is_decoded(tmp_path):
    text = (REPO / "configs" / "ahrs.yaml").read_text()
    for codec, bom in (("utf-16-le", b"\xff\xfe"), ("utf-16-be", b""), ("utf-16-le", b"")):
        cfg = _write(tmp_path, "c.yaml", bom + text.encode(codec))
        r = run_cli(["run", cfg, "--print-config"])
        assert r.code == 0, (codec, r.err)
        assert "attitude" in r.out


def test_blank_padded_cells_are_empty(tmp_path):
    # "1, 2, , " exported with a blank after each comma: the blank cells are "no sample"
    rows = ["t, acc_x, acc_y, acc_z, mag_x"]
    rows += [f"{i * 0.01:.2f}, 0.1, 0.2, 9.8, " + (" " if i % 2 else "30") for i in range(50)]
    r = run_cli(["inspect", _write(tmp_path, "pad.csv", "\n".join(rows) + "\n"), "--json"])
    assert r.code == 0, r.err
    streams = {s["name"] if "name" in s else s["stream"]: s for s in json.loads(r.out)["streams"]} \
        if isinstance(json.loads(r.out)["streams"], list) else json.loads(r.out)["streams"]
    assert streams["acc"]["samples"] == 50 and streams["mag"]["samples"] == 25


# --------------------------------------------------------------------------- wrong results

def _traj(path: Path, t: np.ndarray, q: np.ndarray, frame: str | None = None) -> str:
    rows = np.column_stack([t, q])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("t,qw,qx,qy,qz\n" + "\n".join(",".join(f"{v:.12g}" for v in r)
                                                  for r in rows) + "\n")
    if frame is not None:
        (path.parent / "report.json").write_text(json.dumps({"frame": frame}))
    return str(path)


def test_evaluate_converts_a_ned_trajectory_to_the_enu_truth(tmp_path):
    from scipy.spatial.transform import Rotation

    from fusecli.cli.evaluate_cmd import NED_ENU

    t = np.arange(50) * 0.1
    rot = Rotation.from_euler("xyz", np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(t), t]))
    q_enu = rot.as_quat()[:, [3, 0, 1, 2]]
    q_ned = (Rotation.from_matrix(NED_ENU) * rot).as_quat()[:, [3, 0, 1, 2]]
    truth = _traj(tmp_path / "truth.csv", t, q_enu)
    ned = _traj(tmp_path / "ned" / "trajectory.csv", t, q_ned, frame="NED")
    r = run_cli(["evaluate", ned, truth, "--json"])
    assert r.code == 0, r.err
    assert "trajectory is in NED" in r.err and "turned into ENU" in r.err
    assert json.loads(r.out)["attitude_total_deg"] < 1e-6
    # the same file without its report.json: not converted, but the 180° tilt is flagged
    plain = _traj(tmp_path / "plain" / "trajectory.csv", t, q_ned)
    r = run_cli(["evaluate", plain, truth, "--json"])
    assert r.code == 0 and json.loads(r.out)["attitude_inclination_deg"] > 170
    assert "world frames likely differ" in r.err and "no frame" in r.err
    # --truth-frame NED: the truth is NED too, nothing converted (and nothing to flag)
    r = run_cli(["evaluate", ned, _traj(tmp_path / "t2" / "truth.csv", t, q_ned), "--json",
                 "--truth-frame", "ned"])
    assert r.code == 0 and json.loads(r.out)["attitude_total_deg"] < 1e-6, r.err
    assert "turned" not in r.err and "differ" not in r.err


@pytest.mark.parametrize("size", [0, 10, (1 << 16) - 1, 1 << 16, (1 << 16) + 7, 300_000])
def test_read_stdin_keeps_every_byte(size):
    import io

    from fusecli.io.sniff import read_stdin

    body = (HEADER + "\n" + "\n".join(PHONE_ROWS[1:]) * 40).encode()[:size]
    src = read_stdin(io.BytesIO(b"\xef\xbb\xbf" + body))  # a BOM is dropped, nothing else
    assert src.data == body and src.name == "<stdin>"
    assert src.head == body[: len(src.head)] and len(src.head) >= min(size, (1 << 16) - 3)


def test_walk_blocks_do_not_change_the_walk(monkeypatch):
    # the walk simulator computes rotations in blocks (so Ctrl-C acts promptly): the block
    # edges, where a body rate needs the previous block's last attitude, must not show
    from fusecli.simulate import walk

    whole = walk.simulate_walk(6, 1, rate=100)
    monkeypatch.setattr(walk, "BLOCK", 7)
    pieces = walk.simulate_walk(6, 1, rate=100)
    for a, b in ((whole.gyr, pieces.gyr), (whole.acc, pieces.acc), (whole.q, pieces.q)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- fuzzing (issue 11)
# any YAML document as a calibrate config, a calibration document, or (through the CLI) a run
# config: accepted or refused with a FuseError / exit 2 — never another exception, exit 1 or a
# hang. The library-level fuzzing of run configs and mappings is in test_yaml_and_evaluate.py.

import contextlib  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from fusecli.errors import FuseError  # noqa: E402

_N = int(os.environ.get("FUSE_FUZZ_EXAMPLES", "25"))
_fuzz = settings(max_examples=_N, deadline=None, suppress_health_check=list(HealthCheck))
_WORDS = ["gyr", "acc", "mag", "wheels", "offset", "sensitivity", "misalignment", "hard_iron",
          "soft_iron", "noise_std", "offset_std", "bias_track", "t_s", "radius", "nominal_radius",
          "field_magnitude", "fuse_calibration", "calibrate", "standstill", "vehicle", "noise",
          "track", "left", "right", "window_s", "false_alarm", "sigma_gyr", "allan_min_s",
          "model", "name", "attitude", "sensors", "filter", "output", "gate", "std", "rate",
          "smoother", "rts", "none", "frame", "NED", "rl", "rr", "x", "z"]
_num = st.one_of(st.integers(-3, 10**12), st.floats(allow_nan=True, allow_infinity=True))
_scalar = st.one_of(st.none(), st.booleans(), _num, st.sampled_from(_WORDS),
                    st.text(max_size=5))
_doc = st.recursive(_scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.lists(_num, min_size=3, max_size=3),
    st.lists(st.lists(_num, min_size=3, max_size=3), min_size=3, max_size=3),
    st.dictionaries(st.sampled_from(_WORDS), inner, max_size=5)), max_leaves=20)
_CALIBRATION = st.fixed_dictionaries(
    {"fuse_calibration": st.one_of(st.just(1), _scalar)},
    optional={s: st.one_of(_doc, st.fixed_dictionaries(
        {}, optional={k: _doc for k in ("offset", "sensitivity", "misalignment", "hard_iron",
                                        "soft_iron", "noise_std", "bias_track", "radius")}))
              for s in ("gyr", "acc", "mag", "wheels")})


def _dump(doc) -> str:
    import yaml

    return yaml.safe_dump(doc, sort_keys=False)


@_fuzz
@given(st.one_of(_CALIBRATION, _doc))
def test_any_calibration_document_is_read_or_refused(doc):
    import io

    from fusecli.calibration.result import load_calibration

    t0 = time.perf_counter()
    with contextlib.suppress(FuseError):
        load_calibration(io.StringIO(_dump(doc)))
    assert time.perf_counter() - t0 < 3.0


@_fuzz
@given(st.one_of(st.fixed_dictionaries({"calibrate": _doc}), _doc))
def test_any_calibrate_config_is_read_or_refused(tmp_path_factory, doc):
    from fusecli.config import load_calibrate_config

    p = tmp_path_factory.mktemp("cal") / "cal.yaml"
    p.write_text(_dump(doc))
    t0 = time.perf_counter()
    with contextlib.suppress(FuseError):
        load_calibrate_config(p)
    assert time.perf_counter() - t0 < 3.0


_small = st.one_of(_scalar, st.floats(0.001, 10), st.sampled_from([0.9, 0.99, 1, 5, "rts"]))
_RUN_DOC = st.fixed_dictionaries(
    {"model": st.fixed_dictionaries({"name": st.just("attitude")},
                                    optional={"params": _doc}),
     "sensors": st.one_of(st.fixed_dictionaries(
         {"gyr": st.just({"role": "input"}),
          "acc": st.dictionaries(st.sampled_from(["gate", "std", "gate_timeout", "stream"]),
                                 _small, max_size=2)},
         optional={"mag": st.dictionaries(st.sampled_from(["gate", "std", "stream"]), _small,
                                          max_size=2)}), _doc)},
    optional={"filter": st.one_of(st.dictionaries(
        st.sampled_from(["smoother", "type", "gate"]),
        st.sampled_from(["rts", "none", "ekf", "ukf", 0.5, None]), max_size=2), _doc),
              "output": st.one_of(st.dictionaries(
                  st.sampled_from(["rate", "frame", "tum", "csv"]),
                  st.one_of(_small, st.sampled_from(["NED", "ENU", True, False])),
                  max_size=2), _doc)})


def _exit_0_or_2(r) -> None:
    assert r.code in (0, 2), (r.code, r.err[-2000:])
    if r.code == 2:
        last = r.err.strip().splitlines()[-1]
        assert last.startswith("fuse: ") and "Traceback" not in r.err, r.err
        assert len(last) <= 2100


@settings(max_examples=max(_N // 4, 5), deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(_RUN_DOC, _doc), st.binary(max_size=40))
def test_any_config_through_the_cli_exits_0_or_2(tmp_path_factory, doc, junk):
    d = tmp_path_factory.mktemp("cli")
    cfg = d / "c.yaml"
    cfg.write_bytes(_dump(doc).encode() + (junk if junk[:1] == b"#" else b""))
    t0 = time.perf_counter()
    _exit_0_or_2(run_cli(["run", str(cfg), "--print-config"]))
    _exit_0_or_2(run_cli(["calibrate", _phone(d), "--config", str(cfg), "-o", "-"]))
    assert time.perf_counter() - t0 < 60.0  # no hang (room for a cold numba cache in CI)


@pytest.fixture(scope="module")
def warm_attitude(tmp_path_factory) -> None:
    """One attitude run first, so that the timing below never includes numba compiling the
    attitude kernel (~30 s on a cold cache, as in CI from a fresh clone)."""
    d = tmp_path_factory.mktemp("warm")
    r = run_cli(["run", str(Path(__file__).resolve().parents[1] / "configs" / "ahrs.yaml"),
                 _phone(d), "-o", str(d / "o"), "--no-rerun", "-q"])
    assert r.code == 0, r.err


#: a handful of full runs (the attitude kernel is compiled once, cached on disk)
@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(_RUN_DOC)
def test_fuzzed_attitude_runs_exit_0_or_2_and_write_all_or_nothing(tmp_path_factory,
                                                                    warm_attitude, doc):
    d = tmp_path_factory.mktemp("run")
    cfg = d / "c.yaml"
    cfg.write_text(_dump(doc))
    out = d / "o"
    t0 = time.perf_counter()
    r = run_cli(["run", str(cfg), _phone(d), "-o", str(out), "--no-rerun", "-q"])
    _exit_0_or_2(r)
    assert time.perf_counter() - t0 < 60.0  # no hang (a warm run takes ~2 s)
    files = {p.name for p in out.iterdir()} if out.exists() else set()
    assert not any(n.endswith((".part", ".old", ".tmp")) for n in files), files
    if r.code == 2:
        assert files == set(), files  # a refused run writes nothing
    else:
        assert {"report.json", "manifest.json"} <= files


# --------------------------------------------------------------------------- sweep 3 findings
# exit 1 (internal error) for user errors: absurd parameters overflowing or dividing by zero

EXIT1 = [
    # (config text, log, overrides, message)
    ("model: {name: attitude, params: {gyro_noise: 1e300}}\nsensors: {gyr: {role: input}, "
     "acc: {}}\n", "phone", [], r"c\.yaml:1 \(model\.params\.gyro_noise\).*beyond any physical"),
    ("model: {name: attitude}\nsensors: {gyr: {role: input}, acc: {std: 1e300}}\n", "phone", [],
     r"\(sensors\.acc\.std\): 'std' = 1e\+300 is beyond any physical"),
    ("model: {name: kinematic, params: {dim: 2, order: 2}}\nsensors: {gnss: {model: "
     "gnss_position, std: 1e-300, params: {dim: 2}}}\n", "target", [],
     r"c\.yaml:2 \(sensors\.gnss\.std\): 'std' = 1e-300 is beyond"),
    ("model: {name: kinematic, params: {dim: 2, order: 2}}\nsensors: {gnss: {model: "
     "gnss_position, std: 1, params: {dim: 2}}}\nfilter: {init: {std: {px: 1e300}}}\n",
     "target", [], r"\(filter\.init\.std\.px\): 'px' = 1e\+300 is beyond"),
    ("model: {name: kinematic, params: {dim: 2, order: 2, noise: 1e300}}\nsensors: {gnss: "
     "{model: gnss_position, std: 1, params: {dim: 2}}}\n", "target", [],
     r"\(model\.params\.noise\): 'noise' = 1e\+300 is beyond"),
    ("model: {name: kinematic, params: {dim: 2, order: 2}}\nsensors: {gnss: {model: "
     "gnss_position, std: 1, params: {dim: 2}}}\nfilter: {type: ukf, ukf: {alpha: 1e-9}}\n",
     "target", [], r"filter\.ukf\.alpha\): 'alpha' must be ≥ 0\.0001"),
    ("model: {name: kinematic, params: {dim: 2, order: 2}}\nsensors: {gnss: {model: "
     "gnss_position, std: 1, params: {dim: 2}}}\nfilter: {type: ukf, ukf: {kappa: -4}}\n",
     "target", [], r"kappa = -4 give the sigma points no spread.*4 error states"),
]


def _target(tmp: Path) -> str:
    rows = (REPO / "sample_logs" / "target.csv").read_text().splitlines()[:60]
    return _write(tmp, "target.csv", "\n".join(rows) + "\n")


@pytest.mark.parametrize(("text", "log", "extra", "match"), EXIT1,
                         ids=["gyro_noise 1e300", "acc std 1e300", "gnss std 1e-300 (exit 3)",
                              "init std 1e300 (exit 3)", "model noise 1e300", "ukf alpha 1e-9",
                              "ukf kappa -n"])
def test_absurd_parameters_exit_2_not_1(text, log, extra, match, tmp_path):
    cfg = _write(tmp_path, "c.yaml", text)
    data = _phone(tmp_path) if log == "phone" else _target(tmp_path)
    r = run_cli(["run", cfg, data, "-o", str(tmp_path / "o"), "-q", "--no-rerun", *extra])
    assert r.code == 2, r.err
    assert re.search(match, r.err.strip().splitlines()[-1]), r.err
    assert not (tmp_path / "o").exists()


# silent wrong results: a sensor reading another sensor's stream, a unit off by g, a time
# column that lost its precision, latitudes that are not degrees, the time column as a value

def _log_scaled(tmp, cols, factor):
    rows = []
    for r in PHONE_ROWS[1:]:
        c = r.split(",")
        for i in cols:
            if c[i]:
                c[i] = repr(float(c[i]) * factor)
        rows.append(",".join(c))
    return _write(tmp, "scaled.csv", "\n".join([HEADER, *rows]) + "\n")


def _float32_time(tmp):
    rows = [f"{1.7e9 + float(r.split(',')[0]):.7g}," + r.split(",", 1)[1] for r in PHONE_ROWS[1:]]
    return _write(tmp, "f32.csv", "\n".join([HEADER, *rows]) + "\n")


SILENT = [
    ("acc reads the gyro", lambda tmp: (["--set", "sensors.acc.stream=gyr"], _phone(tmp)),
     r"sensor 'acc' reads stream 'gyr', whose unit is 'rad/s', not 'm/s\^2'"),
    ("mag reads the accelerometer", lambda tmp: (["--set", "sensors.mag.stream=acc"],
                                                 _phone(tmp)),
     r"sensor 'mag' reads stream 'acc'.*'m/s\^2', not 'uT'"),
    ("acc in g", lambda tmp: ([], _log_scaled(tmp, [1, 2, 3], 1 / 9.81)),
     r"median norm is (1|0.999) m/s², far from gravity.*looks like g.*unit: g"),
    ("acc in mg", lambda tmp: ([], _log_scaled(tmp, [1, 2, 3], 1000 / 9.81)),
     r"looks like mg"),
    ("float32 time", lambda tmp: ([], _float32_time(tmp)),
     r"only 1 distinct stamps in 300 rows.*significant digits"),
]


@pytest.mark.parametrize(("name", "make", "match"), SILENT, ids=[c[0] for c in SILENT])
def test_silent_wrong_results_are_refused(name, make, match, tmp_path):
    extra, log = make(tmp_path)
    r = run_cli(["run", AHRS, log, "-o", str(tmp_path / "o"), "-q", "--no-rerun", *extra])
    assert r.code == 2, (name, r.err)
    assert re.search(match, r.err.strip().splitlines()[-1]), r.err
    assert not (tmp_path / "o").exists()


def test_gyro_in_deg_per_s_warns(tmp_path):
    r = run_cli(["run", AHRS, _log_scaled(tmp_path, [4, 5, 6], 57.2958), "-o",
                 str(tmp_path / "o"), "-q", "--no-rerun"])
    assert r.code == 0 and "looks like deg/s (set unit: deg/s)" in r.err, r.err


READER_REFUSED = [
    ("latitude beyond 90", "t,gnss_lat,gnss_lon\n0,58,15\n1,95,15\n2,58,15\n", None,
     r"x\.csv:3: stream 'gnss': lat 95° in column 'gnss_lat' is outside ±90°"),
    ("longitude beyond 360", "t,gnss_lat,gnss_lon\n0,58,15\n1,58,1500\n", None,
     r"lon 1500° .* outside ±360°"),
    ("time column as a value", "t,ax,ay\n0,1,2\n0.01,1,2\n",
     "acc: {columns: [t, ax, ay]}", r"reads the time column 't' as a value"),
    ("wheels as a list", "t,w1,w2\n0,1,2\n0.01,1,2\n", "wheels: {columns: [w1, w2]}",
     r"'wheels' needs each column's wheel name.*\{rl: w1, rr: w2\}"),
    ("mapping from stdin", "t,ax\n0,1\n", "-", r"'-' \(standard input\) is not read"),
]


@pytest.mark.parametrize(("name", "text", "streams", "match"), READER_REFUSED,
                         ids=[c[0] for c in READER_REFUSED])
def test_reader_refuses(name, text, streams, match, tmp_path):
    log = _write(tmp_path, "x.csv", text)
    args = ["inspect", log]
    if streams == "-":
        args += ["-i", "-"]
    elif streams:
        args += ["-i", _mapping(tmp_path, streams)]
    r = run_cli(args)
    assert r.code == 2, (name, r.err)
    assert re.search(match, r.err.strip().splitlines()[-1]), r.err


def _rows(sep: str, eol: str = "\n") -> str:
    lines = [HEADER, *[r.replace(",,,", ",nan,nan,nan") for r in PHONE_ROWS[1:]]]
    return eol.join(ln.replace(",", sep) for ln in lines) + eol


LAYOUTS = [
    ("aligned with runs of blanks", _rows("   ")),
    ("leading blanks", "".join("  " + ln + "\n" for ln in _rows(" ").splitlines())),
    ("classic Mac line ends (CR)", _rows(",", "\r")),
    ("header wider than 64 KiB", "\n".join(
        [HEADER + "".join(f",extra_{i}" for i in range(9000)),
         *[r + ",0" * 9000 for r in PHONE_ROWS[1:40]]]) + "\n"),
]


@pytest.mark.parametrize(("name", "text"), LAYOUTS, ids=[c[0] for c in LAYOUTS])
def test_awkward_layouts_are_read_whole(name, text, tmp_path):
    r = run_cli(["inspect", _write(tmp_path, "x.csv", text), "--json"])
    assert r.code == 0, (name, r.err)
    streams = json.loads(r.out)["streams"]
    n_acc = sum(1 for row in PHONE_ROWS[1:40 if "64 KiB" in name else None]
                if row.split(",")[1])
    assert streams["acc"]["samples"] == n_acc, streams["acc"]
    assert "extra" not in streams or "64 KiB" in name


CALIBRATION_REFUSED = [
    ("unknown section", "fuse_calibration: 1\nbaro: {offset: 1}\n",
     r"c\.yaml:2 \(baro\): unknown key 'baro' in the calibration file"),
    ("version as a string", "fuse_calibration: '1'\n",
     r"must be the number 1, not the string '1'"),
    ("offset 1e300", "fuse_calibration: 1\ngyr: {offset: [1e300, 0, 0]}\n",
     r"c\.yaml:2 \(gyr\.offset\): 'offset' holds 1e\+300, beyond any sensor"),
    ("a folder", None, r"is a folder, not a calibration file"),
    ("bias track out of order", "fuse_calibration: 1\ngyr:\n  bias_track:\n    t_s: [3, 1, 2]\n"
     "    offset: [[0, 0, 0], [0, 0, 0], [0, 0, 0]]\n", r"c\.yaml:4 .*t_s must increase"),
]


@pytest.mark.parametrize(("name", "text", "match"), CALIBRATION_REFUSED,
                         ids=[c[0] for c in CALIBRATION_REFUSED])
def test_calibration_refused(name, text, match, tmp_path):
    cal = _write(tmp_path, "c.yaml", text) if text is not None else str(tmp_path)
    r = run_cli(["run", AHRS, _phone(tmp_path), "-c", cal, "-o", str(tmp_path / "o"), "-q",
                 "--no-rerun"])
    assert r.code == 2, r.err
    assert re.search(match, r.err.strip().splitlines()[-1]), r.err


def test_huge_yaml_is_refused_quickly(tmp_path):
    # 600 000 values: composed in pure Python this took 55 s before being refused
    n = 100_001
    text = ("fuse_calibration: 1\ngyr:\n  bias_track:\n    t_s: ["
            + ",".join(["1"] * n) + "]\n    offset: [" + ",".join(["[0,0,0]"] * n) + "]\n")
    t0 = time.perf_counter()
    r = run_cli(["run", AHRS, _phone(tmp_path), "-c", _write(tmp_path, "c.yaml", text), "-o",
                 str(tmp_path / "o"), "-q"])
    assert r.code == 2 and "more than 100000 values" in r.err, r.err
    assert time.perf_counter() - t0 < 20.0  # refused while parsing (was 55 s: no hang)


def test_evaluate_truth_gaps_tum_with_commas_and_sparse_truth(tmp_path):
    t = np.arange(200) * 0.01
    yaw = 0.5 * np.sin(t * 3)
    q = np.column_stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)])
    est = _traj(tmp_path / "e" / "trajectory.csv", t, q)
    qg = q.copy()
    qg[50:150] = np.nan  # a 1 s dropout of the truth
    qg[50:150, 0] = np.nan
    gap = _traj(tmp_path / "gap.csv", t, np.where(np.isnan(qg), np.nan, q))
    r = run_cli(["evaluate", est, gap, "--json"])
    assert r.code == 0, r.err
    assert json.loads(r.out)["attitude_samples"] == 100  # the dropout is not interpolated
    sparse = _traj(tmp_path / "sparse.csv", t[::50], q[::50])
    r = run_cli(["evaluate", est, sparse])
    assert r.code == 0 and "one orientation every 0.5 s" in r.err, r.err
    tum = tmp_path / "c.tum"
    tum.write_text("\n".join(f"{a},0,0,0,0,0,{q[i, 3]},{q[i, 0]}" for i, a in enumerate(t)))
    r = run_cli(["evaluate", str(tum), est, "--json"])  # TUM rows with commas
    assert r.code == 0, r.err
    assert json.loads(r.out)["attitude_heading_deg"] < 1e-4
    csv_named_tum = tmp_path / "t.tum"
    csv_named_tum.write_text(Path(est).read_text())
    r = run_cli(["evaluate", str(csv_named_tum), est, "--json"])  # a CSV under a .tum name
    assert r.code == 0 and json.loads(r.out)["attitude_total_deg"] < 1e-6, r.err


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_a_swallowed_sigterm_still_stops_the_commit(command, tmp_path, monkeypatch):
    # Python drops an exception a signal handler raises while a finaliser runs; the handler
    # also records the signal, and no output is committed after it (seen once: a calibrate
    # that got SIGTERM wrote its file and exited 0)
    import signal

    from fusecli.errors import TERMINATION_SIGNALS

    if command == "simulate":
        from fusecli.cli import simulate_cmd

        real = simulate_cmd.write_canonical_csv

        def write(log, fh):
            TERMINATION_SIGNALS.append(signal.SIGTERM)  # as the handler does, then swallowed
            real(log, fh)

        monkeypatch.setattr(simulate_cmd, "write_canonical_csv", write)
        args = ["simulate", "target", "-o", str(tmp_path / "s.csv"), "--duration", "1.5"]
    else:
        import fusecli.io.trajectory as trajectory

        real_csv = trajectory.write_trajectory_csv

        def write_csv(*a, **k):
            TERMINATION_SIGNALS.append(signal.SIGTERM)
            return real_csv(*a, **k)

        monkeypatch.setattr("fusecli.pipeline.write_trajectory_csv", write_csv)
        args = ["run", AHRS, _phone(tmp_path), "-o", str(tmp_path / "o"), "-q", "--no-rerun"]
    r = run_cli(args)
    assert r.code == 128 + signal.SIGTERM, r.err
    assert "terminated (SIGTERM)" in r.err
    left = sorted(p.name for p in tmp_path.rglob("*") if p.is_file() and p.name != "log.csv")
    assert left == [], left
    if command == "run":  # the next command in the same process starts afresh
        r = run_cli(["simulate", "target", "-o", str(tmp_path / "s.csv"), "--duration", "1.5"])
        assert r.code == 0, r.err


def test_evaluate_flags_a_truth_of_another_recording(tmp_path):
    # a phone trajectory scored against a walk's truth: exit 0 with 127° and no hint before
    t = np.arange(100) * 0.05
    est = _traj(tmp_path / "e" / "trajectory.csv", t, np.tile([1.0, 0, 0, 0], (100, 1)))
    roll = np.pi / 2 + 0.3 * np.sin(t)  # lying on its side, the estimate is level
    other = np.column_stack([np.cos(roll / 2), np.sin(roll / 2), 0 * t, 0 * t])
    r = run_cli(["evaluate", est, _traj(tmp_path / "walk.csv", t, other)])
    assert r.code == 0 and "are the trajectory and the truth of the same recording" in r.err
    r = run_cli(["evaluate", est, est])
    assert r.code == 0 and "warning" not in r.err, r.err


def test_pf_with_rts_names_the_line(tmp_path):
    cfg = _write(tmp_path, "c.yaml", "model: {name: kinematic, params: {dim: 2, order: 2}}\n"
                 "sensors: {gnss: {model: gnss_position, std: 1, params: {dim: 2}}}\n"
                 "filter:\n  type: pf\n  smoother: rts\n")
    r = run_cli(["run", cfg, "--print-config"])
    assert r.code == 2 and re.search(r"c\.yaml:5 \(filter\.smoother\): the RTS smoother needs "
                                     r"an ekf or ukf filter, not pf", r.err), r.err


def test_sfapp_log_with_comment_lines_is_read(tmp_path):
    lines = [f"{1000 + 10 * i} ACC 0.1 0.2 9.8\n{1000 + 10 * i} GYR 0.01 0.02 0.03"
             for i in range(30)]
    log = _write(tmp_path, "s.txt", "# exported by hand\n% another note\n" + "\n".join(lines))
    r = run_cli(["inspect", log, "--json"])
    assert r.code == 0, r.err
    streams = json.loads(r.out)["streams"]
    assert streams["acc"]["samples"] == 30 and streams["gyr"]["samples"] == 30


def test_target_blocks_do_not_change_the_track(monkeypatch):
    # the target simulator integrates its 100 Hz truth in blocks (bounded memory, prompt
    # Ctrl-C): heading and position carry across the block edges
    from fusecli.simulate import target

    whole = target.simulate_target(200.0, 3, rate=10.0)
    monkeypatch.setattr(target, "_BLOCK", 997)
    pieces = target.simulate_target(200.0, 3, rate=10.0)
    assert np.array_equal(whole.t_ns, pieces.t_ns)
    np.testing.assert_allclose(pieces.truth, whole.truth, rtol=0, atol=1e-8)
    np.testing.assert_allclose(pieces.measured, whole.measured, rtol=0, atol=1e-8)
