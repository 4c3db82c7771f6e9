"""A streaming scanner of MCAP files that tolerates truncation.

The file is read front to back in blocks (never the summary section, so a file a crashed recorder
left behind reads as far as it goes). Top-level records and the records inside (uncompressed,
zstd or lz4) chunks are located by a numba kernel; schemas and channels are parsed in Python and
messages are handed on in batches as arrays of payload offsets into the decompressed buffer, so no
Python work is done per message. A chunk cut by the end of the file is decompressed as far as its
bytes go and the complete messages in it are kept.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numba import njit

MAGIC = b"\x89MCAP0\r\n"
BLOCK = 8 << 20
_CAP = 1 << 16
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_DATA_END = 0x0F
_OP_NAMES = {OP_HEADER: "header", OP_FOOTER: "footer", OP_SCHEMA: "schema",
             OP_CHANNEL: "channel", OP_MESSAGE: "message", OP_CHUNK: "chunk"}


class McapFormatError(ValueError):
    """The bytes are not an MCAP file (bad magic, empty, header missing)."""


class McapJoinedError(McapFormatError):
    """Another MCAP file follows this one's footer (files joined with ``cat``)."""

    def __init__(self, msg: str, begins_at: int):
        super().__init__(msg)
        self.begins_at = begins_at


class McapCorruptError(McapFormatError):
    """The record structure is broken beyond resynchronising (a length past the file's end)."""


#: longest record believed: longer ones are damage, not a recording cut short (whose last
#: record may well claim more bytes than the cut file has)
MAX_RECORD = 1 << 36
#: largest uncompressed chunk believed (a chunk header claiming more is damaged)
MAX_CHUNK = 1 << 32


@njit(cache=True, nogil=True)
def _scan(buf, start, end, ops, pos, lens, chan, logt):  # pragma: no cover - numba
    """Locate complete records in buf[start:end]; return (count, position after the last)."""
    cap = ops.shape[0]
    n = 0
    p = start
    while n < cap and p + 9 <= end:
        length = np.uint64(0)
        for i in range(8):
            length |= np.uint64(buf[p + 1 + i]) << np.uint64(8 * i)
        if length > np.uint64(end - p - 9):
            break
        ln = np.int64(length)
        op = buf[p]
        ops[n] = op
        pos[n] = p + 9
        lens[n] = ln
        if op == 5 and ln >= 22:
            chan[n] = np.int32(buf[p + 9]) | (np.int32(buf[p + 10]) << 8)
            t = np.uint64(0)
            for i in range(8):
                t |= np.uint64(buf[p + 15 + i]) << np.uint64(8 * i)
            logt[n] = np.int64(t)
        n += 1
        p += 9 + ln
    return n, p


@njit(cache=True, nogil=True)
def gather_rows(buf, offsets, length, out):  # pragma: no cover - numba
    """Copy buf[offsets[i]:offsets[i]+length] into out[i] for every i."""
    for i in range(offsets.shape[0]):
        o = offsets[i]
        for j in range(length):
            out[i, j] = buf[o + j]


@dataclass(frozen=True)
class Schema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class Batch:
    """Messages located in one buffer: payload offsets/lengths, channel ids and log times."""

    buf: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray
    channels: np.ndarray
    log_time: np.ndarray


@dataclass
class ScanState:
    """What the scan found besides messages: profile, completeness, counts, problems."""

    profile: str = ""
    complete: bool = False
    messages: int = 0
    lost_chunks: int = 0
    damaged: int = 0
    #: messages estimated lost in damaged stretches inside chunks
    skipped_messages: int = 0
    notes: list[str] = field(default_factory=list)


class McapRecordError(McapCorruptError):
    """A record body shorter than its fields (a damaged length or field)."""


def _need(b: bytes | memoryview, p: int, n: int) -> None:
    if p < 0 or p + n > len(b):
        raise McapRecordError(f"a field at byte {p} of the record needs {n} bytes but the "
                              f"record has {len(b)}")


def _string(b: bytes | memoryview, p: int) -> tuple[str, int]:
    _need(b, p, 4)
    (n,) = struct.unpack_from("<I", b, p)
    _need(b, p + 4, n)
    return bytes(b[p + 4 : p + 4 + n]).decode("utf-8", "replace"), p + 4 + n


