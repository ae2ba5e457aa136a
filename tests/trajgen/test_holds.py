"""`hold`, `stop` and `tangents` in the waypoint file: parsing, the curve and the messages."""

import textwrap

import numpy as np
import pytest

from trajgen import CatmullRom, MonotoneCatmullRom
from trajgen.config import ConfigError, parse_plan

HEAD = """\
units: deg
joints:
  - {name: base, limits: {min: -90, max: 90}}
  - {name: gripper, limits: {min: 0, max: 60}}
waypoints:
"""


def plan_of(waypoints: str, head: str = HEAD, **kwargs):
    return parse_plan("arm.yaml", head + textwrap.dedent(waypoints), **kwargs)


def error_of(waypoints: str, head: str = HEAD, **kwargs) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        plan_of(waypoints, head, **kwargs)
    assert "\n" not in str(info.value)
    return info.value


HELD = """\
  - {t: 0, q: [0, 10]}
  - {t: 1, q: [30, 45], hold: 0.75}
  - {t: 2.5, q: [-20, 10]}
"""


def test_a_hold_is_two_knots_at_rest_and_later_times_stay_as_written():
    plan = plan_of(HELD)
    np.testing.assert_array_equal(plan.times, [0.0, 1.0, 1.75, 2.5])
    np.testing.assert_array_equal(plan.positions, [[0, 10], [30, 45], [30, 45], [-20, 10]])
    np.testing.assert_array_equal(plan.velocities[1:3], np.zeros((2, 2)))
    assert np.isnan(plan.velocities[[0, 3]]).all()
    assert plan.lines == (6, 7, 7, 8)
    assert plan.waypoint_indices == (0, 1, 1, 2) and plan.waypoint_count == 3


def test_the_curve_rests_at_the_pose_for_the_whole_hold():
    spline = plan_of(HELD).spline()
    during = np.linspace(1.0, 1.75, 301)
    np.testing.assert_array_equal(spline(during), np.tile([30.0, 45.0], (301, 1)))
    np.testing.assert_array_equal(spline([1.0, 1.75], nu=1), np.zeros((2, 2)))
    assert np.abs(spline(np.linspace(0.2, 0.8, 7), nu=1)).min() > 0  # it moves around it
    assert np.abs(spline(np.linspace(1.9, 2.4, 7), nu=1)).min() > 0


def test_holds_at_the_first_and_last_waypoints_rest_before_and_after_the_motion():
    plan = plan_of("""\
      - {t: 0, q: [0, 10], hold: 0.5}
      - {t: 1, q: [30, 45], hold: 2}
    """)
    np.testing.assert_array_equal(plan.times, [0.0, 0.5, 1.0, 3.0])
    assert plan.duration == 3.0 and plan.waypoint_count == 2
    spline = plan.spline()
    assert spline(0.25).tolist() == [[0.0, 10.0]] and spline(2.0).tolist() == [[30.0, 45.0]]


def test_stop_is_zero_velocity_for_every_joint_and_false_changes_nothing():
    plan = plan_of("""\
      - {t: 0, q: [0, 10]}
      - {t: 1, q: [30, 45], stop: true}
      - {t: 2, q: [60, 50], stop: false}
      - {t: 3, q: [0, 10]}
    """)
    assert plan.velocities[1].tolist() == [0.0, 0.0]
    assert np.isnan(plan.velocities[2]).all() and len(plan.times) == 4
    assert plan.spline()(1.0, nu=1).tolist() == [[0.0, 0.0]]
    assert plan.spline()(2.0, nu=1)[0, 0] != 0.0


def test_a_hold_with_stop_true_is_the_same_hold():
    a = plan_of(HELD)
    b = plan_of(HELD.replace("hold: 0.75", "hold: 0.75, stop: true"))
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.velocities, b.velocities)


def test_retiming_keeps_a_hold_at_its_length():
    head = HEAD.replace("min: -90, max: 90", "min: -90, max: 90, velocity: 20")
    plan = plan_of(HELD, head, retime=True)
    assert plan.duration > 2.5
    assert plan.times[2] - plan.times[1] == pytest.approx(0.75, abs=1e-12)


