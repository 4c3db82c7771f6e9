"""Protobuf channels of MCAP files (Foxglove's schemas, or anyone's): mapped fields only.

The messages are decoded with ``mcap-protobuf-support``'s decoder (the FileDescriptorSet stored
in the schema), one by one, and the mapping's field paths are followed on the decoded objects:
``a.b``, ``a.b[2]`` (repeated field element) and ``a.b[name=x]`` (the element whose sibling
repeated string ``name`` holds ``x``), as for CDR and JSON channels. A path naming a message
stands for its numeric leaves. Stamps: ``timestamp`` (google.protobuf.Timestamp, what Foxglove's
schemas carry) or ``header.stamp`` when the message has one, else the MCAP log time.
There are no default streams for protobuf types: a mapping names the topic and the fields.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fusecli.errors import ConfigError
from fusecli.io.mcap_plan import Column

#: protobuf field types fuse reads as numbers (FieldDescriptor.CPPTYPE_*: int32 … bool, enum)
_NUMERIC_CPP = {1, 2, 3, 4, 5, 6, 7, 8}
_MESSAGE_CPP = 10
#: the stamp fields looked for, in order: (path of seconds, path of nanoseconds)
STAMPS = (("timestamp.seconds", "timestamp.nanos"), ("header.stamp.sec", "header.stamp.nanosec"),
          ("header.stamp.seconds", "header.stamp.nanos"))


def decoder(schema: Any) -> tuple[Callable[[bytes], Any], Any]:
    """(decode bytes → message, the message's Descriptor) of a protobuf schema record."""
    from mcap_protobuf.decoder import DecoderFactory

    decode = DecoderFactory().decoder_for("protobuf", schema)
    if decode is None:
        raise ValueError("not a protobuf schema")
    return decode, decode(b"").DESCRIPTOR


def _field(desc: Any, path: str) -> Any:
    """The FieldDescriptor at a dotted path (indices/selectors stripped); KeyError if none."""
    fd = None
    for part in path.split("."):
        name = part.split("[")[0]
        if desc is None or name not in desc.fields_by_name:
            raise KeyError(name)
        fd = desc.fields_by_name[name]
        desc = fd.message_type
    return fd


def leaf_paths(desc: Any, prefix: str = "") -> list[str]:
    """Numeric leaf paths of a message (repeated ones written ``name[]``), for messages."""
    out: list[str] = []
    for fd in desc.fields:
        rep = "[]" if _repeated(fd) else ""
        if fd.cpp_type == _MESSAGE_CPP:
            out.extend(leaf_paths(fd.message_type, f"{prefix}{fd.name}{rep}."))
        elif fd.cpp_type in _NUMERIC_CPP:
            out.append(f"{prefix}{fd.name}{rep}")
    return out


def _repeated(fd: Any) -> bool:
    rep = getattr(fd, "is_repeated", None)
    return bool(rep) if rep is not None else fd.label == 3


def expand(desc: Any, msgtype: str, col: Column, key: str) -> list[Column]:
    """Check a column against the message type; a message-valued path becomes its leaves."""
    try:
        fd = _field(desc, col.path)
        if col.select is not None:
            sel = _field(desc, col.select[0])
            if sel.cpp_type != 9 or not _repeated(sel):  # CPPTYPE_STRING
                raise KeyError(col.select[0])
    except KeyError as e:
        have = leaf_paths(desc)
        raise ConfigError(f"message type {msgtype} has no field {e.args[0]!r} (asked for "
                          f"{col.path!r})", where=key,
                          hint=f"fields of {msgtype}: {', '.join(have[:60]) or 'none'}"
                          ) from None
    if fd.cpp_type in _NUMERIC_CPP:
        if _repeated(fd) and col.index is None and col.select is None:
            raise ConfigError(f"field {col.path!r} of {msgtype} is repeated", where=key,
                              hint=f"pick an element, e.g. {col.path}[0]")
        return [col]
    if fd.cpp_type != _MESSAGE_CPP:
        raise ConfigError(f"field {col.path!r} of {msgtype} is not a number", where=key,
                          hint="pick a numeric field")
    prefix = col.path + (f"[{col.index}]" if col.index is not None else "")
    return [Column(p) for p in leaf_paths(fd.message_type, prefix + ".") if "[]" not in p]


def stamp_fields(desc: Any) -> tuple[str, str] | None:
    """The (seconds, nanoseconds) field paths of a message's stamp, or None."""
    for sec, nsec in STAMPS:
        try:
            _field(desc, sec)
            _field(desc, nsec)
        except KeyError:
            continue
        return sec, nsec
    return None


def get(msg: Any, col: Column) -> float:
    """One column of a decoded message (NaN where a repeated field lacks the element)."""
    cur, parent = msg, msg
    for part in col.path.split("."):
        parent = cur
        name, _, rest = part.partition("[")
        cur = getattr(cur, name)
        if rest:
            i = int(rest.rstrip("]"))
            if i >= len(cur):
                return float("nan")
            cur = cur[i]
    if col.select is not None:
        names = list(getattr(parent, col.select[0].rsplit(".", 1)[-1]))
        if col.select[1] not in names:
            return float("nan")
        i = names.index(col.select[1])
        return float(cur[i]) if i < len(cur) else float("nan")
    if col.index is not None:
        return float(cur[col.index]) if col.index < len(cur) else float("nan")
    return float(cur)


def decode_rows(decode: Callable[[bytes], Any], buf: np.ndarray, offsets: np.ndarray,
                lengths: np.ndarray) -> list[Any]:
    """Decode the payloads one by one."""
    mv = memoryview(buf)
    return [decode(bytes(mv[o : o + n])) for o, n in zip(offsets.tolist(), lengths.tolist(),
                                                         strict=True)]


def stamps(objs: list[Any], fields: tuple[str, str]) -> np.ndarray:
    """int64 ns stamps of decoded messages from their (seconds, nanoseconds) fields."""
    sec, nsec = Column(fields[0]), Column(fields[1])
    return np.array([int(get(o, sec)) * 1_000_000_000 + int(get(o, nsec)) for o in objs],
                    np.int64)
