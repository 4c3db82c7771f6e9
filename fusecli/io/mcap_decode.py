"""Batch decoding of message payloads into columns: CDR with numpy views, JSON per message.

CDR: the payloads of one channel in one buffer are grouped by length, gathered into an (n, L)
uint8 array, and split into sub-groups that share one ``Layout`` (same length words, see
``fusecli.io.cdr``). Every numeric column is then a strided view of that array. Strings are only
decoded for ``[name=...]`` selectors, once per distinct byte pattern.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator

import numpy as np

from fusecli.io.cdr import Layout, walk
from fusecli.io.mcap_plan import Column
from fusecli.io.mcap_scan import gather_rows

#: the header stamp fields of ROS 2 messages
SEC, NSEC = Column("header.stamp.sec"), Column("header.stamp.nanosec")


class Group:
    """Messages of one channel sharing one layout: an (n, L) byte array and its leaf offsets."""

    def __init__(self, rows: np.ndarray, layout: Layout):
        self.rows = rows
        self.layout = layout
        self._end = "<" if layout.little else ">"

    def has(self, col: Column) -> bool:
        """Whether the layout holds the column's leaf."""
        return col.path in self.layout.leaves

    def _leaf_at(self, path: str, i: int) -> np.ndarray:
        leaf = self.layout.leaves.get(path)
        n = self.rows.shape[0]
        if leaf is None or leaf.kind in ("str", "seq") or i >= leaf.count:
            return np.full(n, np.nan)
        size = int(leaf.kind[1])
        off = leaf.offset + i * size
        v = self.rows[:, off : off + size].view(self._end + leaf.kind)[:, 0]
        return v.astype(np.float64)

    def names(self, row: np.ndarray, path: str) -> list[str]:
        """The strings of a string sequence in one row."""
        leaf = self.layout.leaves.get(path)
        if leaf is None:
            return []
        out = []
        for i in range(leaf.count):
            s = self.layout.leaves[f"{path}[{i}]"]
            out.append(bytes(row[s.offset : s.offset + s.count]).decode("utf-8", "replace"))
        return out

    def values(self, col: Column) -> np.ndarray:
        """One column as float64 (NaN where the message lacks the element)."""
        if col.select is None:
            return self._leaf_at(col.path, col.index or 0)
        names_path, wanted = col.select
        leaf = self.layout.leaves.get(names_path)
        n = self.rows.shape[0]
        if leaf is None or leaf.count == 0:
            return np.full(n, np.nan)
        first = self.layout.leaves[f"{names_path}[0]"]
        last = self.layout.leaves[f"{names_path}[{leaf.count - 1}]"]
        region = self.rows[:, first.offset - 4 : last.offset + last.count + 1]
        if (region == region[0]).all():
            patterns, inverse = region[:1], np.zeros(n, np.intp)
        else:
            patterns, inverse = np.unique(region, axis=0, return_inverse=True)
            inverse = inverse.reshape(-1)
        out = np.full(n, np.nan)
        for k in range(patterns.shape[0]):
            rows = np.flatnonzero(inverse == k)
            names = self.names(self.rows[rows[0]], names_path)
            if wanted in names:
                out[rows] = self._leaf_at(col.path, names.index(wanted))[rows]
        return out

    def stamps(self) -> np.ndarray:
        """Header stamps in int64 ns."""
        sec = self._leaf_at(SEC.path, 0).astype(np.int64)
        nsec = self._leaf_at(NSEC.path, 0).astype(np.int64)
        return sec * 1_000_000_000 + nsec


def cdr_groups(
    buf: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    layouts: dict[int, list[Layout]],
    make_layout: Callable[[bytes], Layout],
) -> Iterator[tuple[np.ndarray, Group]]:
    """Split one channel's payloads into layout groups; yield (indices into offsets, group)."""
    if len(offsets) == 0:
        return
    ulen = np.unique(lengths)
    for L in ulen.tolist():
        idx = np.flatnonzero(lengths == L) if len(ulen) > 1 else np.arange(len(offsets))
        rows = np.empty((len(idx), L), np.uint8)
        gather_rows(buf, offsets[idx], L, rows)
        cached = layouts.setdefault(L, [])
        pending = np.ones(len(idx), bool)
        tried = 0
        while pending.any():
            if tried < len(cached):
                layout = cached[tried]
                tried += 1
            else:
                first = int(np.flatnonzero(pending)[0])
                layout = make_layout(rows[first].tobytes())
                cached.append(layout)
                tried = len(cached)
            match = pending & _matches(rows, layout)
            if match.any():
                sub = np.flatnonzero(match)
                pending &= ~match
                yield idx[sub], Group(rows[sub] if len(sub) < len(rows) else rows, layout)


def _matches(rows: np.ndarray, layout: Layout) -> np.ndarray:
    """Rows whose encapsulation and length words equal those the layout was built from."""
    ok = rows[:, 1] == layout.kind
    for p, v in zip(layout.length_words, layout.ref, strict=True):
        word = rows[:, p : p + 4].view("<u4" if layout.little else ">u4")[:, 0]
        ok &= word == v
    return ok


def layout_maker(defs: dict, msgtype: str) -> Callable[[bytes], Layout]:
    """A function that walks one payload of a type into its Layout."""
    return lambda data: walk(data, defs, msgtype)


def json_get(obj: object, col: Column) -> float:
    """One column of a decoded JSON message (KeyError naming the missing part)."""
    cur = obj
    parent = obj
    for part in col.path.split("."):
        parent = cur
        key, _, rest = part.partition("[")
        if not isinstance(cur, dict) or key not in cur:
            raise KeyError(part)
        cur = cur[key]
        if rest:
            cur = cur[int(rest.rstrip("]"))]
    if col.select is not None:
        names = parent.get(col.select[0].rsplit(".", 1)[-1], []) if isinstance(parent, dict) \
            else []
        if col.select[1] not in names:
            return float("nan")
        cur = cur[names.index(col.select[1])]
    elif col.index is not None:
        cur = cur[col.index] if col.index < len(cur) else float("nan")
    if isinstance(cur, bool | int | float):
        return float(cur)
    raise KeyError(col.path)


def json_rows(buf: np.ndarray, offsets: np.ndarray, lengths: np.ndarray) -> list[object]:
    """Decode JSON payloads one by one."""
    mv = memoryview(buf)
    return [json.loads(bytes(mv[o : o + n])) for o, n in zip(offsets.tolist(), lengths.tolist(),
                                                                  strict=True)]
