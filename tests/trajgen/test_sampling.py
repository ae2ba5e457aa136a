import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.trajgen.strategies import waypoints
from trajgen import CatmullRom
from trajgen.sampling import MAX_RATE_HZ, MIN_RATE_HZ, grid_slack, grid_times, sample_count


@pytest.mark.parametrize(
    ("t0", "t_end", "rate", "expected_k"),
    [
        (0.0, 1.0, 100.0, 100),  # whole number of periods: no extra sample
        (0.0, 1.005, 100.0, 101),  # past it: one more, beyond t_end
        (0.0, 0.3, 10.0, 3),  # 0.3 * 10 = 3.0000000000000004 in floats
        (2.0, 2.25, 1000.0, 250),
        (0.0, 1e-12, 100.0, 0),  # within the slack of zero periods
    ],
)
def test_sample_count_follows_the_ceiling_rule(t0, t_end, rate, expected_k):
    assert sample_count(t0, t_end, rate) == expected_k + 1
    assert expected_k == math.ceil((t_end - t0) * rate - 1e-9)


@pytest.mark.parametrize("rate", [0.0, -5.0, math.nan, math.inf])
def test_sample_count_refuses_bad_rates(rate):
    with pytest.raises(ValueError, match="rate_hz"):
        sample_count(0.0, 1.0, rate)


def _direct(s, tk, rate):
    """The spline called sample by sample, with a sample within the grid slack of a knot on it."""
    nearest = s.times[np.clip(np.searchsorted(s.times, tk), 0, len(s.times) - 1)]
    at = np.where(np.abs(nearest - tk) <= 1e-9 / rate, nearest, tk)
    return s(at), s(at, 1), s(at, 2)


@given(waypoints(), st.sampled_from([7.0, 50.0, 100.0, 333.0, 1000.0]))
@settings(max_examples=60)
def test_grid_is_computed_from_k_and_matches_the_spline(data, rate):
    t, p = data
    s = CatmullRom(t, p)
    tk, q, dq, ddq = s.sample(rate, derivatives=True)
    k = np.arange(tk.size)
    assert tk.size == sample_count(t[0], t[-1], rate)
    np.testing.assert_array_equal(tk, t[0] + k / rate)  # bit for bit: no accumulation
    assert tk[-1] >= t[-1] - 1e-9 / rate and tk[-1] - 1.0 / rate < t[-1]
    inside = tk <= t[-1]
    scale = 1 + np.abs(p).max()
    # A sample within the grid slack (1e-9 periods) of a knot is taken as on it; the
    # acceleration of a C1 curve may step there, so compare with the value on the knot.
    q_at, dq_at, ddq_at = _direct(s, tk[inside], rate)
    np.testing.assert_allclose(q[inside], q_at, atol=1e-9 * scale)
    np.testing.assert_allclose(dq[inside], dq_at, atol=1e-7 * scale, rtol=1e-9)
    np.testing.assert_allclose(ddq[inside], ddq_at, atol=1e-6 * scale, rtol=1e-9)
    # Past the last waypoint: hold it, at rest.
    assert np.all(q[~inside] == p[-1])
    assert np.all(dq[~inside] == 0) and np.all(ddq[~inside] == 0)


@given(waypoints(max_points=8), st.integers(1, 500))
@settings(max_examples=40, deadline=None)
def test_chunks_cover_the_same_grid(data, chunk):
    t, p = data
    s = CatmullRom(t, p)
    whole = s.sample(50.0, derivatives=True)
    parts = list(s.iter_samples(50.0, chunk=chunk, derivatives=True))
    assert all(part[0].size <= chunk for part in parts)
    for i, array in enumerate(whole):
        joined = np.concatenate([part[i] for part in parts])
        if i == 0:
            np.testing.assert_array_equal(joined, array)
        else:
            np.testing.assert_allclose(joined, array, atol=1e-9 * (1 + np.abs(array).max()))


def test_uniform_and_irregular_segments_give_the_same_curve():
    # Uniform knots take the single-product path, irregular ones the padded path.
    rng = np.random.default_rng(3)
    p = rng.normal(size=(40, 3))
    uniform = CatmullRom(np.arange(40) * 0.1, p)
    t_u, q_u = uniform.sample(100.0)
    np.testing.assert_allclose(q_u, uniform(t_u), atol=1e-12)
    irregular = CatmullRom(np.cumsum(rng.uniform(0.001, 0.5, 40)), p)
    t_i, q_i = irregular.sample(100.0)
    inside = t_i <= irregular.times[-1]
    np.testing.assert_allclose(q_i[inside], irregular(t_i[inside]), atol=1e-12)


def test_grid_times_are_exact_multiples():
    t = grid_times(0.1, 1000.0, 5, 10)
    assert t.tolist() == [0.1 + k / 1000.0 for k in range(5, 10)]


def test_chunk_must_be_positive():
    with pytest.raises(ValueError, match="chunk"):
        next(CatmullRom([0, 1], [0, 1]).iter_samples(10.0, chunk=0))


def test_a_chunk_holding_only_a_sample_just_below_the_last_knot():
    # 7.19 - 2.07 is 5.12 s, but 2.07 + 1024 / 200 rounds just below 7.19.
    s = CatmullRom([2.07, 7.19], [0.0, 0.5])
    n = sample_count(2.07, 7.19, 200.0)
    whole = s.sample(200.0)
    for chunk in (1, 7, n - 1):
        parts = list(s.iter_samples(200.0, chunk=chunk))
        np.testing.assert_allclose(np.concatenate([p[1] for p in parts]), whole[1], atol=1e-12)
    assert whole[1][-1, 0] == 0.5


