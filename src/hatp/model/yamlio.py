"""YAML reading that remembers line numbers, so errors can name the file, line and field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from hatp.errors import Issue, ModelError


class YDict(dict[str, Any]):
    """A mapping read from YAML; ``line`` is where it starts, ``lines[key]`` where a key is."""

    line: int
    lines: dict[str, int]


class YList(list[Any]):
    """A sequence read from YAML; ``line`` is where it starts, ``lines[i]`` where item i is."""

    line: int
    lines: list[int]


def _convert(node: yaml.Node, path: Path) -> Any:
    if isinstance(node, yaml.MappingNode):
        out = YDict()
        out.line = node.start_mark.line + 1
        out.lines = {}
        for key_node, value_node in node.value:
            key = _convert(key_node, path)
            if not isinstance(key, str | int | float | bool) or key is None:
                raise ModelError(Issue("mapping keys must be plain names", path, out.line))
            key = str(key)
            if key in out:
                raise ModelError(
                    Issue(f"duplicate key {key!r}", path, key_node.start_mark.line + 1, key)
                )
            out[key] = _convert(value_node, path)
            out.lines[key] = key_node.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        seq = YList()
        seq.line = node.start_mark.line + 1
        seq.lines = []
        for item in node.value:
            seq.append(_convert(item, path))
            seq.lines.append(item.start_mark.line + 1)
        return seq
    assert isinstance(node, yaml.ScalarNode)
    return yaml.SafeLoader(node.value).construct_object(node) if node.tag else node.value


def load_yaml(path: Path) -> Any:
    """Read ``path``; syntax errors and unreadable files become :class:`ModelError`."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ModelError(Issue(f"cannot read: {exc.strerror}", path)) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark else None
        raise ModelError(Issue(f"YAML syntax: {exc.problem}", path, line)) from None
    except yaml.YAMLError as exc:
        raise ModelError(Issue(f"YAML syntax: {exc}", path)) from None
    if node is None:
        return YDict()
    return _convert(node, path)


def line_of(container: Any, key: str | int) -> int | None:
    """Line of ``key`` (a dict key or list index) in a YAML container, when known."""
    if isinstance(container, YDict) and isinstance(key, str):
        return container.lines.get(key, container.line)
    if isinstance(container, YList) and isinstance(key, int):
        return container.lines[key] if 0 <= key < len(container.lines) else container.line
    return getattr(container, "line", None)


class IssueCollector:
    """Collects every issue found while reading one file (so all are reported, not the first)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.issues: list[Issue] = []

    def error(self, message: str, container: Any, key: str | int | None, fieldname: str) -> None:
        """Record ``message`` at the line of ``key`` in ``container`` (or the container's)."""
        line = line_of(container, key) if key is not None else getattr(container, "line", None)
        self.issues.append(Issue(message, self.path, line, fieldname))
