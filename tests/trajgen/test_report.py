"""What validate says about a file: every violation once, what removes it, unit warnings."""

import re

import numpy as np
import pytest

from trajgen.config import LimitError, parse_plan
from trajgen.limits import check
from trajgen.report import findings, limit_failure, unit_warnings

#: One joint, max 90: the curve swings above 90 after waypoint 1 (its tangent still climbs);
#: a zero velocity at waypoint 1 removes it, one at waypoint 2 does not.
OVERSHOOT = """\
units: deg
joints: [{name: elbow, limits: {min: -90, max: 90}}]
waypoints:
  - {t: 0, q: [0]}
  - {t: 1, q: [90]}
  - {t: 2, q: [60]}
  - {t: 3, q: [0]}
"""
#: The same swing where waypoint 2 comes soon and steeply: only zero velocities at both ends
#: of the segment remove it.
STEEP = OVERSHOOT.replace("{t: 2, q: [60]}", "{t: 1.5, q: [85]}")

#: The issue's gripper: closed at 0 (its min) and "held" by repeating the pose; the curve
#: dips below 0 between the two. The base overshoots its min on the way in.
PICK = """\
units: deg
endpoints: rest
joints:
  - {name: base, id: 1, limits: {min: -60, max: 60, velocity: 90, acceleration: 360}}
  - {name: gripper, id: 6, limits: {min: 0, max: 60, velocity: 120, acceleration: 600}}
waypoints:
  - {t: 0.0, q: [0, 30]}
  - {t: 1.0, q: [-60, 10]}
  - {t: 1.5, q: [-60, 0]}
  - {t: 2.0, q: [-60, 0]}
  - {t: 3.0, q: [40, 45]}
  - {t: 4.0, q: [0, 30]}
"""


def limit_error(text, name="arm.yaml", **kwargs):
    with pytest.raises(LimitError) as info:
        parse_plan(name, text, **kwargs)
    return info.value


def with_zero_velocity(text, waypoint, joints):
    """``text`` with ``v`` pinned to 0 for every joint at ``waypoint`` (what stop: true does)."""
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith("  - {t:")]
    i = starts[waypoint]
    lines[i] = lines[i].rstrip("}") + f", v: [{', '.join(['0'] * joints)}]}}"
    return "\n".join(lines) + "\n"


def remaining(text):
    """``(joint, kind, segment)`` of every violation of ``text``, none if it passes."""
    try:
        parse_plan("arm.yaml", text)
    except LimitError as exc:
        return {(v.joint, v.kind, v.segment) for v in exc.violations}
    return set()


def test_the_zero_velocity_offered_is_at_the_waypoint_that_removes_the_overshoot():
    exc = limit_error(OVERSHOOT)
    (found,) = findings(exc.plan, exc.violations)
    assert found.where.startswith("between waypoints 1 and 2")
    assert found.fix == (
        "stop: true at waypoint 1 (or v: {elbow: 0} there) or tangents: monotone removes it"
    )
    assert (0, "max", 1) not in remaining(with_zero_velocity(OVERSHOOT, 1, 1))
    assert (0, "max", 1) in remaining(with_zero_velocity(OVERSHOOT, 2, 1))  # the other end fails


def test_where_one_zero_velocity_is_not_enough_both_ends_are_offered():
    exc = limit_error(STEEP)
    (found,) = findings(exc.plan, exc.violations)
    assert found.fix == "stop: true at waypoints 1 and 2 or tangents: monotone removes it"
    for end in (1, 2):
        assert (0, "max", 1) in remaining(with_zero_velocity(STEEP, end, 1))
    both = with_zero_velocity(with_zero_velocity(STEEP, 1, 1), 2, 1)
    assert (0, "max", 1) not in remaining(both)


def test_a_pose_written_twice_is_offered_a_hold_and_the_hold_removes_the_dip():
    exc = limit_error(PICK)
    gripper = [f for f in findings(exc.plan, exc.violations) if "'gripper'" in f.what]
    (dip,) = gripper
    assert dip.where.startswith("between waypoints 2 and 3")
    assert "below its min 0 deg" in dip.what
    assert (
        dip.fix == "hold: 0.5 on waypoint 2 in place of waypoint 3 or tangents: monotone removes it"
    )
    # A hold is a zero velocity at both ends of the pose.
    held = with_zero_velocity(with_zero_velocity(PICK, 2, 2), 3, 2)
    assert not {r for r in remaining(held) if r[:2] == (1, "min")}
    # One end alone does not do it, which is why a hold is offered.
    for end in (2, 3):
        assert (1, "min", 2) in remaining(with_zero_velocity(PICK, end, 2))


def test_every_violation_is_listed_once_earliest_first():
    exc = limit_error(PICK)
    listed = findings(exc.plan, exc.violations)
    # check() reports a violation at a waypoint from both segments that meet there.
    raw = check(exc.plan.spline(), exc.plan.limits)
    at_knots = {
        (v.joint, v.kind, round(v.time, 9))
        for v in raw
        if np.isclose(exc.plan.times, v.time, rtol=0, atol=1e-9).any()
    }
    between = [v for v in raw if not np.isclose(exc.plan.times, v.time, rtol=0, atol=1e-9).any()]
    assert len(listed) == len(at_knots) + len(between) == 5
    assert [f.violation.time for f in listed] == sorted(f.violation.time for f in listed)
    kinds = [(exc.plan.joints[f.violation.joint].name, f.violation.kind) for f in listed]
    assert kinds == [
        ("base", "min"),
        ("gripper", "min"),
        ("base", "min"),
        ("base", "acceleration"),
        ("base", "velocity"),
    ]


