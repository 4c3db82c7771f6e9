"""Reading a log input once and telling what it is, without consuming it.

``open_source(path)`` returns a ``Source``: a regular file is re-readable, so only its first
bytes are read for detection and the parser reads the file itself; stdin, a named pipe, a
process substitution (``<(cat log)``) or a device can be read only once, so it is read into a
buffer once (the first bytes checked before the rest is read) and every later step parses that
buffer. Nothing is lost to format detection and a pipe is never opened twice.

``binary_problem(head)`` recognises inputs that are not text logs — gzip/zstd/xz/bzip2/zip
archives, a ROS 2 bag (sqlite ``.db3``), a ROS 1 bag, other binary files, UTF-16 text — and says
what to do, quoting at most ~80 printable characters of the file. ``bag_folder`` does the same for
a ROS 2 bag folder (``metadata.yaml``).
"""

from __future__ import annotations

import stat
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fusecli.errors import InputError, printable
from fusecli.io.table import HEAD_BYTES, _explained, strip_bom

MCAP_MAGIC = b"\x89MCAP"


@dataclass
class Source:
    """One log input: a re-readable file (``path``) or the bytes of a stream (``data``)."""

    name: str
    head: bytes
    path: Path | None = None
    data: bytes | None = None

    @property
    def body(self) -> bytes | Path:
        """What parsers read: the buffered bytes of a stream, else the file's path."""
        if self.data is not None:
            return self.data
        assert self.path is not None
        return self.path

    def read_all(self) -> bytes:
        """The whole content (reads a regular file now; a stream's buffer as it is)."""
        if self.data is not None:
            return self.data
        assert self.path is not None
        with _explained(self.path):
            return self.path.read_bytes()


def _read_stream(fh: Any, name: str) -> tuple[bytes, bytes]:
    """(head, everything) of a stream: the head is checked before the rest is read."""
    chunks, n = [], 0
    while n < HEAD_BYTES:
        b = fh.read(HEAD_BYTES - n)
        if not b:
            break
        chunks.append(b)
        n += len(b)
    head = b"".join(chunks)
    problem = binary_problem(head)
    # /dev/zero, /dev/urandom, a gzip pipe: do not read on (bags are read: fusecli.io.bag_reader)
    if problem is not None and not head.startswith(BAG_MAGICS):
        raise InputError(problem, where=name)
    rest = fh.read() if len(head) == HEAD_BYTES else b""
    return head, head + rest if rest else head


def read_stdin(stdin: Any = None) -> Source:
    """Read standard input (a binary stream: ``sys.stdin.buffer``) once into a Source."""
    stream = stdin if stdin is not None else getattr(sys.stdin, "buffer", sys.stdin)
    if stream is None:
        raise InputError("standard input is closed", where="-",
                         hint="pipe the data in (cat log.csv | fuse …) or name the file")
    try:
        head, data = _read_stream(stream, "<stdin>")
    except (OSError, ValueError) as err:  # closed or unreadable descriptor
        raise InputError(f"cannot read standard input: {getattr(err, 'strerror', None) or err}",
                         where="-", hint="pipe the data in or name the file") from None
    return Source("<stdin>", strip_bom(head), data=strip_bom(data))


def open_source(path: str | Path, *, stdin: Any = None) -> Source:
    """Open a log input for detection and parsing (see the module docstring)."""
    if str(path) == "-":
        return read_stdin(stdin)
    p = Path(path)
    with _explained(p):
        mode = p.stat().st_mode
    if stat.S_ISDIR(mode):
        raise InputError("is a folder", where=str(p))
    if stat.S_ISREG(mode):
        with _explained(p), p.open("rb") as fh:
            head = fh.read(HEAD_BYTES)
        return Source(str(p), strip_bom(head), path=p)
    # a FIFO, /dev/fd/N of a process substitution, a device: readable once
    with _explained(p), p.open("rb") as fh:
        head, data = _read_stream(fh, str(p))
    return Source(str(p), strip_bom(head), data=strip_bom(data))


# --------------------------------------------------------------------------- binary inputs

#: leading bytes of the bags fuse reads through rosbags (ROS 1 .bag, rosbag2 sqlite3 .db3)
BAG_MAGICS = (b"#ROSBAG V2.0", b"SQLite format 3\x00")

_CONVERT = ("convert it with `rosbags-convert` (rosbags-convert --src BAG --dst OUT "
            "--dst-storage mcap, then pass OUT) or pass the .mcap")
_ROS2_BAG = "a ROS 2 bag (sqlite): " + _CONVERT

