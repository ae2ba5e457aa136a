import math
import textwrap

import numpy as np
import pytest

from trajgen.config import ConfigError, LimitError, load_plan, parse_plan
from trajgen.limits import check

GOOD = """\
rate_hz: 50
tension: 0.5
units: deg
endpoints: neighbor
joints:
  - name: shoulder
    id: 1
    limits: {min: -90, max: 90, velocity: 180, acceleration: 720}
  - name: elbow
    id: 2
    offset: 5
    inverted: true
waypoints:
  - {t: 0.0, q: [0, 0]}
  - {t: 1.5, q: [30, -20], v: [null, 0]}
  - {t: 2.5, q: {shoulder: 10, elbow: 5}}
"""


def error_of(text, **kwargs):
    with pytest.raises(ConfigError) as info:
        parse_plan("arm.yaml", textwrap.dedent(text), **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return info.value


def test_the_documented_format_loads():
    plan = parse_plan("arm.yaml", GOOD)
    assert [j.name for j in plan.joints] == ["shoulder", "elbow"]
    assert [j.id for j in plan.joints] == [1, 2]
    assert plan.joints[1].offset == 5 and plan.joints[1].inverted is True
    assert plan.joints[0].limits.velocity == 180 and plan.joints[1].limits.max is None
    assert plan.rate_hz == 50 and plan.units == "deg" and plan.tension == 0.5
    np.testing.assert_array_equal(plan.times, [0.0, 1.5, 2.5])
    np.testing.assert_array_equal(plan.positions, [[0, 0], [30, -20], [10, 5]])
    assert math.isnan(plan.velocities[1, 0]) and plan.velocities[1, 1] == 0
    assert plan.lines == (14, 15, 16)
    assert plan.radians_per_unit == pytest.approx(math.pi / 180)
    assert plan.spline()(1.5, nu=1)[0, 1] == 0.0


def test_defaults_and_rate_override(tmp_path):
    f = tmp_path / "pan.yaml"
    f.write_text("joints: [{name: pan}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n")
    plan = load_plan(f, rate_hz=250)
    assert (plan.rate_hz, plan.units, plan.tension, plan.endpoints) == (250, "rad", 0.5, "neighbor")
    assert load_plan(f).rate_hz == 100


BAD = [
    ("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}\n", 3, "invalid YAML"),
    ("rate_hz: 100\nratehz: 5\njoints: []\n", 2, "unknown key 'ratehz'; did you mean 'rate_hz'?"),
    ("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}]\n", 2, "at least 2 waypoints, got 1"),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 0, q: [0]}\n  - {t: 1, q: [.nan]}\n",
        4,
        "waypoint 1 (t=1): q for joint 'a' must be finite",
    ),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 0, q: [0]}\n  - {t: .inf, q: [1]}\n",
        4,
        "waypoint 1: t must be finite",
    ),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 1, q: [0]}\n  - {t: 1, q: [1]}\n",
        4,
        "waypoint 1 (t=1): times must increase, but waypoint 0 has t=1",
    ),
    (
        "joints: [{name: a}, {name: b}]\nwaypoints:\n  - {t: 0, q: [0]}\n  - {t: 1, q: [1, 2]}\n",
        3,
        "waypoint 0 (t=0): q has 1 values for 2 joints",
    ),
    (
        "joints: [{name: a}, {name: a}]\nwaypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [1, 1]}]\n",
        1,
        "joint 'a': the name is used by joint 0 too",
    ),
    (
        "joints:\n  - {name: a, id: 3}\n  - {name: b, id: 3}\n"
        "waypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [1, 1]}]\n",
        3,
        "joint 'b': id 3 is used by joint 'a' too",
    ),
    (
        "joints: [{name: a, id: 300}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "id 300 is outside 0..252",
    ),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 0, q: [0]}\n  - {t: one, q: [1]}\n",
        4,
        "waypoint 1: t must be a number, got 'one'",
    ),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 0, q: [0]}\n  - {t: 1, q: {b: 1}}\n",
        4,
        "unknown key 'b'",
    ),
    (
        "joints: [{name: a, limits: {max: 10, velocty: 3}}]\n"
        "waypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "unknown key 'velocty'; did you mean 'velocity'?",
    ),
    (
        "joints: [{name: a, limits: {min: 5, max: 1}}]\n"
        "waypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "limit min 5 rad is not below max 1 rad",
    ),
    (
        "units: deg\njoints:\n  - {name: elbow, limits: {max: 90}}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [95]}\n",
        6,
        "waypoint 1 (t=1): joint 'elbow' q=95 deg is above its max 90 deg",
    ),
    (
        "units: degrees\njoints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "units must be one of deg, rad; got 'degrees'",
    ),
    ("joints: !!python/object/apply:os.system ['echo hi']\n", 1, "tag"),
    ("a: &a [1, *a]\n", 1, "recursive alias"),
    ("- 1\n- 2\n", 1, "the file must be a mapping"),
    ("joints: [{name: a}]\n", 1, "missing 'waypoints'"),
    ("joints: [{name: a}]\nwaypoints: [{t: 0}, {t: 1, q: [1]}]\n", 2, "waypoint 0: missing 'q'"),
    (
        "joints: [{name: a}]\nwaypoints:\n  - {t: 0, q: [0], dt: 1}\n  - {t: 1, q: [1]}\n",
        3,
        "waypoint 0: unknown key 'dt'; did you mean 't'?",
    ),
    (
        "joints: [{name: a, inverted: maybe}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "inverted must be true or false",
    ),
    (
        "joints: [{name: a, inverted: yes}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "inverted must be true or false",
    ),
    (
        "joints: [{name: a, id: 1:30}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "id must be a whole number",
    ),
    (
        "joints: [{name: 'a,b'}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "has a comma, quote or line break",
    ),
    (
        "joints: [{name: t}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "is taken by a CSV column",
    ),
    (
        "joints: [{name: ' '}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "is empty",
    ),
    (
        "tension: -0.5\njoints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n",
        1,
        "tension must be 0 or more, got -0.5",
    ),
    (
        "base: &base {name: a}\njoints: [{<<: *base}]\n",
        2,
        "YAML merge keys (<<) are not supported",
    ),
]

