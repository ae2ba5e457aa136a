"""Cubic Hermite and Catmull-Rom splines in real time, evaluated analytically.

Pure mathematics: numpy only, no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trajgen import sampling

__all__ = [
    "HERMITE_BASIS",
    "TANGENT_RULES",
    "CatmullRom",
    "HermiteSpline",
    "MonotoneCatmullRom",
    "NonFiniteError",
    "Tangents",
    "hermite_constraints",
    "in_monotone_region",
    "monotone_velocities",
    "waypoint_spline",
]

#: The tangent rules a waypoint file may name (``tangents:``), the first the default.
TANGENT_RULES = ("catmull-rom", "monotone")
Tangents = Literal["catmull-rom", "monotone"]


class NonFiniteError(ValueError):
    """A number of the curve overflowed: a coefficient or an extreme is not finite.

    Waypoints too close together for the change in position between them, a pinned velocity
    or a tension too large, or times too far apart make the cubic of a segment overflow.

    Attributes
    ----------
    segment : int
        The first offending segment ``[t_i, t_{i+1}]``, ``i = segment``.
    joint : int
        The first offending joint in it.
    """

    def __init__(self, segment: int, joint: int, message: str) -> None:
        super().__init__(message)
        self.segment, self.joint = segment, joint


def first_non_finite(values: NDArray[np.float64]) -> tuple[int, int] | None:
    """``(segment, joint)`` of the first non-finite entry of a ``(..., segments, J)`` array."""
    bad = ~np.isfinite(values).reshape(-1, *values.shape[-2:]).all(axis=0)
    if not bad.any():
        return None
    segment, joint = np.argwhere(bad)[0]
    return int(segment), int(joint)


def hermite_constraints() -> NDArray[np.float64]:
    """Return the constraint matrix M of one cubic segment on the unit parameter.

    Rows are the constraints ``x(0), x(1), x'(0), x'(1)`` written in the monomial basis
    ``[1, s, s^2, s^3]`` (seed section 14.2, eq. 18), so ``M @ a`` gives the four constrained
    values of the cubic with coefficients ``a``.

    Returns
    -------
    ndarray, shape (4, 4)
    """
    s0 = np.array([1.0, 0.0, 0.0, 0.0])
    s1 = np.array([1.0, 1.0, 1.0, 1.0])
    d0 = np.array([0.0, 1.0, 0.0, 0.0])
    d1 = np.array([0.0, 1.0, 2.0, 3.0])
    return np.stack([s0, s1, d0, d1])


#: ``M^{-1}``: maps ``[x_j, x_{j+1}, x'_j, x'_{j+1}]`` to monomial coefficients (seed eq. 19).
HERMITE_BASIS: NDArray[np.float64] = np.linalg.solve(hermite_constraints(), np.eye(4))


def _prepare(
    times: ArrayLike, positions: ArrayLike, velocities: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """Validate and normalise spline inputs to ``(N,)``, ``(N, J)`` and ``(N, J)`` arrays."""
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"`times` must be 1-D, got shape {t.shape}")
    if t.size < 2:
        raise ValueError(f"`times` must hold at least 2 waypoints, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError("`times` must be finite")
    with np.errstate(over="ignore"):
        h = np.diff(t)
    if np.any(h <= 0):
        raise ValueError("`times` must be strictly increasing")
    if not np.all(np.isfinite(h)):
        raise ValueError("consecutive `times` must differ by a finite amount")
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[0] != t.size or p.shape[1] == 0:
        raise ValueError(f"`positions` must have shape ({t.size}, J), J >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("`positions` must be finite")
    if velocities is None:
        return t, p, None
    v = np.asarray(velocities, dtype=np.float64)
    if v.ndim == 1 and p.shape[1] == 1:
        v = v[:, None]
    if v.shape != p.shape:
        raise ValueError(f"`velocities` must have shape {p.shape}, got {v.shape}")
    if np.any(np.isinf(v)):
        raise ValueError("`velocities` must be finite or NaN")
    return t, p, v


class HermiteSpline:
    """Piecewise-cubic Hermite interpolant, C1 smooth in real time.

    Each segment ``[t_i, t_{i+1}]`` of duration ``h_i`` is the cubic that takes the values
    ``p_i, p_{i+1}`` and the velocities ``v_i, v_{i+1}`` at its ends.

    Parameters
    ----------
    times : array_like, shape (N,)
        Knot times in seconds, strictly increasing, ``N >= 2``.
    positions : array_like, shape (N, J) or (N,)
        Values at the knots; a 1-D array is one joint.
    velocities : array_like, shape (N, J) or (N,)
        Time derivatives at the knots, finite.

    Raises
    ------
    ValueError
        For inputs of the wrong shape, times that are not finite and strictly increasing, or
        values that are not finite; :class:`NonFiniteError` when a segment's coefficients
        overflow (knots too close for the change between them, or too far apart).

    Notes
    -----
    With ``s = (t - t_i) / h_i`` the segment is (seed eq. 19)

    .. math:: x(s) = [1, s, s^2, s^3] M^{-1} [p_i, p_{i+1}, h_i v_i, h_i v_{i+1}]^T

    where ``M`` is the constraint matrix of eq. 18. The tangents are scaled by the segment's own
    duration, so ``dx/dt`` equals ``v_i`` on both sides of every knot whatever the spacing. The
    coefficients are stored in powers of ``t - t_i``: ``c_k = a_k / h_i^k``.

    Examples
    --------
    >>> s = HermiteSpline([0.0, 2.0], [0.0, 1.0], [0.0, 0.0])
    >>> float(s(1.0)[0, 0]), float(s(1.0, nu=1)[0, 0])
    (0.5, 0.75)
    """

    def __init__(self, times: ArrayLike, positions: ArrayLike, velocities: ArrayLike) -> None:
        t, p, v = _prepare(times, positions, velocities)
        if v is None or np.any(np.isnan(v)):
            raise ValueError("`velocities` must be given and finite")
        self._set_knots(t, p, v)

    def _set_knots(
        self, t: NDArray[np.float64], p: NDArray[np.float64], v: NDArray[np.float64]
    ) -> None:
        h = np.diff(t)
        segments, joints = len(h), p.shape[1]
        # Overflow is looked for once, below, and refused: no warning reaches the caller.
        with np.errstate(over="ignore", invalid="ignore"):
            # One value per coefficient, so the products below are flat loops, not broadcasts.
            h_rows = np.repeat(h, joints).reshape(segments, joints)
            ends = np.empty((4, segments, joints))  # [p_i, p_{i+1}, h v_i, h v_{i+1}]
            ends[0], ends[1] = p[:-1], p[1:]
            np.multiply(h_rows, v[:-1], out=ends[2])
            np.multiply(h_rows, v[1:], out=ends[3])
            unit = (HERMITE_BASIS @ ends.reshape(4, -1)).reshape(4, segments, joints)
            inverse = np.divide(1.0, h_rows, out=h_rows)  # s = (t - t_i) / h: c_k = a_k / h^k
            unit[1] *= inverse
            unit[2] *= inverse * inverse
            unit[3] *= inverse * inverse * inverse
        bad = first_non_finite(unit)
        if bad is not None:
            i, j = bad
            raise NonFiniteError(
                i,
                j,
                f"the cubic of segment {i} (t={t[i]:g}..{t[i + 1]:g}), joint {j}, overflows: "
                f"its coefficients are not finite (knots too close for the change between "
                f"them, a velocity too large, or knots too far apart)",
            )
        self.times = t
        self.positions = p
        self.velocities = v
        # (N-1, 4, J), a view of one contiguous array per power, which sampling gathers from.
        self.coefficients = unit.transpose(1, 0, 2)

    @property
    def duration(self) -> float:
        """Time from the first knot to the last, in seconds."""
        return float(self.times[-1] - self.times[0])

    @property
    def n_joints(self) -> int:
        """Number of joints ``J``."""
        return int(self.positions.shape[1])

    def __call__(self, t: ArrayLike, nu: int = 0, extrapolate: bool = False) -> NDArray:
        """Evaluate the ``nu``-th time derivative at ``t``.

        Parameters
        ----------
        t : array_like, shape (M,) or scalar
            Times in seconds.
        nu : int
            0 for position, 1 for velocity, 2 for acceleration, 3 for jerk.
        extrapolate : bool
            If False (default), outside ``[t_0, t_end]`` the position holds the end value and
            every derivative is 0. If True, the end segments' cubics continue.

        Returns
        -------
        ndarray, shape (M, J)
        """
        if nu < 0:
            raise ValueError(f"`nu` must be >= 0, got {nu}")
        tq = np.atleast_1d(np.asarray(t, dtype=np.float64))
        idx = np.clip(np.searchsorted(self.times, tq, side="right") - 1, 0, len(self.times) - 2)
        dt = (tq - self.times[idx])[:, None]
        c = sampling.derivative_coefficients(self.coefficients, nu)[idx]
        out = np.zeros((tq.size, self.n_joints))
        for k in range(c.shape[1] - 1, -1, -1):
            out *= dt
            out += c[:, k]
        if nu == 0:
            out[tq == self.times[-1]] = self.positions[-1]  # exact at the last knot too
        if not extrapolate:
            before, after = tq < self.times[0], tq > self.times[-1]
            if nu == 0:
                out[before] = self.positions[0]
                out[after] = self.positions[-1]
            else:
                out[before | after] = 0.0
        return out

    def sample(self, rate_hz: float, derivatives: bool = False) -> tuple[NDArray[np.float64], ...]:
        """Sample on the fixed-rate grid ``t_k = t_0 + k / rate_hz``, ``k = 0..K``.

        ``K = ceil((t_end - t_0) * rate_hz - 1e-9)`` (the slack at most 1e-9 s below 1 Hz), so
        the last sample is at or just past the final knot; samples past it hold the last
        position with zero velocity. See :func:`trajgen.sampling.sample_count` for the grids
        refused.

        Parameters
        ----------
        rate_hz : float
            Sampling rate in Hz, positive.
        derivatives : bool
            Also return velocities and accelerations.

        Returns
        -------
        t : ndarray, shape (K+1,)
        q : ndarray, shape (K+1, J)
        dq, ddq : ndarray, shape (K+1, J)
            Only with ``derivatives=True``.
        """
        n = sampling.sample_count(self.times[0], self.times[-1], rate_hz)
        return sampling.evaluate_grid(self, rate_hz, 0, n, derivatives)

    def iter_samples(
        self, rate_hz: float, chunk: int = 4096, derivatives: bool = False
    ) -> Iterator[tuple[NDArray[np.float64], ...]]:
        """Yield the grid of :meth:`sample` in consecutive chunks of at most ``chunk`` samples.

        Memory stays bounded by the chunk size whatever the trajectory's duration. The
        concatenated chunks hold the grid times of :meth:`sample` exactly, and its values to
        rounding (the chunks cut their evaluation blocks elsewhere).
        """
        if chunk < 1:
            raise ValueError(f"`chunk` must be >= 1, got {chunk}")
        n = sampling.sample_count(self.times[0], self.times[-1], rate_hz)
        for k0 in range(0, n, chunk):
            yield sampling.evaluate_grid(self, rate_hz, k0, min(n, k0 + chunk), derivatives)


def catmull_rom_velocities(
    t: NDArray[np.float64],
    p: NDArray[np.float64],
    tension: float,
    endpoints: Literal["neighbor", "rest"],
) -> NDArray[np.float64]:
    """Catmull-Rom velocities at the knots.

    Interior knots: ``v_j = 2 kappa (p_{j+1} - p_{j-1}) / (t_{j+1} - t_{j-1})``.
    Ends (seed eq. 21-22 in time units): ``v_0 = kappa (p_1 - p_0) / (t_1 - t_0)`` and
    ``v_{N-1} = kappa (p_{N-1} - p_{N-2}) / (t_{N-1} - t_{N-2})``, or 0 with ``"rest"``.
    """
    v = np.empty_like(p)
    # A velocity that overflows makes its segments' coefficients non-finite, which the spline
    # refuses; no warning here.
    with np.errstate(over="ignore", invalid="ignore"):
        v[1:-1] = 2.0 * tension * (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
        if endpoints == "rest":
            v[0] = v[-1] = 0.0
        else:
            v[0] = tension * (p[1] - p[0]) / (t[1] - t[0])
            v[-1] = tension * (p[-1] - p[-2]) / (t[-1] - t[-2])
    return v


class CatmullRom(HermiteSpline):
    """Catmull-Rom spline through joint waypoints, C1 smooth in real time.

    A :class:`HermiteSpline` whose knot velocities come from neighbouring waypoints.

    Parameters
    ----------
    times : array_like, shape (N,)
        Waypoint times in seconds, strictly increasing, ``N >= 2``.
    positions : array_like, shape (N, J) or (N,)
        Joint positions at the waypoints.
    tension : float
        kappa of seed section 14.2, finite and ``>= 0``; 0.5 is the classic Catmull-Rom spline.
    endpoints : {"neighbor", "rest"}
        ``"neighbor"``: end velocities point at the only neighbour (seed eq. 21-22);
        ``"rest"``: the trajectory starts and ends at rest.
    velocities : array_like, shape (N, J), optional
        Pinned velocities; NaN entries use the Catmull-Rom rule. Pinning a velocity is the
        derivative constraint of seed eq. 11-13.

    Notes
    -----
    Interior velocity ``v_j = 2 kappa (p_{j+1} - p_{j-1}) / (t_{j+1} - t_{j-1})``. With uniform
    spacing ``h``, ``h v_j = kappa (p_{j+1} - p_{j-1})`` and every segment is exactly seed
    eq. 20; with non-uniform spacing the velocity stays continuous in real time, which the
    seed's per-segment unit parameter would not give.

    References
    ----------
    E. Catmull and R. Rom, "A class of local interpolating splines", 1974.

    Examples
    --------
    >>> s = CatmullRom([0.0, 1.0, 3.0], [[0.0], [1.0], [0.0]])
    >>> float(s(1.0)[0, 0]), float(s(1.0, nu=1)[0, 0])
    (1.0, 0.0)
    """

    def __init__(
        self,
        times: ArrayLike,
        positions: ArrayLike,
        *,
        tension: float = 0.5,
        endpoints: Literal["neighbor", "rest"] = "neighbor",
        velocities: ArrayLike | None = None,
    ) -> None:
        t, p, pinned = _prepare(times, positions, velocities)
        if not (np.isfinite(tension) and tension >= 0):
            raise ValueError(f"`tension` must be finite and >= 0, got {tension}")
        if endpoints not in ("neighbor", "rest"):
            raise ValueError(f"`endpoints` must be 'neighbor' or 'rest', got {endpoints!r}")
        self.tension = float(tension)
        self.endpoints = endpoints
        self._set_knots(t, p, self._knot_velocities(t, p, pinned))

    def _knot_velocities(
        self, t: NDArray[np.float64], p: NDArray[np.float64], pinned: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """The tangent rule: Catmull-Rom velocities, pinned ones in their place."""
        v = catmull_rom_velocities(t, p, self.tension, self.endpoints)
        return v if pinned is None else np.where(np.isnan(pinned), v, pinned)


def in_monotone_region(alpha: ArrayLike, beta: ArrayLike) -> NDArray[np.bool_]:
    """Whether a cubic Hermite segment with these tangent ratios is monotone.

    Parameters
    ----------
    alpha, beta : array_like
        ``alpha = v_i / delta_i`` and ``beta = v_{i+1} / delta_i``: the end velocities of a
        segment over its secant slope ``delta_i = (p_{i+1} - p_i) / h_i`` (``delta_i != 0``).

    Returns
    -------
    ndarray of bool
        True where the segment is monotone between its two waypoints, so it cannot pass
        either of their values.

    Notes
    -----
    Fritsch and Carlson's region M (1980, Lemma 2): ``alpha, beta >= 0`` and one of
    ``alpha + beta - 2 <= 0``, ``2 alpha + beta - 3 <= 0``, ``alpha + 2 beta - 3 <= 0``, or
    ``phi(alpha, beta) = alpha - (2 alpha + beta - 3)^2 / (3 (alpha + beta - 2)) >= 0``. It is
    exact: outside it the segment's velocity changes sign between the waypoints. The disc
    ``alpha^2 + beta^2 <= 9`` lies inside it.

    Examples
    --------
    >>> in_monotone_region([1.0, 3.0, 4.0], [1.0, 0.0, 0.0]).tolist()
    [True, True, False]
    """
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        s = a + b - 2.0
        left, right = 2.0 * a + b - 3.0, a + 2.0 * b - 3.0
        phi = a - left * left / (3.0 * s)
        return (a >= 0) & (b >= 0) & ((s <= 0) | (left <= 0) | (right <= 0) | (phi >= 0))


def monotone_velocities(
    t: NDArray[np.float64],
    p: NDArray[np.float64],
    tension: float,
    endpoints: Literal["neighbor", "rest"],
    pinned: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Catmull-Rom velocities limited so that no segment overshoots its waypoints.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Knot times, strictly increasing.
    p : ndarray, shape (N, J)
        Knot values.
    tension : float
        kappa of the Catmull-Rom rule the tangents start from.
    endpoints : {"neighbor", "rest"}
        As for :func:`catmull_rom_velocities`.
    pinned : ndarray, shape (N, J), optional
        Velocities the caller fixes (NaN elsewhere); they are kept as given, and only the free
        tangents are limited around them.

    Returns
    -------
    ndarray, shape (N, J)

    Notes
    -----
    Fritsch and Carlson's algorithm (1980) applied to the Catmull-Rom tangents, in real time
    with non-uniform spacing. With the secant slopes ``delta_i = (p_{i+1} - p_i) / h_i``:

    1. a free tangent is 0 at a local extremum (``delta_{i-1} delta_i <= 0``) and at either end
       of a flat segment (``delta_i = 0``);
    2. on a segment whose ratios ``alpha = v_i / delta_i``, ``beta = v_{i+1} / delta_i`` lie
       outside the monotonicity region M (:func:`in_monotone_region`), the free tangents are
       scaled onto the disc ``alpha^2 + beta^2 = 9`` inside M (a few roundings inside it):
       both by ``tau = 3 / sqrt(alpha^2 + beta^2)``, or the free one alone to
       ``sqrt(9 - r^2)`` beside a pinned ratio ``r`` (0 if ``|r| >= 3``);
    3. a knot shared by two segments takes the smaller of their scalings, and step 2 repeats
       until every segment is in M. Scaling only shrinks tangents, and the disc is closed
       under shrinking, so a segment once scaled stays monotone: at most ``N - 1`` rounds, in
       practice one or two.

    Where the Catmull-Rom tangents already satisfy these conditions (the Catmull-Rom curve is
    monotone on every segment), the result is the Catmull-Rom tangents bit for bit. A pinned
    velocity of the wrong sign or too large can still make its segments overshoot. The
    velocity stays continuous at every knot (each knot has one tangent): the curve is C1.

    References
    ----------
    F. N. Fritsch and R. E. Carlson, "Monotone Piecewise Cubic Interpolation",
    SIAM J. Numer. Anal. 17(2), 238-246, 1980.
    """
    v = catmull_rom_velocities(t, p, tension, endpoints)
    free = np.ones(p.shape, dtype=bool) if pinned is None else np.isnan(pinned)
    if pinned is not None:
        v = np.where(free, v, pinned)
    # Overflowing slopes or ratios end as non-finite tangents, which the spline refuses.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        delta = np.diff(p, axis=0) / np.diff(t)[:, None]
        sign = np.sign(delta)
        extreme = np.empty(p.shape, dtype=bool)
        extreme[1:-1] = sign[:-1] * sign[1:] <= 0
        extreme[0], extreme[-1] = sign[0] == 0, sign[-1] == 0
        v = np.where(free & extreme, 0.0, v)
        sloped = delta != 0
        safe = np.where(sloped, delta, 1.0)
        for _ in range(len(t)):
            alpha, beta = v[:-1] / safe, v[1:] / safe
            outside = sloped & ~in_monotone_region(alpha, beta)
            if not outside.any():
                break
            start, end = _limits_to_disc(alpha, beta, free[:-1], free[1:], outside)
            scale = np.ones(p.shape)
            scale[:-1] = start
            np.minimum(scale[1:], end, out=scale[1:])
            limited = v * scale
            if np.array_equal(limited, v):
                break
            v = limited
    return v


