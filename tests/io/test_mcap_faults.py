"""read_mcap on broken input: truncated recordings, non-MCAP bytes, files with nothing to read."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import InputError
from fusecli.io.mcap_reader import read_mcap

from ._mcap_fixtures import message_ends, write_imu_only, write_mcap_lib


def _cut(src: Path, at: int, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes()[:at])
    return dst


def _recovered(path: Path) -> tuple[int, object]:
    try:
        log = read_mcap(path)
    except InputError as e:
        assert "\n" not in str(e) and path.name in str(e)
        return 0, None
    return len(log["acc"]), log


def _offsets(size: int, k: int = 20) -> list[int]:
    return sorted({int(x) for x in np.linspace(40, size - 1, k)})


@pytest.mark.parametrize("kind", ["unchunked", "rosbags-plain-chunks"])
def test_truncated_uncompressed_recovers_every_complete_message(tmp_path, kind):
    if kind == "unchunked":
        w = write_mcap_lib(tmp_path / "src.mcap", 400, chunked=False, json_topic=False)
    else:
        w = write_imu_only(tmp_path / "src", 7000)  # ~2.2 MiB: three chunks
    size = w.path.stat().st_size
    ends = np.array(message_ends(w.path))
    assert len(ends) == len(w.stamps["t"])
    counts = []
    for at in [*_offsets(size), int(ends[len(ends) // 2])]:
        got, log = _recovered(_cut(w.path, at, tmp_path / "cut.mcap"))
        want = int((ends <= at).sum())
        assert got == want, (at, got, want)
        counts.append((at, got))
        if 0 < got < len(ends):
            np.testing.assert_array_equal(log["acc"].values, w.values["acc"][:got])
            assert log.meta["truncated"]
            assert any("truncated" in m and f"{got} complete messages recovered" in m
                       for m in log.warnings)
    got_sorted = [g for _, g in sorted(counts)]
    assert got_sorted == sorted(got_sorted) and got_sorted[-1] > 0


@pytest.mark.parametrize("compression", ["zstd-rosbags", "lz4", "zstd"])
def test_truncated_compressed_keeps_complete_chunks(tmp_path, compression):
    if compression == "zstd-rosbags":
        w = write_imu_only(tmp_path / "src", 9000, compression=True)
    else:
        w = write_mcap_lib(tmp_path / "src.mcap", 600, compression=compression,
                           json_topic=False)
    size = w.path.stat().st_size
    chunk_ends = np.array(message_ends(w.path))  # end of the chunk holding each message
    n = len(w.stamps["t"])
    last = -1
    for at in _offsets(size):
        got, log = _recovered(_cut(w.path, at, tmp_path / "cut.mcap"))
        assert got >= int((chunk_ends <= at).sum())
        assert got <= n and got >= last
        last = got
        if got:
            # what is recovered is exactly the start of what was written
            np.testing.assert_array_equal(log["acc"].values, w.values["acc"][:got])
            np.testing.assert_array_equal(log["acc"].t_ns, w.stamps["t"][:got])
    assert last > 0


def test_complete_file_has_no_truncation_warning(tmp_path):
    w = write_mcap_lib(tmp_path / "ok.mcap", 50, json_topic=False)
    log = read_mcap(w.path)
    assert not log.meta["truncated"] and not log.warnings


def test_file_cut_after_data_end_reads_everything(tmp_path):
    w = write_mcap_lib(tmp_path / "ok.mcap", 50, json_topic=False)
    data = w.path.read_bytes()
    cut = tmp_path / "summary_cut.mcap"
    cut.write_bytes(data[:-30])  # footer and magic lost, all messages present
    log = read_mcap(cut)
    assert len(log["acc"]) == 50


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"", "empty"),
        (b"hello, this is a CSV file\n1,2,3\n", "magic"),
        (b"\x89MCAP0\r\n", "header"),
        (b"\x89MCAP0\r\n\x01\x20\x00\x00\x00", "header"),
    ],
    ids=["empty", "not-mcap", "magic-only", "header-cut"],
)
def test_not_mcap_is_input_error(tmp_path, content, words):
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    with pytest.raises(InputError) as e:
        read_mcap(p)
    msg = str(e.value)
    assert words in msg and "bad.mcap" in msg and "\n" not in msg


def test_header_only_is_input_error(tmp_path):
    w = write_mcap_lib(tmp_path / "src.mcap", 5, json_topic=False)
    data = w.path.read_bytes()
    hlen = 8 + 9 + int.from_bytes(data[9:17], "little")
    p = _cut(w.path, hlen, tmp_path / "head.mcap")
    with pytest.raises(InputError, match="truncated"):
        read_mcap(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_mcap(tmp_path / "nope.mcap")


def test_cut_before_any_message_is_input_error_naming_topics(tmp_path):
    w = write_mcap_lib(tmp_path / "src.mcap", 5, chunked=False, json_topic=False)
    first = message_ends(w.path)[0]
    p = _cut(w.path, first - 3, tmp_path / "c.mcap")
    with pytest.raises(InputError, match=r"no complete message.*truncated.*/imu/data"):
        read_mcap(p)
