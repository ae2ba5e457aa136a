import numpy as np
import pytest
from hypothesis import given, settings

from tests.trajgen.strategies import waypoints
from trajgen import CatmullRom, HermiteSpline
from trajgen.limits import JointLimits, RetimeError, check, extrema, retime
from trajgen.spline import NonFiniteError


def dense(spline, n=20001):
    t = np.linspace(spline.times[0], spline.times[-1], n)
    return spline(t), spline(t, 1), spline(t, 2)


@given(waypoints())
@settings(max_examples=80)
def test_exact_extremes_are_never_beaten_by_dense_sampling(data):
    t, p = data
    s = CatmullRom(t, p)
    ex = extrema(s)
    q, v, a = dense(s)
    tol = 1e-9 * (1 + np.abs(p).max())
    assert np.all(q.max(0) <= ex.high.max(0) + tol)
    assert np.all(q.min(0) >= ex.low.min(0) - tol)
    assert np.all(np.abs(v).max(0) <= ex.peak_velocity * (1 + 1e-9) + tol)
    assert np.all(np.abs(a).max(0) <= ex.peak_acceleration * (1 + 1e-9) + tol)
    # ...and they are reached: dense sampling comes within its resolution.
    assert np.all(q.max(0) >= ex.high.max(0) - 1e-3 * (1 + np.abs(p).max()))


@given(waypoints())
@settings(max_examples=40)
def test_reported_times_and_values_agree_with_the_curve(data):
    t, p = data
    s = CatmullRom(t, p)
    ex = extrema(s)
    for j in range(p.shape[1]):
        for seg in range(len(t) - 1):
            tol = 1e-9 * (1 + np.abs(p).max())
            assert s(ex.high_time[seg, j])[0, j] == pytest.approx(ex.high[seg, j], abs=tol)
            assert s(ex.low_time[seg, j])[0, j] == pytest.approx(ex.low[seg, j], abs=tol)
            got_v = s(ex.velocity_time[seg, j], 1)[0, j]
            assert got_v == pytest.approx(ex.velocity[seg, j], abs=1e-6 * (1 + abs(got_v)))


def test_overshoot_between_waypoints_is_caught():
    # Every waypoint is inside [-90, 90], but the curve overshoots past 90 between them.
    s = CatmullRom([0.0, 1.0, 1.5, 3.0], [0.0, 90.0, 85.0, 0.0])
    found = check(s, [JointLimits(min=-90, max=90)])
    assert [v.kind for v in found] == ["max"]
    v = found[0]
    assert v.segment == 1 and 1.0 < v.time < 1.5 and v.value > 90 and v.limit == 90
    assert s(v.time)[0, 0] == pytest.approx(v.value)


def test_waypoint_exactly_on_a_limit_passes():
    s = CatmullRom([0.0, 1.0, 2.0], [0.0, 90.0, 0.0])  # tangent 0 at the peak: max is 90
    assert check(s, [JointLimits(max=90.0)]) == []


def test_velocity_and_acceleration_violations_name_joint_time_value_limit():
    s = CatmullRom([0.0, 1.0, 2.0], [[0.0, 0.0], [10.0, 100.0], [0.0, 0.0]])
    found = check(s, [JointLimits(velocity=50), JointLimits(velocity=50, acceleration=100)])
    assert {(v.joint, v.kind) for v in found} >= {(1, "velocity"), (1, "acceleration")}
    assert all(v.joint == 1 for v in found)
    for v in found:
        nu = 1 if v.kind == "velocity" else 2
        side = 1e-12 if v.time < 1.0 else -1e-12
        assert s(v.time + side, nu)[0, 1] == pytest.approx(v.value, rel=1e-6)
        assert abs(v.value) > v.limit


def test_billion_second_trajectory_is_checked_analytically():
    t = np.array([0.0, 4e8, 1e9])
    s = CatmullRom(t, [[0.0], [50.0], [0.0]])
    assert check(s, [JointLimits(min=-10, max=60, velocity=1.0, acceleration=1.0)]) == []
    assert check(s, [JointLimits(max=40)])[0].kind == "max"


