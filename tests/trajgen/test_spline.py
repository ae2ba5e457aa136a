import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicHermiteSpline

from tests.trajgen.strategies import waypoints
from trajgen import CatmullRom, HermiteSpline
from trajgen.spline import HERMITE_BASIS, NonFiniteError, hermite_constraints

# Seed section 14.2, eq. 19, as printed.
EQ19 = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [-3, 3, -2, -1], [2, -2, 1, 1]], dtype=float)


def eq20(k):
    """Seed eq. 20 as printed, for tension k."""
    return np.array(
        [[0, 1, 0, 0], [-k, 0, k, 0], [2 * k, k - 3, 3 - 2 * k, -k], [-k, 2 - k, k - 2, k]],
        dtype=float,
    )


def test_basis_solved_from_eq18_is_eq19():
    np.testing.assert_allclose(HERMITE_BASIS, EQ19, atol=1e-15)
    np.testing.assert_allclose(hermite_constraints() @ HERMITE_BASIS, np.eye(4), atol=1e-15)


@pytest.mark.parametrize("k", [0.0, 0.25, 0.5, 1.0])
def test_basis_with_catmull_rom_tangents_is_eq20(k):
    # [x_j, x_{j+1}, k(x_{j+1}-x_{j-1}), k(x_{j+2}-x_j)] from [x_{j-1}, x_j, x_{j+1}, x_{j+2}]
    tangents = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [-k, 0, k, 0], [0, -k, 0, k]], dtype=float)
    np.testing.assert_allclose(HERMITE_BASIS @ tangents, eq20(k), atol=1e-15)


@pytest.mark.parametrize("h", [1.0, 0.25, 3.0])
@pytest.mark.parametrize("k", [0.5, 0.3])
def test_uniform_spacing_segments_are_eq20(h, k):
    rng = np.random.default_rng(1)
    x = rng.normal(size=7)
    spline = CatmullRom(np.arange(7) * h, x, tension=k)
    for j in range(1, 5):  # interior segments have both neighbours
        s = np.linspace(0, 1, 11)
        expected = np.vander(s, 4, increasing=True) @ eq20(k) @ x[j - 1 : j + 3]
        got = spline(j * h + s * h)[:, 0]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@given(waypoints(), st.floats(0.0, 1.0), st.sampled_from(["neighbor", "rest"]))
def test_passes_through_every_waypoint(data, tension, endpoints):
    t, p = data
    spline = CatmullRom(t, p, tension=tension, endpoints=endpoints)
    np.testing.assert_allclose(spline(t), p, rtol=1e-12, atol=1e-9)


def _segment_end(spline, i, nu):
    """The nu-th derivative of segment i's own cubic at its right end (t_{i+1})."""
    c = spline.coefficients[i]
    h = spline.times[i + 1] - spline.times[i]
    powers = np.arange(4)
    fall = np.array([np.prod(np.arange(k, k - nu, -1)) if k >= nu else 0.0 for k in powers])
    return (fall * np.where(powers >= nu, h ** np.maximum(powers - nu, 0), 0.0)) @ c


@given(waypoints(min_points=3))
def test_c1_at_every_interior_knot_with_nonuniform_times(data):
    t, p = data
    spline = CatmullRom(t, p)
    for i in range(len(t) - 2):
        # Segment i's end meets segment i+1's start in value and in velocity (real time).
        scale = 1.0 + np.abs(spline.velocities).max()
        np.testing.assert_allclose(
            _segment_end(spline, i, 0),
            spline.coefficients[i + 1, 0],
            atol=1e-9 * (1 + np.abs(p).max()),
        )
        np.testing.assert_allclose(
            _segment_end(spline, i, 1), spline.coefficients[i + 1, 1], atol=1e-9 * scale
        )
        np.testing.assert_allclose(
            spline(t[i + 1], nu=1)[0], spline.velocities[i + 1], atol=1e-9 * scale
        )


def test_velocities_follow_the_tangent_rule():
    t = np.array([0.0, 1.0, 1.5, 4.0])
    p = np.array([0.0, 2.0, 3.0, -1.0])
    s = CatmullRom(t, p, tension=0.4)
    v = s.velocities[:, 0]
    assert v[0] == pytest.approx(0.4 * (2.0 - 0.0) / 1.0)
    assert v[1] == pytest.approx(2 * 0.4 * (3.0 - 0.0) / 1.5)
    assert v[2] == pytest.approx(2 * 0.4 * (-1.0 - 2.0) / 3.0)
    assert v[3] == pytest.approx(0.4 * (-1.0 - 3.0) / 2.5)
    np.testing.assert_allclose(s(t, nu=1)[:, 0], v, atol=1e-12)