def parse_schema(body: memoryview) -> Schema:
    """Decode a Schema record body."""
    _need(body, 0, 2)
    (sid,) = struct.unpack_from("<H", body, 0)
    name, p = _string(body, 2)
    enc, p = _string(body, p)
    _need(body, p, 4)
    (n,) = struct.unpack_from("<I", body, p)
    _need(body, p + 4, n)
    return Schema(sid, name, enc, bytes(body[p + 4 : p + 4 + n]))


def parse_channel(body: memoryview) -> Channel:
    """Decode a Channel record body."""
    _need(body, 0, 4)
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, p = _string(body, 4)
    enc, p = _string(body, p)
    _need(body, p, 4)
    (n,) = struct.unpack_from("<I", body, p)
    p += 4
    end = p + n
    _need(body, p, n)
    meta: dict[str, str] = {}
    while p < end:
        k, p = _string(body, p)
        v, p = _string(body, p)
        meta[k] = v
    return Channel(cid, sid, topic, enc, meta)


def _decompress(kind: str, data: bytes | memoryview, size: int, partial: bool) -> bytes | None:
    """The chunk's records; None for an unknown compression; raises ValueError when corrupt."""
    try:
        return _decompress_raw(kind, data, size, partial)
    except MemoryError:
        raise ValueError(f"an uncompressed size of {size} bytes") from None
    except Exception as err:  # zstandard.ZstdError, lz4's RuntimeError: corrupt data
        if kind in ("zstd", "lz4"):
            raise ValueError(f"corrupt {kind} data ({err})") from None
        raise


def _decompress_raw(kind: str, data: bytes | memoryview, size: int, partial: bool
                    ) -> bytes | None:
    if kind == "":
        return bytes(data)
    if kind == "zstd":
        import zstandard

        if partial:
            try:
                return zstandard.ZstdDecompressor().decompressobj().decompress(bytes(data))
            except zstandard.ZstdError:
                return b""
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if kind == "lz4":
        import lz4.frame

        if partial:
            try:
                return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
            except RuntimeError:
                return b""
        return lz4.frame.decompress(bytes(data))
    return None


def _cut_record(inner: np.ndarray, p: int) -> bool:
    """Whether the record at p looks like the last one of a chunk cut by the file's end."""
    rest = len(inner) - p
    if rest < 9:
        return True
    length = int(inner[p + 1 : p + 9].view("<u8")[0])
    return 1 <= int(inner[p]) <= OP_DATA_END + 1 and length + 9 > rest and length < MAX_CHUNK


def _resync(inner: np.ndarray, p: int, t0: int, t1: int, channels: set[int]) -> int | None:
    """Offset of the next plausible message record at or after p (None: none is left).

    Plausible: opcode 5, a length that fits, a declared channel id, a log time within the
    chunk's time range, and followed by the end of the records or another such header.
    """
    n = len(inner)
    cands = np.flatnonzero(inner[p : max(p, n - 31)] == OP_MESSAGE) + p

    def ok(c: int) -> bool:
        if c + 31 > n:
            return c == n
        length = int(inner[c + 1 : c + 9].view("<u8")[0])
        if length < 22 or length > n - c - 9:
            return False
        cid = int(inner[c + 9]) | (int(inner[c + 10]) << 8)
        t = int(inner[c + 15 : c + 23].view("<u8")[0])
        return (not channels or cid in channels) and (t0 <= t <= t1 or not t1)

    for c in cands.tolist():
        if ok(c):
            nxt = c + 9 + int(inner[c + 1 : c + 9].view("<u8")[0])
            if nxt == n or (nxt + 31 <= n and inner[nxt] == OP_MESSAGE and ok(nxt)) \
                    or (nxt < n and nxt + 31 > n):
                return c
    return None


