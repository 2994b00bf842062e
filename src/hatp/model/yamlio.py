"""YAML reading that remembers line numbers, so errors can name the file, line and field.

A cell file is small and shallow, so reading refuses, before any value is built, what only a
mistake or an attack produces: a file over :data:`MAX_FILE_BYTES`, text that is not UTF-8,
nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_ALIASES` aliases, and a document
whose aliases would expand to more than :data:`MAX_NODES` values (the "billion laughs").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from hatp.errors import Issue, ModelError

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest cell file read (bytes); the example cell's files are a few kB."""
MAX_DEPTH = 64
"""Deepest nesting of mappings and sequences, aliases expanded."""
MAX_ALIASES = 1000
"""Most aliases (``*name``) in one file."""
MAX_NODES = 1_000_000
"""Most values (scalars, mappings, sequences) in one file once its aliases are expanded."""


def read_text(path: Path, what: str = "file", limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of ``path``, refused over ``limit`` bytes or when not UTF-8 text.

    Raises:
        ModelError: unreadable, too large, binary, UTF-16/32 or invalid UTF-8 (line named).
    """
    try:
        with path.open("rb") as f:
            # Read one byte past the limit: a special file (/dev/zero) has no size to check first.
            data = f.read(limit + 1)
    except OSError as exc:
        raise ModelError(Issue(f"cannot read: {exc.strerror}", path)) from None
    if len(data) > limit:
        raise ModelError(Issue(f"{what} larger than {limit // (1024 * 1024)} MiB: refused", path))
    for bom, name in (
        (b"\xff\xfe\x00\x00", "UTF-32"),
        (b"\x00\x00\xfe\xff", "UTF-32"),
        (b"\xff\xfe", "UTF-16"),
        (b"\xfe\xff", "UTF-16"),
    ):
        if data.startswith(bom):
            raise ModelError(Issue(f"{name} text: save the {what} as UTF-8", path, 1))
    if b"\x00" in data:
        line = data.count(b"\n", 0, data.index(b"\x00")) + 1
        raise ModelError(Issue(f"binary data (a NUL byte): not a text {what}", path, line))
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        bad = data[exc.start]
        raise ModelError(
            Issue(f"not UTF-8 (byte 0x{bad:02x}): save the {what} as UTF-8", path, line)
        ) from None


class _Refused(Exception):
    """A limit exceeded while composing; carries the message and where."""

    def __init__(self, message: str, mark: Any) -> None:
        super().__init__(message)
        self.line: int | None = mark.line + 1 if mark is not None else None


class _LimitedLoader(yaml.SafeLoader):
    """The safe loader's composer, counting nesting and aliases as it goes (it recurses once per
    level, so a 20 000-deep file would otherwise end in RecursionError)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _Refused(f"more than {MAX_ALIASES} aliases", event.start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a graph whose aliases expand past :data:`MAX_NODES` values or :data:`MAX_DEPTH`.

    Sizes and depths are computed once per distinct node (an alias shares its anchor's node),
    without recursion, so the check costs the size of the file, not of the expansion."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        key = id(node)
        if key in size:
            continue
        kids = _children(node)
        if not expanded:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in size)
            continue
        size[key] = 1 + sum(size[id(k)] for k in kids)
        depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
        if size[key] > MAX_NODES:
            raise _Refused(f"aliases expand to more than {MAX_NODES} values", node.start_mark)
        if depth[key] > MAX_DEPTH:
            raise _Refused(
                f"aliases expand to nesting deeper than {MAX_DEPTH} levels", node.start_mark
            )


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
    if not node.tag:
        return node.value
    try:
        return yaml.SafeLoader(node.value).construct_object(node)
    except Exception as exc:
        # PyYAML's scalar constructors do not guard their input: a timestamp like 2024-13-45
        # (ValueError), an integer of thousands of digits (ValueError), "!!int ''" (IndexError),
        # "!!timestamp x" (AttributeError). Whatever they raise, the value is bad.
        line = node.start_mark.line + 1
        why = "an integer of more than 4300 digits" if "4300" in str(exc) else str(exc)
        raise ModelError(Issue(f"bad value {node.value[:40]!r}: {why}", path, line)) from None


def load_yaml(path: Path) -> Any:
    """Read ``path`` within the limits above; syntax errors, unreadable files and refused
    inputs become :class:`ModelError`."""
    text = read_text(path, "YAML file")
    try:
        # The reader checks the characters as the loader is built.
        loader = _LimitedLoader(text)
    except yaml.reader.ReaderError as exc:
        raise ModelError(
            Issue(
                # Text in, so the reader reports the code point.
                f"character U+{int(exc.character):04X} is not allowed in YAML",
                path,
                text.count("\n", 0, exc.position) + 1,
            )
        ) from None
    try:
        node = loader.get_single_node()
        if node is not None:
            _check_expansion(node)
    except _Refused as exc:
        raise ModelError(Issue(f"refused: {exc}", path, exc.line)) from None
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark else None
        raise ModelError(Issue(f"YAML syntax: {exc.problem}", path, line)) from None
    except yaml.YAMLError as exc:
        raise ModelError(Issue(f"YAML syntax: {exc}", path)) from None
    finally:
        loader.dispose()
    if node is None:
        empty = YDict()
        empty.line, empty.lines = 1, {}
        return empty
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
