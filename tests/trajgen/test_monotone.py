"""`tangents: monotone`: Fritsch-Carlson limiting of the Catmull-Rom tangents."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.interpolate import PchipInterpolator

from tests.trajgen.strategies import waypoints
from trajgen import CatmullRom, MonotoneCatmullRom
from trajgen.limits import extrema
from trajgen.spline import in_monotone_region, monotone_velocities, waypoint_spline


@st.composite
def staircases(draw, max_points=10, max_joints=3):
    """Waypoints with runs of repeated and steadily rising values: the data where the
    Catmull-Rom curve is monotone on some files and overshoots on others."""
    n = draw(st.integers(3, max_points))
    j = draw(st.integers(1, max_joints))
    gaps = draw(hnp.arrays(np.float64, n - 1, elements=st.floats(0.1, 2.0)))
    steps = draw(
        hnp.arrays(np.float64, (n - 1, j), elements=st.sampled_from([0.0, 1.0, 1.0, 2.0, -1.0]))
    )
    scale = draw(st.floats(0.5, 50.0))
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    return times, scale * np.concatenate([np.zeros((1, j)), np.cumsum(steps, axis=0)])


def segment_is_monotone(spline, i, j):
    """Exactly: segment i of joint j never moves against its secant (constant if flat)."""
    c = spline.coefficients[i, :, j]
    h = spline.times[i + 1] - spline.times[i]
    rise = spline.positions[i + 1, j] - spline.positions[i, j]
    scale = 1e-9 * (1.0 + np.abs(c[1:]).max() * max(h, 1.0) ** 3)
    if rise == 0:
        return np.abs(c[1:]).max() <= scale
    points = [0.0, h]
    if c[3] != 0:
        points.append(min(max(-c[2] / (3.0 * c[3]), 0.0), h))  # the velocity's vertex
    velocity = [c[1] + x * (2.0 * c[2] + 3.0 * c[3] * x) for x in points]
    return min(np.sign(rise) * v for v in velocity) >= -scale


def assert_no_overshoot(spline):
    ex = extrema(spline)
    p = spline.positions
    low, high = np.minimum(p[:-1], p[1:]), np.maximum(p[:-1], p[1:])
    slack = 1e-9 * (1.0 + np.abs(p).max())
    assert np.all(ex.low >= low - slack), (ex.low - low).min()
    assert np.all(ex.high <= high + slack), (ex.high - high).max()


@settings(max_examples=60, deadline=None)
@given(
    st.one_of(waypoints(min_points=2), staircases()),
    st.floats(0.0, 2.0),
    st.sampled_from(["neighbor", "rest"]),
)
def test_no_segment_overshoots_its_waypoints(data, tension, endpoints):
    t, p = data
    spline = MonotoneCatmullRom(t, p, tension=tension, endpoints=endpoints)
    assert_no_overshoot(spline)
    for i in range(len(t) - 1):
        for j in range(p.shape[1]):
            assert segment_is_monotone(spline, i, j), (i, j)


@settings(max_examples=40, deadline=None)
@given(st.one_of(waypoints(min_points=3), staircases()))
def test_c1_at_every_knot(data):
    t, p = data
    spline = MonotoneCatmullRom(t, p)
    h = np.diff(t)[:, None]
    c = spline.coefficients
    end_value = c[:, 0] + h * (c[:, 1] + h * (c[:, 2] + h * c[:, 3]))
    end_velocity = c[:, 1] + h * (2.0 * c[:, 2] + 3.0 * h * c[:, 3])
    scale = 1e-9 * (1.0 + np.abs(p).max() + np.abs(spline.velocities).max())
    np.testing.assert_allclose(end_value, p[1:], atol=scale)
    np.testing.assert_allclose(c[:, 0], p[:-1], atol=0)
    np.testing.assert_allclose(end_velocity, spline.velocities[1:], atol=scale)
    np.testing.assert_allclose(c[:, 1], spline.velocities[:-1], atol=0)


@settings(max_examples=80, deadline=None)
@given(staircases(), st.floats(0.2, 1.0), st.sampled_from(["neighbor", "rest"]))
def test_equals_catmull_rom_exactly_where_catmull_rom_does_not_overshoot(data, tension, ends):
    # "Equals": the knot velocities are identical bit for bit, joint by joint, whenever the
    # Catmull-Rom curve of that joint is monotone on every segment; where it is not, they differ.
    t, p = data
    cr = CatmullRom(t, p, tension=tension, endpoints=ends)
    mono = MonotoneCatmullRom(t, p, tension=tension, endpoints=ends)
    for j in range(p.shape[1]):
        monotone = all(segment_is_monotone(cr, i, j) for i in range(len(t) - 1))
        same = np.array_equal(cr.velocities[:, j], mono.velocities[:, j])
        assert same == monotone, (j, cr.velocities[:, j], mono.velocities[:, j])


def test_a_repeated_pose_is_held_without_swinging_past_it():
    # The gripper: closed at 45 from t=3.2 to 4.2, open at 10 around it.
    t = [0.0, 2.5, 3.2, 4.2, 5.0]
    q = [[10.0], [10.0], [45.0], [45.0], [10.0]]
    tq = np.linspace(0.0, 5.0, 2001)
    assert CatmullRom(t, q)(tq).max() > 45.5  # the overshoot tangents: monotone removes
    assert CatmullRom(t, q)(tq).min() < 9.5
    mono = MonotoneCatmullRom(t, q)(tq)
    assert mono.max() == 45.0 and mono.min() == 10.0
    held = (tq >= 3.2) & (tq <= 4.2)
    assert np.all(mono[held] == 45.0)


def test_fritsch_carlson_region_is_exactly_where_the_unit_cubic_is_monotone():
    alpha = np.array([0.0, 1.0, 3.0, 0.0, 1.0, 3.0, 3.1, 4.0, 0.0, -0.1])
    beta = np.array([0.0, 1.0, 0.0, 3.0, 3.5, 3.0, 3.1, 0.0, 3.5, 1.0])
    expected = [True, True, True, True, True, True, False, False, False, False]
    assert in_monotone_region(alpha, beta).tolist() == expected
    # Against the derivative of the cubic from 0 to 1 with end slopes alpha, beta (secant 1),
    # 6 s (1 - s) + alpha (1 - s)(1 - 3 s) + beta s (3 s - 2), on a grid away from the border.
    a, b = np.meshgrid(np.linspace(0.0, 5.0, 81), np.linspace(0.0, 5.0, 81))
    s = np.linspace(0.0, 1.0, 2001)[:, None, None]
    slope = 6 * s * (1 - s) + a * (1 - s) * (1 - 3 * s) + b * s * (3 * s - 2)
    lowest = slope.min(axis=0)
    clear = np.abs(lowest) > 1e-3
    assert np.array_equal(in_monotone_region(a, b)[clear], (lowest >= 0)[clear])
    # The disc of radius 3 lies inside the region.
    angles = np.linspace(0.0, np.pi / 2, 201)
    assert in_monotone_region(3.0 * np.cos(angles), 3.0 * np.sin(angles)).all()


def test_a_local_extremum_gets_a_zero_tangent_and_large_tangents_are_scaled():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    p = np.array([[0.0], [2.0], [1.0], [1.5]])
    v = monotone_velocities(t, p, 0.5, "neighbor")
    assert v[1, 0] == 0.0 and v[2, 0] == 0.0  # both interior knots are extremes
    # Tension 4: ratios (4, 4) on the only segment, scaled onto the disc of radius 3.
    v = monotone_velocities(np.array([0.0, 2.0]), np.array([[0.0], [2.0]]), 4.0, "neighbor")
    np.testing.assert_allclose(v[:, 0], 3.0 / np.sqrt(2.0))


def test_pinned_velocities_are_kept_and_the_free_ones_limited_beside_them():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    p = np.array([[0.0], [1.0], [2.0], [3.0]])
    pins = np.full_like(p, np.nan)
    pins[1, 0] = 2.5  # secants 1: ratio 2.5 on both its segments
    # Tension 3.5: (3.5, 2.5), (2.5, 7) and (7, 3.5) leave the region. Beside the pin the free
    # tangent goes onto the disc, sqrt(9 - 2.5^2); the last segment, free at both ends, is
    # scaled by 3 / |(7, 3.5)|, and knot 2 keeps the smaller of its two scalings.
    v = monotone_velocities(t, p, 3.5, "neighbor", pins)
    beside = np.sqrt(9.0 - 6.25)
    np.testing.assert_allclose(v[:, 0], [beside, 2.5, beside, 3.5 * 3.0 / np.hypot(7.0, 3.5)])
    assert v[1, 0] == 2.5
    s = MonotoneCatmullRom(t, p, tension=3.5, velocities=pins)
    np.testing.assert_array_equal(s.velocities, v)
    assert_no_overshoot(s)


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.float64, st.integers(3, 12), elements=st.integers(-200, 200).map(lambda k: k / 4))
)
def test_agrees_with_scipy_pchip_where_their_rules_coincide(values):
    # PCHIP takes a harmonic mean of the secants, the monotone rule limits Catmull-Rom's
    # arithmetic one, so the tangents differ in general. What they share, on uniform data:
    # a zero tangent exactly at the same interior knots (extremes and flat segments), the
    # same range on every segment (both monotone: the range of its two waypoints), and the
    # same curve on data that is linear (equal neighbouring secants).
    t = np.arange(values.size, dtype=float)
    ours = MonotoneCatmullRom(t, values)
    pchip = PchipInterpolator(t, values)
    zero_ours = ours.velocities[1:-1, 0] == 0.0
    zero_pchip = pchip(t[1:-1], 1) == 0.0
    assert zero_ours.tolist() == zero_pchip.tolist()
    tq = np.linspace(0.0, t[-1], 40 * values.size)
    seg = np.minimum(tq.astype(int), values.size - 2)
    low = np.minimum(values[seg], values[seg + 1])
    high = np.maximum(values[seg], values[seg + 1])
    slack = 1e-9 * (1.0 + np.abs(values).max())
    for curve in (ours(tq)[:, 0], pchip(tq)):
        assert np.all(curve >= low - slack) and np.all(curve <= high + slack)


def test_equals_scipy_pchip_on_linear_data():
    t = np.arange(6, dtype=float)
    q = 3.0 * t - 2.0
    tq = np.linspace(1.0, 4.0, 101)
    # Between interior knots only: the end tangents differ (kappa times the secant here,
    # a one-sided three-point formula in scipy).
    np.testing.assert_allclose(
        MonotoneCatmullRom(t, q)(tq)[:, 0], PchipInterpolator(t, q)(tq), atol=1e-12
    )


def test_waypoint_spline_names_the_rule():
    assert type(waypoint_spline([0, 1], [0, 1])) is CatmullRom
    assert type(waypoint_spline([0, 1], [0, 1], tangents="monotone")) is MonotoneCatmullRom
    with pytest.raises(ValueError, match="`tangents` must be one of catmull-rom, monotone"):
        waypoint_spline([0, 1], [0, 1], tangents="akima")


@pytest.mark.filterwarnings("error")
def test_overflowing_tangents_are_refused_without_a_warning():
    with pytest.raises(ValueError, match="overflows"):
        MonotoneCatmullRom([0.0, 1e-200, 1.0], [0.0, 90.0, 91.0])
