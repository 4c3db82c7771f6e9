"""Regression tests of the second QA sweep over bad inputs (exit 2 with a clear message)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest

from fusecli.io.mcap_reader import read_mcap
from tests.helpers import run_cli

HUSKY = Path("/work/shared/data/husky_mcap/test1_husky_ros2mcap.mcap")
needs_husky = pytest.mark.skipif(not HUSKY.is_file(), reason="husky sample not available")


def _head(tmp_path: Path, n: int) -> bytearray:
    with HUSKY.open("rb") as f:
        return bytearray(f.read(n))


@needs_husky
@pytest.mark.parametrize(("record", "length"), [("header", 0), ("header", 3), ("schema", 1),
                                                 ("channel", 5)])
@pytest.mark.parametrize("cmd", ["inspect", "run"])
def test_mcap_short_record_exits_2_naming_offset(tmp_path, record, length, cmd):
    data = _head(tmp_path, 200_000)
    # top-level records: header at 8, then the first chunk (schemas/channels are inside)
    if record == "header":
        at = 8
        struct.pack_into("<Q", data, at + 1, length)
    else:  # a schema/channel record inside the first (uncompressed) chunk
        body = 8 + 9 + 26 + 9
        (clen,) = struct.unpack_from("<I", data, body + 28)
        rec = body + 32 + clen + 8
        op = {"schema": 3, "channel": 4}[record]
        while data[rec] != op:
            rec += 9 + struct.unpack_from("<Q", data, rec + 1)[0]
        # shrink the record and pad the freed bytes with a skippable record
        (old,) = struct.unpack_from("<Q", data, rec + 1)
        struct.pack_into("<Q", data, rec + 1, length)
        pad = rec + 9 + length
        data[pad] = 0x80  # user opcode: ignored
        struct.pack_into("<Q", data, pad + 1, old - length - 9)
    f = tmp_path / "bad.mcap"
    f.write_bytes(bytes(data))
    args = ["inspect", str(f)] if cmd == "inspect" else \
        ["run", "configs/vehicle.yaml", str(f), "-o", str(tmp_path / "o"), "--no-rerun"]
    r = run_cli(args)
    if record == "header":
        assert r.code == 2, r.err
        assert "bad.mcap" in r.err and "byte 8" in r.err and "internal" not in r.err, r.err
        assert len(r.err.strip().splitlines()) == 1
    else:  # inside a chunk: that chunk is skipped with a warning naming it, the rest is read
        assert r.code == 0, r.err
        text = r.out + r.err
        assert f"malformed {record} record in the chunk at byte 43" in text, text
        assert "the messages in them are lost" in text
        if cmd == "inspect":  # the odometry of the later chunks is still there, all of it
            assert re.search(r"odom \[x y z qw.*\n\s+105 samples", r.out), r.out
        else:
            assert (tmp_path / "o" / "trajectory.csv").is_file()
            assert "the file is truncated" not in r.err or "recovered" in r.err


@needs_husky
@pytest.mark.parametrize("where", [1_173_000, 1_172_990])
def test_mcap_damaged_stretch_is_reported_and_skipped(tmp_path, where):
    data = _head(tmp_path, 2_000_000)
    good = read_mcap(HUSKY, data=bytes(data))
    rng = np.random.default_rng(where)
    data[where : where + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    f = tmp_path / "bad.mcap"
    f.write_bytes(bytes(data))
    bad = read_mcap(f)
    notes = [w for w in bad.warnings if "damaged" in w]
    assert notes and "messages lost" in notes[0] and "at byte" in notes[0], bad.warnings
    n_good = sum(len(s.t_ns) for s in good.streams.values())
    n_bad = sum(len(s.t_ns) for s in bad.streams.values())
    assert n_bad >= 0.95 * n_good, (n_bad, n_good)


REPO = Path(__file__).resolve().parents[1]
T = np.arange(20) * 0.1 + 1.0


def _csv(path: Path, header: str, rows: np.ndarray) -> str:
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.9g}" for v in r) for r in rows)
                    + "\n")
    return str(path)


@pytest.mark.parametrize(("est", "ref", "holds"), [
    ("quat", "heading", "the trajectory holds 3-D attitude"),
    ("heading", "quat", "the truth 3-D attitude"),
])
def test_evaluate_3d_attitude_against_planar_heading_is_refused(tmp_path, est, ref, holds):
    def make(kind: str, name: str) -> str:
        if kind == "quat":
            return _csv(tmp_path / name, "t,qw,qx,qy,qz",
                        np.column_stack([T, np.ones(20), np.zeros((20, 3))]))
        return _csv(tmp_path / name, "t,px,py,h", np.column_stack([T, T, T, 0.1 * T]))
    a, b = make(est, "est.csv"), make(ref, "ref.csv")
    r = run_cli(["evaluate", a, b])
    assert r.code == 2 and holds in r.err and "--heading-only" in r.err, r.err
    assert len(r.err.strip().splitlines()) == 1
    r = run_cli(["evaluate", a, b, "--heading-only"])
    assert r.code == 0 and "heading RMS" in r.out, r.err


def test_evaluate_align_without_positions_warns(tmp_path):
    a = _csv(tmp_path / "est.csv", "t,qw,qx,qy,qz",
             np.column_stack([T, np.ones(20), np.zeros((20, 3))]))
    r = run_cli(["evaluate", a, a, "--align"])
    assert r.code == 0 and "--align ignored: no positions" in r.err, r.err


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_run_refuses_a_log_without_any_measurement_sensor(tmp_path, quiet):
    r = run_cli(["run", str(REPO / "configs/vehicle.yaml"), str(REPO / "sample_logs/phone.csv"),
                 "-o", str(tmp_path / "o"), *quiet])
    assert r.code == 2, r.err
    assert "none of the config's measurement sensors (wheels, gnss)" in r.err, r.err
    assert "streams in the log:" in r.err.strip().splitlines()[-1]
    assert not quiet or len(r.err.strip().splitlines()) == 1
