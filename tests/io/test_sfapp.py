"""The Sensor Fusion app reader on the shared phone logs and on synthetic edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.errors import InputError
from fusecli.io.sfapp import read_sfapp


def test_real_logs_have_all_streams_sorted(shared_data):
    for name in ("calibration.txt", "rotation.txt", "accdisturbance.txt"):
        path = shared_data / "sfapp" / name
        log = read_sfapp(path.read_bytes(), str(path))
        assert {"acc", "gyr", "mag", "ori"} <= set(log)
        for s in log.streams.values():
            assert np.all(np.diff(s.t_ns) > 0)
        assert 95 < 1 / log["acc"].median_dt_s < 105
        assert 45 < 1 / log["mag"].median_dt_s < 55
        assert 8.5 < np.median(np.linalg.norm(log["acc"].values, axis=1)) < 10.5
        np.testing.assert_allclose(np.linalg.norm(log["ori"].values, axis=1), 1, atol=1e-3)


def test_lines_out_of_order_are_sorted_per_stream():
    data = b"30\tACC\t1\t2\t3\n10\tACC\t4\t5\t6\n20\tGYR\t0\t0\t1\n"
    log = read_sfapp(data, "x")
    np.testing.assert_array_equal(log["acc"].t_ns, [10_000_000, 30_000_000])
    np.testing.assert_array_equal(log["acc"].values[0], [4, 5, 6])


def test_unknown_tags_kept_as_streams():
    data = b"1\tACC\t0\t0\t9.8\n2\tLIGHT\t120.5\n3\tPRESSURE\t1013\t21\n"
    log = read_sfapp(data, "x")
    assert "light" in log and "pressure" in log
    assert log["pressure"].values.shape == (1, 2)
    assert any("LIGHT" in w for w in log.warnings)


@pytest.mark.parametrize(("data", "match"), [
    (b"1\tACC\t0\tx\t9.8\n", r"x:1: 'x' is not a number"),
    (b"1\tACC\t0\t0\t9.8\n2\tACC\t0\t0\n", r"x:2: tag ACC has 2 values"),
    (b"", "empty"),
    (b"12345\n", r"x:1: expected"),
])
def test_bad_lines_name_the_line(data, match):
    with pytest.raises(InputError, match=match):
        read_sfapp(data, "x")
