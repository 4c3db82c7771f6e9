"""Fuzzing the text readers: any input either parses or raises FuseError — nothing else."""

from __future__ import annotations

import contextlib
import os

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusecli.errors import FuseError
from fusecli.io import read_log
from fusecli.io.csv_reader import read_canonical_csv
from fusecli.io.sfapp import read_sfapp

_cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.integers(-10**6, 10**6).map(str), st.just(""), st.text(max_size=5))
_row = st.lists(_cells, min_size=0, max_size=6).map(",".join)
_header = st.sampled_from(["t,acc_x,acc_y,acc_z", "t_ns,gyr_x,gyr_y,gyr_z", "t,wheel_rl,speed",
                           "t", "t,acc_x,acc_x", ""])
_EXAMPLES = int(os.environ.get("FUSE_FUZZ_EXAMPLES", "150"))  # raise for a long fuzz run
_fuzz = settings(max_examples=_EXAMPLES, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])


@_fuzz
@given(_header, st.lists(_row, max_size=8))
def test_canonical_reader_total(header, rows):
    data = "\n".join([header, *rows]).encode()
    with contextlib.suppress(FuseError):
        read_canonical_csv(data, "fuzz.csv")


@_fuzz
@given(st.binary(max_size=300))
def test_autodetect_on_random_bytes(data):
    import io

    with contextlib.suppress(FuseError):
        read_log(["-"], stdin=io.BytesIO(data))


_tags = st.sampled_from(["ACC", "GYR", "MAG", "ORI", "LIGHT", "x", "1", ""])
_sf_line = st.tuples(st.one_of(st.integers(-5, 10**7).map(str), st.text(max_size=3)), _tags,
                     st.lists(_cells, max_size=5)).map(lambda t: "\t".join([t[0], t[1], *t[2]]))


@_fuzz
@given(st.lists(_sf_line, max_size=10))
def test_sfapp_reader_total(lines):
    with contextlib.suppress(FuseError):
        read_sfapp("\n".join(lines).encode(), "fuzz.txt")
