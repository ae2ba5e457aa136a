"""``validate --retime -o OUT.yaml``: the waypoint file with the retimed times, and what changed.

Only the text of each changed ``t`` is replaced, found by its position in the composed YAML, so
comments, layout, key order and keys this module does not know survive byte for byte. A ``t``
that is not a plain number of its own (an alias) cannot be replaced in place; the file is then
written from its composed data, with a header comment that says so.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
import yaml
from numpy.typing import NDArray

from trajgen import yamlsource as ys
from trajgen.config import LimitError, Plan, apart, parse_plan
from trajgen.errors import ConfigError

__all__ = ["Retimed", "retime_lines", "retimed_file"]

#: Fewest decimals written for a retimed time (a millisecond); more when the file uses more.
MIN_DECIMALS = 3
#: Most decimals tried before the times are written at full precision.
MAX_DECIMALS = 12


@dataclass(frozen=True, eq=False)
class Retimed:
    """The retimed waypoint file.

    Attributes
    ----------
    text : str
        The file to write; the input's own text when nothing changed.
    plan : Plan
        ``text`` as planned (it passes every limit).
    before, after : ndarray, shape (N,)
        The waypoint times of the input and of ``text``.
    comments_kept : bool
        False when the file had to be written from its data.
    """

    text: str
    plan: Plan
    before: NDArray[np.float64]
    after: NDArray[np.float64]
    comments_kept: bool = True

    @property
    def changed(self) -> NDArray[np.bool_]:
        """Per segment, whether its duration changed."""
        noise = 4 * np.finfo(float).eps * max(np.abs(self.before).max(), 1.0)
        return np.abs(np.diff(self.after) - np.diff(self.before)) > max(noise, 1e-12)


def retimed_file(name: str, source: str, rate_hz: float | None = None) -> Retimed:
    """Retime the waypoint file ``source`` and write the result as a waypoint file.

    Retimed times are rounded up, segment by segment, to the millisecond (or to the file's own
    precision if finer), so no segment is shorter than the limits need; the text is planned
    again, and if a rounding breaks a limit, more decimals are tried, then full precision.

    Parameters
    ----------
    name : str
        The file's name, for messages.
    source : str
        Its text.
    rate_hz : float, optional
        ``--rate``: the plan returned uses it; the text keeps the file's own ``rate_hz``.

    Raises
    ------
    LimitError
        When a limit still breaks after retiming (a position: time cannot fix it).
    ConfigError
        For any other problem of the file.
    """
    retimed = parse_plan(name, source, rate_hz=rate_hz, retime=True)
    if retimed.original_duration is None or retimed.original_duration == retimed.duration:
        return Retimed(source, retimed, retimed.times, retimed.times)
    try:
        original = parse_plan(name, source, rate_hz=rate_hz)
    except LimitError as exc:
        original = exc.plan
    root = ys.compose(name, source)
    items = _waypoint_items(name, root, original)
    decimals = max(MIN_DECIMALS, _decimals(original.times))
    attempts = [*range(decimals, MAX_DECIMALS + 1), None]
    for digits in attempts:
        times = _rounded_up(retimed.times, original.times, digits)
        text, kept = _rewritten(name, source, root, items, original.times, times, digits)
        try:
            written = parse_plan(name, text)
        except LimitError:
            if digits is None:
                raise
            continue
        plan = written if rate_hz is None else parse_plan(name, text, rate_hz=rate_hz)
        return Retimed(text, plan, original.times, plan.times, kept)
    raise AssertionError("unreachable: the last attempt returns or raises")


def _waypoint_items(name: str, root: yaml.Node, plan: Plan) -> list[tuple[int, yaml.Node]]:
    """Each waypoint's ``t`` node with the index of its knot in ``plan``.

    A waypoint that plans into several knots (a hold) is the first of the knots that carry its
    line.
    """
    top = ys.mapping(name, root, "the file")
    items = ys.sequence(name, top["waypoints"][1], "waypoints")
    nodes = [ys.mapping(name, item, "waypoint")["t"][1] for item in items]
    if len(items) == len(plan.times):
        return list(enumerate(nodes))
    found, knot = [], 0
    for item, node in zip(items, nodes, strict=True):
        while knot < len(plan.lines) and plan.lines[knot] != ys.line_of(item):
            knot += 1
        if knot == len(plan.lines):
            raise ConfigError(name, ys.line_of(item), "cannot match this waypoint to its times")
        found.append((knot, node))
        while knot < len(plan.lines) and plan.lines[knot] == ys.line_of(item):
            knot += 1
    return found


def _decimals(times: NDArray[np.float64]) -> int:
    """The fewest decimals that write every time exactly (at most :data:`MAX_DECIMALS`)."""
    for d in range(MAX_DECIMALS + 1):
        if np.all(np.abs(np.round(times, d) - times) <= 1e-12 * np.maximum(np.abs(times), 1.0)):
            return d
    return MAX_DECIMALS


def _rounded_up(
    new: NDArray[np.float64], old: NDArray[np.float64], digits: int | None
) -> NDArray[np.float64]:
    """``new``'s segment durations, each rounded up to ``digits`` decimals from the rounded
    start of the segment; times before the first stretched segment stay as they are."""
    if digits is None:
        return new.copy()
    scale = 10.0**digits
    out = old.copy()
    for i in range(1, len(new)):
        end = out[i - 1] + (new[i] - new[i - 1])
        slack = 1e-6 + 4 * np.finfo(float).eps * abs(end) * scale  # a sum that is exact
        out[i] = math.ceil(end * scale - slack) / scale
        if abs(out[i] - old[i]) <= 0.5 / scale:
            out[i] = old[i]
    return out


def _number(value: float, digits: int | None) -> str:
    if digits is None:
        return repr(float(value))
    text = f"{value:.{digits}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _rewritten(
    name: str,
    source: str,
    root: yaml.Node,
    items: list[tuple[int, yaml.Node]],
    old: NDArray[np.float64],
    new: NDArray[np.float64],
    digits: int | None,
) -> tuple[str, bool]:
    """The text with each changed ``t`` replaced, and whether it is the input's own text."""
    changes = [(node, _number(new[knot], digits)) for knot, node in items if new[knot] != old[knot]]
    uses = _uses(root)
    in_place = all(
        isinstance(node, yaml.ScalarNode)
        and not node.style
        and uses[id(node)] == 1
        and source[node.start_mark.index : node.end_mark.index] == node.value
        for node, _ in changes
    )
    if in_place:
        text = source
        for node, value in sorted(changes, key=lambda c: -c[0].start_mark.index):
            text = text[: node.start_mark.index] + value + text[node.end_mark.index :]
        return text, True
    return _written_from_data(name, root, changes), False


