"""The joints a recording reads: a waypoint file's ``joints`` block, or bare servo ids.

A file to record with needs no waypoints of its own: a file of only ``joints`` (and ``units``,
``rate_hz``, ...) is read as if it had two waypoints at rest inside every joint's limits, so
that every rule of the waypoint file still checks the joints.
"""

from __future__ import annotations

from collections.abc import Sequence

import yaml

from trajgen import yamlsource as ys
from trajgen.config import Plan, load_plan, parse_plan
from trajgen.errors import ConfigError
from trajgen.files import read_source

__all__ = ["file_joints", "servo_joints"]


def file_joints(path: str) -> Plan:
    """The plan of ``path``, whose joints, units, rate, tension and tangents a recording takes.

    Every joint must have a servo ``id``.

    Raises
    ------
    ConfigError
        As :func:`trajgen.config.load_plan` does, and for a joint without an id.
    """
    try:
        source = read_source(path)
    except (OSError, UnicodeDecodeError, ConfigError):
        plan = load_plan(path)  # says why, in load_plan's words
    else:
        plan = _parse_without_waypoints(path, source)
    plan.require_ids()
    return plan


def servo_joints(ids: Sequence[int]) -> Plan:
    """Joints ``id1``, ``id2``, ... for servo ids ``ids``: radians, no calibration, no limits."""
    lines = ["units: rad", "joints:"] + [f"  - {{name: id{i}, id: {i}}}" for i in ids]
    name = f"--ids {','.join(map(str, ids))}"
    return _parse_without_waypoints(name, "\n".join(lines) + "\n")


def _parse_without_waypoints(path: str, source: str) -> Plan:
    root = ys.compose(path, source)
    block = isinstance(root, yaml.MappingNode) and not root.flow_style
    top = root.value if block else []
    keys = {k.value for k, _ in top}
    if "waypoints" in keys or "joints" not in keys:  # nothing to pad, or nowhere to put it
        return parse_plan(path, source)
    joints = next(v for k, v in top if k.value == "joints")
    pose = ", ".join(repr(q) for q in _inside_limits(joints))
    padded = (
        f"{source.rstrip()}\nwaypoints:\n  - {{t: 0, q: [{pose}]}}\n  - {{t: 1, q: [{pose}]}}\n"
    )
    try:
        return parse_plan(path, padded)
    except ConfigError as exc:
        if exc.line is not None and exc.line <= len(source.splitlines()):
            raise
        return parse_plan(path, source)  # the padding did not fit: the file's own error


def _inside_limits(joints: yaml.Node) -> list[float]:
    """A position inside each joint's ``min``/``max`` (0 where it has none)."""
    items = joints.value if isinstance(joints, yaml.SequenceNode) else []
    return [_inside(_limit(item, "min"), _limit(item, "max")) for item in items]


def _limit(item: yaml.Node, key: str) -> float | None:
    if not isinstance(item, yaml.MappingNode):
        return None
    limits = next((v for k, v in item.value if k.value == "limits"), None)
    if not isinstance(limits, yaml.MappingNode):
        return None
    node = next((v for k, v in limits.value if k.value == key), None)
    try:
        return float(node.value) if isinstance(node, yaml.ScalarNode) else None
    except ValueError:
        return None


def _inside(low: float | None, high: float | None) -> float:
    if low is not None and high is not None:
        return 0.5 * (low + high)
    return low if low is not None else high if high is not None else 0.0