TWO = "joints: [{name: a}]\nwaypoints:\n"
LAST = "  - {t: 5, q: [1]}\n"
WAY = "waypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n"
#: Numbers that overflow or degenerate, and numbers YAML 1.1 reads in other bases (issue 8).
BAD_NUMBERS = [
    (  # the curve reaches 1.5e154 deg; the overflowing b^2 - 4ac hid it
        "units: deg\njoints: [{name: pan, limits: {min: -30, max: 30}}]\nwaypoints:\n"
        "  - {t: 0, q: [0], v: [1e155]}\n  - {t: 1, q: [10]}\n",
        4,
        "joint 'pan' reaches q=1.48148e+154 deg, above its max 30 deg",
    ),
    (
        "units: deg\njoints: [{name: pan, limits: {velocity: 30}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1e-200, q: [90]}\n",
        4,
        "between waypoints 0 and 1 (t=0..1e-200): joint 'pan': the curve overflows",
    ),
    (
        "tension: 1e308\n" + TWO + "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n  - {t: 2, q: [0]}\n",
        4,
        "the curve overflows (not finite): the waypoints are too close for the change between "
        "them, or a velocity or the tension is too large",
    ),
    ("rate_hz: 1e-308\n" + TWO, 1, "rate_hz must be 1 to 10000 Hz, got 1e-308"),
    ("rate_hz: 1e9\n" + TWO, 1, "rate_hz must be 1 to 10000 Hz, got 1e+09"),
    ("rate_hz: 0.5\n" + TWO, 1, "rate_hz must be 1 to 10000 Hz, got 0.5"),
    (TWO + "  - {t: -1e308, q: [0]}\n  - {t: 1, q: [1]}\n", 3, "too many samples to count"),
    (TWO + "  - {t: 1e12, q: [0]}\n  - {t: 2e12, q: [1]}\n", 4, "too coarse for a grid"),
    (
        TWO + "  - {t: 0b_, q: [0]}\n" + LAST,
        3,
        "waypoint 0: t must be a number in decimal, got '0b_'",
    ),
    (
        TWO + "  - {t: 0x_, q: [0]}\n" + LAST,
        3,
        "waypoint 0: t must be a number in decimal, got '0x_'",
    ),
    (TWO + "  - {t: 0x" + "F" * 300 + ", q: [0]}\n" + LAST, 3, "t must be a number in decimal"),
    (TWO + "  - {t: 0x1F, q: [0]}\n" + LAST, 3, "t must be a number in decimal, got '0x1F'"),
    (TWO + "  - {t: 1:30, q: [0]}\n" + LAST, 3, "t must be a number in decimal, got '1:30'"),
    (
        TWO + "  - {t: 0, q: [0]}\n  - {t: 1, q: [12:30]}\n",
        4,
        "q for joint 'a' must be a number in decimal, got '12:30'",
    ),
    (
        "joints: [{name: a, id: " + "1" * 5000 + "}]\n" + WAY,
        1,
        "joint 'a' id " + "1" * 39 + "\u2026 is far too large",
    ),
]

