"""What ``validate`` tells the user: the summary table, every limit violation with what would
remove it, and the warnings of a file that passes."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan, describe_violation
from trajgen.limits import JointLimits, Violation, check, extrema
from trajgen.sampling import sample_count
from trajgen.spline import HermiteSpline

__all__ = [
    "Finding",
    "findings",
    "limit_failure",
    "moving_ends",
    "summary_lines",
    "unit_warnings",
]

#: One turn: a position or a limit past it, in a file in radians, is likely in degrees.
TURN = 2.0 * math.pi


@dataclass(frozen=True)
class Finding:
    """One violation as the user reads it.

    Attributes
    ----------
    violation : Violation
        The worst value and where it is reached.
    line : int
        The file line of the waypoint ``where`` names (else of the segment's first one).
    where : str
        ``"waypoint 3 (t=1.5)"`` or ``"between waypoints 2 and 3 (t=1.43)"``.
    what : str
        ``"joint 'gripper' reaches q=-4.5 deg, below its min 0 deg"``.
    fix : str
        What would remove it (``"stop: true at waypoint 3 ... removes it"``, ``"--retime
        stretches time to fit"``), or empty when only editing the values can.
    label : str
        A short name for the marker on a plot: ``"-4.5 < min 0"``, ``"|v| 95 > 90"``.
    """

    violation: Violation
    line: int
    where: str
    what: str
    fix: str
    label: str

    def text(self, source: str) -> str:
        """The finding on one line: ``FILE:LINE: where: what; fix``."""
        fix = f"; {self.fix}" if self.fix else ""
        return f"{source}:{self.line}: {self.where}: {self.what}{fix}"


def findings(plan: Plan, violations: Sequence[Violation]) -> list[Finding]:
    """Every violation once, earliest first, each with what would remove it.

    A violation at a waypoint is reported by both segments that meet there; it is listed once,
    with the worse of the two values.
    """
    spline = plan.spline()
    found: dict[tuple, Finding] = {}
    for v in violations:
        line, where, what, hint = describe_violation(plan, v)
        at = np.isclose(plan.times, v.time, rtol=0, atol=1e-9)
        knot = int(np.argmax(at)) if at.any() else None
        key = (v.joint, v.kind, ("waypoint", knot) if knot is not None else v.segment)
        if key in found and abs(found[key].violation.value) >= abs(v.value):
            continue
        if v.kind in ("min", "max"):
            fix = _position_fix(plan, spline, v, violations, at_waypoint=knot is not None)
        else:
            fix = _pinned_too_fast(plan, v, knot) or hint
        found[key] = Finding(v, line, where, what, fix, _label(v))
    return list(found.values())


def _label(v: Violation) -> str:
    if v.kind == "min":
        return f"{v.value:.3g} < min {v.limit:g}"
    if v.kind == "max":
        return f"{v.value:.3g} > max {v.limit:g}"
    symbol = "v" if v.kind == "velocity" else "a"
    return f"|{symbol}| {abs(v.value):.3g} > {v.limit:g}"


def _pinned_too_fast(plan: Plan, v: Violation, knot: int | None) -> str:
    """For a velocity at a waypoint whose pinned ``v`` is itself too fast: say so."""
    if v.kind != "velocity" or knot is None:
        return ""
    pinned = plan.velocities[knot, v.joint]
    if not np.isnan(pinned) and abs(pinned) > v.limit:
        return f"its pinned v={pinned:g} is above the limit; lower it (time cannot fix it)"
    return ""


def _yaml_key(name: str) -> str:
    # Joint names never hold a double quote, so quoting one is always safe.
    return name if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", name) else f'"{name}"'


def _position_fix(
    plan: Plan,
    spline: HermiteSpline,
    v: Violation,
    violations: Sequence[Violation],
    at_waypoint: bool,
) -> str:
    """What removes an overshoot between two waypoints that are within the limit themselves.

    A zero velocity at the waypoint next to it (``stop: true``, or ``v: {joint: 0}`` for that
    joint alone) is offered when it removes this overshoot without adding another one to the
    segments it changes; where only zero velocities at both ends do, and the two waypoints are
    one pose, ``hold:``. ``tangents: monotone`` never overshoots the waypoints on either side,
    so it removes every such overshoot unless a pinned ``v`` causes it.
    """
    s, j = v.segment, v.joint
    q = plan.positions[:, j]
    side = np.less if v.kind == "min" else np.greater
    if at_waypoint or side(q[s : s + 2], v.limit).any():
        return ""  # a waypoint past its limit: only moving it helps
    pinned = ~np.isnan(plan.velocities[:, j])
    name = plan.joints[j].name
    ends = sorted((s, s + 1), key=lambda k: abs(plan.times[k] - v.time))
    candidates = ([ends[0]], [ends[1]], [s, s + 1])
    zeroed = next((ks for ks in candidates if _zero_removes(spline, v, ks, violations)), None)
    offers = []
    if zeroed is not None and len(zeroed) == 1:
        k = zeroed[0]
        if pinned[k]:
            offers.append(f"v: {{{_yaml_key(name)}: 0}} at waypoint {plan.waypoint_index(k)}")
        else:
            at = plan.waypoint_index(k)
            offers.append(f"stop: true at waypoint {at} (or v: {{{_yaml_key(name)}: 0}} there)")
    elif zeroed is not None:
        if np.array_equal(plan.positions[s], plan.positions[s + 1]):
            hold = plan.times[s + 1] - plan.times[s]
            first, second = plan.waypoint_index(s), plan.waypoint_index(s + 1)
            offers.append(f"hold: {hold:g} on waypoint {first} in place of waypoint {second}")
        else:
            first, second = plan.waypoint_index(s), plan.waypoint_index(s + 1)
            offers.append(f"stop: true at waypoints {first} and {second}")
    if not (pinned[s] or pinned[s + 1]):
        offers.append("tangents: monotone")
    return f"{' or '.join(offers)} removes it" if offers else ""


def _zero_removes(
    spline: HermiteSpline, v: Violation, knots: list[int], violations: Sequence[Violation]
) -> bool:
    """Whether zero velocities at ``knots`` remove ``v`` without a new position violation.

    A knot's velocity shapes only the two segments that meet there, and each segment's cubic
    only its own ends, so the segments around ``knots`` are rebuilt alone, with the plan's
    velocities elsewhere: exact whatever rule made the tangents.
    """
    j = v.joint
    velocity = spline.velocities[:, j].copy()
    if np.all(velocity[knots] == 0.0):
        return False
    velocity[knots] = 0.0
    first = max(min(knots) - 1, 0)
    last = min(max(knots) + 1, len(spline.times) - 1)
    part = slice(first, last + 1)
    local = HermiteSpline(spline.times[part], spline.positions[part, j], velocity[part])
    limit = [JointLimits(min=v.limit if v.kind == "min" else None,
                         max=v.limit if v.kind == "max" else None)]  # fmt: skip
    before = {w.segment for w in violations if w.joint == j and w.kind == v.kind}
    after = {first + w.segment for w in check(local, limit)}
    return v.segment not in after and after <= before


def limit_failure(plan: Plan, violations: Sequence[Violation]) -> tuple[str, list[str]]:
    """The error of a file that breaks its limits: a summary and one line per violation.

    Returns
    -------
    summary : str
        ``"FILE:LINE: 3 limit violations, each on a line below"``, the line that of the first.
    details : list of str
        ``"  FILE:LINE: where: what; fix"``, earliest first.
    """
    listed = findings(plan, violations)
    n = len(listed)
    summary = (
        f"{plan.source}:{listed[0].line}: {n} limit violations, each on a line below"
        if n > 1
        else f"{plan.source}:{listed[0].line}: 1 limit violation, on the line below"
    )
    return summary, [f"  {f.text(plan.source)}" for f in listed]


def summary_lines(plan: Plan) -> list[str]:
    """The ``ok`` line and, per joint, the position range and the peaks beside the limits."""
    ex = extrema(plan.spline())
    u = plan.units
    samples = sample_count(plan.times[0], plan.times[-1], plan.rate_hz)
    lines = [
        f"{plan.source}: ok: {len(plan.joints)} joints, {plan.waypoint_count} waypoints, "
        f"duration {plan.duration:g} s, {samples} samples at {plan.rate_hz:g} Hz"
    ]
    width = max(5, *(len(j.name) for j in plan.joints))
    lines.append(
        f"  {'joint':<{width}}  {'id':>3}  {'range':>21}  {'peak |v|':>22}  {'peak |a|':>24}"
    )

    def beside(value: float, limit: float | None, unit: str) -> str:
        return f"{value:.4g} / {limit:g} {unit}" if limit is not None else f"{value:.4g} {unit}"

    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        low, high = _snapped(ex.low[:, j].min(), ex.high[:, j].max(), plan.positions[:, j])
        q_range = f"{low:.4g}..{high:.4g} {u}"
        lines.append(
            f"  {joint.name:<{width}}  {'-' if joint.id is None else joint.id:>3}  "
            f"{q_range:>21}  {beside(ex.peak_velocity[j], lim.velocity, u + '/s'):>22}  "
            f"{beside(ex.peak_acceleration[j], lim.acceleration, u + '/s^2'):>24}"
        )
    return lines


def _snapped(low: float, high: float, waypoints: NDArray[np.float64]) -> tuple[float, float]:
    """The range's ends, each replaced by a waypoint value it equals up to rounding (so a range
    that starts at a waypoint's 0 prints 0, not -7.105e-15)."""
    scale = 1e-9 * max(abs(low), abs(high), 1e-300)

    def snap(value: float) -> float:
        nearest = waypoints[abs(waypoints - value).argmin()]
        return float(nearest) if abs(nearest - value) <= scale else float(value)

    return snap(low), snap(high)


def moving_ends(plan: Plan) -> list[str]:
    """A note for each end of the trajectory that is not at rest (fastest joint named)."""
    velocities = plan.spline().velocities
    notes = []
    for index, verb, plans in ((0, "starts", "a run-in to that velocity"),
                               (-1, "ends", "a run-out to rest")):  # fmt: skip
        v = velocities[index]
        if np.any(v != 0):
            j = int(np.argmax(np.abs(v)))
            notes.append(
                f"  note: the trajectory {verb} moving (joint '{plan.joints[j].name}' at "
                f"{v[j]:.4g} {plan.units}/s); trajgen stream plans {plans}, or set endpoints: "
                f"rest / a pinned v at waypoint {plan.waypoint_index(index % len(plan.times))}"
            )
    return notes


def unit_warnings(plan: Plan) -> list[str]:
    """A warning when a file in radians holds angles or limits past one turn, as degrees do.

    Positions, ``min``, ``max`` and ``velocity`` (rad/s) are looked at; accelerations above
    2 pi rad/s^2 are common and prove nothing.
    """
    if plan.units != "rad":
        return []
    joints = []
    for j, joint in enumerate(plan.joints):
        signs = [
            f"{key} {value:g}"
            for key in ("min", "max", "velocity")
            if (value := getattr(joint.limits, key)) is not None and abs(value) > TURN
        ]
        i = int(np.argmax(np.abs(plan.positions[:, j])))
        if abs(plan.positions[i, j]) > TURN:
            signs.append(f"q={plan.positions[i, j]:g} at waypoint {plan.waypoint_index(i)}")
        if signs:
            joints.append(f"'{joint.name}' ({', '.join(signs)})")
    if not joints:
        return []
    several = len(joints) > 1
    return [
        f"  warning: the file's angles are in radians (units: rad, the default), but "
        f"joint{'s' if several else ''} {', '.join(joints)} {'go' if several else 'goes'} past "
        f"one turn (2 pi = 6.283 rad, or rad/s) as degrees would; if they are degrees, add "
        f"units: deg"
    ]
