"""YAML reading that remembers line numbers, so errors can name the file, line and field.

A cell file is small and shallow, so reading refuses, before any value is built, what only a
mistake or an attack produces: a file over :data:`MAX_FILE_BYTES`, text that is not UTF-8,
nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_ALIASES` aliases, and a document
whose aliases would expand to more than :data:`MAX_NODES` values (the "billion laughs").
"""

from __future__ import annotations

from collections.abc import Iterator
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
    """A limit exceeded while reading; carries the message and where."""

    def __init__(self, message: str, mark: Any) -> None:
        super().__init__(message)
        self.line: int | None = mark.line + 1 if mark is not None else None


class YDict(dict[str, Any]):
    """A mapping read from YAML; ``line`` is where it starts, ``lines[key]`` where a key is."""

    line: int
    lines: dict[str, int]


class YList(list[Any]):
    """A sequence read from YAML; ``line`` is where it starts, ``lines[i]`` where item i is."""

    line: int
    lines: list[int]


_STR_TAG = "tag:yaml.org,2002:str"
_RESOLVER = yaml.resolver.Resolver()
_CONSTRUCTORS = yaml.constructor.SafeConstructor.yaml_constructors
_NO_KEY = object()
"""A mapping frame waiting for its next key (None is a key's possible value)."""
_NO_DOCUMENT = object()
"""What a stream without a document (empty, or only comments) reads as."""


class _Frame:
    """A mapping or sequence being read: its value so far and what its aliases expand to."""

    __slots__ = ("anchor", "height", "key", "key_line", "mark", "size", "value")

    def __init__(self, value: YDict | YList, anchor: str | None, mark: Any) -> None:
        self.value = value
        self.anchor = anchor
        self.mark = mark
        self.size = 1
        self.height = 0
        self.key: Any = _NO_KEY
        self.key_line = 0


def _parser(text: str) -> Any:
    """An event parser of ``text``: libyaml's when PyYAML was built with it (the file is read
    in C, about 20 times faster), else PyYAML's own."""
    loader = yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader
    return loader(text)


def _scalar(event: Any, ctor: yaml.constructor.SafeConstructor, path: Path) -> Any:
    """The value of a scalar event, resolved and constructed as PyYAML's safe loader does."""
    tag = event.tag
    if tag is None and not event.implicit[0]:
        return event.value  # quoted: a string, as the resolver would say
    if tag is None or tag == "!":
        tag = _RESOLVER.resolve(yaml.ScalarNode, event.value, event.implicit)  # type: ignore[no-untyped-call]
    if tag == _STR_TAG:
        return event.value
    node = yaml.ScalarNode(tag, event.value, event.start_mark, event.end_mark, event.style)
    construct = _CONSTRUCTORS.get(tag) or _CONSTRUCTORS[None]
    try:
        value = construct(ctor, node)
        if isinstance(value, Iterator):  # a collection tag on a scalar (``!!map x``)
            raise yaml.constructor.ConstructorError(None, None, f"{tag} on a scalar")
        return value
    except Exception as exc:
        # PyYAML's scalar constructors do not guard their input: a timestamp like 2024-13-45
        # (ValueError), an integer of thousands of digits (ValueError), "!!int ''" (IndexError),
        # "!!timestamp x" (AttributeError). Whatever they raise, the value is bad.
        line = event.start_mark.line + 1
        why = "an integer of more than 4300 digits" if "4300" in str(exc) else str(exc)
        raise ModelError(Issue(f"bad value {event.value[:40]!r}: {why}", path, line)) from None