#: Messages that lost the line, leaked internal names or echoed whole values (issue 8).
BAD_MESSAGES = [
    (TWO + "  - {t: 0, q: [0]}\n# a \x01 in a comment\n", 4, "invalid YAML: U+0001 is a control"),
    (
        "joints: [{name: a}]\n---\nwaypoints: []\n",
        2,
        "invalid YAML: expected a single document in the stream, but found another document",
    ),
    (
        "joints: [{name: a}]\nwaypoints: [\n  {t: 0, q: [0]}\n",
        4,
        "invalid YAML: while parsing a flow sequence (from line 2), did not find expected",
    ),
    (TWO + "  - {t: [1], q: [0]}\n" + LAST, 3, "waypoint 0: t must be a number, got a list"),
    (TWO + "  - {t: {a: 1}, q: [0]}\n" + LAST, 3, "waypoint 0: t must be a number, got a mapping"),
    ("joints: 5\n" + "waypoints: []\n", 1, "joints must be a list, got '5'"),
    ("joints:\n" + "waypoints: []\n", 1, "joints must be a list, got nothing"),
    ("joints: [[a]]\n" + "waypoints: []\n", 1, "joint 0 must be a mapping, got a list"),
    (
        TWO + "  - {t: '" + "x" * 5000 + "', q: [0]}\n" + LAST,
        3,
        "t must be a number, got 'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx\u2026'",
    ),
    (
        "units: " + "d" * 100_000 + "\n" + TWO,
        1,
        "units must be one of deg, rad; got 'dddddddddddddddddddddddddddddddddddddd\u2026'",
    ),
    (
        'joints: [{name: "\\x85"}]\n' + WAY,
        1,
        "joint 0: name '\\x85' has a control or non-printable character",
    ),
    (
        'joints: [{name: "a\\x07b"}]\n' + WAY,
        1,
        "joint 0: name 'a\\x07b' has a control or non-printable character",
    ),
    ("joints: [{name: " + "n" * 65 + "}]\n" + WAY, 1, "is longer than 64 characters"),
]


@pytest.mark.filterwarnings("error")  # and no numpy RuntimeWarning reaches the terminal
@pytest.mark.parametrize(("text", "line", "fragment"), BAD_NUMBERS + BAD_MESSAGES)
def test_bad_numbers_and_messages_give_one_short_line_with_the_line(text, line, fragment):
    err = error_of(text)
    assert fragment in err.message
    assert err.line == line
    assert str(err).startswith(f"arm.yaml:{line}: ")
    assert len(str(err)) < 300


@pytest.mark.parametrize(("text", "line", "fragment"), BAD)
def test_bad_files_give_one_line_with_file_line_and_rule(text, line, fragment):
    err = error_of(text)
    assert fragment in err.message
    assert err.line == line
    assert str(err).startswith(f"arm.yaml:{line}: " if line else "arm.yaml: ")


def test_an_alias_bomb_is_refused_quickly():
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for i in range(1, 10):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]")
    err = error_of("\n".join(lines) + "\n")
    assert "too many nodes" in err.message


def test_overshoot_between_waypoints_names_the_segment():
    text = (
        "units: deg\njoints:\n  - {name: elbow, limits: {min: -90, max: 90}}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [90]}\n  - {t: 1.5, q: [85]}\n  - {t: 3, q: [0]}\n"
    )
    err = error_of(text)
    assert err.line == 6
    assert err.message.startswith("between waypoints 1 and 2 (t=1.1")
    assert "joint 'elbow' reaches q=94.57" in err.message and "above its max 90 deg" in err.message


