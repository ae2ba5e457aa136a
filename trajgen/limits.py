"""Exact joint-limit checks on piecewise cubics, and retiming to meet them.

Pure mathematics: numpy only, no I/O, no clock. Every check is analytic per segment, so its cost
is O(segments x joints) whatever the trajectory's duration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from trajgen.spline import HermiteSpline, NonFiniteError, first_non_finite

__all__ = ["Extrema", "JointLimits", "RetimeError", "Violation", "check", "extrema", "retime"]

#: Relative slack for comparisons against limits, so a waypoint placed exactly on a limit passes
#: despite the rounding of the cubic's evaluation at its far end.
RELATIVE_SLACK = 1e-9

Kind = Literal["min", "max", "velocity", "acceleration"]


@dataclass(frozen=True)
class JointLimits:
    """Limits of one joint, each optional, in the units of the spline (e.g. deg, deg/s, deg/s^2).

    Parameters
    ----------
    min, max : float, optional
        Position range.
    velocity : float, optional
        Largest allowed ``|dq/dt|``, positive.
    acceleration : float, optional
        Largest allowed ``|d^2q/dt^2|``, positive.
    """

    min: float | None = None
    max: float | None = None
    velocity: float | None = None
    acceleration: float | None = None


@dataclass(frozen=True)
class Violation:
    """One limit broken by the continuous curve.

    ``value`` is the worst value reached in ``segment`` at ``time``, ``limit`` the bound it
    passes. For ``"velocity"`` and ``"acceleration"`` values are signed, limits magnitudes.
    """

    joint: int
    kind: Kind
    segment: int
    time: float
    value: float
    limit: float


@dataclass(frozen=True)
class Extrema:
    """Per-segment extremes of a piecewise cubic, arrays of shape ``(segments, J)``.

    ``*_time`` arrays hold the time (s) at which each extreme is reached; ``velocity`` and
    ``acceleration`` are the signed values of largest magnitude.
    """

    low: NDArray[np.float64]
    low_time: NDArray[np.float64]
    high: NDArray[np.float64]
    high_time: NDArray[np.float64]
    velocity: NDArray[np.float64]
    velocity_time: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    acceleration_time: NDArray[np.float64]

    @property
    def peak_velocity(self) -> NDArray[np.float64]:
        """Largest ``|dq/dt|`` per joint, shape ``(J,)``."""
        return np.abs(self.velocity).max(axis=0)

    @property
    def peak_acceleration(self) -> NDArray[np.float64]:
        """Largest ``|d^2q/dt^2|`` per joint, shape ``(J,)``."""
        return np.abs(self.acceleration).max(axis=0)


def _quadratic_roots(a, b, c):
    """Real roots of ``a x^2 + b x + c`` elementwise, NaN where absent (stable form)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        # Scaled by a power of two (exact) so that b^2 - 4ac cannot overflow: the roots of a
        # cubic with coefficients near 1e155 are still found, not lost to an infinite disc.
        _, exponent = np.frexp(np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(c)))
        a, b, c = (np.ldexp(x, -exponent) for x in (a, b, c))
        disc = b * b - 4.0 * a * c
        q = -0.5 * (b + np.copysign(np.sqrt(np.where(disc >= 0, disc, np.nan)), b))
        r1 = np.where(a != 0, q / a, np.where(b != 0, -c / b, np.nan))
        r2 = np.where(q != 0, c / q, np.nan)
    return r1, r2


def _value_at(c: NDArray[np.float64], dt: NDArray[np.float64]) -> NDArray[np.float64]:
    out = c[:, 3] * dt + c[:, 2]
    out = out * dt + c[:, 1]
    return out * dt + c[:, 0]


def _pick(values: list, points: list, score: NDArray) -> tuple[NDArray, NDArray]:
    """The value, and its point, with the highest ``score`` among candidate points."""
    idx = np.argmax(score, axis=0)[None]
    return (
        np.take_along_axis(np.stack(values), idx, 0)[0],
        np.take_along_axis(np.stack(points), idx, 0)[0],
    )


