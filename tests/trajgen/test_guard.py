"""The command guard on its own: bad goals are refused, sampled planned motion never is."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajgen.limits import JointLimits
from trajgen.motion import RampError, approach, run_in, run_out
from trajgen.sampling import evaluate_grid, sample_count
from trajgen.spline import CatmullRom
from trajgen.stream.guard import Bounds, CommandGuard, GuardTrip

RATE = 100.0
BOUNDS = Bounds(
    low=np.array([-1.0, -2.0]),
    high=np.array([1.0, 2.0]),
    velocity=np.array([2.0, 3.0]),
    acceleration=np.array([8.0, 10.0]),
)


def guard_at(q=(0.0, 0.0)):
    guard = CommandGuard(BOUNDS, 1 / RATE)
    guard.start(np.array(q), -1)
    return guard


def test_a_goal_at_rest_is_accepted():
    guard = guard_at()
    guard.check(np.array([0.0, 0.0]), 0)
    assert guard.accepted == 2


@pytest.mark.parametrize(
    ("goal", "joint", "kind"),
    [
        ([math.nan, 0.0], 0, "non-finite"),
        ([0.0, math.inf], 1, "non-finite"),
        ([-1.5, 0.0], 0, "min"),
        ([0.0, 2.5], 1, "max"),
        ([0.0, 0.05], 1, "velocity"),  # 5 rad/s against 3
        ([0.0, 0.002], 1, "acceleration"),  # 0.2 rad/s in one tick from rest: 20 rad/s^2
    ],
)
def test_bad_goals_trip_the_guard_and_are_not_taken(goal, joint, kind):
    guard = guard_at()
    with pytest.raises(GuardTrip) as info:
        guard.check(np.array(goal), 0)
    assert (info.value.joint, info.value.kind) == (joint, kind)
    np.testing.assert_array_equal(guard.last, [0.0, 0.0])  # the last accepted goal stays
    assert guard.accepted == 1


def test_the_first_goal_outside_the_range_is_refused():
    with pytest.raises(GuardTrip, match="max"):
        guard_at((0.0, 3.0))


def test_the_acceleration_test_measures_against_the_previous_step():
    guard = guard_at()
    a = 8.0  # the bound: q = a t^2 / 2 sampled exactly
    for k in range(1, 5):
        guard.check(np.array([0.5 * a * (k / RATE) ** 2, 0.0]), k - 1)
    with pytest.raises(GuardTrip, match="acceleration"):
        k = 5
        guard.check(np.array([0.5 * 1.1 * a * (k / RATE) ** 2, 0.0]), k - 1)


def test_a_skipped_tick_is_measured_over_the_time_it_took():
    guard = guard_at()
    v = 1.5
    ticks = [0, 1, 2, 5, 6, 7]  # a stall skipped ticks 3 and 4
    ramp = 20  # ticks of constant acceleration first, so the speed is reached smoothly
    for k in range(ramp):
        guard.check(np.array([0.5 * v / (ramp / RATE) * (k / RATE) ** 2, 0.0]), k)
    q0 = 0.5 * v * (ramp / RATE) - v / RATE
    for k in ticks:
        guard.check(np.array([q0 + v * (k + 1) / RATE, 0.0]), ramp + k)
    np.testing.assert_allclose(guard.velocity, [v, 0.0])


def curve_goals(spline, rate):
    n = sample_count(spline.times[0], spline.times[-1], rate)
    return evaluate_grid(spline, rate, 0, n)[1]


@settings(max_examples=60, deadline=None)
@given(
    rate=st.floats(10.0, 2000.0),
    start=st.lists(st.floats(-0.9, 0.9), min_size=2, max_size=2),
    goal=st.lists(st.floats(-0.9, 0.9), min_size=2, max_size=2),
    speed=st.lists(st.floats(-1.9, 1.9), min_size=2, max_size=2),
)
def test_run_in_and_run_out_never_trip_the_guard(rate, start, goal, speed):
    limits = [
        JointLimits(lo, hi, v, a)
        for lo, hi, v, a in zip(
            BOUNDS.low, BOUNDS.high, BOUNDS.velocity, BOUNDS.acceleration, strict=True
        )
    ]
    start, goal, speed = np.array(start), np.array(goal), np.array(speed)
    guard = CommandGuard(BOUNDS, 1 / rate)
    guard.start(start, -1)
    try:
        move = run_in(start, goal, speed, limits, rate)
        tail = run_out(goal, speed, limits)
    except RampError:
        return  # no ramp fits inside the range: the stream refuses before moving
    goals = curve_goals(move, rate)[:-1]
    np.testing.assert_allclose(move(move.times[-1])[0], goal, atol=1e-12)
    np.testing.assert_allclose(move(move.times[-1], nu=1)[0], speed, atol=1e-9)
    assert move.times[-1] * rate == pytest.approx(round(move.times[-1] * rate), abs=1e-6)
    for k, q in enumerate(goals):
        guard.check(q, k)
    # The stream carries on from the run-in's end at speed; model it with the run-out.
    for k, q in enumerate(curve_goals(tail, rate)):
        guard.check(q, len(goals) + k)
    np.testing.assert_allclose(guard.last, goal, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    rate=st.floats(10.0, 2000.0),
    knots=st.lists(st.floats(-0.8, 0.8), min_size=3, max_size=6),
)
def test_a_catmull_rom_within_the_bounds_never_trips_the_guard(rate, knots):
    times = np.arange(len(knots), dtype=float) * 1.5
    spline = CatmullRom(times, np.array(knots), endpoints="rest")
    bounds = Bounds(np.array([-1.0]), np.array([1.0]), np.array([2.0]), np.array([8.0]))
    guard = CommandGuard(bounds, 1 / rate)
    guard.start(np.array([knots[0]]), -1)
    for k, q in enumerate(curve_goals(spline, rate)):
        guard.check(q, k)


def test_approach_is_rest_to_rest_within_the_default_bounds():
    move = approach(np.zeros(2), np.array([0.5, -0.5]), [JointLimits(), JointLimits()])
    np.testing.assert_allclose(move.velocities, 0.0)