def test_retime_meets_velocity_and_acceleration_limits():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.1, 0.5, 12))
    p = rng.uniform(-90, 90, size=(12, 3))
    limits = [JointLimits(velocity=120, acceleration=600)] * 3
    build = lambda times: CatmullRom(times, p)  # noqa: E731
    assert check(build(t), limits)
    new = retime(t, build, limits)
    assert new[0] == t[0] and np.all(np.diff(new) >= np.diff(t) - 1e-12)
    assert check(build(new), limits) == []
    ex = extrema(build(new))
    assert np.all(ex.peak_velocity <= 120 * (1 + 1e-6))


def test_retime_leaves_a_feasible_plan_alone():
    t = np.array([0.0, 1.0, 2.0])
    new = retime(t, lambda x: CatmullRom(x, [0.0, 1.0, 0.0]), [JointLimits(velocity=100)])
    np.testing.assert_array_equal(new, t)


def test_retime_cannot_beat_a_pinned_velocity():
    pins = np.array([[np.nan], [500.0], [np.nan]])

    def build(times):
        return CatmullRom(times, [0.0, 1.0, 2.0], velocities=pins)

    with pytest.raises(RetimeError):
        retime(np.array([0.0, 1.0, 2.0]), build, [JointLimits(velocity=100)], max_rounds=30)


def test_a_huge_pinned_velocity_is_not_lost_to_overflow():
    # v = 1e155 at waypoint 0: b^2 - 4ac of the stationary points overflowed, so the interior
    # maximum (1.5e154) was missed and a joint limited to 30 passed.
    s = CatmullRom([0.0, 1.0], [0.0, 10.0], velocities=[[1e155], [np.nan]])
    ex = extrema(s)
    assert ex.high[0, 0] == pytest.approx(4e155 / 27, rel=1e-12)  # at t = 1/3
    found = check(s, [JointLimits(min=-30, max=30)])
    assert [v.kind for v in found] == ["max"] and found[0].value > 1e154


@pytest.mark.filterwarnings("error")
def test_extremes_that_overflow_raise_instead_of_returning_inf():
    # Coefficients near 1e308 are finite, but the acceleration 2 c_2 = -3e308 is not.
    s = HermiteSpline([0.0, 1.0], [0.0, 0.0], [5e307, 5e307])
    assert np.isfinite(s.coefficients).all()
    with pytest.raises(NonFiniteError, match="segment 0 .* overflows") as info:
        extrema(s)
    assert isinstance(info.value, ValueError)
    with pytest.raises(NonFiniteError):
        check(s, [JointLimits(velocity=1.0)])


def test_a_stationary_point_on_a_knot_reads_the_waypoint_exactly():
    # Ends at rest: the stationary point at the last knot is found up to rounding; its value
    # must be the waypoint's (0), not -7e-15.
    s = CatmullRom([7.6, 9.5], [52.0, 0.0], endpoints="rest", velocities=[[-20.8], [np.nan]])
    ex = extrema(s)
    assert ex.low[0, 0] == 0.0


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        (JointLimits(max=np.nan), r"limits\[0\]\.max` must be finite"),
        (JointLimits(velocity=np.nan), r"limits\[0\]\.velocity` must be finite"),
        (JointLimits(acceleration=-1.0), r"limits\[0\]\.acceleration` must be positive"),
        (JointLimits(min=1.0, max=0.0), r"limits\[0\]\.min` .* must not be above"),
    ],
)
def test_limits_a_comparison_would_silently_pass_are_refused(limits, message):
    s = CatmullRom([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match=message):
        check(s, [limits])
    with pytest.raises(ValueError, match=message):
        retime(s.times, lambda t: CatmullRom(t, [0.0, 1.0, 0.0]), [limits])


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("limits", [JointLimits(velocity=5e-324), JointLimits(acceleration=5e-324)])
def test_retime_with_absurdly_small_limits_is_a_retime_error(limits):
    with pytest.raises(RetimeError, match="retiming overflows.*too small"):
        retime(np.array([0.0, 1.0, 2.0]), lambda t: CatmullRom(t, [0.0, 1.0, 0.0]), [limits])
