"""Inputs: read once (pipes, FIFOs, stdin), binary input named briefly, BOM and delimiters.

Every case writes real files into tmp_path (archives with the real compressors, bags with
rosbags' writers) and checks what fuse reads against what was written.
"""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import os
import signal
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import InputError
from fusecli.io import read_log
from tests.helpers import run_cli

from ._mcap_fixtures import write_imu_only

FUSE = [sys.executable, "-m", "fusecli"]
N = 400
RNG = np.random.default_rng(3)
ACC = RNG.normal(size=(N, 3)) + np.array([0, 0, 9.8])
GYR = RNG.normal(size=(N, 3)) * 0.1


def canonical(delim: str = ",", decimal: str = ".") -> str:
    """A canonical IMU log (N rows, 100 Hz) as text."""
    rows = [delim.join(["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"])]
    for i in range(N):
        cells = [f"{i * 0.01:.2f}", *(f"{v:.6f}" for v in (*ACC[i], *GYR[i]))]
        rows.append(delim.join(c.replace(".", decimal) for c in cells))
    return "\n".join(rows) + "\n"


def sfapp() -> str:
    """A Sensor Fusion app log (tab separated, ms stamps)."""
    lines = []
    for i in range(N):
        lines.append(f"{i * 10}\tACC\t" + "\t".join(f"{v:.6f}" for v in ACC[i]))
        lines.append(f"{i * 10}\tGYR\t" + "\t".join(f"{v:.6f}" for v in GYR[i]))
    return "\n".join(lines) + "\n"


def _check_imu(log, t_scale: float = 1.0) -> None:
    np.testing.assert_allclose(log["acc"].values, ACC, atol=1e-6)
    np.testing.assert_allclose(log["gyr"].values, GYR, atol=1e-6)
    np.testing.assert_array_equal(log["acc"].t_ns,
                                  np.round(np.arange(N) * 1e7 * t_scale).astype(np.int64))


def _make(tmp_path: Path, kind: str) -> tuple[Path, str | None]:
    """A log file of a kind and the mapping it needs (or None)."""
    if kind == "canonical":
        p = tmp_path / "log.csv"
        p.write_text(canonical())
        return p, None
    if kind == "bom":
        p = tmp_path / "log.csv"
        p.write_bytes(b"\xef\xbb\xbf" + canonical().encode())
        return p, None
    if kind == "sfapp":
        p = tmp_path / "log.txt"
        p.write_text(sfapp())
        return p, None
    if kind == "mapped":
        p = tmp_path / "log.csv"
        p.write_text(canonical().replace("acc_", "a").replace("gyr_", "g"))
        m = tmp_path / "m.yaml"
        m.write_text("input:\n  time: {column: t, unit: s}\n  streams:\n"
                     "    acc: {columns: [ax, ay, az]}\n    gyr: {columns: [gx, gy, gz]}\n")
        return p, str(m)
    if kind == "mcap":
        from fusecli.io.mcap_writer import write_mcap

        src = tmp_path / "src.csv"
        src.write_text(canonical())
        p = tmp_path / "log.mcap"
        write_mcap(read_log(src), p)
        return p, None
    raise AssertionError(kind)


KINDS = ["canonical", "bom", "sfapp", "mapped", "mcap"]


# --------------------------------------------------------------------------- read once

@pytest.mark.parametrize("kind", KINDS)
def test_stdin_reads_every_format_whole(tmp_path, kind):
    path, mapping = _make(tmp_path, kind)
    from_file = read_log(path, mapping)
    from_stdin = read_log("-", mapping, stdin=io.BytesIO(path.read_bytes()))
    _check_imu(from_stdin)
    for name in from_file.streams:
        np.testing.assert_array_equal(from_stdin[name].values, from_file[name].values)


@pytest.mark.parametrize("kind", KINDS)
def test_named_fifo_is_read_once_and_whole(tmp_path, kind):
    path, mapping = _make(tmp_path, kind)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    data = path.read_bytes()

    def writer() -> None:
        with open(fifo, "wb") as fh:  # blocks until fuse opens the FIFO (once)
            fh.write(data)

    def hung(*_a) -> None:
        raise TimeoutError("fuse waits for a second writer: it opened the FIFO twice")

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    old = signal.signal(signal.SIGALRM, hung)
    signal.alarm(20)
    try:
        log = read_log(fifo, mapping)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    th.join(timeout=10)
    assert not th.is_alive(), "fuse opened the FIFO more than once or not at all"
    _check_imu(log)


