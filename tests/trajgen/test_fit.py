"""Fitting waypoints to a demonstration: the bound at every sample, and few waypoints."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.trajgen.fit_reference import fewest_waypoints, within
from trajgen import CatmullRom
from trajgen.fit import curve_error, fit_waypoints
from trajgen.spline import waypoint_spline

options = st.fixed_dictionaries(
    {
        "tension": st.floats(0.2, 1.0),
        "endpoints": st.sampled_from(["rest", "neighbor"]),
        "tangents": st.sampled_from(["catmull-rom", "monotone"]),
    }
)


@st.composite
def smooth_motions(draw, min_samples=2, max_samples=300, max_joints=4):
    """A few sines per joint, sampled at uneven times: what a hand does, roughly."""
    k = draw(st.integers(min_samples, max_samples))
    j = draw(st.integers(1, max_joints))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.01, 0.05, k) if draw(st.booleans()) else np.full(k, 0.02))
    t -= t[0]
    q = np.zeros((k, j))
    for column in q.T:
        for _ in range(rng.integers(1, 4)):
            column += rng.uniform(1.0, 40.0) * np.sin(
                2 * np.pi * rng.uniform(0.05, 2.0) * t + rng.uniform(0, 2 * np.pi)
            )
    spread = np.ptp(q, axis=0) + 1e-3
    tolerance = spread * draw(st.floats(0.002, 0.2))
    return t, q, tolerance


def check_result(fit, t, q, tolerance, **opts):
    k = len(t)
    assert fit.indices[0] == 0 and fit.indices[-1] == k - 1
    assert np.all(np.diff(fit.indices) > 0)
    np.testing.assert_array_equal(fit.times, t[fit.indices])
    np.testing.assert_array_equal(fit.positions, q[fit.indices])
    # The bound, on the curve a waypoint file of these waypoints plans, at every sample.
    curve = waypoint_spline(fit.times, fit.positions, **opts)(t)
    error = np.abs(curve - q)
    assert np.all(error <= tolerance), (error / tolerance).max()
    np.testing.assert_array_equal(fit.max_error, error.max(axis=0))
    assert fit.samples == k and fit.compression == k / len(fit.indices)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(smooth_motions(), options)
def test_the_bound_holds_at_every_sample(motion, opts):
    t, q, tolerance = motion
    fit = fit_waypoints(t, q, tolerance, **opts)
    check_result(fit, t, q, tolerance, **opts)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(smooth_motions(min_samples=3, max_samples=12, max_joints=3), options)
def test_within_one_and_a_half_times_the_fewest_waypoints(motion, opts):
    t, q, tolerance = motion
    fit = fit_waypoints(t, q, tolerance, **opts)
    check_result(fit, t, q, tolerance, **opts)
    best = fewest_waypoints(t, q, tolerance, **opts)
    assert within(t, q, tolerance, best, **opts)
    assert len(fit.indices) <= 1.5 * len(best), (fit.indices, best)


def test_the_exhaustive_reference_finds_a_known_minimum():
    # Samples of a curve through 3 of them: those 3 reproduce it exactly.
    t = np.linspace(0.0, 2.0, 9)
    q = CatmullRom([0.0, 0.75, 2.0], [[0.0], [10.0], [-5.0]], endpoints="rest")(t)
    assert fewest_waypoints(t, q, 1e-9, endpoints="rest") == (0, 3, 8)
    assert len(fit_waypoints(t, q, 1e-9).indices) == 3


def test_a_still_joint_needs_two_waypoints_and_a_loose_one_adds_none():
    t = np.linspace(0.0, 10.0, 501)
    busy = 20.0 * np.sin(t)
    fit = fit_waypoints(t, np.full_like(t, 7.0), 0.1)
    assert fit.indices.tolist() == [0, 500] and fit.max_error.tolist() == [0.0]
    alone = fit_waypoints(t, busy, 0.1)
    both = fit_waypoints(t, np.column_stack([busy, 5.0 * np.cos(t)]), [0.1, 1e6])
    assert both.indices.tolist() == alone.indices.tolist()
    assert both.max_error[0] <= 0.1


def test_a_tighter_tolerance_needs_more_waypoints_and_stays_within_it():
    t = np.arange(0, 1501) / 50.0
    q = np.column_stack([30 * np.sin(0.7 * t), 10 * np.cos(0.3 * t) + 5 * np.sin(1.9 * t)])
    counts = []
    for tolerance in (2.0, 0.5, 0.1):
        fit = fit_waypoints(t, q, tolerance)
        assert np.all(curve_error(t, q, fit.indices) <= tolerance)
        counts.append(len(fit.indices))
    assert counts[0] < counts[1] < counts[2] < len(t) / 5


@pytest.mark.parametrize(
    ("times", "positions", "tolerance", "message"),
    [
        ([0.0], [[0.0]], 1.0, "at least 2 samples"),
        ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], 1.0, "strictly increasing"),
        ([0.0, np.nan], [0.0, 1.0], 1.0, "finite"),
        ([0.0, 1.0], [0.0, np.inf], 1.0, "`positions` must be finite"),
        ([0.0, 1.0], [[0.0, 1.0, 2.0]], 1.0, "must have shape"),
        ([0.0, 1.0], [0.0, 1.0], 0.0, "`tolerance` must be positive"),
        ([0.0, 1.0], [0.0, 1.0], np.nan, "`tolerance` must be positive"),
        ([0.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], [1.0, 2.0, 3.0], r"one per joint \(2\)"),
    ],
)
def test_bad_input_names_the_parameter(times, positions, tolerance, message):
    with pytest.raises(ValueError, match=message):
        fit_waypoints(times, positions, tolerance)


def test_an_unknown_tangent_rule_is_refused():
    with pytest.raises(ValueError, match="`tangents` must be one of"):
        fit_waypoints([0.0, 1.0], [0.0, 1.0], 1.0, tangents="akima")
