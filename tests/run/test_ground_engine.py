"""The generic engine's ground-vehicle helpers (fusecli.engines.ground): the mounting check
against gravity, per-fix GNSS covariances grouped into fixed-R streams, the crop of
measurements to the inputs' span."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.engines import ground
from fusecli.errors import ConfigError
from fusecli.log import Stream


def _acc(g_body: np.ndarray, n: int = 300) -> Stream:
    t = np.arange(n, dtype=np.int64) * 10_000_000
    rng = np.random.default_rng(0)
    return Stream(t, g_body + rng.normal(scale=0.05, size=(n, 3)), ("x", "y", "z"),
                  "m/s^2", "body")


def test_horizontal_yaw_axis_is_refused_and_tilts_are_reported() -> None:
    """Gravity on +y: reading gyr z as the yaw rate is an error naming the axis and gravity's;
    a 6.4° pitch gives two warnings (yaw axis off vertical, forward axis sees g sin 6.4°)."""
    log = {"acc": _acc(np.array([0.0, 9.81, 0.0]))}
    with pytest.raises(ConfigError, match="gyr z is horizontal in this log: the accelerometer "
                                          r"sees gravity on \+y") as e:
        ground.check_mounting([("gyr", "gyr", "z", "vertical", "cfg.yaml:3")], log)
    assert "cfg.yaml:3" in str(e.value)
    assert ground.check_mounting([("gyr", "gyr", "y", "vertical", "")], log) == []
    with pytest.raises(ConfigError, match="acc y is vertical"):
        ground.check_mounting([("acc", "acc", "y", "horizontal", "")], log)
    th = np.radians(6.4)
    log = {"acc": _acc(9.81 * np.array([np.sin(th), 0.0, np.cos(th)]))}
    notes = ground.check_mounting([("gyr", "gyr", "z", "vertical", ""),
                                   ("acc", "acc", "x", "horizontal", "")], log)
    assert len(notes) == 2
    assert "6.4° from vertical" in notes[0] and "tilted 6.4° from horizontal" in notes[1]
    assert "1.09 m/s² of gravity" in notes[1]
    assert ground.check_mounting([("gyr", "gyr", "z", "vertical", "")], {}) == []


def test_yaw_axis_pointing_down_is_refused() -> None:
    """Gravity on −z (an IMU mounted z-down, e.g. FRD): gyr z reads −ω about the world's up
    axis, so reading it as the yaw rate mirrors the heading; refused (was: no warning at all,
    since only |g·z| was tested). z up stays silent."""
    log = {"acc": _acc(np.array([0.0, 0.0, -9.81]))}
    with pytest.raises(ConfigError, match=r"gyr z points down in this log.*gravity on -z") as e:
        ground.check_mounting([("gyr", "gyr", "z", "vertical", "cfg.yaml:7")], log)
    assert "cfg.yaml:7" in str(e.value)
    log = {"acc": _acc(np.array([0.0, 0.0, 9.81]))}
    assert ground.check_mounting([("gyr", "gyr", "z", "vertical", "")], log) == []


def test_message_variances_and_groups() -> None:
    """Variances with type 0 (unknown) or non-positive values are unusable; equal rows form
    one group; more than MAX_GROUPS distinct values are binned to 5 % at their geometric
    mean."""
    var = np.array([[0.64, 0.64, 2.56, 1], [1.0, 1.0, 4.0, 1], [0.64, 0.64, 2.56, 1],
                    [0.64, 0.64, 2.56, 0], [-1.0, 1.0, 1.0, 1]])
    s = Stream(np.arange(5, dtype=np.int64), np.column_stack([np.zeros((5, 3)), var]),
               ("lat", "lon", "alt", "var_e", "var_n", "var_u", "cov_type"), "deg", "body")
    v = ground.message_variances(s, 2)
    assert v.shape == (5, 2) and np.isnan(v[3:]).all() and np.isfinite(v[:3]).all()
    gid, vals = ground.covariance_groups(v)
    np.testing.assert_array_equal(gid, [0, 1, 0, -1, -1])
    np.testing.assert_allclose(vals, [[0.64, 0.64], [1.0, 1.0]])
    assert len(ground.split_stream(s, gid, 0)) == 2 and len(ground.split_stream(s, gid, -1)) == 2
    many = np.exp(np.linspace(0.0, 0.2, 200))[:, None] * np.ones((1, 2))
    gid, vals = ground.covariance_groups(many)
    assert len(vals) <= 6 and (gid >= 0).all()
    rel = many[:, 0] / vals[gid, 0]
    assert np.all(np.abs(rel - 1) < 0.05)
    assert ground.message_variances(Stream(s.t_ns, s.values[:, :3], ("x", "y", "z"), "m",
                                           "world"), 2) is None


def test_crop_to_inputs() -> None:
    """Fixes before the first or after the last input sample are dropped, with a warning."""
    t_in = np.arange(100, 201, dtype=np.int64) * 1_000_000_000
    t_m = np.arange(0, 301, 10, dtype=np.int64) * 1_000_000_000
    work = {"acc": Stream(t_in, np.zeros((len(t_in), 3)), ("x", "y", "z"), "m/s^2", "body"),
            "gnss": Stream(t_m, np.zeros((len(t_m), 2)), ("x", "y"), "m", "world")}
    notes = ground.crop_to_inputs(work, ["acc"], ["gnss"])
    assert work["gnss"].t_ns[0] == t_in[0] and work["gnss"].t_ns[-1] == t_in[-1]
    assert len(work["gnss"]) == 11 and "20 of 31 samples" in notes[0]
    assert ground.crop_to_inputs(work, [], ["gnss"]) == []
