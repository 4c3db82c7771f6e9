"""Canonical and mapped CSV readers: values, units, multi-rate rows, repairs, stdin."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from fusecli.errors import ConfigError, InputError
from fusecli.io import read_log
from fusecli.io.csv_writer import write_canonical_csv
from fusecli.log import SensorLog, make_stream

CANONICAL = b"""t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z,mag_x,mag_y,mag_z,wheel_rl,wheel_rr,speed
0.00,0.1,0.2,9.8,0.01,0.02,0.03,20,0,-40,,,
0.01,0.1,0.2,9.8,0.01,0.02,0.03,,,,10.5,10.6,3.2
0.02,0.1,0.2,9.9,0.01,0.02,0.03,,,,,,
0.03,0.1,0.2,9.7,0.01,0.02,0.03,21,0,-40,10.7,10.8,3.3
"""


def test_canonical_multirate_empty_cells_mean_no_sample(tmp_path):
    p = tmp_path / "log.csv"
    p.write_bytes(CANONICAL)
    log = read_log([p])
    assert set(log) == {"acc", "gyr", "mag", "wheels", "speed"}
    assert len(log["acc"]) == 4 and len(log["mag"]) == 2 and len(log["wheels"]) == 2
    assert log["wheels"].components == ("rl", "rr")
    np.testing.assert_array_equal(log["mag"].t_ns, [0, 30_000_000])
    np.testing.assert_allclose(log["acc"].column("z"), [9.8, 9.8, 9.9, 9.7])
    assert log["speed"].components == ("v",) and log["speed"].unit == "m/s"
    assert log.warnings == []


def test_canonical_t_ns_is_exact(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t_ns,acc_x,acc_y,acc_z\n1432235498025043042,0,0,9.81\n"
                 "1432235498035043043,0,0,9.81\n")
    log = read_log([p])
    np.testing.assert_array_equal(log["acc"].t_ns, [1432235498025043042, 1432235498035043043])


def test_canonical_round_trip_through_writer(tmp_path):
    rng = np.random.default_rng(1)
    log = SensorLog(sources=["sim"])
    t = np.cumsum(rng.integers(2_000_000, 3_000_000, 500))
    log.add("acc", make_stream("acc", t, rng.normal(size=(500, 3)), "xyz", "m/s^2"))
    log.add("mag", make_stream("mag", t[::7] + 1, rng.normal(size=(len(t[::7]), 3)), "xyz", "uT"))
    log.add("wheels", make_stream("wheels", t[::3], rng.normal(size=(len(t[::3]), 2)),
                                  ("rl", "rr"), "rad/s", frame="world"))
    out = tmp_path / "out.csv"
    write_canonical_csv(log, out)
    back = read_log([out])
    for name, s in log.items():
        np.testing.assert_array_equal(back[name].t_ns, s.t_ns)
        np.testing.assert_array_equal(back[name].values, s.values)
        assert back[name].components == s.components


def test_nan_inf_dropped_and_counted_duplicates_and_disorder(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0.0,0,0,9.8\n0.2,0,0,9.5\n0.25,nan,0,9.8\n"
                 "0.1,0,0,9.7\n0.1,1,1,1\n0.3,inf,0,9.8\n0.4,0,0,9.6\n")
    log = read_log([p])
    acc = log["acc"]
    np.testing.assert_array_equal(acc.t_ns, [0, 100_000_000, 200_000_000, 400_000_000])
    np.testing.assert_allclose(acc.column("z"), [9.8, 9.7, 9.5, 9.6])  # first of duplicates kept
    assert acc.repairs == {"nonfinite": 2, "out_of_order": 1, "duplicates": 1}
    assert any("2 samples with NaN/inf" in w and "acc" in w for w in log.warnings)


def test_mapped_units_axes_scale_drop_repeats(tmp_path):
    p = tmp_path / "imu.txt"
    p.write_text("# exported by some logger\nms;gx;gy;gz;ax;ay;az;mx;my;mz\n"
                 "0;90;0;0;1;0;0;0.5;0;0\n10;0;180;0;0;1;0;0.5;0;0\n20;0;0;-90;0;0;1;0.4;0;0\n")
    mapping = {"input": {
        "delimiter": ";",
        "time": {"column": "ms", "unit": "ms"},
        "streams": {
            "gyr": {"columns": ["gx", "gy", "gz"], "unit": "deg/s"},
            "acc": {"columns": ["ax", "ay", "az"], "unit": "g", "axes": ["y", "-x", "z"]},
            "mag": {"columns": ["mx", "my", "mz"], "unit": "gauss", "drop_repeats": True,
                    "scale": [1, 1, 2]},
        }}}
    log = read_log([p], mapping)
    np.testing.assert_array_equal(log["gyr"].t_ns, [0, 10_000_000, 20_000_000])
    np.testing.assert_allclose(log["gyr"].values[1], [0, math.pi, 0])
    np.testing.assert_allclose(log["acc"].values[0], [0, -9.80665, 0])
    np.testing.assert_allclose(log["acc"].values[1], [9.80665, 0, 0])
    assert len(log["mag"]) == 2 and log["mag"].unit == "uT"
    np.testing.assert_allclose(log["mag"].values[:, 0], [50, 40])


def test_mapped_wheels_linear_speed_needs_radius(tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("t,rl,rr\n0,36,36\n0.1,72,36\n")
    m = {"time": {"column": "t"}, "streams": {"wheels": {"columns": {"rl": "rl", "rr": "rr"},
                                                          "unit": "km/h", "radius": 0.5}}}
    log = read_log([p], m)
    np.testing.assert_allclose(log["wheels"].values, [[20, 20], [40, 20]])
    del m["streams"]["wheels"]["radius"]
    with pytest.raises(ConfigError, match="radius"):
        read_log([p], m)


def test_mapped_header_less_file_by_index(tmp_path):
    p = tmp_path / "raw.csv"
    p.write_text("1000,0,0,1\n2000,0,0,1\n")
    m = {"header": None, "time": {"column": 0, "unit": "us"},
         "streams": {"acc": {"columns": [1, 2, 3], "unit": "g"}}}
    log = read_log([p], m)
    np.testing.assert_array_equal(log["acc"].t_ns, [1_000_000, 2_000_000])


def test_stdin_canonical_and_sfapp():
    log = read_log(["-"], stdin=io.BytesIO(CANONICAL))
    assert len(log["acc"]) == 4 and log.sources == ["<stdin>"]
    sf = b"10\tACC\t0\t0\t9.8\n5\tGYR\t0.1\t0\t0\n20\tACC\t0\t0\t9.7\n"
    log = read_log(["-"], stdin=io.BytesIO(sf))
    np.testing.assert_array_equal(log["acc"].t_ns, [10_000_000, 20_000_000])


def test_unknown_layout_lists_columns(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time,foo,bar\n0,1,2\n")
    with pytest.raises(InputError, match=r"'foo', 'bar'.*--input"):
        read_log([p])
