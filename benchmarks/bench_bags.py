"""Messages/s of the bag reader (rosbags → fuse's CDR batch decoder) next to the MCAP reader.

The same recording in three containers: the MCAP as given, a rosbag2 sqlite3 folder and a
ROS 1 .bag, both made with ``rosbags-convert`` (run by hand, not in CI)::

    rosbags-convert --src ../shared/data/husky_mcap --dst /tmp/husky_db3 --dst-storage sqlite3
    rosbags-convert --src ../shared/data/husky_mcap --dst /tmp/husky.bag
    python benchmarks/bench_bags.py ../shared/data/husky_mcap /tmp/husky_db3 /tmp/husky.bag

Each input is read ``--repeat`` times in this process (numba kernels warmed up first); the best
time is reported, with the messages in the file (all topics) per second.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def _messages(path: Path) -> int:
    """Messages in the bag or MCAP (all topics), counted by rosbags."""
    from rosbags.highlevel import AnyReader

    p = path
    if p.is_dir() and (p / "metadata.yaml").is_file():
        files = sorted(p.glob("*.mcap"))
        if files and not list(p.glob("*.db3")):
            p = files[0]
    with AnyReader([p]) as r:
        return int(r.message_count)


def main() -> None:
    """Read each input --repeat times and print messages/s."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("inputs", nargs="+", type=Path)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from fusecli.io import read_log

    read_log(args.inputs[0])  # warm-up: numba kernels, imports
    for path in args.inputs:
        n = _messages(path)
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            log = read_log(path)
            best = min(best, time.perf_counter() - t0)
        kind = log.meta.get("format", "?")
        streams = ", ".join(f"{k} {len(s)}" for k, s in log.items())
        print(f"{path}: {kind:8s} {n} messages in {best * 1e3:7.1f} ms = "
              f"{n / best / 1e3:8.1f} k messages/s ({streams})")


if __name__ == "__main__":
    main()
