"""Strict reading of the YAML files users write: missions, machine files, studies, joint-log
descriptions.

What "strict" means here, and why:

- **Text encoding.** UTF-8, with or without a byte-order mark (Windows editors write one).
  Anything else — Latin-1 text, UTF-16, binary junk — is refused naming the file and the first
  bad byte, instead of being decoded as something the user did not write.
- **Duplicate keys are refused.** PyYAML keeps the last of two ``points:`` silently; a plan of
  half the points would look like a valid answer.
- **YAML 1.2 numbers and booleans.** PyYAML implements YAML 1.1, where ``4e-1`` and ``2e-06``
  (no dot, as Python and C print them) are *strings* and ``yes``/``no``/``on``/``off`` are
  booleans (so a point called ``NO`` became ``False``). Here, as in YAML 1.2's core schema,
  ``4e-1`` is a float and only ``true``/``false`` are booleans.

``.inf`` and ``.nan`` still load as floats: whether a field may hold them is the schema's call,
which names the field (the mission and machine schemas refuse them everywhere).
"""

from __future__ import annotations

import re
from collections.abc import Hashable
from pathlib import Path

import yaml
from yaml.nodes import MappingNode, Node

from planner.errors import ModelFileError

__all__ = [
    "MAX_FILE_BYTES",
    "StrictLoader",
    "YamlFileError",
    "load_yaml",
    "loads_yaml",
    "read_text",
]

MAX_FILE_BYTES = 64 << 20
"""Largest file read, bytes (assumed: a mission with 10⁵ points is ~10 MB; above 64 MB a file
is not something a user wrote by hand, and reading it whole would only exhaust memory)."""


class YamlFileError(ModelFileError):
    """A YAML file that cannot be read: missing, not UTF-8 text, bad syntax, duplicate key.

    Attributes:
        path: the file; field: dotted path of the failing key ("" for the whole file);
        problem: what is wrong, without the file and field (for callers that re-wrap it).
    """

    def __init__(self, path: str, field: str, problem: str, hint: str = "") -> None:
        self.problem = problem
        super().__init__(path, field, problem, hint)


# YAML 1.2 core schema floats PyYAML (1.1) misses: an exponent without a dot or without a sign
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
_BOOL_12 = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")


class _DuplicateKey(yaml.constructor.ConstructorError):
    def __init__(self, key: Hashable, first: yaml.Mark, again: yaml.Mark) -> None:
        self.key = key
        self.first_line = first.line + 1
        super().__init__(
            None,
            None,
            f"duplicate key {key!r} (first at line {first.line + 1}); a key may appear once",
            again,
        )


MAX_NODES = 2_000_000
"""Most values in one file, with every alias (``*name``) expanded (assumed: a mission with
10⁵ points has ~10⁶; a "billion laughs" file of nested aliases would expand to 10⁹)."""


# libyaml's parser where PyYAML was built with it: 10-20× faster than the pure-Python one
# (the machine files alone took 0.25 s of a 0.5 s `planner check`); same events, same nodes.
_Base: type[yaml.SafeLoader] = (
    yaml.CSafeLoader if getattr(yaml, "__with_libyaml__", False) else yaml.SafeLoader  # type: ignore[assignment]
)


class StrictLoader(_Base):  # type: ignore[valid-type,misc]
    """PyYAML's safe loader with duplicate keys refused and YAML 1.2 floats and booleans."""

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Hashable, object]:
        if isinstance(node, MappingNode):
            seen: dict[Hashable, Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # keys merged in (<<: *base) may be overridden here
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    continue  # SafeLoader itself reports an unhashable key
                if key in seen:
                    raise _DuplicateKey(key, seen[key].start_mark, key_node.start_mark)
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def _install_resolvers() -> None:
    # a copy of SafeLoader's resolvers, without YAML 1.1's yes/no/on/off booleans
    resolvers: dict[str | None, list[tuple[str, re.Pattern[str]]]] = {}
    for first, entries in yaml.SafeLoader.yaml_implicit_resolvers.items():
        resolvers[first] = [(tag, rx) for tag, rx in entries if tag != "tag:yaml.org,2002:bool"]
    StrictLoader.yaml_implicit_resolvers = resolvers
    StrictLoader.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL_12, list("tTfF"))
    # appended after PyYAML's own int and float: "10" stays an int, "1.5" PyYAML's float
    StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


_install_resolvers()


def read_text(path: Path) -> str:
    """The text of ``path``: UTF-8, a leading byte-order mark dropped.

    Raises:
        YamlFileError: missing or unreadable file, too large, binary (NUL bytes), not UTF-8
            (naming the line and byte of the first bad character).
    """
    p = Path(path)
    if not p.is_file():
        what = "is a folder, not a file" if p.is_dir() else "no such file"
        raise YamlFileError(str(p), "", what)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise YamlFileError(
                str(p), "", f"{size} bytes: too large for a YAML file (at most {MAX_FILE_BYTES})"
            )
        raw = p.read_bytes()
    except OSError as exc:
        raise YamlFileError(str(p), "", f"cannot read: {exc.strerror or exc}") from exc
    return decode(raw, str(p))


