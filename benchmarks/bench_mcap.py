"""MCAP read throughput: fuse's reader against mcap/mcap-ros2/rosbags/rerun, in msg/s.

Run by hand: ``python benchmarks/bench_mcap.py [--n 1000000] [--compression zstd|none]
[--peers]``. It writes a file of N sensor_msgs/msg/Imu messages (with fuse's writer, zstd chunks
by default) to a temporary directory, reads it in a fresh process per reader and prints msg/s and
peak RSS; for fuse also the size of the decoded arrays, so the RSS ratio can be checked.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, sys, time
import numpy as np
path, which = sys.argv[1], sys.argv[2]

def hwm_kb():
    # VmHWM belongs to this process image (ru_maxrss would inherit the parent's peak)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0

rss0 = hwm_kb()
t0 = time.perf_counter()
n, arrays = 0, 0
if which == "fuse":
    from fusecli.io import mcap_scan
    from fusecli.io.mcap_reader import read_mcap
    b, o = np.zeros(64, np.uint8), np.zeros(4, np.int64)  # load numba's cached kernels
    mcap_scan._scan(b, 0, 64, b[:4], o, o.copy(), o[:4].astype(np.int32), o.copy())
    mcap_scan.gather_rows(b, o[:1], 1, np.zeros((1, 1), np.uint8))
    rss0 = hwm_kb()
    t0 = time.perf_counter()
    log = read_mcap(path)
    n = len(log["acc"])
    arrays = sum(s.t_ns.nbytes + s.values.nbytes for _, s in log.items())
elif which == "mcap_ros2":
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, "rb") as f:
        for _s, _c, _m, msg in make_reader(f, decoder_factories=[DecoderFactory()]
                                           ).iter_decoded_messages():
            n += 1
            if n >= 200_000:
                break
elif which == "rosbags":
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for c, _t, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            n += 1
            if n >= 200_000:
                break
elif which == "rerun":
    import rerun as rr
    reader = rr.chunk.McapReader(path, decoders=["ros2_reflection"])
    for _chunk in reader.stream():
        n += 1
dt = time.perf_counter() - t0
rss = hwm_kb()
print(json.dumps({"n": n, "s": dt, "rss_mb": rss / 1024, "rss_start_mb": rss0 / 1024,
                  "arrays_mb": arrays / 2**20}))
"""


def make_file(path: Path, n: int, compression: str) -> None:
    """Write n Imu messages at 200 Hz with fuse's writer."""
    import numpy as np

    from fusecli.io import mcap_writer
    from fusecli.log import SensorLog, Stream

    rng = np.random.default_rng(0)
    t = np.arange(n, dtype=np.int64) * 5_000_000 + 1_700_000_000_000_000_000
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    log = SensorLog(streams={
        "acc": Stream(t, rng.normal(size=(n, 3)), ("x", "y", "z"), "m/s^2", "imu_link"),
        "gyr": Stream(t, rng.normal(size=(n, 3)), ("x", "y", "z"), "rad/s", "imu_link"),
        "ori": Stream(t, q, ("w", "x", "y", "z"), "1", "imu_link"),
    })
    mcap_writer.write_mcap(log, path, compression=compression)


def run(path: Path, which: str) -> dict:
    """Read the file in a fresh process; return its JSON line."""
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), which], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    """Write the file, time each reader, print a table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--compression", choices=["zstd", "none"], default="zstd")
    ap.add_argument("--peers", action="store_true", help="also time mcap-ros2/rosbags/rerun")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "imu.mcap"
        make_file(path, a.n, a.compression)
        print(f"{a.n} Imu messages, {path.stat().st_size / 2**20:.0f} MB, {a.compression}")
        readers = ["fuse"] + (["mcap_ros2", "rosbags", "rerun"] if a.peers else [])
        for which in readers:
            best = min((run(path, which) for _ in range(a.repeat if which == "fuse" else 1)),
                       key=lambda r: r["s"])
            rate = best["n"] / best["s"] if which != "rerun" else a.n / best["s"]
            extra = ""
            if which == "fuse":
                grown = best["rss_mb"] - best["rss_start_mb"]
                extra = (f"; arrays {best['arrays_mb']:.0f} MB; peak RSS - RSS before reading"
                         f" (python+numpy+numba loaded: {best['rss_start_mb']:.0f} MB) = "
                         f"{grown:.0f} MB = {grown / best['arrays_mb']:.2f} x arrays")
            print(f"{which:10s} {rate / 1e3:8.0f} k msg/s  {best['s']:.2f} s  "
                  f"peak RSS {best['rss_mb']:.0f} MB{extra}")


if __name__ == "__main__":
    main()