def test_velocity_violation_suggests_retime_and_retime_fixes_it():
    text = (
        "units: deg\njoints:\n  - {name: pan, limits: {velocity: 30, acceleration: 100}}\n"
        "waypoints:\n  - {t: 0, q: [0]}\n  - {t: 1, q: [60]}\n  - {t: 2, q: [0]}\n"
    )
    err = error_of(text)
    assert "velocity" in err.message and "exceeds its limit 30 deg/s" in err.message
    assert "--retime" in err.message
    plan = parse_plan("arm.yaml", text, retime=True)
    assert plan.original_duration == 2.0 and plan.duration > 2.0


def test_retime_keeps_position_errors():
    text = (
        "joints:\n  - {name: pan, limits: {max: 1, velocity: 0.1}}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n  - {t: 1.2, q: [0.95]}\n  - {t: 3, q: [0]}\n"
    )
    err = error_of(text, retime=True)
    assert "above its max 1 rad" in err.message


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_plan(tmp_path / "nope.yaml")


def test_plain_scientific_notation_is_a_number():
    text = (
        "tension: 5e-1\nrate_hz: 1e2\njoints: [{name: a, limits: {acceleration: 1e3}}]\n"
        "waypoints: [{t: 0, q: [0]}, {t: 1e0, q: [1e-1]}]\n"
    )
    plan = parse_plan("a.yaml", text)
    assert (plan.tension, plan.rate_hz, plan.joints[0].limits.acceleration) == (0.5, 100, 1000)
    assert plan.times.tolist() == [0.0, 1.0] and plan.positions[1, 0] == 0.1


def test_quoted_numbers_are_text():
    err = error_of("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: '1', q: [1]}]\n")
    assert "t must be a number, got '1'" in err.message


def test_a_limit_error_names_the_line_of_the_waypoint_it_names():
    # The velocity peaks at waypoint 1 (pinned), the far end of segment 0: its line, not 0's.
    text = (
        "joints: [{name: a, limits: {velocity: 10}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [1], v: [100]}\n  - {t: 2, q: [1]}\n"
    )
    err = error_of(text)
    assert err.message.startswith("waypoint 1 (t=1): joint 'a' velocity 100 rad/s exceeds")
    assert err.line == 4


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            "joints: [{name: a, limits: {velocity: 1}}]\nwaypoints:\n  - {t: 0, q: [0]}\n"
            "  - {t: 1, q: [1], v: [1.0000000000000002]}\n  - {t: 2, q: [1]}\n",
            "pinned v=1.0000000000000002 rad/s is above its velocity limit 1;",
        ),
        (
            "joints: [{name: a, limits: {max: 90}}]\nwaypoints:\n  - {t: 0, q: [0]}\n"
            "  - {t: 1, q: [90.0000001]}\n",
            "q=90.0000001 rad is above its max 90 rad",
        ),
    ],
)
def test_a_value_a_hair_past_its_limit_is_printed_with_the_digits_that_show_it(text, fragment):
    assert fragment in error_of(text, retime=True).message


@pytest.mark.filterwarnings("error")
def test_retime_with_absurd_limits_is_a_config_error():
    text = (
        "joints: [{name: a, limits: {velocity: 5e-324}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n  - {t: 2, q: [1]}\n"
    )
    assert "retiming overflows" in error_of(text, retime=True).message


@pytest.mark.parametrize("rate", [1e-9, 0.0, 1e308, 10_001.0, math.nan, math.inf])
def test_the_rate_override_has_the_documented_range(rate):
    err = error_of(GOOD, rate_hz=rate)
    assert err.line is None and err.message.startswith("--rate must be 1 to 10000 Hz, got ")


def test_rates_at_the_ends_of_the_range_are_taken():
    assert parse_plan("arm.yaml", GOOD, rate_hz=1.0).rate_hz == 1.0
    assert parse_plan("arm.yaml", GOOD, rate_hz=10_000.0).rate_hz == 10_000.0


