"""The compiled float formatter used for trajectory files."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.io.numfmt import format_rows


def _parse(chunks, sep=","):
    lines = b"".join(chunks).decode().split("\n")[:-1]
    return np.array([[float(v) if v else np.nan for v in ln.split(sep)] for ln in lines])


@pytest.mark.parametrize("digits", [6, 9, 12, 16])
def test_values_within_their_digits(digits):
    rng = np.random.default_rng(digits)
    x = rng.normal(size=(5000, 4)) * 10.0 ** rng.integers(-9, 12, size=(5000, 4))
    back = _parse(format_rows(x, [digits] * 4))
    # half a unit of the last digit, plus ~2 ulp for the power-of-ten scaling and parsing
    assert np.max(np.abs(back - x) / np.abs(x)) <= 0.5 * 10.0 ** (1 - digits) + 5e-16


def test_special_values_and_forms():
    x = np.array([[0.0, -1.5, 1e-7, 0.000123, 123456789.0, np.nan, np.inf, -np.inf, 1e20]])
    text = b"".join(format_rows(x, [9] * x.shape[1])).decode().strip()
    assert text == "0,-1.5,1e-07,0.000123,123456789,,inf,-inf,1e+20"
    text = b"".join(format_rows(x[:, 5:6], [9], nan_empty=False, sep=" ")).decode().strip()
    assert text == "nan"


def test_stamps_round_trip_to_the_nanosecond():
    t_ns = 1_000_000_000 + np.cumsum(np.random.default_rng(1).integers(1, 5_000_000, 100_000))
    back = _parse(format_rows((t_ns * 1e-9)[:, None], [16]))[:, 0]
    np.testing.assert_array_equal(np.round(back * 1e9).astype(np.int64), t_ns)
