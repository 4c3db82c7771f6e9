"""YAML loading that remembers where every key stands, so errors can name file:line.

``load_yaml`` returns plain dicts/lists (``YDict``/``YList`` subclasses) carrying the source
file and the line of each key or item; ``where(node, key)`` formats ``file:line key.path``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, ClassVar

import yaml

from fusecli.errors import ConfigError

#: line number recorded for keys set on the command line with --set
OVERRIDDEN = -1


class YDict(dict):
    """A dict that knows its source file, its key path and the line of each key."""

    source: str = "<config>"
    path: str = ""
    line: int = 0
    key_lines: dict[Any, int]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.key_lines = {}


class YList(list):
    """A list that knows its source file, its key path and the line of each item."""

    source: str = "<config>"
    path: str = ""
    line: int = 0
    item_lines: list[int]

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.item_lines = []


def _child_path(parent: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


#: bounds of a YAML document fuse accepts: configs, mappings and calibrations are small, so
#: anything beyond these is a mistake or an attack ("billion laughs", deep nesting)
MAX_BYTES = 4 << 20
MAX_DEPTH = 64
MAX_NODES = 200_000

_CORE = "tag:yaml.org,2002:"
_SCALAR_TAGS = {f"{_CORE}{t}" for t in ("str", "int", "float", "bool", "null")}
_MAP_TAG, _SEQ_TAG = f"{_CORE}map", f"{_CORE}seq"


class _Loader(yaml.SafeLoader):
    """SafeLoader resolving only the core schema (dates stay strings), with bounded depth."""

    yaml_implicit_resolvers: ClassVar[dict[Any, list[Any]]] = {
        ch: [r for r in rs if r[0] != f"{_CORE}timestamp"]
        for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def __init__(self, stream: str, source: str) -> None:
        super().__init__(stream)
        self.source = source
        self.depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose one node, refusing to go deeper than ``MAX_DEPTH``."""
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise ConfigError(f"the YAML is nested more than {MAX_DEPTH} levels deep",
                                  where=f"{self.source}:{mark.line + 1}",
                                  hint="fuse documents are a few levels deep; check the file")
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


# YAML 1.2 reads 1e-3 and 1.5e3 as floats; PyYAML (YAML 1.1) would give strings
_Loader.add_implicit_resolver(f"{_CORE}float", re.compile(
    r"^[-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)[eE][-+]?[0-9]+$"),
                              list("-+.0123456789"))


#: most YAML nodes (scalars, aliases, mappings, lists) read from the text before building:
#: composing is pure-Python-slow (a 600 000-node calibration took 55 s before being refused)
MAX_EVENTS = 100_000

_FastParser = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser when present


def _prescan(text: str, source: str) -> None:
    """Refuse a document with more than ``MAX_EVENTS`` nodes or nested deeper than
    ``MAX_DEPTH``, by streaming the parser's events (libyaml: ~0.3 s per 100 000) before the
    slow composition. Syntax errors are left to the loader, which reports them with the line."""
    depth = count = 0
    try:
        for event in yaml.parse(text, Loader=_FastParser):
            if isinstance(event, yaml.NodeEvent):
                count += 1
                if count > MAX_EVENTS:
                    raise ConfigError(f"the YAML has more than {MAX_EVENTS} values",
                                      where=f"{source}:{event.start_mark.line + 1}",
                                      hint="configs, mappings and calibrations are small; "
                                           "is this the right file?")
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ConfigError(f"the YAML is nested more than {MAX_DEPTH} levels deep",
                                      where=f"{source}:{event.start_mark.line + 1}",
                                      hint="fuse documents are a few levels deep; check the "
                                           "file")
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1
    except yaml.YAMLError:
        return