def test_after_a_hold_the_fixes_name_the_file_s_waypoints_not_the_curve_s_knots():
    held = OVERSHOOT.replace("{t: 0, q: [0]}", "{t: 0, q: [0], hold: 0.5}")
    exc = limit_error(held)
    (found,) = findings(exc.plan, exc.violations)
    assert found.where.startswith("between waypoints 1 and 2")  # the hold added a knot before
    assert found.fix.startswith("stop: true at waypoint 1 ")
    assert (0, "max", 2) not in remaining(with_zero_velocity(held, 1, 1))


def test_each_zero_velocity_offered_for_the_pick_removes_its_overshoot():
    exc = limit_error(PICK)
    for found in findings(exc.plan, exc.violations):
        match = re.match(r"stop: true at waypoint (\d+)", found.fix)
        if match:
            v = found.violation
            fixed = with_zero_velocity(PICK, int(match[1]), 2)
            assert (v.joint, v.kind, v.segment) not in remaining(fixed), found.text("arm.yaml")


def test_velocity_and_acceleration_offer_retime_unless_a_pinned_v_is_the_cause():
    exc = limit_error(
        "joints: [{name: a, limits: {velocity: 10, acceleration: 30}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [8]}\n  - {t: 2, q: [9], v: [40]}\n  - {t: 3, q: [9]}\n"
    )
    listed = findings(exc.plan, exc.violations)
    pinned = [
        f for f in listed if f.where.startswith("waypoint 2") and f.violation.kind == "velocity"
    ]
    assert [f.fix for f in pinned] == [
        "its pinned v=40 is above the limit; lower it (time cannot fix it)"
    ]
    others = [f for f in listed if f not in pinned]
    assert others and {f.fix for f in others} == {"--retime stretches time to fit"}


def test_a_pinned_velocity_that_causes_an_overshoot_is_named_and_monotone_is_not_offered():
    exc = limit_error(
        "joints: [{name: wrist roll, limits: {max: 1}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [1], v: [2]}\n  - {t: 2, q: [0]}\n"
    )
    (found,) = findings(exc.plan, exc.violations)
    assert found.fix == 'v: {"wrist roll": 0} at waypoint 1 removes it'


def test_a_waypoint_past_its_limit_is_listed_with_the_rest_and_offered_no_curve_fix():
    text = STEEP.replace("[85]", "[95]").replace("{t: 3, q: [0]}", "{t: 3, q: [-120]}")
    exc = limit_error(text)
    assert exc.message == "waypoint 3 (t=3): joint 'elbow' q=-120 deg is below its min -90 deg"
    listed = findings(exc.plan, exc.violations)
    where = [(f.where, f.fix) for f in listed]
    assert ("waypoint 2 (t=1.5)", "") in where
    assert ("waypoint 3 (t=3)", "") in where
    assert all("below its min" in f.what for f in listed if f.where.startswith("waypoint 3"))


def test_limit_failure_is_a_summary_and_one_indented_line_per_violation():
    exc = limit_error(PICK, name="pick.yaml")
    summary, details = limit_failure(exc.plan, exc.violations)
    assert summary == "pick.yaml:8: 5 limit violations, each on a line below"
    assert len(details) == 5
    assert details[0] == (
        "  pick.yaml:8: between waypoints 1 and 2 (t=1.167): joint 'base' reaches q=-62.963 deg, "
        "below its min -60 deg; stop: true at waypoint 1 (or v: {base: 0} there) or tangents: "
        "monotone removes it"
    )
    assert all(re.match(r"  pick\.yaml:\d+: (waypoint|between waypoints) \d", d) for d in details)
    summary, details = limit_failure(*(lambda e: (e.plan, e.violations))(limit_error(OVERSHOOT)))
    assert summary == "arm.yaml:5: 1 limit violation, on the line below" and len(details) == 1


def test_the_one_line_error_of_sample_and_stream_points_at_validate():
    assert limit_error(PICK).message.endswith("(and 4 more; trajgen validate lists them all)")


RAD = (
    "joints:\n  - {name: pan, limits: %s}\n  - {name: tilt}\n"
    "waypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [%s, 1]}]\n"
)


@pytest.mark.parametrize(
    ("limits", "q", "fragment"),
    [
        ("{min: -160, max: 160}", "0.5", "joint 'pan' (min -160, max 160) goes past one turn"),
        ("{}", "90", "joint 'pan' (q=90 at waypoint 1) goes past one turn"),
        ("{velocity: 180}", "0.5", "joint 'pan' (velocity 180) goes past"),
    ],
)
def test_a_file_in_radians_with_angles_like_degrees_is_warned(limits, q, fragment):
    plan = parse_plan("arm.yaml", RAD % (limits, q))
    (warning,) = unit_warnings(plan)
    assert warning.startswith("  warning: the file's angles are in radians (units: rad")
    assert fragment in warning and warning.endswith("if they are degrees, add units: deg")


@pytest.mark.parametrize(
    "text",
    [
        RAD % ("{min: -3, max: 3, velocity: 6, acceleration: 720}", "2.5"),  # real radians
        "units: deg\n" + RAD % ("{min: -160, max: 160}", "90"),
    ],
)
def test_radians_that_look_like_radians_and_degrees_are_not_warned(text):
    assert unit_warnings(parse_plan("arm.yaml", text)) == []


def test_several_joints_in_degrees_are_named_in_one_warning():
    text = "joints: [{name: a}, {name: b, limits: {max: 90}}]\n"
    text += "waypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [45, 30]}]\n"
    (warning,) = unit_warnings(parse_plan("arm.yaml", text))
    assert "joints 'a' (q=45 at waypoint 1), 'b' (max 90, q=30 at waypoint 1) go past" in warning
