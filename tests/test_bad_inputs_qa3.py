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

_N = int(os.environ.get("FUSE_FUZZ_EXAMPLES", "40"))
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
    assert time.perf_counter() - t0 < 20.0


#: a handful of full runs (the attitude kernel is compiled once, cached on disk)
@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(_RUN_DOC)
def test_fuzzed_attitude_runs_exit_0_or_2_and_write_all_or_nothing(tmp_path_factory, doc):
    d = tmp_path_factory.mktemp("run")
    cfg = d / "c.yaml"
    cfg.write_text(_dump(doc))
    out = d / "o"
    t0 = time.perf_counter()
    r = run_cli(["run", str(cfg), _phone(d), "-o", str(out), "--no-rerun", "-q"])
    _exit_0_or_2(r)
    assert time.perf_counter() - t0 < 20.0
    files = {p.name for p in out.iterdir()} if out.exists() else set()
    assert not any(n.endswith((".part", ".old", ".tmp")) for n in files), files
    if r.code == 2:
        assert files == set(), files  # a refused run writes nothing
    else:
        assert {"report.json", "manifest.json"} <= files