def extrema(spline: HermiteSpline) -> Extrema:
    """Exact extremes of position, velocity and acceleration on every segment.

    Notes
    -----
    With ``q(dt) = c_0 + c_1 dt + c_2 dt^2 + c_3 dt^3`` on ``0 <= dt <= h``:
    position extremes lie at the ends or at the roots of ``q' = c_1 + 2 c_2 dt + 3 c_3 dt^2``;
    velocity extremes at the ends or at the vertex ``dt = -c_2 / (3 c_3)``; the acceleration
    ``2 c_2 + 6 c_3 dt`` is linear, so its extremes are at the ends.

    Raises
    ------
    NonFiniteError
        A ``ValueError`` when an extreme (or a candidate for one) overflows.
    """
    c = spline.coefficients
    h = np.diff(spline.times)[:, None] * np.ones(c.shape[2])
    start = spline.times[:-1, None]
    zero = np.zeros_like(h)

    def inside(x: NDArray) -> NDArray:
        return np.clip(np.nan_to_num(x, nan=0.0), 0.0, h)

    def position_at(points: NDArray) -> NDArray:
        # At the knots the cubic equals the waypoint by construction; use it without rounding
        # (a stationary point clipped onto a knot would otherwise read 0 as -7e-15).
        return np.where(
            points == 0.0,
            c[:, 0],
            np.where(points == h, spline.positions[1:], _value_at(c, points)),
        )

    # Every value is checked finite below; an overflow on the way is refused there, silently.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r1, r2 = _quadratic_roots(3.0 * c[:, 3], 2.0 * c[:, 2], c[:, 1])
        q_points = [zero, h, inside(r1), inside(r2)]
        q_values = [c[:, 0], spline.positions[1:], position_at(q_points[2]),
                    position_at(q_points[3])]  # fmt: skip
        low, low_at = _pick(q_values, q_points, -np.stack(q_values))
        high, high_at = _pick(q_values, q_points, np.stack(q_values))

        vertex = inside(-c[:, 2] / (3.0 * c[:, 3]))
        v_points = [zero, h, vertex]
        v_values = [c[:, 1] + p * (2.0 * c[:, 2] + 3.0 * c[:, 3] * p) for p in v_points]
        velocity, v_at = _pick(v_values, v_points, np.abs(np.stack(v_values)))

        a_points = [zero, h]
        a_values = [2.0 * c[:, 2] + 6.0 * c[:, 3] * p for p in a_points]
        acceleration, a_at = _pick(a_values, a_points, np.abs(np.stack(a_values)))
    for what, values in (("position", np.stack([low, high])),
                         ("velocity", np.stack(v_values)),
                         ("acceleration", np.stack(a_values))):  # fmt: skip
        bad = first_non_finite(values)
        if bad is not None:
            i, j = bad
            t = spline.times
            raise NonFiniteError(
                i, j, f"the {what} of segment {i} (t={t[i]:g}..{t[i + 1]:g}), joint {j}, "
                f"overflows: it is not finite",
            )  # fmt: skip
    return Extrema(
        low,
        start + low_at,
        high,
        start + high_at,
        velocity,
        start + v_at,
        acceleration,
        start + a_at,
    )


def _check_limits(limits: Sequence[JointLimits], n_joints: int) -> None:
    """Refuse limits a comparison would silently pass: NaN, infinite, or not positive."""
    if len(limits) != n_joints:
        raise ValueError(f"`limits` must have one entry per joint ({n_joints})")
    for j, lim in enumerate(limits):
        for key in ("min", "max", "velocity", "acceleration"):
            value = getattr(lim, key)
            if value is None:
                continue
            if not math.isfinite(value):
                raise ValueError(f"`limits[{j}].{key}` must be finite, got {value}")
            if key in ("velocity", "acceleration") and value <= 0:
                raise ValueError(f"`limits[{j}].{key}` must be positive, got {value}")
        if lim.min is not None and lim.max is not None and lim.min > lim.max:
            raise ValueError(f"`limits[{j}].min` ({lim.min}) must not be above `max` ({lim.max})")


def _exceeds(value: NDArray, limit: float) -> NDArray:
    return value > limit + RELATIVE_SLACK * max(abs(limit), 1.0)


