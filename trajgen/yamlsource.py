"""Read a YAML document as position-marked nodes, safely.

The document is composed, never constructed: no tag can build a Python object, aliases are
checked for cycles and for expansion size, and every node keeps its line for error messages.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable

import yaml

from trajgen.errors import ConfigError

try:
    _Loader = yaml.CSafeLoader
except AttributeError:  # PyYAML built without libyaml
    _Loader = yaml.SafeLoader  # type: ignore[misc]

_STANDARD_TAGS = {
    f"tag:yaml.org,2002:{name}" for name in ("str", "int", "float", "bool", "null", "seq", "map")
}
#: Nodes that aliases may add to a document, counted as its expanded size less its distinct
#: nodes; above it the document is refused as an alias bomb. A large file without aliases adds
#: none (its size is bounded by :data:`trajgen.files.MAX_SOURCE_BYTES`).
MAX_NODES = 5_000_000
#: Deepest nesting accepted (a waypoint file needs 5 levels); deeper is refused before the
#: checks below recurse past Python's stack.
MAX_DEPTH = 100
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")


def line_of(node: yaml.Node) -> int:
    """1-based line where ``node`` starts."""
    return node.start_mark.line + 1


def compose(path: str, text: str) -> yaml.Node:
    """Compose ``text`` into a node tree and check its tags and aliases.

    Raises
    ------
    ConfigError
        On malformed YAML, an empty document, a non-standard tag, a recursive alias, nesting
        deeper than :data:`MAX_DEPTH` or aliases that add more than :data:`MAX_NODES` nodes.
    """
    try:
        root = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(path, line, f"invalid YAML: {_marked_problem(exc)}") from None
    except yaml.reader.ReaderError as exc:
        raise _reader_error(path, text, exc) from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, None, f"invalid YAML: {shown(str(exc), quote=False)}") from None
    if root is None:
        raise ConfigError(path, None, "the file is empty")
    _check_graph(path, root)
    return root


def _marked_problem(exc: yaml.MarkedYAMLError) -> str:
    """The parser's problem with its context: "expected a single document in the stream, but
    found another document", "while parsing a flow sequence (from line 2), did not find...".
    """
    problem, context = exc.problem or "", exc.context or ""
    if context and problem:
        started = exc.context_mark
        if context.startswith("while") and started and exc.problem_mark:
            if started.line != exc.problem_mark.line:
                context = f"{context} (from line {started.line + 1})"
        return f"{context}, {problem}"
    return problem or context


def _reader_error(path: str, text: str, exc: yaml.reader.ReaderError) -> ConfigError:
    """One line, with the line of the character the reader refused."""
    # libyaml counts its position in UTF-8 bytes, the Python reader in characters; the
    # offending character's first occurrence is where either reader stopped.
    at = text.find(chr(exc.character)) if isinstance(exc.character, int) else -1
    line = text.count("\n", 0, at) + 1 if at >= 0 else None
    code = f"U+{exc.character:04X}" if isinstance(exc.character, int) else "a character"
    return ConfigError(
        path,
        line,
        f"invalid YAML: {code} is a control or special character, not allowed in a YAML file "
        f"(in a double-quoted string, write it as an escape such as \\x01)",
    )


def _check_graph(path: str, root: yaml.Node) -> None:
    size: dict[int, int] = {}  # expanded size of each distinct node visited so far
    open_nodes: set[int] = set()

    def visit(node: yaml.Node) -> int:
        key = id(node)
        if key in size:
            return size[key]
        if key in open_nodes:
            raise ConfigError(path, line_of(node), "recursive alias")
        if len(open_nodes) >= MAX_DEPTH:
            raise ConfigError(path, line_of(node), f"nested more than {MAX_DEPTH} levels deep")
        if node.tag == "tag:yaml.org,2002:merge":
            raise ConfigError(path, line_of(node), "YAML merge keys (<<) are not supported")
        if node.tag not in _STANDARD_TAGS:
            raise ConfigError(path, line_of(node), f"tag {shown(node.tag)} is not allowed")
        open_nodes.add(key)
        total = 1
        if isinstance(node, yaml.MappingNode):
            total += sum(visit(k) + visit(v) for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            total += sum(visit(item) for item in node.value)
        open_nodes.discard(key)
        size[key] = total
        # The subtree has at most len(size) distinct nodes, so this many or more are repeats.
        if total - len(size) > MAX_NODES:
            raise ConfigError(path, line_of(node), "aliases expand to too many nodes")
        return total

    visit(root)


#: Longest value a message quotes; longer ones are cut with an ellipsis.
SHOWN_LENGTH = 40


def shown(value: str, quote: bool = True) -> str:
    """``value`` for a message: quoted (as ``repr`` does), cut to about 40 characters."""
    text = repr(value) if quote else value
    if len(text) <= SHOWN_LENGTH:
        return text
    return text[: SHOWN_LENGTH - 1] + "\u2026" + (text[0] if quote else "")


def kind_of(node: yaml.Node) -> str:
    """What a node is, in the file's words: "a list", "a mapping", "nothing", or its text."""
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if is_null(node) and not node.value:
        return "nothing"
    return shown(node.value)