#: leading bytes → what the file is and what to do
_MAGIC: list[tuple[bytes, str]] = [
    (b"\x1f\x8b", "looks like gzip-compressed data: decompress it first (gunzip -k FILE, or "
                  "zcat FILE | fuse … -)"),
    (b"\x28\xb5\x2f\xfd", "looks like zstd-compressed data: decompress it first (zstd -d "
                          "FILE, or zstdcat FILE | fuse … -)"),
    (b"\xfd7zXZ\x00", "looks like xz-compressed data: decompress it first (unxz -k FILE)"),
    (b"BZh", "looks like bzip2-compressed data: decompress it first (bunzip2 -k FILE)"),
    (b"PK\x03\x04", "looks like a zip archive: unpack it first and pass the log inside"),
    (b"#ROSBAG V2.0", "a ROS 1 bag, read only with input format auto or mcap (not as a "
                      "text table): drop the mapping's format: key"),
    (b"SQLite format 3\x00", "an SQLite database, not a log; if it is a ROS 2 bag (.db3), "
                             + _CONVERT),
    (b"PAR1", "looks like a Parquet file: export it as CSV"),
    (b"\x89HDF\r\n\x1a\n", "looks like an HDF5 file: export the data as CSV"),
    (b"\x7fELF", "looks like a program (ELF), not a log"),
    (b"%PDF", "looks like a PDF document, not a log"),
    (b"\x89PNG", "looks like a PNG image, not a log"),
    (b"\xff\xd8\xff", "looks like a JPEG image, not a log"),
    (b"\xff\xfe", "is UTF-16 text: save it as UTF-8 (iconv -f UTF-16 -t UTF-8 FILE)"),
    (b"\xfe\xff", "is UTF-16 text: save it as UTF-8 (iconv -f UTF-16 -t UTF-8 FILE)"),
]


def binary_problem(head: bytes) -> str | None:
    """What is wrong with a binary (non-text) input, or None for text and MCAP."""
    if not head or head.startswith(MCAP_MAGIC):
        return None
    for magic, what in _MAGIC:
        if head.startswith(magic):
            return what
    sample = head[:4096]
    if b"\x00" in sample or _undecodable_fraction(sample) > 0.1:
        return (f"binary data, not a text log (starts with {printable(_quote(sample), 80)}); "
                "fuse reads CSV/text logs and ROS 2 MCAP")
    return None


def sqlite_tables(path: Path) -> set[str]:
    """The table names of an SQLite file opened read-only (empty when it cannot be read)."""
    import sqlite3

    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
        finally:
            con.close()
    except sqlite3.Error:
        return set()


def sqlite_problem(path: Path) -> str:
    """Message for an SQLite file: a ROS 2 bag (tables topics + messages) or another database."""
    tables = sqlite_tables(path)
    if {"topics", "messages"} <= tables or path.suffix == ".db3":
        return _ROS2_BAG
    return "an SQLite database, not a log; export the data as CSV"


def _undecodable_fraction(sample: bytes) -> float:
    text = sample.decode("utf-8", errors="replace")
    if not text:
        return 0.0
    bad = sum(1 for ch in text if ch == "\ufffd" or (ord(ch) < 32 and ch not in "\t\r\n\f\v"))
    return bad / len(text)


def _quote(sample: bytes) -> str:
    return repr(sample[:60])[1:]


def check_binary(source: Source) -> None:
    """Raise an InputError for a binary input (with a bounded, printable message)."""
    problem = binary_problem(source.head)
    if problem is None:
        return
    if source.head.startswith(b"SQLite format 3\x00") and source.path is not None:
        problem = sqlite_problem(source.path)
    raise InputError(problem, where=source.name)


# --------------------------------------------------------------------------- bag folders

def bag_folder(path: Path) -> tuple[str, list[Path]] | None:
    """(storage, data files) of a ROS 2 bag folder (``metadata.yaml``), else None."""
    meta = path / "metadata.yaml"
    if not meta.is_file():
        return None
    try:
        text = meta.read_text(errors="replace")[:1 << 20]
    except OSError:
        return None
    if "rosbag2_bagfile_information" not in text:
        return None
    storage = "sqlite3" if "storage_identifier: sqlite3" in text else (
        "mcap" if "storage_identifier: mcap" in text else "")
    listed = _listed_files(path, text)
    files = listed if listed else sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
    if not storage:
        storage = "mcap" if files and all(f.suffix == ".mcap" for f in files) else "sqlite3"
    return storage, files


def _listed_files(path: Path, text: str) -> list[Path]:
    """The .mcap/.db3 files metadata.yaml lists (``relative_file_paths``) that are there: only
    they are the bag (another .mcap beside them, e.g. a trajectory.mcap written into the
    folder, is not), or [] when it lists none."""
    import yaml

    try:
        info = (yaml.safe_load(text) or {}).get("rosbag2_bagfile_information") or {}
        rel = info.get("relative_file_paths") or []
    except (yaml.YAMLError, AttributeError):
        return []
    if not isinstance(rel, list):
        return []
    out = []
    for r in rel:
        f = path / str(r)
        if not f.is_file():  # early rosbag2 wrote the paths with the bag's own folder first
            f = path / Path(str(r)).name
        if f.suffix in (".mcap", ".db3") and f.is_file() and f not in out:
            out.append(f)
    return out


def bag_folder_files(path: Path) -> list[Path] | None:
    """The .mcap files of a ROS 2 bag folder to read; an InputError for a sqlite bag."""
    bag = bag_folder(path)
    if bag is None:
        return None
    storage, files = bag
    mcaps = [f for f in files if f.suffix == ".mcap"]
    if storage == "mcap" and mcaps:
        return mcaps
    raise InputError(f"is a ROS 2 bag folder (storage {storage or 'unknown'}); "
                     + _CONVERT, where=str(path))