class _Builder:
    """Builds YDict/YList trees from composed nodes, counting nodes so that aliases cannot
    expand without bound and recursive anchors cannot recurse."""

    def __init__(self, loader: _Loader, source: str) -> None:
        self.loader, self.source, self.count = loader, source, 0

    def at(self, node: yaml.Node) -> str:
        return f"{self.source}:{node.start_mark.line + 1}"

    def build(self, node: yaml.Node, path: str, depth: int = 0) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise ConfigError(f"the YAML expands to more than {MAX_NODES} values",
                              where=self.source,
                              hint="aliases (*name) repeated inside each other multiply "
                                   "the document (a 'billion laughs'); write it out plainly")
        if depth > MAX_DEPTH:
            raise ConfigError(f"the YAML is nested more than {MAX_DEPTH} levels deep",
                              where=self.at(node), hint="an alias that refers to its own "
                                                        "anchor makes a document endless")
        if isinstance(node, yaml.MappingNode):
            return self._mapping(node, path, depth)
        if isinstance(node, yaml.SequenceNode):
            self._tag(node, _SEQ_TAG)
            seq = YList()
            seq.source, seq.path, seq.line = self.source, path, node.start_mark.line + 1
            for i, item in enumerate(node.value):
                seq.append(self.build(item, _child_path(path, i), depth + 1))
                seq.item_lines.append(item.start_mark.line + 1)
            return seq
        return self._scalar(node)

    def _tag(self, node: yaml.Node, expected: str) -> None:
        if node.tag != expected:
            raise ConfigError(f"YAML tag {node.tag!r} is not allowed", where=self.at(node),
                              hint="fuse reads plain YAML (core schema): remove the tag")

    def _scalar(self, node: yaml.Node) -> Any:
        if node.tag == f"{_CORE}merge":
            raise ConfigError("merge keys ('<<') are not supported", where=self.at(node),
                              hint="write the keys out")
        if node.tag == f"{_CORE}value":
            return str(node.value)
        if node.tag not in _SCALAR_TAGS:
            self._tag(node, f"{_CORE}str")
        return self.loader.construct_object(node, deep=True)

    def _mapping(self, node: yaml.MappingNode, path: str, depth: int) -> YDict:
        self._tag(node, _MAP_TAG)
        out = YDict()
        out.source, out.path, out.line = self.source, path, node.start_mark.line + 1
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise ConfigError("a key must be a plain name, not a list or mapping",
                                  where=self.at(key_node))
            key = self._scalar(key_node)
            if key is None or isinstance(key, bool | float):
                shown = f"{key_node.value!r}" if key_node.value else "an empty key"
                raise ConfigError(
                    f"key {shown} in {path or 'the document'} reads as "
                    f"{'null' if key is None else repr(key).lower()}, not a name",
                    where=self.at(key_node),
                    hint="write the sensor/key name (quote it, e.g. 'on':, if it is meant "
                         "literally)")
            if key in out:
                raise ConfigError(f"key {_child_path(path, key)!r} appears twice",
                                  where=self.at(key_node))
            out[key] = self.build(value_node, _child_path(path, key), depth + 1)
            out.key_lines[key] = key_node.start_mark.line + 1
        return out


def load_yaml_text(text: str, source: str = "<config>") -> Any:
    """Parse YAML text into YDict/YList trees; syntax errors become ConfigError with the line.

    Only the core schema (str, int, float, bool, null, mappings, lists) is accepted; depth,
    size and alias expansion are bounded (``MAX_DEPTH``, ``MAX_BYTES``, ``MAX_NODES``).
    """
    if len(text) > MAX_BYTES:
        raise ConfigError(f"the YAML text is larger than {MAX_BYTES >> 20} MB", where=source,
                          hint="configs, mappings and calibrations are small files")
    if "\x00" in text:
        raise ConfigError("binary data (NUL bytes), not YAML text", where=source)
    _prescan(text, source)
    try:
        loader = _Loader(text, source)
    except yaml.YAMLError as err:  # the reader refuses control characters up front
        raise ConfigError(f"invalid YAML: {' '.join(str(err).split())[:200]}",
                          where=source, hint="is this a text file?") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return YDict()
        return _Builder(loader, source).build(node, "")
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = f":{mark.line + 1}" if mark else ""
        problem = " ".join(str(err.problem or err).split())[:200]
        raise ConfigError(f"invalid YAML: {problem}", where=f"{source}{line}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"invalid YAML: {' '.join(str(err).split())[:200]}",
                          where=source) from None
    except RecursionError:
        raise ConfigError("the YAML is nested too deeply", where=source) from None
    finally:
        loader.dispose()


#: leading bytes of binary formats people pass by mistake, and what they are
_MAGIC = ((b"\x1f\x8b", "gzip data"), (b"PK\x03\x04", "a zip archive"),
          (b"\x89MCAP", "an MCAP file"), (b"SQLite format 3", "an SQLite database"),
          (b"#ROSBAG", "a ROS 1 bag"), (b"\x28\xb5\x2f\xfd", "zstd data"),
          (b"\x89PNG", "a PNG image"), (b"%PDF", "a PDF"), (b"\x7fELF", "a program"))


