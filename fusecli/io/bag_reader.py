"""Read ROS bags through ``rosbags``: rosbag2 (sqlite3 ``.db3`` or mcap storage) and ROS 1 ``.bag``.

``rosbags`` (pure Python, well kept) opens the bag and hands out raw payloads; fuse's own batch
decoder — the MCAP reader's ``_Reader`` (numpy views on CDR layouts, ``fusecli.io.mcap_decode``)
— turns them into streams. So the default streams per message type (sensor_msgs Imu,
MagneticField, NavSatFix, JointState, nav_msgs Odometry, geometry_msgs TwistStamped), the
mapping syntax (``topic``, ``fields``, ``unit``, ``components``, ``axes``), ``time: header|log``
and the warnings are exactly those of ``fusecli.io.mcap_reader``.

ROS 1 payloads are packed (no alignment, no encapsulation header, strings without NUL): each
gets ``cdr.ROS1_HEADER`` in front, which ``cdr.walk`` follows with alignment 1. Message
definitions come from the bag (ROS 1 connection headers, rosbag2 ``message_definitions``);
older sqlite bags without them use the definitions of rosbags' type store (ROS 2 Humble,
ROS 1 Noetic) for the standard types. Only the topics a stream is read from are fetched.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fusecli.errors import InputError
from fusecli.io.cdr import ROS1_HEADER
from fusecli.io.mcap_scan import Batch, Channel, ScanState, Schema
from fusecli.log import SensorLog

#: messages decoded per batch (bounded memory; large enough to amortise numpy work)
BATCH = 1 << 16
ROS1_MAGIC = b"#ROSBAG V2.0"
SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass
class _Scan:
    """What ``_Reader.result`` asks of a scan: its state."""

    state: ScanState


def bag_kind(path: Path, head: bytes = b"") -> str | None:
    """``"ros1"`` for a ROS 1 bag, ``"ros2"`` for a rosbag2 folder or .db3 file, else None."""
    if path.is_dir():
        meta = path / "metadata.yaml"
        return "ros2" if meta.is_file() else None
    if head.startswith(ROS1_MAGIC) or (not head and path.suffix.lower() == ".bag"):
        return "ros1"
    if path.suffix.lower() == ".db3" and (not head or head.startswith(SQLITE_MAGIC)):
        return "ros2"
    if head.startswith(SQLITE_MAGIC) and _has_bag_tables(path):
        return "ros2"
    return None


def _has_bag_tables(path: Path) -> bool:
    from fusecli.io.sniff import sqlite_tables

    return {"topics", "messages"} <= sqlite_tables(path)


def _msgdef(conn: Any, ros: str, stores: dict[str, Any]) -> tuple[str, str]:
    """(schema encoding, text) of a connection: the bag's own, else rosbags' type store's."""
    md = getattr(conn, "msgdef", None)
    data = getattr(md, "data", md if isinstance(md, str) else "") or ""
    fmt = str(getattr(getattr(md, "format", None), "name", "MSG"))
    if data and fmt in ("MSG", "NONE"):
        return "ros2msg", data
    try:
        from rosbags.typesys import Stores, get_typestore

        if ros not in stores:
            stores[ros] = get_typestore(Stores.ROS1_NOETIC if ros == "ros1"
                                        else Stores.ROS2_HUMBLE)
        text, _ = stores[ros].generate_msgdef(conn.msgtype, ros_version=1 if ros == "ros1"
                                              else 2)
        return "ros2msg", text
    except Exception:  # a type rosbags does not know: the topic is listed, not read
        return ("ros2idl" if fmt == "IDL" else "unknown"), ""


def _open(path: Path, ros: str) -> Any:
    if ros == "ros1":
        from rosbags.rosbag1 import Reader as Reader1

        return Reader1(path)
    from rosbags.rosbag2 import Reader as Reader2

    return Reader2(path)