def test_a_joint_without_a_servo_id_is_refused_to_stream_with_its_line():
    text = "joints:\n  - {name: pan, id: 1}\n  - {name: tilt}\n" + WAY.replace("[0]", "[0, 0]")
    plan = parse_plan("arm.yaml", text.replace("[1]}", "[1, 1]}"))
    assert plan.joint_lines == (2, 3)
    with pytest.raises(ConfigError) as info:
        plan.require_ids()
    assert str(info.value) == (
        "arm.yaml:3: joint 'tilt' has no servo id; give it an 'id' to stream it"
    )
    parse_plan("arm.yaml", GOOD).require_ids()  # every joint has one


def test_an_empty_file_name_says_so():
    with pytest.raises(ConfigError) as info:
        load_plan("")
    assert str(info.value) == "empty file name; give the waypoint file's path"


LIMITED = (
    "units: deg\njoints:\n  - {name: elbow, limits: {min: -90, max: 90, velocity: 100}}\n"
    "waypoints:\n  - {t: 0, q: [0]}\n  - {t: 1, q: [90]}\n  - {t: 1.5, q: [85]}\n"
    "  - {t: 3, q: [0]}\n"
)


def test_a_limit_error_carries_the_plan_and_every_violation():
    with pytest.raises(LimitError) as info:
        parse_plan("arm.yaml", LIMITED)
    exc = info.value
    assert isinstance(exc, ConfigError)
    assert exc.plan.times.tolist() == [0, 1, 1.5, 3] and exc.plan.lines == (5, 6, 7, 8)
    assert exc.violations == check(exc.plan.spline(), exc.plan.limits)
    kinds = sorted({v.kind for v in exc.violations})
    assert kinds == ["max", "velocity"]
    more = len(exc.violations) - 1
    assert exc.message.endswith(f"(and {more} more; trajgen validate lists them all)")


def test_a_waypoint_past_its_limit_keeps_its_message_and_carries_the_curve_s_violations():
    with pytest.raises(LimitError) as info:
        parse_plan("arm.yaml", LIMITED.replace("[85]", "[95]"))
    exc = info.value
    assert exc.message == "waypoint 2 (t=1.5): joint 'elbow' q=95 deg is above its max 90 deg"
    assert (0, "max", 1.5, 95.0) in {(v.joint, v.kind, v.time, v.value) for v in exc.violations}


def test_a_limit_error_the_grid_cannot_sample_is_a_plain_config_error():
    # Nothing could draw it: its times are too far apart to count samples.
    text = LIMITED.replace("{t: 3, q: [0]}", "{t: 1e300, q: [0]}")
    with pytest.raises(ConfigError) as info:
        parse_plan("arm.yaml", text)
    assert type(info.value) is ConfigError
    assert info.value.message.startswith("between waypoints 0 and 1 (t=0.5248): joint 'elbow'")


def test_bus_baudrate_and_servo_models():
    plan = parse_plan("arm.yaml", GOOD)
    assert plan.baudrate == 1_000_000 and [j.model for j in plan.joints] == [None, None]
    text = GOOD.replace("rate_hz: 50", "baudrate: 57600").replace(
        "    id: 1\n", "    id: 1\n    model: xl430-w250\n"
    )
    text = text.replace("    id: 2\n", "    id: 2\n    model: 12\n")
    plan = parse_plan("arm.yaml", text)
    assert plan.baudrate == 57600 and [j.model for j in plan.joints] == [1060, 12]
    calibration = plan.calibration()
    assert calibration[1].offset == 0 and not calibration[1].inverted
    assert calibration[2].offset == pytest.approx(math.radians(5)) and calibration[2].inverted


@pytest.mark.parametrize(
    ("replace", "line", "message"),
    [
        ("rate_hz: 50", 1, "baudrate 12345 is not a Dynamixel baud rate (9 600, "),
        ("    id: 1\n", 8, "joint 'shoulder': model 'XL430-W25' is not a Dynamixel model; did "
         "you mean 'XL430-W250'?"),
        ("    id: 2\n", 11, "joint 'elbow': model number 99 is not a Dynamixel model"),
    ],
)  # fmt: skip
def test_bad_baudrate_and_models_name_the_line(replace, line, message):
    extra = {
        "rate_hz: 50": "baudrate: 12345",
        "    id: 1\n": "    id: 1\n    model: XL430-W25\n",
        "    id: 2\n": "    id: 2\n    model: 99\n",
    }[replace]
    error = error_of(GOOD.replace(replace, extra))
    assert error.line == line and message in str(error)