def decode_yaml_bytes(data: bytes, source: str) -> str:
    """Text of a YAML file's bytes (UTF-8, optional BOM); binary data is a ConfigError."""
    for magic, what in _MAGIC:
        if data.startswith(magic):
            raise ConfigError(f"is {what}, not a YAML text file", where=source,
                              hint="pass the YAML config/mapping/calibration file")
    utf16 = _utf16(data)
    if utf16 is not None:
        try:
            return data.decode(utf16).lstrip("\ufeff")
        except UnicodeDecodeError:
            raise ConfigError("looks like UTF-16 text but does not decode as such",
                              where=source, hint="save the file as UTF-8") from None
    if b"\x00" in data[:MAX_BYTES]:
        raise ConfigError("is a binary file (NUL bytes), not a YAML text file", where=source,
                          hint="pass the YAML config/mapping/calibration file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ConfigError(f"is not UTF-8 text (byte 0x{data[err.start]:02x} at line {line})",
                          where=source, hint="save the file as UTF-8") from None


def _utf16(data: bytes) -> str | None:
    """The codec of UTF-16 text (with a byte-order mark, or mostly-ASCII text with nearly every
    other byte NUL, as Windows editors save "Unicode"), else None."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return "utf-16"
    sample = data[:4096]
    if len(sample) >= 4:
        even, odd = sample[0::2], sample[1::2]
        if odd.count(0) >= 0.8 * len(odd) and even.count(0) <= 0.05 * len(even):
            return "utf-16-le"
        if even.count(0) >= 0.8 * len(even) and odd.count(0) <= 0.05 * len(odd):
            return "utf-16-be"
    return None


def load_yaml(path: str | Path) -> Any:
    """Read and parse a YAML file; a missing, unreadable, binary or huge file is a ConfigError."""
    if str(path) == "-":
        raise ConfigError("'-' (standard input) is not read for this file", where="-",
                          hint="save the YAML to a file and pass its path (stdin can carry "
                               "the config of `fuse run`, a calibration (-c -) or a log)")
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError("file not found", where=str(p), hint="check the path") from None
    except IsADirectoryError:
        raise ConfigError("is a folder, not a YAML file", where=str(p)) from None
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror or err}", where=str(p)) from None
    if len(data) > MAX_BYTES:
        raise ConfigError(f"is larger than {MAX_BYTES >> 20} MB: not a config, mapping or "
                          "calibration", where=str(p))
    return load_yaml_text(decode_yaml_bytes(data, str(p)), str(p))


def where(node: Any, key: Any = None) -> str:
    """Format 'file:line key.path' for a key of a YDict/YList (or the node itself)."""
    source = getattr(node, "source", "<config>")
    path = getattr(node, "path", "")
    line = getattr(node, "line", 0)
    if key is not None:
        if isinstance(node, YDict) and key in node.key_lines:
            line = node.key_lines[key]
        elif isinstance(node, YList) and isinstance(key, int) and key < len(node.item_lines):
            line = node.item_lines[key]
        path = _child_path(path, key)
    if line == OVERRIDDEN:
        return f"--set {path}"
    loc = f"{source}:{line}" if line else source
    return f"{loc} ({path})" if path else loc


def require_mapping(node: Any, what: str, parent: Any = None, key: Any = None) -> YDict:
    """Check that a config node is a mapping, else ConfigError naming where it is."""
    if isinstance(node, dict):
        if not isinstance(node, YDict):
            y = YDict(node)
            y.source = getattr(parent, "source", "<config>")
            y.path = _child_path(getattr(parent, "path", ""), key) if key is not None else ""
            return y
        return node
    raise ConfigError(
        f"{what} must be a mapping (key: value), got {type(node).__name__}",
        where=where(parent, key) if parent is not None else None,
    )


def check_keys(node: YDict, allowed: set[str] | dict[str, Any], what: str) -> None:
    """Reject unknown keys, listing the valid ones and suggesting the nearest name."""
    import difflib

    for key in node:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise ConfigError(
                f"unknown key {key!r} in {what}",
                where=where(node, key),
                hint=f"{hint}valid keys: {', '.join(sorted(allowed))}",
            )
