"""The calibration maths against drivers.units: what calibration measures, the bus reproduces."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.control_table import load_model
from drivers.units import Calibration, rad_to_ticks, ticks_to_rad
from trajgen.calibrate.maths import (
    MIN_MOTION,
    Sweep,
    calibrate_joint,
    inverted_from_motion,
    joint_range,
    offset_from_zero,
    parse_angle,
    proposed_limits,
    zero_pose,
)
from trajgen.config import UNITS, parse_plan

MODELS = [load_model(1060), load_model(12)]  # XL430 (4096 per turn), AX-12A (1024 per 300 deg)


def servo_angle(ticks, model):
    """What the bus reads with identity calibration: the servo's own angle."""
    return ticks_to_rad(ticks, model)


mountings = st.fixed_dictionaries(
    {
        "model": st.sampled_from(MODELS),
        "units": st.sampled_from(["deg", "rad"]),
        "offset_rad": st.floats(-1.5, 1.5),
        "inverted": st.booleans(),
        "zero_rad": st.floats(-1.0, 1.0),
    }
)


@given(mountings)
def test_offset_measured_at_the_zero_pose_reproduces_the_pose_within_a_tick(m):
    model, r = m["model"], UNITS[m["units"]]
    true = Calibration(m["offset_rad"], m["inverted"])
    ticks = rad_to_ticks(m["zero_rad"], model, true)  # where the servo sits in the zero pose
    offset = offset_from_zero(m["zero_rad"] / r, servo_angle(ticks, model), m["inverted"], r)
    tick = 1 / model.ticks_per_rad
    assert abs(offset * r - m["offset_rad"]) <= tick / 2 + 1e-12
    # The bus, given the measured calibration, reads the zero pose back exactly.
    measured = Calibration(offset * r, m["inverted"])
    assert ticks_to_rad(ticks, model, measured) == pytest.approx(m["zero_rad"], abs=1e-12)


@given(mountings, st.floats(MIN_MOTION + 0.02, 1.0))
def test_a_positive_joint_move_tells_inverted(m, move):
    model = m["model"]
    true = Calibration(m["offset_rad"], m["inverted"])
    before = rad_to_ticks(m["zero_rad"], model, true)
    after = rad_to_ticks(m["zero_rad"] + move, model, true)
    motion = servo_angle(after, model) - servo_angle(before, model)
    assert inverted_from_motion(motion) is m["inverted"]


def test_a_move_within_the_threshold_tells_nothing():
    assert inverted_from_motion(0.0) is None
    assert inverted_from_motion(MIN_MOTION) is None
    assert inverted_from_motion(-MIN_MOTION) is None
    assert inverted_from_motion(MIN_MOTION * 1.01) is False
    assert inverted_from_motion(-MIN_MOTION * 1.01) is True
    assert inverted_from_motion(math.nan) is None


@given(mountings, st.lists(st.integers(0, 1023), min_size=1, max_size=20))
def test_joint_range_bounds_every_reading_through_the_calibration(m, ticks):
    model, r = m["model"], UNITS[m["units"]]
    angles = [servo_angle(t, model) for t in ticks]
    offset = m["offset_rad"] / r
    low, high = joint_range(min(angles), max(angles), offset, m["inverted"], r)
    joint = [ticks_to_rad(t, model, Calibration(offset * r, m["inverted"])) / r for t in ticks]
    assert low == pytest.approx(min(joint), abs=1e-9)
    assert high == pytest.approx(max(joint), abs=1e-9)


def test_an_inverted_joint_with_an_offset_exactly():
    # Mounted upside down with the joint at 30 deg where the servo reads 0; in the zero pose
    # (joint 0) the servo reads +30 deg; it was swept over servo -50..+90 deg.
    c = calibrate_joint(
        "shoulder", 2, zero_value=0.0, zero_servo=math.radians(30), inverted=True,
        servo_min=math.radians(-50), servo_max=math.radians(90), margin=5.0, units="deg",
    )  # fmt: skip
    assert (c.offset, c.inverted) == (30.0, True)
    assert (c.measured_min, c.measured_max) == pytest.approx((-60.0, 80.0))
    assert (c.min, c.max) == (-55.0, 75.0)