#: The disc's radius, a few roundings inside 3: a ratio scaled onto it is never read back as
#: 3 + 1 ulp, which would sit outside M near the axes, where the disc touches M's border.
_RADIUS = 3.0 * (1.0 - 8.0 * np.finfo(np.float64).eps)


def _limits_to_disc(alpha, beta, free_start, free_end, outside):
    """Per segment, the factors that bring its free tangents onto the disc of radius 3."""
    both = free_start & free_end
    tau = _RADIUS / np.hypot(alpha, beta)

    def beside(pinned_ratio, own):
        room = np.sqrt(np.maximum(_RADIUS * _RADIUS - pinned_ratio * pinned_ratio, 0.0))
        return np.where(own != 0, room / np.abs(own), 1.0)

    start = np.where(both, tau, np.where(free_start, beside(beta, alpha), 1.0))
    end = np.where(both, tau, np.where(free_end, beside(alpha, beta), 1.0))
    return (
        np.where(outside, np.minimum(start, 1.0), 1.0),
        np.where(outside, np.minimum(end, 1.0), 1.0),
    )


class MonotoneCatmullRom(CatmullRom):
    """Catmull-Rom spline whose tangents are limited so that it never overshoots, C1 smooth.

    Between two waypoints the curve stays between their values: a repeated pose is held
    without swinging past it, and a joint never passes the extremes it is given. Parameters
    as :class:`CatmullRom`; the tangents are :func:`monotone_velocities` (Fritsch-Carlson
    limiting of the Catmull-Rom ones), identical to Catmull-Rom's wherever that curve is
    already monotone between its waypoints.

    References
    ----------
    F. N. Fritsch and R. E. Carlson, "Monotone Piecewise Cubic Interpolation",
    SIAM J. Numer. Anal. 17(2), 238-246, 1980.

    Examples
    --------
    >>> t, q = [0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 1.0, 0.0]
    >>> bool(CatmullRom(t, q)(1.5)[0, 0] > 1.0), float(MonotoneCatmullRom(t, q)(1.5)[0, 0])
    (True, 1.0)
    """

    def _knot_velocities(
        self, t: NDArray[np.float64], p: NDArray[np.float64], pinned: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        return monotone_velocities(t, p, self.tension, self.endpoints, pinned)


def waypoint_spline(
    times: ArrayLike,
    positions: ArrayLike,
    *,
    tension: float = 0.5,
    endpoints: Literal["neighbor", "rest"] = "neighbor",
    tangents: Tangents = "catmull-rom",
    velocities: ArrayLike | None = None,
) -> CatmullRom:
    """The spline a waypoint file describes: :class:`CatmullRom` or :class:`MonotoneCatmullRom`.

    Parameters as :class:`CatmullRom`, and ``tangents``, one of :data:`TANGENT_RULES`.
    """
    if tangents == "catmull-rom":
        kind: type[CatmullRom] = CatmullRom
    elif tangents == "monotone":
        kind = MonotoneCatmullRom
    else:
        raise ValueError(f"`tangents` must be one of {', '.join(TANGENT_RULES)}, got {tangents!r}")
    return kind(times, positions, tension=tension, endpoints=endpoints, velocities=velocities)
