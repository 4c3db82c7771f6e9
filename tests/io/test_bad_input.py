"""Bad input through the CLI: one-line error naming file:line or key, exit code 2, no traceback."""

from __future__ import annotations

import pytest

from tests.helpers import run_cli


def _fails_cleanly(args, match, stdin=b""):
    r = run_cli(args, stdin=stdin)
    assert r.code == 2, (r.code, r.out, r.err)
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert len(lines) == 1, r.err
    assert "Traceback" not in r.err
    assert match in lines[0], lines[0]
    return lines[0]


def test_missing_file(tmp_path):
    _fails_cleanly(["inspect", str(tmp_path / "nope.csv")], "nope.csv: file not found")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.csv"
    p.write_text("")
    _fails_cleanly(["inspect", str(p)], "empty.csv: the file is empty")


def test_non_numeric_cell_names_line_and_column(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n0.01,0,zero,9.8\n")
    _fails_cleanly(["inspect", str(p)], "bad.csv:3: column 'acc_y': 'zero' is not a number")


def test_ragged_row(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n0.01,0,9.8\n")
    _fails_cleanly(["inspect", str(p)], "bad.csv:3: expected 4 fields but found 3")


def test_wrong_delimiter_in_mapping_is_explained(tmp_path):
    p = tmp_path / "semi.csv"
    p.write_text("time;ax;ay;az\n0;0;0;1\n")
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  delimiter: ','\n  time: {column: time}\n"
                 "  streams:\n    acc: {columns: [ax, ay, az], unit: g}\n")
    line = _fails_cleanly(["inspect", str(p), "-i", str(m)], "column 'time' not found")
    assert "';' as delimiter" in line


def test_missing_column_lists_columns_and_mapping_line(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,ax,ay,az\n0,0,0,1\n")
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  time: {column: t}\n  streams:\n"
                 "    acc: {columns: [ax, ay, AZ], unit: g}\n")
    line = _fails_cleanly(["inspect", str(p), "-i", str(m)], "column 'AZ' not found")
    assert "'ax', 'ay', 'az'" in line and "m.yaml:3" in line


def test_unknown_unit_lists_valid_units(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,ax,ay,az\n0,0,0,1\n")
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  time: {column: t}\n  streams:\n"
                 "    acc:\n      columns: [ax, ay, az]\n      unit: furlongs\n")
    line = _fails_cleanly(["inspect", str(p), "-i", str(m)], "unknown unit 'furlongs'")
    assert "m.yaml:6" in line and "m/s^2" in line


def test_typo_in_mapping_key_suggests_nearest(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,ax,ay,az\n0,0,0,1\n")
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  time: {column: t}\n  streams:\n"
                 "    acc: {colums: [ax, ay, az], unit: g}\n")
    line = _fails_cleanly(["inspect", str(p), "-i", str(m)], "unknown key 'colums'")
    assert "did you mean 'columns'" in line and "m.yaml:4" in line


def test_invalid_yaml_names_line(tmp_path):
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  time: [unclosed\n")
    p = tmp_path / "x.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0,0,0,1\n")
    _fails_cleanly(["inspect", str(p), "-i", str(m)], "m.yaml:")


def test_nan_values_are_a_warning_not_an_error(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,acc_x,acc_y,acc_z\n0,0,0,9.8\n0.01,nan,0,9.8\n0.02,0,0,9.8\n")
    r = run_cli(["inspect", str(p)])
    assert r.code == 0
    assert "1 NaN/inf samples dropped" in r.out


@pytest.mark.parametrize("name", ["inspect", "convert"])
def test_help_has_examples(name):
    r = run_cli([name, "--help"])
    assert r.code == 0 and "Examples:" in r.out