def _read(parser: Any, path: Path) -> Any:
    """Build the document's values from the parser's events, in one pass and without
    recursion, refusing what the module's limits refuse as soon as it is seen.

    An alias gives the value of its anchor (shared, as PyYAML's loader shares it); its
    expansion is counted without being built: each value knows how many values and how many
    levels it stands for once its aliases are expanded.
    """
    get = parser.get_event
    get()  # stream start
    first = get()
    if isinstance(first, yaml.StreamEndEvent):
        return _NO_DOCUMENT
    anchors: dict[str, tuple[Any, int, int]] = {}
    anchor_marks: dict[str, Any] = {}
    aliases = 0
    stack: list[_Frame] = []
    ctor = yaml.constructor.SafeConstructor()
    result: Any = None
    while True:
        event = get()
        kind = type(event)
        if kind is yaml.DocumentEndEvent:
            last = get()
            if not isinstance(last, yaml.StreamEndEvent):
                raise yaml.composer.ComposerError(
                    "expected a single document in the stream",
                    first.start_mark,
                    "but found another document",
                    last.start_mark,
                )
            return result
        if kind is yaml.SequenceEndEvent or kind is yaml.MappingEndEvent:
            frame = stack.pop()
            if frame.size > MAX_NODES:
                raise _Refused(f"aliases expand to more than {MAX_NODES} values", frame.mark)
            value, size, height, line = frame.value, frame.size, frame.height + 1, frame.value.line
            if height > MAX_DEPTH:
                raise _Refused(
                    f"aliases expand to nesting deeper than {MAX_DEPTH} levels", frame.mark
                )
            anchor = frame.anchor
        else:
            if len(stack) >= MAX_DEPTH:
                raise _Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
            line = event.start_mark.line + 1
            if kind is yaml.AliasEvent:
                aliases += 1
                if aliases > MAX_ALIASES:
                    raise _Refused(f"more than {MAX_ALIASES} aliases", event.start_mark)
                if event.anchor not in anchors:
                    problem = (
                        f"found alias {event.anchor!r} inside the value it names"
                        if event.anchor in anchor_marks
                        else f"found undefined alias {event.anchor!r}"
                    )
                    raise yaml.composer.ComposerError(None, None, problem, event.start_mark)
                value, size, height = anchors[event.anchor]
                anchor = None
            else:
                anchor = event.anchor
                if anchor is not None:
                    if anchor in anchor_marks:
                        raise yaml.composer.ComposerError(
                            f"found duplicate anchor {anchor!r}; first occurrence",
                            anchor_marks[anchor],
                            "second occurrence",
                            event.start_mark,
                        )
                    anchor_marks[anchor] = event.start_mark
                if kind is yaml.ScalarEvent:
                    value, size, height = _scalar(event, ctor, path), 1, 1
                else:
                    container: YDict | YList
                    if kind is yaml.MappingStartEvent:
                        container = YDict()
                        container.lines = {}
                    else:
                        container = YList()
                        container.lines = []
                    container.line = line
                    stack.append(_Frame(container, anchor, event.start_mark))
                    continue
        if anchor is not None:
            anchors[anchor] = (value, size, height)
        if not stack:
            result = value
            continue
        parent = stack[-1]
        parent.size += size
        if height > parent.height:
            parent.height = height
        into = parent.value
        if isinstance(into, YList):
            into.append(value)
            into.lines.append(line)
        elif parent.key is _NO_KEY:
            if not isinstance(value, str | int | float | bool):
                raise ModelError(Issue("mapping keys must be plain names", path, into.line))
            key = str(value)
            if key in into:
                raise ModelError(Issue(f"duplicate key {key!r}", path, line, key))
            parent.key, parent.key_line = key, line
        else:
            into[parent.key] = value
            into.lines[parent.key] = parent.key_line
            parent.key = _NO_KEY


def load_yaml(path: Path) -> Any:
    """Read ``path`` within the limits above; syntax errors, unreadable files and refused
    inputs become :class:`ModelError`.

    The time is linear in the file's size (one pass over the parser's events; the values an
    alias expands to are counted, never built)."""
    text = read_text(path, "YAML file")
    try:
        # PyYAML's reader checks the characters (libyaml's would name a byte offset).
        yaml.reader.Reader(text)
    except yaml.reader.ReaderError as exc:
        raise ModelError(
            Issue(
                # Text in, so the reader reports the code point.
                f"character U+{int(exc.character):04X} is not allowed in YAML",
                path,
                text.count("\n", 0, exc.position) + 1,
            )
        ) from None
    parser = _parser(text)
    try:
        data = _read(parser, path)
    except _Refused as exc:
        raise ModelError(Issue(f"refused: {exc}", path, exc.line)) from None
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark else None
        if "maximum nesting depth" in str(exc.problem):
            # libyaml's own limit (1000 levels), met while it scans ahead: ours, in its words
            raise ModelError(
                Issue(f"refused: nested deeper than {MAX_DEPTH} levels", path, line)
            ) from None
        raise ModelError(Issue(f"YAML syntax: {exc.problem}", path, line)) from None
    except yaml.YAMLError as exc:
        raise ModelError(Issue(f"YAML syntax: {exc}", path)) from None
    finally:
        parser.dispose()
    if data is _NO_DOCUMENT:
        empty = YDict()
        empty.line, empty.lines = 1, {}
        return empty
    return data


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