def test_limits_are_rounded_inward_and_the_offset_to_the_nearest():
    c = calibrate_joint(
        "elbow", 3, zero_value=10.0, zero_servo=math.radians(1.234567), inverted=False,
        servo_min=math.radians(-40.123456), servo_max=math.radians(60.987654), margin=2.0,
        units="deg",
    )  # fmt: skip
    assert c.offset == 8.77  # 10 - 1.234567
    assert c.min == -29.35  # 8.77 - 40.123456 + 2 = -29.353456, rounded up
    assert c.max == 67.75  # 8.77 + 60.987654 - 2 = 67.757654, rounded down
    assert c.measured_min < c.min < c.max < c.measured_max
    r = calibrate_joint(
        "pan", 1, zero_value=0.0, zero_servo=0.123456789, inverted=True,
        servo_min=-1.0, servo_max=1.0, margin=0.05, units="rad",
    )  # fmt: skip
    assert r.offset == 0.1235
    assert (r.min, r.max) == (-0.8265, 1.0735)  # 0.1235 -+ 1 +- 0.05


def test_a_range_no_wider_than_twice_the_margin_gives_no_limits():
    assert proposed_limits(0.0, 10.0, 5.0) is None
    assert proposed_limits(0.0, 10.01, 5.0) == pytest.approx((5.0, 5.01))
    narrow = dict(zero_value=0.0, zero_servo=0.0, inverted=False, units="deg", margin=5.0)
    assert calibrate_joint("a", 1, servo_min=0.0, servo_max=math.radians(10), **narrow) is None
    assert calibrate_joint("a", 1, servo_min=0.0, servo_max=math.radians(11), **narrow)


def test_offset_is_never_written_as_minus_zero():
    c = calibrate_joint(
        "a", 1, zero_value=0.0, zero_servo=1e-9, inverted=False, servo_min=-1, servo_max=1,
        margin=0.0, units="rad",
    )  # fmt: skip
    assert math.copysign(1, c.offset) == 1


def test_sweep_keeps_the_extremes_per_servo():
    sweep = Sweep([1, 2])
    sweep.add({1: 0.5, 2: -0.1})
    sweep.add({1: -0.2, 3: 9.0})
    assert (sweep.low, sweep.high) == ({1: -0.2, 2: -0.1}, {1: 0.5, 2: -0.1})


@pytest.mark.parametrize(
    ("text", "rad"),
    [("5deg", math.radians(5)), ("0.1rad", 0.1), (" 2.5 deg ", math.radians(2.5)),
     ("0deg", 0.0), (".5rad", 0.5), ("1e-2rad", 0.01)],
)  # fmt: skip
def test_parse_angle(text, rad):
    assert parse_angle(text) == pytest.approx(rad)


@pytest.mark.parametrize(
    ("text", "message"),
    [("5", "takes an angle with its unit"), ("5 degrees", "takes an angle with its unit"),
     ("nan deg", "takes an angle with its unit"), ("-1deg", "0 or more"),
     ("1e400deg", "finite")],
)  # fmt: skip
def test_parse_angle_refuses(text, message):
    with pytest.raises(ValueError, match=message):
        parse_angle(text)


PLAN = parse_plan(
    "arm.yaml",
    "units: deg\njoints: [{name: a, id: 1}, {name: b, id: 2}]\n"
    "waypoints:\n  - {t: 0, q: [10, 20]}\n  - {t: 1.5, q: [30, -40]}\n  - {t: 2, q: [0, 5]}\n",
)


@pytest.mark.parametrize(
    ("which", "values", "text"),
    [
        ("zero", [0, 0], "every joint at 0"),
        ("first", [10, 20], "waypoint 0 (t=0 s): a 10, b 20 deg"),
        ("1", [30, -40], "waypoint 1 (t=1.5 s): a 30, b -40 deg"),
        ("last", [0, 5], "waypoint 2 (t=2 s): a 0, b 5 deg"),
        ("-3", [10, 20], "waypoint 0 (t=0 s): a 10, b 20 deg"),
    ],
)
def test_zero_pose(which, values, text):
    pose, shown = zero_pose(PLAN, which)
    np.testing.assert_array_equal(pose, values)
    assert shown == text


@pytest.mark.parametrize(
    ("which", "message"),
    [("home", "--zero takes zero, first, last or a waypoint index (0 to 2), not 'home'"),
     ("3", "--zero 3: arm.yaml has waypoints 0 to 2 (or -1 to -3)"), ("-4", "--zero -4")],
)  # fmt: skip
def test_zero_pose_refuses(which, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        zero_pose(PLAN, which)
