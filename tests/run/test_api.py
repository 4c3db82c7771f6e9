"""The Python API (``fusecli.run``, ``fusecli.calibrate``): configs, logs, overrides, writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fusecli
from fusecli.errors import ConfigError, InputError
from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[2]
AHRS = REPO / "configs" / "ahrs.yaml"


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    """The first ~8 s of sample_logs/phone.csv (a fast run)."""
    lines = (REPO / "sample_logs" / "phone.csv").read_text().splitlines()[:1000]
    p = tmp_path_factory.mktemp("api") / "phone_short.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.fixture(scope="module")
def base(short_log):
    """fusecli.run on the short log with the repository's ahrs config."""
    return fusecli.run(str(AHRS), short_log)


def test_result_trajectory_is_a_dataframe_in_seconds(base, short_log):
    df = base.trajectory
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns[:5]) == ["t", "qw", "qx", "qy", "qz"]
    states = [c for c in df.columns[1:] if not c.startswith("std_")]
    assert [c for c in df.columns if c.startswith("std_")][:len(states)] == [
        f"std_{c}" for c in states][:len(states)]
    first_t = float(short_log.read_text().splitlines()[1].split(",")[0])
    assert df["t"].iloc[0] == pytest.approx(first_t)
    assert np.all(np.diff(df["t"].to_numpy()) > 0)
    assert len(df) == base.report["samples"]
    assert base.report["filter"] == {"type": "ekf", "smoother": "rts"}
    assert set(base.report["sensors"]) >= {"acc"}


def test_config_from_path_dict_and_text_agree(base, short_log):
    import yaml

    text = AHRS.read_text()
    from_text = fusecli.run(text, short_log)
    from_dict = fusecli.run(yaml.safe_load(text), [short_log])
    for r in (from_text, from_dict):
        assert np.array_equal(r.result.x, base.result.x)
        assert np.array_equal(r.result.std, base.result.std)


def test_overrides_as_keywords_or_set_dict(base, short_log):
    kw = fusecli.run(AHRS, short_log, filter__smoother="none")
    st = fusecli.run(AHRS, short_log, set={"filter.smoother": "none"})
    assert kw.report["filter"]["smoother"] == "none"
    assert np.array_equal(kw.result.x, st.result.x)
    assert not np.array_equal(kw.result.x, base.result.x)  # the override took effect
    # a non-string value is passed as YAML (JSON) and validated like --set
    with pytest.raises(ConfigError, match="smoother"):
        fusecli.run(AHRS, short_log, filter__smoother=3)
    with pytest.raises(ConfigError, match="nosuchkey"):
        fusecli.run(AHRS, short_log, filter__nosuchkey=True)


def test_dataframe_log_gives_the_csv_result(base, short_log):
    df = pd.read_csv(short_log)
    r = fusecli.run(AHRS, df)
    assert np.array_equal(r.result.t_ns, base.result.t_ns)
    assert np.array_equal(r.result.x, base.result.x)
    r2 = fusecli.run(AHRS, df.set_index("t"))
    assert np.array_equal(r2.result.x, base.result.x)
    with pytest.raises(InputError, match="no time column"):
        fusecli.run(AHRS, df.drop(columns="t"))
    with pytest.raises(InputError, match="DataFrame"):
        fusecli.run(AHRS, 42)


def test_write_matches_fuse_run(base, short_log, tmp_path):
    written = base.write(tmp_path / "api")
    assert set(written) >= {"trajectory", "tum", "report", "manifest"}
    r = run_cli(["run", str(AHRS), str(short_log), "-o", str(tmp_path / "cli"), "-q",
                 "--no-rerun"])
    assert r.code == 0, r.err
    for name in ("trajectory.csv", "trajectory.tum"):
        assert (tmp_path / "api" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    csv = pd.read_csv(tmp_path / "api" / "trajectory.csv")
    assert list(csv.columns) == list(base.trajectory.columns)
    # states are written with 12 significant digits, standard deviations with 6
    assert np.allclose(csv.to_numpy(), base.trajectory.to_numpy(), rtol=1e-5, atol=1e-12)

def test_write_refuses_to_replace_its_log(short_log, tmp_path):
    log = tmp_path / "trajectory.csv"  # a log named like an output, in the output folder
    log.write_bytes(short_log.read_bytes())
    r = fusecli.run(AHRS, log, filter__smoother="none")
    with pytest.raises(fusecli.FuseError, match="one of the inputs"):
        r.write(tmp_path, rerun=False)
    assert log.read_bytes() == short_log.read_bytes()


def test_the_submodule_import_does_not_shadow_the_function(short_log):
    import fusecli.run  # the old pipeline module name: rebinds fusecli.run
    from fusecli.pipeline import run as pipeline_run
    from fusecli.run import run as old_run

    assert old_run is pipeline_run  # old scripts keep their import
    r = fusecli.run(AHRS, short_log, filter__smoother="none")
    assert isinstance(r, fusecli.Result)


def test_calibrate_returns_a_calibration_run_accepts(short_log):
    calib = fusecli.calibrate(short_log)
    from fusecli.calibration.result import Calibration

    assert isinstance(calib, Calibration)
    r = fusecli.run(AHRS, short_log, calibration=calib, filter__smoother="none")
    assert r.report["calibration"] is not None