@pytest.mark.parametrize("kind", ["canonical"])  # MCAP over a pipe: the FIFO/stdin tests
def test_process_substitution_loses_no_bytes(tmp_path, kind):
    path, _ = _make(tmp_path, kind)
    proc = subprocess.run(["bash", "-c", f"{' '.join(FUSE)} inspect --json <(cat {path})"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    import json

    report = json.loads(proc.stdout)
    assert report["streams"]["acc"]["samples"] == N


def test_stdin_through_the_cli(tmp_path):
    path, _ = _make(tmp_path, "mcap")
    r = run_cli(["convert", "-", "-o", str(tmp_path / "back.csv")], stdin=path.read_bytes())
    assert r.code == 0, r.err
    _check_imu(read_log(tmp_path / "back.csv"))


# --------------------------------------------------------------------------- binary input

def _rosbag1(p: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer(p) as w:
        c = w.add_connection("/x", "std_msgs/msg/Int8", typestore=ts)
        w.write(c, 1, ts.serialize_ros1(ts.types["std_msgs/msg/Int8"](data=1),
                                        "std_msgs/msg/Int8"))


def _rosbag2_sqlite(folder: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(folder, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        c = w.add_connection("/x", "std_msgs/msg/Int8", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/Int8"](data=1),
                                       "std_msgs/msg/Int8"))


def _binary_case(tmp_path: Path, kind: str) -> Path:
    text = canonical().encode()
    p = tmp_path / "log.csv"
    if kind == "gzip":
        p.write_bytes(gzip.compress(text))
    elif kind == "zstd":
        import zstandard

        p.write_bytes(zstandard.ZstdCompressor().compress(text))
    elif kind == "xz":
        p.write_bytes(lzma.compress(text))
    elif kind == "bzip2":
        p.write_bytes(bz2.compress(text))
    elif kind == "zip":
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("log.csv", text)
    elif kind == "ros1":
        p = tmp_path / "log.bag"
        _rosbag1(p)
    elif kind in ("ros2-db3", "ros2-folder"):
        _rosbag2_sqlite(tmp_path / "bag")
        p = tmp_path / "bag" if kind == "ros2-folder" else next((tmp_path / "bag").glob("*.db3"))
    elif kind == "utf16":
        p.write_bytes(canonical().encode("utf-16"))
    elif kind == "random-262k":  # no newline: one "header" of 262 KB
        p.write_bytes(bytes(RNG.integers(0, 256, 262_144, dtype=np.uint8)).replace(b"\n", b"x"))
    elif kind == "nul-in-text":
        p.write_bytes(text[:200] + b"\x00\x00" + text[200:])
    else:
        raise AssertionError(kind)
    return p


BINARY = {
    "gzip": "looks like gzip-compressed data: decompress it first",
    "zstd": "looks like zstd-compressed data: decompress it first",
    "xz": "xz-compressed", "bzip2": "bzip2-compressed", "zip": "zip archive",
    # bags are read now (fusecli.io.bag_reader): these hold only a std_msgs/Int8 topic
    "ros1": "no topic fuse understands (topics: /x (std_msgs/msg/Int8))",
    "ros2-db3": "no topic fuse understands (topics: /x (std_msgs/msg/Int8))",
    "ros2-folder": "no topic fuse understands (topics: /x (std_msgs/msg/Int8))",
    "utf16": "UTF-16 text: save it as UTF-8",
    "random-262k": "binary data, not a text log",
    "nul-in-text": "binary data, not a text log",
}


def _bounded_one_line(err: str, needle: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert len(lines[0]) < 420, len(lines[0])
    assert lines[0].isprintable()
    return lines[0]


@pytest.mark.parametrize("kind", list(BINARY))
@pytest.mark.parametrize("command", ["inspect", "calibrate"])
def test_binary_input_is_named_briefly(tmp_path, kind, command):
    p = _binary_case(tmp_path, kind)
    r = run_cli([command, str(p), *(["-o", str(tmp_path / "c.yaml")]
                                    if command == "calibrate" else [])])
    assert r.code == 2, r.err
    _bounded_one_line(r.err, BINARY[kind])


@pytest.mark.parametrize("kind", ["gzip", "zstd", "ros1", "ros2-db3", "random-262k"])
def test_binary_on_stdin_is_named_too(tmp_path, kind):
    p = _binary_case(tmp_path, kind)
    r = run_cli(["inspect", "-"], stdin=p.read_bytes())
    assert r.code == 2
    _bounded_one_line(r.err, BINARY[kind])


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_endless_binary_device_is_refused_without_reading_on(device):
    r = run_cli(["inspect", device])
    assert r.code == 2
    _bounded_one_line(r.err, "binary data, not a text log")


def test_mcap_bag_folder_is_read_as_its_mcap(tmp_path):
    w = write_imu_only(tmp_path / "bag", 300)
    log = read_log(tmp_path / "bag")
    np.testing.assert_allclose(log["acc"].values, w.values["acc"])


def test_plain_folder_still_needs_a_mapping(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(InputError, match="a mapping with 'files:' entries"):
        read_log(tmp_path / "d")


# --------------------------------------------------------------------------- BOM, delimiters

@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize(("delim", "decimal"), [(",", "."), (";", "."), ("\t", "."),
                                                (";", ","), ("\t", ",")])
def test_bom_delimiters_and_decimal_commas(tmp_path, bom, delim, decimal):
    p = tmp_path / "log.csv"
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + canonical(delim, decimal).encode())
    _check_imu(read_log(p))
    _check_imu(read_log("-", stdin=io.BytesIO(p.read_bytes())))


@pytest.mark.parametrize("delim", [";", "\t"])
def test_mapped_csv_with_bom_and_delimiter(tmp_path, delim):
    p = tmp_path / "log.csv"
    text = canonical(delim).replace("acc_", "a").replace("gyr_", "g")
    p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    m = tmp_path / "m.yaml"
    m.write_text("input:\n  time: {column: t}\n  streams:\n    acc: {columns: [ax, ay, az]}\n"
                 "    gyr: {columns: [gx, gy, gz]}\n")
    _check_imu(read_log(p, str(m)))


def test_sfapp_with_bom(tmp_path):
    p = tmp_path / "log.txt"
    p.write_bytes(b"\xef\xbb\xbf" + sfapp().encode())
    _check_imu(read_log(p))


# --------------------------------------------------------------------------- awkward inputs

AWKWARD: dict[str, bytes] = {
    "only_t.csv": b"t\n0\n1\n",
    "header_only.csv": b"t,acc_x\n",
    "all_cells_empty.csv": b"t,acc_x,acc_y,acc_z\n0,,,\n0.01,,,\n",
    "t_nan.csv": b"t,acc_x,acc_y,acc_z\nnan,0,0,9.8\n1,0,0,9.8\n",
    "t_hex.csv": b"t,acc_x,acc_y,acc_z\n0x10,0,0,9.8\n",
    "t_ns_too_big.csv": b"t_ns,acc_x,acc_y,acc_z\n99999999999999999999,0,0,1\n",
    "quoted.csv": b'"t","acc_x","acc_y","acc_z"\n"0","0","0","9.8"\n"0.01","0","0","9.8"\n',
    "crlf.csv": b"t,acc_x,acc_y,acc_z\r\n0,0,0,9.8\r\n0.01,0,0,9.8\r\n",
    "trailing_comma.csv": b"t,acc_x,acc_y,acc_z,\n0,0,0,9.8,\n0.01,0,0,9.8,\n",
    "latin1.csv": "t,temp (\xb0C)\n0,1\n".encode("latin-1"),
    "one_huge_line.csv": b"a" * 300_000,
    "escape_codes.csv": b"t,\x1b[31macc_x,acc_y,acc_z\n0,0,0,1\n",
    "many_columns.csv": (b"t," + b",".join(b"c%d_x" % i for i in range(500)) + b"\n0,"
                         + b",".join(b"1" for _ in range(500)) + b"\n"),
    "sfapp_text_value.txt": b"100\tACC\t1\t2\t3\n110\tACC\tx\t2\t3\n",
    "sfapp_ragged.txt": b"100\tACC\t1\t2\t3\n110\tACC\t1\t2\n",
    "sfapp_inf_time.txt": b"1e400\tACC\t1\t2\t3\n2e400\tACC\t1\t2\t3\n",
    "mcap_magic_only.mcap": b"\x89MCAP0\r\n",
    "mcap_then_noise.mcap": b"\x89MCAP0\r\n" + bytes(range(256)) * 20,
    "empty.mcap": b"",
    "csv_called.mcap": b"t,acc_x,acc_y,acc_z\n0,0,0,1\n",
    "json.csv": b'{"t": [0, 1], "acc": [1, 2]}\n',
    "html.csv": b"<html><body>404</body></html>\n",
}


@pytest.mark.parametrize("name", list(AWKWARD))
@pytest.mark.parametrize("command", ["inspect", "convert"])
def test_awkward_inputs_exit_0_or_2_with_a_short_message(tmp_path, name, command):
    p = tmp_path / name
    p.write_bytes(AWKWARD[name])
    out = ["-o", str(tmp_path / "out.csv")] if command == "convert" else []
    r = run_cli([command, str(p), *out])
    assert r.code in (0, 2), (r.code, r.err)
    assert "Traceback" not in r.err and "internal error" not in r.err
    for line in r.err.splitlines():
        assert line.isprintable() and len(line) < 700, line[:200]
    if r.code == 2:
        assert name in r.err
    _no_part_files(tmp_path)


def _no_part_files(folder: Path) -> None:
    assert not [p for p in folder.iterdir() if p.name.endswith(".part")]
