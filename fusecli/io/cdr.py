"""ROS 2 message definitions (ros2msg text) and the CDR layout of serialised messages.

``parse_msgdef`` turns a schema as stored in MCAP (the main ``.msg`` text, then each dependency
after a line of ``=`` and ``MSG: pkg/Type``) into field lists. ``walk`` follows one serialised
message (XCDR1, 8-byte alignment, or plain XCDR2, 4-byte alignment; both endiannesses) and
returns its ``Layout``: the byte offset of every leaf field and the positions of the u32 length
words (string lengths, sequence counts) that decided those offsets. Two messages of equal length
whose length words are equal have the same layout, which lets the reader decode whole batches
with numpy views. ``encode`` serialises one message from nested dicts (used by the writer to
build a template that is then filled column-wise).

ROS 1 messages (packed, no alignment, strings without a terminating NUL, no encapsulation header)
are walked the same way once ``ROS1_HEADER`` (a made-up encapsulation kind, ``ROS1_KIND``) is put
in front of each: the bag reader does that, so one decoder serves MCAP, rosbag2 and ROS 1 bags.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

#: primitive ROS type -> (numpy kind+size, size in bytes)
PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("u1", 1),
    "byte": ("u1", 1),
    "char": ("u1", 1),
    "uint8": ("u1", 1),
    "int8": ("i1", 1),
    "uint16": ("u2", 2),
    "int16": ("i2", 2),
    "uint32": ("u4", 4),
    "int32": ("i4", 4),
    "uint64": ("u8", 8),
    "int64": ("i8", 8),
    "float32": ("f4", 4),
    "float64": ("f8", 8),
}

_BUILTINS = {
    "time": "builtin_interfaces/Time",
    "duration": "builtin_interfaces/Duration",
    "Header": "std_msgs/Header",
}
_TIME_FIELDS = [("int32", "sec"), ("uint32", "nanosec")]
_FIELD_RE = re.compile(r"^([\w/]+)(<=\d+)?(\[(<=)?(\d*)\])?\s+(\w+)(\s+.*)?$")


#: encapsulation kind fuse gives ROS 1 payloads (not a CDR kind): packed fields, little-endian
ROS1_KIND = 0xF1
#: the 4 bytes put in front of a ROS 1 payload so that it walks like a CDR message
ROS1_HEADER = bytes((0, ROS1_KIND, 0, 0))


class CdrError(ValueError):
    """A schema or a serialised message fuse cannot follow."""


@dataclass(frozen=True)
class FieldDef:
    """One field of a message type: base type, array kind (None/'fixed'/'seq') and length."""

    name: str
    type: str
    array: str | None = None
    length: int = 0


@dataclass(frozen=True)
class Leaf:
    """Where a leaf field sits in one message: byte offset, numpy kind ('str' for text), count."""

    offset: int
    kind: str
    count: int
    is_array: bool


@dataclass
class Layout:
    """Leaf offsets of one serialised message plus the length words that determined them."""

    leaves: dict[str, Leaf] = field(default_factory=dict)
    length_words: list[int] = field(default_factory=list)
    ref: list[int] = field(default_factory=list)
    kind: int = 1
    end: int = 0
    little: bool = True


def normalise(name: str) -> str:
    """Canonical type name ``pkg/Type`` (drops ``/msg/``)."""
    name = _BUILTINS.get(name, name)
    parts = name.split("/")
    if len(parts) == 3:
        return f"{parts[0]}/{parts[2]}"
    return name


def parse_msgdef(msgtype: str, text: str) -> dict[str, list[FieldDef]]:
    """Parse a ros2msg schema (with its ``MSG:`` dependency sections) into field lists by type."""
    defs: dict[str, list[FieldDef]] = {
        "builtin_interfaces/Time": [FieldDef(n, t) for t, n in _TIME_FIELDS],
        "builtin_interfaces/Duration": [FieldDef(n, t) for t, n in _TIME_FIELDS],
    }
    current = normalise(msgtype)
    sections: list[tuple[str, list[str]]] = [(current, [])]
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if set(line) == {"="}:
            sections.append(("", []))
            continue
        if line.startswith("MSG:"):
            sections[-1] = (normalise(line[4:].strip()), sections[-1][1])
            continue
        sections[-1][1].append(line)
    for name, lines in sections:
        if not name:
            continue
        pkg = name.split("/")[0]
        fields: list[FieldDef] = []
        for line in lines:
            m = _FIELD_RE.match(line)
            if not m:
                if "=" in line:  # a constant such as `int8 STATUS_FIX=0`
                    continue
                raise CdrError(f"cannot parse schema line {line!r} of {name}")
            base, _bound, arr, bounded, num, fname, rest = m.groups()
            if (rest is not None and rest.strip().startswith("=")) or "=" in fname:
                continue
            if base not in PRIMITIVES and base not in ("string", "wstring"):
                base = normalise(base) if "/" in base or base in _BUILTINS else f"{pkg}/{base}"
            if arr is None:
                fields.append(FieldDef(fname, base))
            elif num and not bounded:
                fields.append(FieldDef(fname, base, "fixed", int(num)))
            else:
                fields.append(FieldDef(fname, base, "seq"))
        defs[name] = fields
    return defs


def _check(defs: dict[str, list[FieldDef]], name: str) -> list[FieldDef]:
    try:
        return defs[name]
    except KeyError:
        raise CdrError(f"schema has no definition of {name}") from None


def field_paths(defs: dict[str, list[FieldDef]], msgtype: str, prefix: str = "") -> list[str]:
    """All leaf field paths of a type (arrays written ``name[]``), for error messages."""
    out: list[str] = []
    for f in _check(defs, normalise(msgtype)):
        path = prefix + f.name
        suffix = "[]" if f.array else ""
        if f.type in PRIMITIVES or f.type in ("string", "wstring"):
            out.append(path + suffix)
        else:
            out.extend(field_paths(defs, f.type, path + suffix + "."))
    return out


def field_type(defs: dict[str, list[FieldDef]], msgtype: str, path: list[str]) -> FieldDef:
    """The definition of the field at a path (list of names, array indices stripped)."""
    fields = _check(defs, normalise(msgtype))
    for i, name in enumerate(path):
        for f in fields:
            if f.name == name:
                break
        else:
            raise KeyError(name)
        if i == len(path) - 1:
            return f
        if f.type in PRIMITIVES or f.type in ("string", "wstring"):
            raise KeyError(path[i + 1])
        fields = _check(defs, f.type)
    raise KeyError("")


class _Walker:
    def __init__(self, data: bytes | memoryview, defs: dict[str, list[FieldDef]]):
        if len(data) < 4:
            raise CdrError("message shorter than the CDR header")
        self.data = data
        self.defs = defs
        kind = data[1]
        self.ros1 = kind == ROS1_KIND
        if kind in (0, 1):
            self.maxalign = 8
        elif kind in (6, 7):
            self.maxalign = 4
        elif self.ros1:
            self.maxalign = 1
        else:
            raise CdrError(f"unsupported CDR encapsulation 0x{kind:02x}")
        self.little = bool(kind & 1)  # ROS1_KIND is odd: little-endian
        self.u32 = struct.Struct("<I" if self.little else ">I")
        self.layout = Layout(little=self.little, kind=kind)

    def align(self, pos: int, size: int) -> int:
        a = min(size, self.maxalign)
        return 4 + ((pos - 4 + a - 1) // a) * a

    def length(self, pos: int) -> tuple[int, int]:
        pos = self.align(pos, 4)
        if pos + 4 > len(self.data):
            raise CdrError("message ends inside a length word")
        (n,) = self.u32.unpack_from(self.data, pos)
        self.layout.length_words.append(pos)
        self.layout.ref.append(n)
        return n, pos + 4

    def string(self, pos: int, path: str) -> int:
        n, pos = self.length(pos)
        if pos + n > len(self.data):
            raise CdrError(f"string {path} runs past the end of the message")
        # CDR counts the terminating NUL, ROS 1 does not
        self.layout.leaves[path] = Leaf(pos, "str", n if self.ros1 else max(n - 1, 0), False)
        return pos + n

    def prim(self, pos: int, kind: str, path: str, count: int, is_array: bool) -> int:
        np_kind, size = PRIMITIVES[kind]
        if count:
            pos = self.align(pos, size)
        if pos + size * count > len(self.data):
            raise CdrError(f"field {path} runs past the end of the message")
        self.layout.leaves[path] = Leaf(pos, np_kind, count, is_array)
        return pos + size * count

    def element(self, pos: int, ftype: str, path: str) -> int:
        if ftype in PRIMITIVES:
            return self.prim(pos, ftype, path, 1, False)
        if ftype == "string":
            return self.string(pos, path)
        if ftype == "wstring":
            raise CdrError(f"wstring field {path} is not supported")
        return self.struct(pos, ftype, path + ".")

    def struct(self, pos: int, msgtype: str, prefix: str) -> int:
        for f in _check(self.defs, msgtype):
            path = prefix + f.name
            if f.array is None:
                pos = self.element(pos, f.type, path)
                continue
            if f.array == "fixed":
                n = f.length
            else:
                n, pos = self.length(pos)
                if n > len(self.data):
                    raise CdrError(f"sequence {path} claims {n} elements")
            if f.type in PRIMITIVES:
                pos = self.prim(pos, f.type, path, n, True)
            else:
                self.layout.leaves[path] = Leaf(pos, "seq", n, True)
                for i in range(n):
                    pos = self.element(pos, f.type, f"{path}[{i}]")
        return pos


def walk(data: bytes | memoryview, defs: dict[str, list[FieldDef]], msgtype: str) -> Layout:
    """Follow one serialised message and return the offsets of all its leaf fields."""
    w = _Walker(data, defs)
    w.layout.end = w.struct(4, normalise(msgtype), "")
    return w.layout


def encode(defs: dict[str, list[FieldDef]], msgtype: str, value: dict) -> bytes:
    """Serialise one message (nested dicts/lists, missing fields zero) as little-endian XCDR1."""
    out = bytearray(b"\x00\x01\x00\x00")

    def pad(size: int) -> None:
        a = min(size, 8)
        out.extend(b"\x00" * ((-(len(out) - 4)) % a))

    def put(ftype: str, v: object) -> None:
        if ftype in PRIMITIVES:
            np_kind, size = PRIMITIVES[ftype]
            pad(size)
            code = {"u": "BHIQ", "i": "bhiq", "f": "  fd"}[np_kind[0]]["1248".index(np_kind[1])]
            out.extend(struct.pack("<" + code, v if v is not None else 0))
        elif ftype == "string":
            b = (v or "").encode() + b"\x00"
            pad(4)
            out.extend(struct.pack("<I", len(b)) + b)
        else:
            put_struct(ftype, v or {})

    def put_struct(msgtype: str, v: dict) -> None:
        for f in _check(defs, msgtype):
            item = v.get(f.name)
            if f.array is None:
                put(f.type, item)
                continue
            items = list(item) if item is not None else []
            if f.array == "fixed":
                items = (items + [None] * f.length)[: f.length]
            else:
                pad(4)
                out.extend(struct.pack("<I", len(items)))
            for x in items:
                put(f.type, x)

    put_struct(normalise(msgtype), value)
    return bytes(out)