def _batch(datas: list[bytes], cids: list[int], times: list[int], ros1: bool) -> Batch:
    """One Batch over the payloads (ROS 1 ones each behind ROS1_HEADER)."""
    if ros1:
        buf = ROS1_HEADER.join([b"", *datas])
        lengths = np.fromiter(map(len, datas), np.int64, len(datas)) + len(ROS1_HEADER)
    else:
        buf = b"".join(datas)
        lengths = np.fromiter(map(len, datas), np.int64, len(datas))
    offsets = np.zeros(len(datas), np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    return Batch(np.frombuffer(buf, np.uint8), offsets, lengths,
                 np.asarray(cids, np.int32), np.asarray(times, np.int64))


def _errors() -> tuple[type[BaseException], ...]:
    from rosbags.rosbag1 import ReaderError as Error1
    from rosbags.rosbag2 import ReaderError as Error2

    return (Error1, Error2)


def read_bag(path: str | Path, mapping: dict | None = None, *,
             time_source: str = "header", name: str | None = None) -> SensorLog:
    """Read a rosbag2 folder / .db3 file or a ROS 1 .bag into a SensorLog (as MCAP is read).

    ``name`` stands for the bag in messages (a bag from stdin is read from a temporary file).
    """
    from fusecli.io.mcap_reader import _Reader

    path = Path(path)
    if not path.exists():
        raise InputError("file not found", where=str(path), hint="check the path")
    head = b""
    if path.is_file():
        with path.open("rb") as fh:
            head = fh.read(16)
    ros = bag_kind(path, head)
    if ros is None:
        raise InputError("not a ROS bag (no metadata.yaml, not a .db3 or ROS 1 .bag)",
                         where=str(path), hint="pass a rosbag2 folder, a .db3 or a .bag file")
    shown = Path(name) if name is not None else path
    reader = _Reader(shown, mapping, time_source)
    state = ScanState(profile=ros, complete=True)
    stores: dict[str, Any] = {}
    try:
        bag = _open(path, ros)
        with bag:
            ids: dict[int, int] = {}
            for i, conn in enumerate(bag.connections):
                ids[conn.id] = i
                enc, text = _msgdef(conn, ros, stores)
                reader.schemas[i] = Schema(i, conn.msgtype, enc, text.encode())
                msg_enc = "ros1" if ros == "ros1" else str(
                    getattr(getattr(conn, "ext", None), "serialization_format", "cdr"))
                reader.add_channel(Channel(i, i, conn.topic, msg_enc, {}))
            wanted = [c for c in bag.connections if reader.chans.get(ids[c.id]) is not None]
            if wanted:
                state.messages = _feed(reader, bag.messages(connections=wanted), ids,
                                       ros == "ros1")
    except _errors() as e:
        raise InputError(f"cannot read the {'ROS 1 bag' if ros == 'ros1' else 'rosbag2 bag'}"
                         f": {e}", where=str(shown),
                         hint="the bag is damaged or of a version rosbags cannot read; "
                              "`rosbags-convert` or `ros2 bag reindex` may repair it") from None
    except OSError as e:
        raise InputError(f"cannot read the bag: {e.strerror or e}", where=str(shown),
                         hint="check permissions and the disk") from None
    log = reader.result(_Scan(state))
    log.meta["format"] = "rosbag1" if ros == "ros1" else "rosbag2"
    return log


def _feed(reader: Any, messages: Iterable[tuple[Any, int, bytes]], ids: dict[int, int],
          ros1: bool) -> int:
    """Hand the messages to the reader in batches; return how many there were."""
    datas: list[bytes] = []
    cids: list[int] = []
    times: list[int] = []
    total = 0
    for conn, t, raw in messages:
        datas.append(raw)
        cids.append(ids[conn.id])
        times.append(t)
        if len(datas) >= BATCH:
            reader.add_batch(_batch(datas, cids, times, ros1))
            total += len(datas)
            datas, cids, times = [], [], []
    if datas:
        reader.add_batch(_batch(datas, cids, times, ros1))
        total += len(datas)
    return total