def test_rest_endpoints_and_pinned_velocities():
    t = [0.0, 1.0, 2.0, 3.0]
    p = [[0.0, 1.0], [1.0, 2.0], [2.0, 0.0], [0.0, 0.0]]
    pins = np.full((4, 2), np.nan)
    pins[1, 0] = 5.0
    s = CatmullRom(t, p, endpoints="rest", velocities=pins)
    v = s(t, nu=1)
    assert v[0].tolist() == [0.0, 0.0] and v[-1].tolist() == [0.0, 0.0]
    assert v[1, 0] == pytest.approx(5.0)
    assert v[1, 1] == pytest.approx(2 * 0.5 * (0.0 - 1.0) / 2.0)


@given(waypoints())
@settings(max_examples=50)
def test_analytic_derivatives_match_finite_differences(data):
    t, p = data
    s = CatmullRom(t, p)
    eps = 1e-6
    mids = (t[:-1] + t[1:]) / 2
    for nu in (1, 2, 3):
        fd = (s(mids + eps, nu=nu - 1) - s(mids - eps, nu=nu - 1)) / (2 * eps)
        scale = 1.0 + np.abs(fd).max()
        np.testing.assert_allclose(s(mids, nu=nu), fd, atol=1e-4 * scale)


@given(waypoints(max_points=30))
@settings(max_examples=50)
def test_agrees_with_scipy_cubic_hermite_spline(data):
    t, p = data
    s = CatmullRom(t, p)
    ref = CubicHermiteSpline(t, p, s.velocities, axis=0)
    tq = np.linspace(t[0], t[-1], 501)
    for nu in (0, 1, 2):
        expected = ref(tq, nu)
        np.testing.assert_allclose(s(tq, nu=nu), expected, atol=1e-9 * (1 + np.abs(expected).max()))


def test_outside_the_range_holds_unless_extrapolating():
    s = CatmullRom([0.0, 1.0, 2.0], [0.0, 1.0, 3.0])
    out = s([-1.0, 3.0])
    assert out[:, 0].tolist() == [0.0, 3.0]
    assert s([-1.0, 3.0], nu=1)[:, 0].tolist() == [0.0, 0.0]
    assert s(3.0, extrapolate=True)[0, 0] != 3.0


def test_hermite_spline_takes_values_and_slopes():
    s = HermiteSpline([0.0, 2.0], [[0.0], [1.0]], [[0.0], [0.0]])
    assert s(1.0)[0, 0] == pytest.approx(0.5)
    assert s(1.0, nu=1)[0, 0] == pytest.approx(0.75)
    assert s.duration == 2.0


@pytest.mark.parametrize(
    ("times", "positions", "message"),
    [
        ([0.0], [0.0], "at least 2"),
        ([0.0, 0.0, 1.0], [0, 1, 2], "strictly increasing"),
        ([0.0, 1.0], [[0, 1, 2]], "must have shape"),
        ([0.0, 1.0], np.zeros((2, 0)), "J >= 1"),
        ([0.0, np.nan], [0, 1], "finite"),
        ([0.0, 1.0], [0, np.inf], "finite"),
    ],
)
def test_bad_input_names_the_parameter_and_rule(times, positions, message):
    with pytest.raises(ValueError, match=message):
        CatmullRom(times, positions)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="endpoints"):
        CatmullRom([0, 1], [0, 1], endpoints="free")
    with pytest.raises(ValueError, match="velocities"):
        CatmullRom([0, 1], [0, 1], velocities=[[0, 0]])


@pytest.mark.parametrize(
    ("build", "segment"),
    [
        # Waypoints 1e-200 s apart: the cubic's coefficients (~ 1 / h^3) overflow.
        (lambda: CatmullRom([0.0, 1e-200], [0.0, 90.0]), 0),
        (lambda: CatmullRom([0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 1.0, 0.0], tension=1e308), 0),
        (lambda: HermiteSpline([0.0, 1.0], [0.0, 0.0], [1e308, 0.0]), 0),
        (lambda: CatmullRom([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], velocities=[[1e308], [0], [0]]), 0),
    ],
)
@pytest.mark.filterwarnings("error")  # and no numpy RuntimeWarning on the way
def test_coefficients_that_overflow_are_refused_with_their_segment(build, segment):
    with pytest.raises(NonFiniteError, match=f"segment {segment} .*overflows") as info:
        build()
    assert isinstance(info.value, ValueError)
    assert info.value.segment == segment and info.value.joint == 0


@pytest.mark.filterwarnings("error")
def test_times_too_far_apart_are_refused_without_a_warning():
    with pytest.raises(ValueError, match="differ by a finite amount"):
        CatmullRom([-1e308, 1e308], [0.0, 1.0])


@pytest.mark.parametrize("tension", [-0.5, -1e-300, np.nan, np.inf])
def test_tension_below_zero_or_not_finite_is_refused_as_in_the_file_format(tension):
    with pytest.raises(ValueError, match="`tension` must be finite and >= 0"):
        CatmullRom([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], tension=tension)