def _uses(root: yaml.Node) -> Counter:
    """How many places of the document each node fills (more than one: it is aliased)."""
    uses: Counter = Counter()

    def visit(node: yaml.Node) -> None:
        uses[id(node)] += 1
        if uses[id(node)] > 1:
            return
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                visit(key)
                visit(value)
        elif isinstance(node, yaml.SequenceNode):
            for item in node.value:
                visit(item)

    visit(root)
    return uses


def _written_from_data(name: str, root: yaml.Node, changes: list[tuple[yaml.Node, str]]) -> str:
    replacement = {id(node): value for node, value in changes}
    top = dict((k.value, v) for k, v in root.value)
    for item in top["waypoints"].value:
        for index, (key, value) in enumerate(item.value):
            if key.value == "t" and id(value) in replacement:
                text = replacement[id(value)]
                tag = "tag:yaml.org,2002:" + ("int" if text.lstrip("-").isdigit() else "float")
                item.value[index] = (key, yaml.ScalarNode(tag, text))
    header = (
        f"# Retimed by trajgen from {name}, written from its data: its comments and layout are "
        f"not kept\n# (a waypoint's t is an alias, so it could not be replaced in place).\n"
    )
    return header + yaml.serialize(root, Dumper=yaml.SafeDumper, allow_unicode=True, width=100)


def retime_lines(result: Retimed) -> list[str]:
    """What ``--retime`` did: the duration and, per stretched segment, the old and new
    durations and the factor (``segment 2-3: 0.5 s -> 0.71 s (x1.42)``)."""
    changed = result.changed
    if not changed.any():
        return ["  --retime: no change: the file already meets its limits"]
    before, after = np.diff(result.before), np.diff(result.after)
    total = apart(result.before[-1] - result.before[0], result.after[-1] - result.after[0])
    n = int(changed.sum())
    lines = [
        f"  --retime: duration {total[0]} s -> {total[1]} s; {n} of {len(changed)} segment"
        f"{'s' if len(changed) > 1 else ''} stretched:"
    ]
    for i in np.nonzero(changed)[0]:
        old, new = apart(before[i], after[i])
        factor = apart(after[i] / before[i], 1.0, 3)[0]
        lines.append(f"    segment {i}-{i + 1}: {old} s -> {new} s (x{factor})")
    return lines