def decode(raw: bytes, name: str) -> str:
    """``raw`` as UTF-8 text (a BOM dropped); ``name`` names the file in errors.

    Raises:
        YamlFileError: UTF-16/32 (their BOMs), NUL bytes (binary), invalid UTF-8.
    """
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise YamlFileError(name, "", "UTF-16 text", "save the file as UTF-8")
    if b"\x00" in raw[: 1 << 20]:
        raise YamlFileError(name, "", "a binary file (NUL bytes), not YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise YamlFileError(
            name,
            "",
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at line {line}; Latin-1 or another "
            "legacy encoding?)",
            "save the file as UTF-8",
        ) from None
    return text.removeprefix("\ufeff")


def loads_yaml(text: str, name: str) -> object:
    """Parse YAML ``text`` strictly (see the module docstring); ``name`` names it in errors.

    Returns the document as PyYAML builds it (dict, list, str, int, float, bool, None, dates):
    ``object``, so each caller narrows it with ``isinstance`` before reading a field.

    Raises:
        YamlFileError: syntax errors (line and column), duplicate keys (with the key's path).
    """
    loader: StrictLoader | None = None
    try:
        loader = StrictLoader(text)  # the reader refuses control characters here already
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_NODES:
            raise YamlFileError(
                name,
                "",
                f"more than {MAX_NODES} values once its aliases (*name) are expanded",
                "not a file a user wrote; expand fewer aliases",
            )
        return loader.construct_document(node)
    except _DuplicateKey as exc:
        mark = exc.problem_mark
        line = mark.line + 1 if mark else 0
        field = _key_path(text, line - 1)
        if field:
            problem = f"given twice (lines {exc.first_line} and {line}); keep one"
        else:
            problem = f"key {exc.key!r} given twice (lines {exc.first_line} and {line}); keep one"
        raise YamlFileError(name, field, problem, "remove or rename one of them") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown place"
        problem = str(exc.problem or exc)
        raise YamlFileError(name, "", f"YAML syntax error at {where}: {problem}") from None
    except yaml.reader.ReaderError as exc:
        pos, char = _bad_char(text, exc)
        line = text.count("\n", 0, pos) + 1
        raise YamlFileError(
            name, "", f"control character U+{char:04X} at line {line}: not YAML text"
        ) from None
    except yaml.YAMLError as exc:
        raise YamlFileError(name, "", f"YAML error: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise YamlFileError(name, "", "nested too deeply to be a YAML file a user wrote") from None
    finally:
        if loader is not None:
            loader.dispose()


def _bad_char(text: str, exc: yaml.reader.ReaderError) -> tuple[int, int]:
    """Index and code point of the character a reader error is about (libyaml's error gives a
    byte offset and no character: the first character YAML does not allow is the one)."""
    m = yaml.reader.Reader.NON_PRINTABLE.search(text)
    if m is not None:
        return m.start(), ord(m.group()[0])
    char = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[:1] or " ")
    return max(exc.position, 0), char


def _expanded_size(node: Node, memo: dict[int, int]) -> int:
    """Number of nodes under ``node`` with aliases expanded (shared nodes counted each time)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = 1  # a cycle (a recursive alias) counts once
    size = 1
    if isinstance(node, MappingNode):
        size += sum(_expanded_size(k, memo) + _expanded_size(v, memo) for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        size += sum(_expanded_size(v, memo) for v in node.value)
    memo[key] = size = min(size, MAX_NODES + 1)
    return size


def load_yaml(path: Path) -> object:
    """Read and parse a YAML file strictly (:func:`read_text`, :func:`loads_yaml`)."""
    p = Path(path)
    return loads_yaml(read_text(p), str(p))


def _key_path(text: str, line: int) -> str:
    """Dotted path of the block-style key at 0-based ``line`` (best effort, from indentation)."""
    lines = text.splitlines()
    if not 0 <= line < len(lines):
        return ""
    key_rx = re.compile(r"^(\s*)(?:-\s+)?([A-Za-z0-9_.\-]+)\s*:")
    m = key_rx.match(lines[line])
    if m is None:
        return ""
    parts = [m.group(2)]
    indent = len(m.group(1))
    for prev in reversed(lines[:line]):
        pm = key_rx.match(prev)
        if pm is not None and len(pm.group(1)) < indent and not prev.lstrip().startswith("-"):
            parts.append(pm.group(2))
            indent = len(pm.group(1))
            if indent == 0:
                break
    return ".".join(reversed(parts))