class Scanner:
    """Iterate the schemas, channels and message batches of an MCAP file, front to back."""

    def __init__(self, path: Path, *, data: bytes | None = None):
        self.path = path
        self.data = data
        self.state = ScanState()
        self._ops = np.empty(_CAP, np.uint8)
        self._pos = np.empty(_CAP, np.int64)
        self._len = np.empty(_CAP, np.int64)
        self._chan = np.zeros(_CAP, np.int32)
        self._logt = np.zeros(_CAP, np.int64)
        self._channel_ids: set[int] = set()

    def __iter__(self) -> Iterator[Schema | Channel | Batch]:
        f: BinaryIO
        with (io.BytesIO(self.data) if self.data is not None else self.path.open("rb")) as f:
            size = len(self.data) if self.data is not None else os.fstat(f.fileno()).st_size
            yield from self._scan_file(f, size)

    def _scan_file(self, f: BinaryIO, size: int) -> Iterator[Schema | Channel | Batch]:
        """Records of the open file ``f`` of ``size`` bytes, front to back."""
        head = f.read(len(MAGIC))
        if not head:
            raise McapFormatError("the file is empty")
        if head[:5] != MAGIC[:5]:
            raise McapFormatError("the file does not start with the MCAP magic bytes")
        carry = b""
        seen_header = False
        offset = len(head)  # file offset of the end of what has been read
        while True:
            data = f.read(BLOCK)
            offset += len(data)
            buf = carry + data if carry else data
            arr = np.frombuffer(buf, np.uint8)
            p, done = 0, False
            for item in self._records(arr, 0, len(arr), top=True, base=offset - len(buf)):
                if isinstance(item, int):
                    p = item
                elif item == "footer":
                    done = True
                elif item == "header":
                    seen_header = True
                else:
                    yield item
                if done:
                    break
            if not seen_header:
                raise McapFormatError("the MCAP header record is missing or cut")
            if done:
                self._refuse_concatenated(f, offset - len(buf) + p, size)
                self.state.complete = True
                return
            carry = buf[p:]
            if not data:
                break
            if len(carry) >= 9:
                (need,) = struct.unpack_from("<Q", carry, 1)
                start = offset - len(carry)
                if need > MAX_RECORD:
                    k = carry.find(MAGIC)
                    also = (f"; an MCAP file begins at byte {start + k}: were two files "
                            "joined? pass each as its own LOG argument" if k >= 0 else "")
                    raise McapCorruptError(
                        f"the record at byte {start} (opcode {carry[0]:#04x}) claims "
                        f"{need} bytes (the file has {size}){also}")
                if need + 9 > BLOCK:
                    more = f.read(min(need + 9 - len(carry), size - offset))
                    offset += len(more)
                    carry += more
        if len(carry) >= 9 and carry[0] == OP_CHUNK:
            yield from self._partial_chunk(memoryview(carry)[9:], at=offset - len(carry))

    @staticmethod
    def _refuse_concatenated(f: BinaryIO, at: int, size: int) -> None:
        """After the footer only the closing magic may follow: another file's opening magic
        there means two MCAP files were joined, whose second part would be silently lost."""
        if size - at <= 64:
            return
        f.seek(at)
        tail = f.read(min(size - at, 1 << 16))
        k = tail.find(MAGIC)
        if k >= 0 and tail.find(MAGIC, k + 1) == k + len(MAGIC):
            k += len(MAGIC)  # this file's closing magic, then the next file's opening one
        if k >= 0 and at + k + len(MAGIC) < size:  # not just this file's closing magic
            raise McapJoinedError(
                f"the file goes on after its footer: another MCAP file begins at byte "
                f"{at + k} ({size - at - k} more bytes), whose messages would be lost",
                at + k)

    def _records(self, arr: np.ndarray, start: int, end: int, *, top: bool, base: int = 0):
        """Yield records of arr[start:end]; ints report how far complete records reached.

        ``base`` is the file offset of arr[0] (top level) or of the chunk (inside a chunk).
        A record too short for its fields is damage: at the top level an McapCorruptError
        naming its byte offset, inside a chunk a damaged-chunk note (the chunk's other records
        are kept).
        """
        p = start
        while True:
            n, p_next = _scan(
                arr, p, end, self._ops, self._pos, self._len, self._chan, self._logt
            )
            ops = self._ops[:n].copy()
            pos, lens = self._pos[:n].copy(), self._len[:n].copy()
            chan, logt = self._chan[:n].copy(), self._logt[:n].copy()
            others = np.flatnonzero(ops != OP_MESSAGE)
            prev = 0
            for k in [*others.tolist(), n]:
                if k > prev:
                    yield from self._batch(arr, pos[prev:k], lens[prev:k], chan[prev:k],
                                           logt[prev:k])
                prev = k + 1
                if k == n:
                    break
                body = memoryview(arr)[pos[k] : pos[k] + lens[k]]
                op = int(ops[k])
                try:
                    if op == OP_HEADER:
                        self.state.profile, _ = _string(body, 0)
                        parsed = "header"
                    elif op == OP_SCHEMA:
                        parsed = parse_schema(body)
                    elif op == OP_CHANNEL:
                        parsed = parse_channel(body)
                        self._channel_ids.add(parsed.id)
                    else:
                        parsed = None
                except (McapRecordError, struct.error) as err:
                    name = _OP_NAMES.get(op, f"opcode {op:#04x}")
                    if top:
                        raise McapCorruptError(
                            f"the {name} record at byte {base + int(pos[k]) - 9} (length "
                            f"{int(lens[k])}) is malformed: {err}") from None
                    self._damaged(f"a malformed {name} record in the chunk at byte {base}",
                                  lost=False)
                    continue
                if parsed is not None:
                    yield parsed
                elif op == OP_CHUNK and top:
                    yield from self._chunk(body, partial=False, at=base + int(pos[k]) - 9)
                elif op in (OP_FOOTER, OP_DATA_END) and top:
                    yield int(pos[k] + lens[k])
                    yield "footer"
                    return
            p = p_next
            yield p
            if n < _CAP:
                return

    def _batch(self, arr, pos, lens, chan, logt) -> Iterator[Batch]:
        ok = lens >= 22
        if not ok.all():
            self.state.notes.append(f"{int((~ok).sum())} malformed message records skipped")
            pos, lens, chan, logt = pos[ok], lens[ok], chan[ok], logt[ok]
        if len(pos):
            self.state.messages += len(pos)
            yield Batch(arr, pos + 22, lens - 22, chan, logt)

    def _chunk(self, body: memoryview, *, partial: bool, at: int = -1
               ) -> Iterator[Schema | Channel | Batch]:
        if len(body) < 28:
            self.state.lost_chunks += 1
            return
        (size,) = struct.unpack_from("<Q", body, 16)
        try:
            kind, p = _string(body, 28)
            _need(body, p, 8)
            (nrec,) = struct.unpack_from("<Q", body, p)
        except (struct.error, McapRecordError):
            self.state.lost_chunks += 1
            return
        data = body[p + 8 : p + 8 + nrec]
        try:
            if size > MAX_CHUNK and not partial:
                raise ValueError(f"an uncompressed size of {size} bytes")
            raw = _decompress(kind, data, min(size, MAX_CHUNK), partial)
        except ValueError as err:
            self._damaged(str(err))
            return
        if raw is None:
            self.state.lost_chunks += 1
            self.state.notes.append(f"chunk with unsupported compression {kind!r} skipped")
            return
        (crc,) = struct.unpack_from("<I", body, 24)
        if crc and not partial and zlib.crc32(raw) != crc:  # 0: the writer gave no CRC
            self._damaged(f"{kind or 'uncompressed'} data that does not match its CRC")
            return
        inner = np.frombuffer(raw, np.uint8)
        t0, t1 = struct.unpack_from("<QQ", body, 0)
        # file offset of inner[0] when the records are stored as they are
        data_at = at + 9 + p + 8 if kind == "" and at >= 0 else -1
        start, before, skipped = 0, self.state.messages, []
        while True:
            end = start
            for item in self._records(inner, start, len(inner), top=False, base=at):
                if isinstance(item, int):
                    end = item
                elif not isinstance(item, str):
                    yield item
            if end >= len(inner) or (partial and _cut_record(inner, end)):
                break
            nxt = _resync(inner, end + 1, t0, t1, self._channel_ids)
            skipped.append((end, (nxt if nxt is not None else len(inner)) - end))
            if nxt is None:
                break
            start = nxt
        if skipped:
            got = self.state.messages - before
            good = len(inner) - sum(n for _, n in skipped)
            est = round(sum(n for _, n in skipped) * got / good) if got and good > 0 else 0
            self.state.skipped_messages += est
            self.state.damaged += 1
            where = ", ".join(
                f"{n} bytes at byte {data_at + o if data_at >= 0 else o}" for o, n in skipped[:4])
            if len(skipped) > 4:
                where += f" and {len(skipped) - 4} more"
            self.state.notes.append(
                f"damaged chunk(s) skipped (a record length past the chunk's end: in the "
                f"chunk at byte {at}, {where}"
                + ("" if data_at >= 0 else " of its decompressed records")
                + f"); about {est} messages lost there, {got} read from the chunk")

    def _damaged(self, what: str, *, lost: bool = True) -> None:
        """Count a damaged chunk and note it once per kind of damage (a warning of the log)."""
        if lost:
            self.state.lost_chunks += 1
        self.state.damaged += 1
        note = f"damaged chunk(s) skipped ({what}); the messages in them are lost"
        if note not in self.state.notes:
            self.state.notes.append(note)

    def _partial_chunk(self, body: memoryview, *, at: int = -1
                       ) -> Iterator[Schema | Channel | Batch]:
        before = self.state.messages
        yield from self._chunk(body, partial=True, at=at)
        if self.state.messages == before:
            self.state.lost_chunks += 1
