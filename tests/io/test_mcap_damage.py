"""Damaged MCAP files: crafted record lengths give exit 2 (never MemoryError), corrupt chunks are
skipped with a warning and everything else is still read.

Files are written with the mcap library (4 KiB chunks) and then damaged byte by byte.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import FuseError, InputError
from fusecli.io.mcap_reader import read_mcap
from tests.helpers import run_cli

from ._mcap_fixtures import write_mcap_lib

N = 300


def _top_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset, length) of the top-level records."""
    p, out = 8, []
    while p + 9 <= len(data):
        op = data[p]
        (n,) = struct.unpack_from("<Q", data, p + 1)
        out.append((op, p, n))
        if op == 2:
            break
        p += 9 + n
    return out


def _chunk_layout(data: bytes, off: int) -> tuple[int, int, int]:
    """(offset of the uncompressed-size field, offset of the records, their length)."""
    body = off + 9
    (clen,) = struct.unpack_from("<I", data, body + 28)
    rec_len_at = body + 32 + clen
    (rlen,) = struct.unpack_from("<Q", data, rec_len_at)
    return body + 16, rec_len_at + 8, rlen


def _damage(src: Path, dst: Path, how: str, which: int = 1) -> Path:
    data = bytearray(src.read_bytes())
    recs = _top_records(bytes(data))
    chunks = [r for r in recs if r[0] == 6]
    if how.startswith("length"):
        target = {"length-first": recs[1], "length-chunk": chunks[which],
                  "length-last": chunks[-1]}[how]
        struct.pack_into("<Q", data, target[1] + 1, {"length-first": 1 << 62,
                                                     "length-chunk": (1 << 64) - 1,
                                                     "length-last": 1 << 40}[how])
    else:
        size_at, rec_at, rlen = _chunk_layout(bytes(data), chunks[which][1])
        if how == "corrupt-data":
            for i in range(rec_at + rlen // 4, rec_at + rlen // 4 + 64):
                data[i] ^= 0xA5
        elif how == "huge-size":
            struct.pack_into("<Q", data, size_at, 1 << 62)
        elif how in ("inner-length", "inner-length-no-crc"):  # the 2nd record's length
            (first,) = struct.unpack_from("<Q", data, rec_at + 1)
            struct.pack_into("<Q", data, rec_at + 9 + first + 1, 1 << 50)
            if how == "inner-length-no-crc":  # a writer that leaves the CRC out (0)
                struct.pack_into("<I", data, size_at + 8, 0)
        else:
            raise AssertionError(how)
    dst.write_bytes(bytes(data))
    return dst


@pytest.mark.parametrize("compression", ["zstd", "none"])
@pytest.mark.parametrize("how", ["length-first", "length-chunk", "length-last"])
def test_crafted_record_length_exits_2(tmp_path, compression, how):
    w = write_mcap_lib(tmp_path / "src.mcap", N, compression=compression)
    bad = _damage(w.path, tmp_path / "bad.mcap", how)
    r = run_cli(["inspect", str(bad)])
    assert r.code == 2, (r.code, r.err)
    assert "bad.mcap" in r.err and "MemoryError" not in r.err and len(r.err) < 600, r.err
    assert "damaged" in r.err or "header record is missing" in r.err, r.err


@pytest.mark.parametrize(("compression", "how", "note"), [
    ("zstd", "corrupt-data", r"corrupt zstd data|zstd data that does not match its CRC"),
    ("lz4", "corrupt-data", r"corrupt lz4 data|lz4 data that does not match its CRC"),
    ("none", "corrupt-data", r"uncompressed data that does not match its CRC"),
    ("zstd", "huge-size", "an uncompressed size of 4611686018427387904 bytes"),
    ("lz4", "huge-size", "an uncompressed size of"),
    ("none", "inner-length", "uncompressed data that does not match its CRC"),
    ("none", "inner-length-no-crc", "record length past the chunk's end"),
])
@pytest.mark.parametrize("which", [1, 3])
def test_damaged_chunk_is_skipped_with_a_warning(tmp_path, compression, how, note, which):
    w = write_mcap_lib(tmp_path / "src.mcap", N, compression=compression, json_topic=False)
    good = read_mcap(w.path)
    bad = read_mcap(_damage(w.path, tmp_path / "bad.mcap", how, which))
    assert any(re.search(note, m) and "damaged chunk(s) skipped" in m for m in bad.warnings), \
        bad.warnings
    n = len(bad["acc"])
    assert 0 < n < len(good["acc"]) == N
    # what is kept is exactly what was written, in order, with one run of messages missing
    rows = {tuple(r) for r in w.values["acc"].round(12)}
    assert all(tuple(r) in rows for r in bad["acc"].values.round(12))
    idx = np.searchsorted(w.stamps["t"], bad["acc"].t_ns)
    assert np.count_nonzero(np.diff(idx) > 1) <= 1


def test_every_chunk_damaged_exits_2(tmp_path):
    w = write_mcap_lib(tmp_path / "src.mcap", 40, compression="zstd", json_topic=False)
    data = bytearray(w.path.read_bytes())
    for op, off, _ in _top_records(bytes(data)):
        if op == 6:
            _, rec_at, rlen = _chunk_layout(bytes(data), off)
            for i in range(rec_at + 4, rec_at + rlen):
                data[i] ^= 0x5A
    p = tmp_path / "bad.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match="the MCAP file is damaged"):
        read_mcap(p)
    r = run_cli(["inspect", str(p)])
    assert r.code == 2 and "damaged" in r.err


def test_cut_recording_still_recovers(tmp_path):
    # a record whose length runs past the end of a cut file is truncation, not damage
    w = write_mcap_lib(tmp_path / "src.mcap", N, compression="none", chunked=False,
                       json_topic=False)
    data = w.path.read_bytes()
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[: len(data) // 2])
    log = read_mcap(p)
    assert 0 < len(log["acc"]) < N and log.meta["truncated"]


def test_two_joined_files_are_refused_not_half_read(tmp_path):
    """`cat a.mcap b.mcap > ab.mcap`: the reader stopped at a's footer and dropped b's
    messages; now it names where b begins, and that offset splits the file exactly."""
    a = write_mcap_lib(tmp_path / "a.mcap", N)
    joined = tmp_path / "ab.mcap"
    joined.write_bytes(a.path.read_bytes() * 2)
    r = run_cli(["inspect", str(joined)])
    assert r.code == 2, (r.code, r.err)
    size = a.path.stat().st_size
    assert "two MCAP files joined" in r.err and f"begins at byte {size}" in r.err, r.err
    assert f"tail -c +{size + 1}" in r.err
    assert read_mcap(a.path)  # the file alone still reads


def test_a_csv_mapping_on_an_mcap_names_the_mix_up(tmp_path):
    """A CSV mapping's time column given to the MCAP reader: say so instead of 'time must be
    header or log'."""
    a = write_mcap_lib(tmp_path / "a.mcap", N)
    with pytest.raises(FuseError) as err:
        read_mcap(a.path, {"time": {"column": "t", "unit": "s"}, "streams": {"acc": {}}})
    text = str(err.value)
    assert "a.mcap is read as MCAP" in text and "CSV mapping's time column" in text, text