def check(spline: HermiteSpline, limits: Sequence[JointLimits]) -> list[Violation]:
    """Every segment on which the continuous curve breaks a joint's limits, earliest first.

    Parameters
    ----------
    spline : HermiteSpline
        The trajectory, in the same units as ``limits``.
    limits : sequence of JointLimits, one per joint

    Returns
    -------
    list of Violation
        Sorted by time; empty when every limit holds everywhere on ``[t_0, t_end]``.

    Raises
    ------
    ValueError
        For limits that are NaN, infinite or (velocity, acceleration) not positive, and
        (:class:`NonFiniteError`) when an extreme of the curve overflows.
    """
    _check_limits(limits, spline.n_joints)
    ex = extrema(spline)
    found: list[Violation] = []
    for j, lim in enumerate(limits):
        # (kind, limit, worst values, their times, how far past the limit each value is)
        rules = (
            ("min", lim.min, ex.low[:, j], ex.low_time[:, j], -ex.low[:, j], -1.0),
            ("max", lim.max, ex.high[:, j], ex.high_time[:, j], ex.high[:, j], 1.0),
            ("velocity", lim.velocity, ex.velocity[:, j], ex.velocity_time[:, j],
             np.abs(ex.velocity[:, j]), 1.0),
            ("acceleration", lim.acceleration, ex.acceleration[:, j], ex.acceleration_time[:, j],
             np.abs(ex.acceleration[:, j]), 1.0),
        )  # fmt: skip
        for kind, limit, values, times, reach, sign in rules:
            if limit is None:
                continue
            for seg in np.nonzero(_exceeds(reach, sign * limit))[0]:
                found.append(
                    Violation(j, kind, int(seg), float(times[seg]), float(values[seg]), limit)
                )
    found.sort(key=lambda v: (v.time, v.joint))
    return found


class RetimeError(ValueError):
    """The velocity and acceleration limits cannot be met by stretching time."""


def _stretch_needed(spline: HermiteSpline, limits: Sequence[JointLimits]) -> NDArray:
    """Per segment, the factor by which its duration must grow: ``max(v/v_max, sqrt(a/a_max))``."""
    ex = extrema(spline)
    need = np.ones(len(spline.times) - 1)
    with np.errstate(over="ignore"):  # an infinite need is refused by the caller
        for j, lim in enumerate(limits):
            if lim.velocity is not None:
                need = np.maximum(need, np.abs(ex.velocity[:, j]) / lim.velocity)
            if lim.acceleration is not None:
                ratio = np.abs(ex.acceleration[:, j]) / lim.acceleration
                need = np.maximum(need, np.sqrt(ratio))
    return need


def retime(
    times: NDArray[np.float64],
    build: Callable[[NDArray[np.float64]], HermiteSpline],
    limits: Sequence[JointLimits],
    max_rounds: int = 200,
) -> NDArray[np.float64]:
    """Stretch segment durations just enough that velocity and acceleration limits hold.

    Parameters
    ----------
    times : ndarray, shape (N,)
        Original waypoint times.
    build : callable
        ``build(times)`` returns the spline through the same waypoints at new times (the
        tangents depend on the spacing, so they are recomputed each round).
    limits : sequence of JointLimits
    max_rounds : int
        Bound on the refinement rounds.

    Returns
    -------
    ndarray, shape (N,)
        New times, starting at ``times[0]``; unchanged where no segment breaks a limit.

    Notes
    -----
    Scaling a segment's duration by ``f`` scales the velocity it needs by ``1/f`` and the
    acceleration by ``1/f^2``; because Catmull-Rom tangents depend on the neighbours' spacing,
    each round stretches every offending segment by its own factor and the curve is rebuilt
    until no segment needs more. Position limits are not affected by time and are not fixed.

    Raises
    ------
    RetimeError
        When a pinned velocity is itself above the limit, the rounds run out, or the stretch
        the limits need overflows (limits absurdly small for the motion).
    ValueError
        For limits that are NaN, infinite or not positive.
    """
    t = np.asarray(times, dtype=np.float64)
    for _ in range(max_rounds):
        spline = build(t)
        _check_limits(limits, spline.n_joints)
        need = _stretch_needed(spline, limits)
        if np.all(need <= 1.0 + RELATIVE_SLACK):
            return t
        with np.errstate(over="ignore", invalid="ignore"):
            h = np.diff(t) * np.where(need > 1.0, need * (1.0 + 1e-6), 1.0)
            stretched = t[0] + np.concatenate([[0.0], np.cumsum(h)])
        if not (np.all(np.isfinite(stretched)) and np.all(np.diff(stretched) > 0)):
            worst = int(np.argmax(need))
            factor = f"{need[worst]:.3g} times" if np.isfinite(need[worst]) else "infinitely"
            raise RetimeError(
                f"retiming overflows: the limits need segment {worst} {factor} longer; the "
                f"velocity or acceleration limits are too small for this motion"
            )
        t = stretched
    raise RetimeError("retiming did not converge; a pinned velocity may exceed its limit")