def mapping(path: str, node: yaml.Node, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
    """A mapping node's entries as ``{key: (key_node, value_node)}``; keys must be strings."""
    if not isinstance(node, yaml.MappingNode):
        raise ConfigError(path, line_of(node), f"{what} must be a mapping, got {kind_of(node)}")
    out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise ConfigError(path, line_of(k), f"{what}: keys must be names, got {kind_of(k)}")
        if k.value in out:
            raise ConfigError(path, line_of(k), f"{what}: key {shown(k.value)} is given twice")
        out[k.value] = (k, v)
    return out


def reject_unknown(
    path: str, entries: dict[str, tuple[yaml.Node, yaml.Node]], known: Iterable[str], what: str
) -> None:
    """Raise on the first key not in ``known``, suggesting the closest known key."""
    known = list(known)
    for key, (k, _) in entries.items():
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f" (known: {', '.join(known)})"
            raise ConfigError(path, line_of(k), f"{what}: unknown key {shown(key)}{hint}")


def sequence(path: str, node: yaml.Node, what: str) -> list[yaml.Node]:
    """A sequence node's items."""
    if not isinstance(node, yaml.SequenceNode):
        raise ConfigError(path, line_of(node), f"{what} must be a list, got {kind_of(node)}")
    return node.value


def is_null(node: yaml.Node) -> bool:
    return isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null"


#: A number as people write it in decimal: 12, -0.5, 1e3, 1_000 (YAML 1.1's separators).
#: Not YAML 1.1's base 60 (1:30 is 90), hex, octal or binary forms, which surprise people.
_DECIMAL = re.compile(r"[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?")
_SPECIAL_FLOATS = re.compile(r"[-+]?\.(?:inf|Inf|INF|nan|NaN|NAN)")


def number(path: str, node: yaml.Node, what: str) -> float:
    """A finite decimal number from a plain scalar node (``12``, ``-0.5``, ``1e3``).

    Refused: quoted text, YAML 1.1's base-60 (``1:30``), hex, octal and binary forms, and
    non-finite values (``.inf``, ``.nan``, ``1e999``).
    """
    plain = (
        isinstance(node, yaml.ScalarNode)
        and not node.style
        and (node.tag in _NUMBER_TAGS or node.tag.endswith(":str"))
    )
    if plain and _SPECIAL_FLOATS.fullmatch(node.value):
        raise ConfigError(path, line_of(node), f"{what} must be finite, got {node.value}")
    if plain and node.tag in _NUMBER_TAGS and not _DECIMAL.fullmatch(node.value):
        raise ConfigError(
            path, line_of(node), f"{what} must be a number in decimal, got {kind_of(node)}"
        )
    if not (plain and _DECIMAL.fullmatch(node.value)):
        raise ConfigError(path, line_of(node), f"{what} must be a number, got {kind_of(node)}")
    try:
        value = float(node.value.replace("_", ""))
    except ValueError:  # "_" alone, "1_e3" and the like
        raise ConfigError(
            path, line_of(node), f"{what} must be a number, got {kind_of(node)}"
        ) from None
    if not math.isfinite(value):
        raise ConfigError(
            path, line_of(node), f"{what} must be finite, got {shown(node.value, quote=False)}"
        )
    return value


def text(path: str, node: yaml.Node, what: str) -> str:
    """A string from a scalar node."""
    if not isinstance(node, yaml.ScalarNode) or is_null(node):
        raise ConfigError(path, line_of(node), f"{what} must be text")
    return node.value


def boolean(path: str, node: yaml.Node, what: str) -> bool:
    """``true`` or ``false`` (not YAML 1.1's yes/no/on/off, which surprise people)."""
    value = node.value.lower() if isinstance(node, yaml.ScalarNode) else None
    if node.tag != "tag:yaml.org,2002:bool" or value not in ("true", "false"):
        raise ConfigError(path, line_of(node), f"{what} must be true or false")
    return value == "true"


#: Most digits of a whole number, past leading zeros: far beyond any id, and far below
#: Python's limit on converting text to int (4300 digits).
MAX_DIGITS = 18


def integer(path: str, node: yaml.Node, what: str) -> int:
    """A whole number written in decimal (not YAML 1.1's 1:30 or 0o17 forms)."""
    if not (isinstance(node, yaml.ScalarNode) and re.fullmatch(r"[-+]?[0-9]+", node.value)):
        raise ConfigError(path, line_of(node), f"{what} must be a whole number")
    if node.style:
        raise ConfigError(path, line_of(node), f"{what} must be a whole number, not text")
    if len(node.value.lstrip("+-").lstrip("0")) > MAX_DIGITS:
        raise ConfigError(
            path, line_of(node), f"{what} {shown(node.value, quote=False)} is far too large"
        )
    return int(node.value)
