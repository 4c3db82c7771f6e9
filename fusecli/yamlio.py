"""YAML loading that remembers where every key stands, so errors can name file:line.

``load_yaml`` returns plain dicts/lists (``YDict``/``YList`` subclasses) carrying the source
file and the line of each key or item; ``where(node, key)`` formats ``file:line key.path``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def _construct(node: yaml.Node, loader: yaml.SafeLoader, source: str, path: str) -> Any:
    if isinstance(node, yaml.MappingNode):
        out = YDict()
        out.source, out.path, out.line = source, path, node.start_mark.line + 1
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if key in out:
                raise ConfigError(
                    f"key {_child_path(path, key)!r} appears twice",
                    where=f"{source}:{key_node.start_mark.line + 1}",
                )
            out[key] = _construct(value_node, loader, source, _child_path(path, key))
            out.key_lines[key] = key_node.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        seq = YList()
        seq.source, seq.path, seq.line = source, path, node.start_mark.line + 1
        for i, item in enumerate(node.value):
            seq.append(_construct(item, loader, source, _child_path(path, i)))
            seq.item_lines.append(item.start_mark.line + 1)
        return seq
    return loader.construct_object(node, deep=True)


def load_yaml_text(text: str, source: str = "<config>") -> Any:
    """Parse YAML text into YDict/YList trees; syntax errors become ConfigError with the line."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return YDict()
        return _construct(node, loader, source, "")
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = f":{mark.line + 1}" if mark else ""
        raise ConfigError(f"invalid YAML: {err.problem or err}", where=f"{source}{line}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"invalid YAML: {err}", where=source) from None
    finally:
        loader.dispose()


def load_yaml(path: str | Path) -> Any:
    """Read and parse a YAML file; a missing or unreadable file is a ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("file not found", where=str(p), hint="check the path") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read: {err}", where=str(p)) from None
    return load_yaml_text(text, str(p))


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