segment_lengths = st.one_of(
    # Any mix of short and long segments, in sample periods: blocks straddle their starts.
    st.lists(st.one_of(st.floats(0.3, 90.0), st.floats(0.01, 0.5)), min_size=1, max_size=30),
    # Whole, equal numbers of periods: the blocks are the segments.
    st.builds(lambda n, k: [float(k)] * n, st.integers(1, 30), st.integers(1, 600)),
)


@given(segment_lengths, st.floats(0.0, 1.0), st.integers(1, 3000), st.integers(0, 2**32 - 1))
@settings(max_examples=150, deadline=None)
def test_block_evaluation_matches_the_spline_for_any_segment_lengths(periods, phase, chunk, seed):
    rate = 100.0
    t = (phase + np.concatenate([[0.0], np.cumsum(periods)])) / rate
    p = np.random.default_rng(seed).normal(scale=10.0, size=(t.size, 3))
    s = CatmullRom(t, p)
    tk, q, dq, ddq = s.sample(rate, derivatives=True)
    inside = tk <= t[-1]
    expected = _direct(s, tk[inside], rate)
    for got, want in zip((q, dq, ddq), expected, strict=True):
        np.testing.assert_allclose(got[inside], want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert np.all(q[~inside] == p[-1]) and np.all(dq[~inside] == 0)
    parts = list(s.iter_samples(rate, chunk=chunk, derivatives=True))
    for i, whole in enumerate((tk, q, dq, ddq)):
        joined = np.concatenate([part[i] for part in parts])
        np.testing.assert_allclose(joined, whole, rtol=1e-9, atol=1e-9 * np.abs(whole).max())


@pytest.mark.parametrize("phase", [0.05, 0.5, 0.95])
def test_short_end_segments_keep_full_precision(phase):
    # Segments shorter than a sample period have huge cubic coefficients; evaluating one about a
    # point many samples away, where a block would put it, loses digits.
    rate = 100.0
    periods = [0.2, 0.2, 64.0, 600.0, 65.0, 0.3]
    t = (phase + np.concatenate([[0.0], np.cumsum(periods)])) / rate
    p = np.random.default_rng(7).normal(scale=5.0, size=(t.size, 4))
    s = CatmullRom(t, p)
    tk, q, dq, ddq = s.sample(rate, derivatives=True)
    inside = tk < t[-1]  # off the knots: the spline's own analytic evaluation is exact
    expected = [s(tk[inside], nu) for nu in range(3)]
    for got, want in zip((q, dq, ddq), expected, strict=True):
        np.testing.assert_allclose(got[inside], want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("gap_periods", [0.5, 1.0, 3.0, 7.0])
def test_close_waypoints_among_regular_ones(gap_periods):
    # A pause or a sharp corner written as two waypoints a few samples apart: the segment
    # between them is shorter than an evaluation block, which then holds several segment starts.
    rate = 1000.0
    t = np.arange(0.0, 2.0, 0.1)
    t = np.sort(np.concatenate([t, t[3:15:4] + gap_periods / rate]))
    p = np.random.default_rng(5).normal(scale=5.0, size=(t.size, 3))
    s = CatmullRom(t, p)
    tk, q, dq, ddq = s.sample(rate, derivatives=True)
    inside = tk <= t[-1]
    for got, want in zip((q, dq, ddq), _direct(s, tk, rate), strict=True):
        np.testing.assert_allclose(
            got[inside], want[inside], rtol=0, atol=1e-9 * np.abs(want).max()
        )


def test_the_grid_slack_is_bounded_in_seconds_too():
    assert grid_slack(100.0) == 1e-9 / 100.0
    assert grid_slack(1.0) == 1e-9
    assert grid_slack(1e-9) == 1e-9  # not 1e-9 periods, which is a whole second


def test_a_slow_grid_takes_each_sample_from_its_own_segment():
    # At 1e-9 Hz a slack of 1e-9 periods was 1 s: the sample at t=0 came from the second
    # segment's cubic extended back past its start (tilt -2.1 rad against waypoint 0's 0).
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    p = [[0.0, 0.0], [0.8, 0.3], [0.0, -0.3], [-0.8, 0.3], [0.0, 0.0]]
    s = CatmullRom(t, p, endpoints="rest")
    tk, q = s.sample(1e-9)
    assert tk.tolist() == [0.0, 1.0 / 1e-9]
    assert q.tolist() == [p[0], p[-1]]


def test_the_documented_rate_range():
    assert (MIN_RATE_HZ, MAX_RATE_HZ) == (1.0, 10_000.0)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize(
    ("t0", "t_end", "rate", "message"),
    [
        (-1e308, 1.0, 100.0, "too many samples to count"),  # was an OverflowError
        (0.0, 4.0, 1e308, "too many samples to count"),
        (0.0, 4.0, 1e-308, "too small"),
        (1e12, 1e12 + 1.0, 100.0, "too coarse for a grid of 0.01 s periods"),
    ],
)
def test_grids_that_overflow_or_cannot_be_resolved_are_value_errors(t0, t_end, rate, message):
    with pytest.raises(ValueError, match=message):
        sample_count(t0, t_end, rate)
