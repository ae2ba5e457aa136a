"""The moves trajgen adds around a planned trajectory: the approach to waypoint 0 and the stop.

Pure mathematics: numpy only, no I/O, no clock. Positions in the plan's units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.limits import JointLimits
from trajgen.spline import HermiteSpline

__all__ = [
    "DEFAULT_APPROACH_ACCELERATION",
    "DEFAULT_APPROACH_VELOCITY",
    "DEFAULT_STOP_ACCELERATION",
    "DEFAULT_VELOCITY_BOUND",
    "RampError",
    "StopProfile",
    "approach",
    "join",
    "run_in",
    "run_out",
]

#: Approach speed where a joint has no velocity limit: 0.5 rad/s (about 29 deg/s).
DEFAULT_APPROACH_VELOCITY = 0.5
#: Approach acceleration where a joint has no acceleration limit: 1 rad/s^2 (about 57 deg/s^2).
DEFAULT_APPROACH_ACCELERATION = 1.0
#: Deceleration of a stop where a joint has no acceleration limit: 2 pi rad/s^2 (360 deg/s^2).
DEFAULT_STOP_ACCELERATION = 2.0 * np.pi
#: Velocity bound where a joint has no velocity limit and its servo states no top speed:
#: 2 pi rad/s (360 deg/s), about the no-load speed of the common Dynamixel models.
DEFAULT_VELOCITY_BOUND = 2.0 * np.pi


#: Shortest ramp between rest and a moving end (s); a slower ramp accelerates less.
MIN_RAMP = 1e-3


class RampError(ValueError):
    """No ramp between rest and a trajectory's moving end stays inside a joint's range.

    Attributes
    ----------
    joint : int
        Index of the joint.
    position : float
        Where the ramp would have to reach, outside the joint's ``min``/``max``.
    """

    def __init__(self, joint: int, position: float) -> None:
        super().__init__(f"joint {joint} would have to reach {position:.6g}")
        self.joint, self.position = joint, position


def _per_joint(limits: Sequence[JointLimits], field: str, default: float) -> NDArray[np.float64]:
    return np.array([getattr(lim, field) or default for lim in limits], dtype=np.float64)


def approach(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    limits: Sequence[JointLimits],
    radians_per_unit: float = 1.0,
) -> HermiteSpline:
    """Rest-to-rest move from ``start`` to ``goal`` within every joint's limits.

    Each joint follows the cubic ``q = start + d (3 s^2 - 2 s^3)``, ``s = t / T``, whose peak
    speed is ``1.5 |d| / T`` (at ``s = 1/2``) and peak acceleration ``6 |d| / T^2`` (at the ends),
    so ``T = max_j max(1.5 |d_j| / v_j, sqrt(6 |d_j| / a_j))``: all joints arrive together. Where
    a joint has no limit, :data:`DEFAULT_APPROACH_VELOCITY` and
    :data:`DEFAULT_APPROACH_ACCELERATION` (rad units, converted with ``radians_per_unit``) apply.

    Returns
    -------
    HermiteSpline
        On ``[0, T]`` with zero velocity at both ends.
    """
    start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    distance = np.abs(goal - start)
    vmax = _per_joint(limits, "velocity", DEFAULT_APPROACH_VELOCITY / radians_per_unit)
    amax = _per_joint(limits, "acceleration", DEFAULT_APPROACH_ACCELERATION / radians_per_unit)
    duration = float(np.max(np.maximum(1.5 * distance / vmax, np.sqrt(6.0 * distance / amax))))
    duration = max(duration, 1e-3)
    rest = np.zeros((2, start.size))
    return HermiteSpline([0.0, duration], np.stack([start, goal]), rest)


def _ramp(
    end: NDArray[np.float64],
    velocity: NDArray[np.float64],
    limits: Sequence[JointLimits],
    radians_per_unit: float,
) -> tuple[float, NDArray[np.float64]]:
    """The constant-acceleration ramp between rest and ``(end, velocity)``: its duration
    ``tau = max_j |v_j| / a_j`` (at least a millisecond, so that its knots stay apart) and the
    distance it covers, ``velocity * tau / 2``."""
    a = _per_joint(limits, "acceleration", DEFAULT_STOP_ACCELERATION / radians_per_unit)
    tau = float(np.max(np.abs(velocity) / a, initial=0.0))
    if tau > 0.0:
        tau = max(tau, MIN_RAMP)
    return tau, velocity * (tau / 2.0)


def _inside(point: NDArray[np.float64], limits: Sequence[JointLimits]) -> None:
    for j, lim in enumerate(limits):
        if (lim.min is not None and point[j] < lim.min) or (
            lim.max is not None and point[j] > lim.max
        ):
            raise RampError(j, float(point[j]))


def run_in(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    velocity: NDArray[np.float64],
    limits: Sequence[JointLimits],
    rate_hz: float,
    radians_per_unit: float = 1.0,
) -> HermiteSpline:
    """From rest at ``start`` to ``goal`` moving at ``velocity``, ending on a grid tick.

    A trajectory that starts moving (``endpoints: neighbor``, or a pinned ``v`` at waypoint 0)
    is entered at speed: the run-in is a rest-to-rest :func:`approach` to the point
    ``r = goal - velocity * tau / 2``, a rest there, then a constant-acceleration ramp
    ``q = r + (velocity / tau) t^2 / 2`` for ``tau = max_j |v_j| / a_j`` (``a_j`` the joint's
    acceleration limit, else :data:`DEFAULT_STOP_ACCELERATION`), which arrives at ``goal`` with
    ``velocity``. The cubic Hermite segment between ``(r, 0)`` and ``(goal, velocity)`` over
    ``tau`` is that parabola exactly. The rest lasts what it takes for the whole to span a whole
    number of periods ``n / rate_hz``, so the trajectory's first sample falls on the next tick;
    the curve is C1 across every join. With zero ``velocity`` it is the approach alone,
    stretched to a whole number of periods.

    Returns
    -------
    HermiteSpline
        On ``[0, n / rate_hz]``; its velocity is 0 at 0 and ``velocity`` at the end.

    Raises
    ------
    RampError
        If ``r`` lies outside a joint's ``min``/``max``: from rest, no motion reaches ``goal``
        moving that way without leaving the range.
    """
    start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    v = np.asarray(velocity, dtype=np.float64)
    tau, back = _ramp(goal, v, limits, radians_per_unit)
    ramp_from = goal - back
    _inside(ramp_from, limits)
    rest = np.zeros_like(start)
    head = float(approach(start, ramp_from, limits, radians_per_unit).times[-1])
    total = max(1, int(np.ceil((head + tau) * rate_hz - 1e-9))) / rate_hz
    if tau == 0.0:
        return HermiteSpline([0.0, total], np.stack([start, goal]), np.stack([rest, rest]))
    knots = [(0.0, start, rest), (head, ramp_from, rest)]
    if total - tau - head > 1e-12 * total:
        knots.append((total - tau, ramp_from, rest))
    knots.append((total, goal, v))
    times, positions, velocities = zip(*knots, strict=True)
    return HermiteSpline(list(times), np.stack(positions), np.stack(velocities))


def run_out(
    end: NDArray[np.float64],
    velocity: NDArray[np.float64],
    limits: Sequence[JointLimits],
    radians_per_unit: float = 1.0,
) -> HermiteSpline:
    """From ``end`` moving at ``velocity`` to rest at ``end`` again.

    The mirror of :func:`run_in`: a constant deceleration over ``tau = max_j |v_j| / a_j`` to
    rest at ``end + velocity * tau / 2``, then a rest-to-rest :func:`approach` back to ``end``,
    so a trajectory that ends moving still comes to rest on its last waypoint, C1 throughout.

    Returns
    -------
    HermiteSpline
        On ``[0, D]``, starting at ``(end, velocity)``, ending at rest at ``end``.

    Raises
    ------
    RampError
        If the turning point lies outside a joint's ``min``/``max``.
    """
    end, v = np.asarray(end, dtype=np.float64), np.asarray(velocity, dtype=np.float64)
    tau, ahead = _ramp(end, v, limits, radians_per_unit)
    turn = end + ahead
    _inside(turn, limits)
    rest = np.zeros_like(end)
    if tau == 0.0:  # already at rest: hold one millisecond
        return HermiteSpline([0.0, 1e-3], np.stack([end, end]), np.stack([rest, rest]))
    back = float(approach(turn, end, limits, radians_per_unit).times[-1])
    return HermiteSpline(
        [0.0, tau, tau + back], np.stack([end, turn, end]), np.stack([v, rest, rest])
    )


def join(head: HermiteSpline, tail: HermiteSpline) -> HermiteSpline:
    """``tail`` appended after ``head``, time-shifted to begin at ``head``'s last knot.

    ``tail`` must start at ``head``'s last position and velocity, so the result is C1.
    """
    t = np.concatenate([head.times, tail.times[1:] - tail.times[0] + head.times[-1]])
    q = np.concatenate([head.positions, tail.positions[1:]])
    v = np.concatenate([head.velocities, tail.velocities[1:]])
    return HermiteSpline(t, q, v)


@dataclass(frozen=True)
class StopProfile:
    """Constant deceleration of every joint from ``(position, velocity)`` to rest.

    ``q_j(t) = q_j + v_j t - sign(v_j) a_j t^2 / 2`` until ``t_j = |v_j| / a_j``, then held. The
    deceleration ``a_j`` is the joint's acceleration limit (or :data:`DEFAULT_STOP_ACCELERATION`),
    raised where needed so that the joint comes to rest before its position limit:
    ``a_j >= v_j^2 / (2 * room_j)``.
    """

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    deceleration: NDArray[np.float64]

    @classmethod
    def plan(
        cls,
        position: NDArray[np.float64],
        velocity: NDArray[np.float64],
        limits: Sequence[JointLimits],
        radians_per_unit: float = 1.0,
    ) -> StopProfile:
        q, v = np.asarray(position, dtype=np.float64), np.asarray(velocity, dtype=np.float64)
        a = _per_joint(limits, "acceleration", DEFAULT_STOP_ACCELERATION / radians_per_unit)
        high = np.array([np.inf if lim.max is None else lim.max for lim in limits])
        low = np.array([-np.inf if lim.min is None else lim.min for lim in limits])
        room = np.where(v > 0, high - q, q - low)
        with np.errstate(divide="ignore", invalid="ignore"):
            needed = np.where(room > 0, v * v / (2.0 * room), np.inf)
        a = np.where(v != 0, np.maximum(a, needed), a)
        return cls(q, v, a)

    @property
    def stop_times(self) -> NDArray[np.float64]:
        """Per joint, the time (s) at which it is at rest: ``|v| / a`` (0 for an instant stop)."""
        instant = np.isinf(self.deceleration)
        return np.where(
            instant, 0.0, np.abs(self.velocity) / np.where(instant, 1.0, self.deceleration)
        )

    @property
    def duration(self) -> float:
        """Time until the last joint is at rest, in seconds."""
        return float(self.stop_times.max(initial=0.0))

    def __call__(self, t: float) -> NDArray[np.float64]:
        """Positions at time ``t`` after the stop began."""
        tau = np.minimum(t, self.stop_times)
        braking = np.where(np.isinf(self.deceleration), 0.0, self.deceleration)
        return self.position + self.velocity * tau - 0.5 * np.sign(self.velocity) * braking * tau**2

    def velocity_at(self, t: float) -> NDArray[np.float64]:
        """Velocities at time ``t`` after the stop began."""
        tau = np.minimum(t, self.stop_times)
        braking = np.where(np.isinf(self.deceleration), 0.0, self.deceleration)
        return np.where(
            t < self.stop_times, self.velocity - np.sign(self.velocity) * braking * tau, 0.0
        )