@pytest.mark.parametrize(
    ("waypoints", "line", "message"),
    [
        (
            "  - {t: 0, q: [0, 10], hold: -1}\n  - {t: 1, q: [1, 10]}\n",
            6,
            "waypoint 0 (t=0): hold must be a positive number of seconds, got -1 "
            "(stop: true stops without waiting)",
        ),
        ("  - {t: 0, q: [0, 10], hold: 0}\n  - {t: 1, q: [1, 10]}\n", 6, "got 0"),
        (
            "  - {t: 0, q: [0, 10], hold: .inf}\n  - {t: 1, q: [1, 10]}\n",
            6,
            "waypoint 0 (t=0): hold must be finite, got .inf",
        ),
        ("  - {t: 0, q: [0, 10], hold: .nan}\n  - {t: 1, q: [1, 10]}\n", 6, "must be finite"),
        ("  - {t: 0, q: [0, 10], hold: soon}\n  - {t: 1, q: [1, 10]}\n", 6, "must be a number"),
        (
            "  - {t: 1e300, q: [0, 10], hold: 1e-9}\n  - {t: 2e300, q: [1, 10]}\n",
            6,
            "hold 1e-09 s cannot be told apart from t=1e+300",
        ),
        (
            "  - {t: 0, q: [0, 10]}\n  - {t: 1, q: [1, 10], hold: 1}\n  - {t: 1.5, q: [2, 10]}\n",
            8,
            "waypoint 2 (t=1.5): times must increase, but waypoint 1 holds until t=2",
        ),
        (
            "  - {t: 0, q: [0, 10]}\n  - {t: 1, q: [1, 10], hold: 1}\n  - {t: 2, q: [2, 10]}\n",
            8,
            "but waypoint 1 holds until t=2",
        ),
        (
            "  - {t: 0, q: [0, 10], stop: yes}\n  - {t: 1, q: [1, 10]}\n",
            6,
            "waypoint 0 (t=0): stop must be true or false",
        ),
        (
            "  - {t: 0, q: [0, 10]}\n  - {t: 1, q: [1, 10], stop: true, v: [0, null]}\n",
            7,
            "waypoint 1 (t=1): v conflicts with stop: true, which sets every joint's v to 0; "
            "keep one of them",
        ),
        (
            "  - {t: 0, q: [0, 10], v: {base: 0}, hold: 1}\n  - {t: 2, q: [1, 10]}\n",
            6,
            "v conflicts with hold",
        ),
        (
            "  - {t: 0, q: [0, 10], hold: 1, stop: false}\n  - {t: 2, q: [1, 10]}\n",
            6,
            "stop: false contradicts hold, which stops every joint",
        ),
        (
            "  - {t: 0, q: [0, 10], hlod: 1}\n  - {t: 2, q: [1, 10]}\n",
            6,
            "unknown key 'hlod'; did you mean 'hold'?",
        ),
    ],
)
def test_bad_holds_and_stops_are_one_line_with_their_line(waypoints, line, message):
    error = error_of(waypoints)
    assert error.line == line and message in error.message, str(error)
    assert str(error).startswith(f"arm.yaml:{line}: ")


def test_a_hold_multiline_error_points_at_the_value():
    error = error_of("""\
      - t: 0
        q: [0, 10]
        hold: -2
      - {t: 1, q: [1, 10]}
    """)
    assert error.line == 8


def test_messages_after_a_hold_count_the_files_waypoints():
    # Knot 3 is waypoint 2: the file's index and time, not the knots'.
    error = error_of(HELD.replace("[-20, 10]", "[-95, 10]"))
    assert error.line == 8
    assert error.message.startswith("waypoint 2 (t=2.5): joint 'base' q=-95 deg is below")
    # An overshoot after the hold: between the file's waypoints 2 and 3.
    error = error_of(HELD + "  - {t: 3.0, q: [88, 10]}\n  - {t: 5, q: [88, 10]}\n")
    assert error.message.startswith("between waypoints 3 and 4"), error.message
    assert error.line == 9


def test_tangents_selects_the_rule_and_defaults_to_catmull_rom():
    assert type(plan_of(HELD).spline()) is CatmullRom
    monotone = plan_of(HELD, "tangents: monotone\n" + HEAD)
    assert monotone.tangents == "monotone" and type(monotone.spline()) is MonotoneCatmullRom
    error = error_of(HELD, "tangents: akima\n" + HEAD)
    assert error.line == 1
    assert error.message == "tangents must be one of catmull-rom, monotone; got 'akima'"


def test_monotone_fixes_the_issues_overshooting_gripper():
    # The gripper closes at 0 and stays closed: Catmull-Rom dips below its min of 0.
    waypoints = """\
      - {t: 0, q: [0, 40]}
      - {t: 1, q: [0, 0]}
      - {t: 2, q: [30, 0]}
      - {t: 3, q: [30, 40]}
    """
    assert "below its min 0" in error_of(waypoints).message
    plan = plan_of(waypoints, "tangents: monotone\n" + HEAD)
    q = plan.spline()(np.linspace(0, 3, 601))
    assert q[:, 1].min() == 0.0
