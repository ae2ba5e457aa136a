"""The command guard: the one gate every goal passes on its way to the bus.

Pure arithmetic on the commands themselves, in the plan's units, before conversion to ticks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Bounds", "CommandGuard", "GuardTrip"]

#: Rounding allowance, in units of the float64 epsilon times the size of the numbers involved.
ROUNDING_ULPS = 64.0
#: Relative allowance on every bound, the same as the exact limit check's.
RELATIVE_SLACK = 1e-9


@dataclass(frozen=True)
class Bounds:
    """The envelope of every command, per joint, in the plan's units.

    Attributes
    ----------
    low, high : ndarray, shape (J,)
        Position range: the joint's limits narrowed to its servo's goal range.
    velocity : ndarray, shape (J,)
        Largest ``|dq/dt|``: the joint's velocity limit, else the servo's top speed.
    acceleration : ndarray, shape (J,)
        Largest ``|d^2q/dt^2|``: the joint's acceleration limit, else the stop's default.
    """

    low: NDArray[np.float64]
    high: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]


class GuardTrip(Exception):
    """A goal outside the envelope: a bug or a fault upstream, never planned motion.

    Attributes
    ----------
    joint : int
        Index of the first joint whose goal failed.
    kind : str
        ``"non-finite"``, ``"min"``, ``"max"``, ``"velocity"`` or ``"acceleration"``.
    value, bound : float
        What was commanded and the bound it passed (for position: the limit).
    """

    def __init__(self, joint: int, kind: str, value: float, bound: float) -> None:
        super().__init__(kind)
        self.joint, self.kind, self.value, self.bound = joint, kind, value, bound


class CommandGuard:
    """Checks each goal against the envelope and the commands sent before it.

    Goals are sent on ticks ``k`` of the stream's grid, ``T`` apart; a late tick skips some, so
    consecutive goals ``q_0, q_1, q_2`` are ``h_1 = (k_1 - k_0) T`` and ``h_2 = (k_2 - k_1) T``
    apart. The guard requires, per joint,

    - ``q_2`` finite and ``low <= q_2 <= high``;
    - the first divided difference ``|q_2 - q_1| / h_2 <= velocity``;
    - twice the second divided difference,
      ``|(q_2 - q_1) / h_2 - (q_1 - q_0) / h_1| / ((h_1 + h_2) / 2) <= acceleration``.

    A C1 curve whose speed and acceleration stay within the bounds passes both tests exactly:
    the first divided difference is a mean of the velocity over ``[t_1, t_2]``, twice the
    second a weighted mean of the acceleration over ``[t_0, t_2]``. So planned motion never
    trips the guard; a goal that does is replaced by a controlled stop upstream. The first
    command (the servos' present position) is taken as at rest.

    The allowance is for rounding only: ``RELATIVE_SLACK`` (1e-9) of each bound, plus
    ``ROUNDING_ULPS`` (64) float64 epsilons of the positions' size (``max(1, |q|)`` plus the
    distance the joint travels at its top speed in ``t + 1`` seconds, for the rounding of long
    grid times), divided by ``h`` or ``h^2`` for the difference tests.

    Parameters
    ----------
    bounds : Bounds
    period : float
        Seconds between consecutive goals.
    """

    def __init__(self, bounds: Bounds, period: float) -> None:
        self.bounds, self.period = bounds, period
        self._previous: NDArray[np.float64] | None = None
        self._velocity: NDArray[np.float64] | None = None
        self._tick = 0
        self._gap = 1  # ticks between the last two accepted goals
        self.accepted = 0
        # The bounds with their relative slack, for the test most goals pass at once.
        spread = RELATIVE_SLACK * np.maximum(1.0, np.abs(bounds.high - bounds.low))
        with np.errstate(invalid="ignore"):
            self._low = np.where(np.isfinite(bounds.low), bounds.low - spread, -np.inf)
            self._high = np.where(np.isfinite(bounds.high), bounds.high + spread, np.inf)
        self._speed = bounds.velocity * (1 + RELATIVE_SLACK)
        self._accel = bounds.acceleration * (1 + RELATIVE_SLACK)

    def start(self, position: Sequence[float] | NDArray[np.float64], tick: int = -1) -> None:
        """Check the first goal (the servos' present position) and take it as at rest.

        ``tick`` is its place on the grid (the one before the stream's first, by default).

        Raises
        ------
        GuardTrip
            If it is not finite or outside the position range.
        """
        q = np.asarray(position, dtype=np.float64)
        self._check_position(q, self._scale(q, 0.0))
        self._previous, self._velocity = q.copy(), np.zeros_like(q)
        self._tick, self._gap = tick, 1
        self.accepted = 1

    def check(self, goal: NDArray[np.float64], tick: int) -> None:
        """Accept ``goal`` as the command of grid tick ``tick`` (after the previous one's).

        Raises
        ------
        GuardTrip
            If it fails a test; the previous command then stays the last accepted one.
        """
        if self._previous is None:
            self.start(goal, tick)
            return
        gap = max(1, tick - self._tick)
        h, h_before = gap * self.period, self._gap * self.period
        # Most goals pass the bounds without the rounding allowance: a few array operations.
        velocity = (goal - self._previous) / h
        if (
            (goal >= self._low).all()
            and (goal <= self._high).all()
            and (np.abs(velocity) <= self._speed).all()
            and (np.abs(velocity - self._velocity) <= self._accel * (0.5 * (h + h_before))).all()
        ):
            self._previous, self._velocity = goal.copy(), velocity
            self._tick, self._gap = tick, gap
            self.accepted += 1
            return
        self._check_exactly(goal, tick, gap, h, h_before)

    def _check_exactly(
        self, goal: NDArray[np.float64], tick: int, gap: int, h: float, h_before: float
    ) -> None:
        """The tests with the rounding allowance, naming the first one that fails."""
        b = self.bounds
        scale = self._scale(goal, (tick + 1) * self.period)
        self._check_position(goal, scale)
        allowance = ROUNDING_ULPS * np.finfo(np.float64).eps * scale
        velocity = (goal - self._previous) / h
        speed = np.abs(velocity)
        over = speed > b.velocity * (1 + RELATIVE_SLACK) + 2 * allowance / h
        if over.any():
            j = int(np.argmax(over))
            raise GuardTrip(j, "velocity", float(speed[j]), float(b.velocity[j]))
        span = 0.5 * (h + h_before)
        accel = np.abs(velocity - self._velocity) / span
        over = accel > b.acceleration * (1 + RELATIVE_SLACK) + 4 * allowance / (h * span)
        if over.any():
            j = int(np.argmax(over))
            raise GuardTrip(j, "acceleration", float(accel[j]), float(b.acceleration[j]))
        self._previous, self._velocity = goal.copy(), velocity
        self._tick, self._gap = tick, gap
        self.accepted += 1

    @property
    def last(self) -> NDArray[np.float64]:
        """The last accepted command."""
        if self._previous is None:
            raise RuntimeError("no command accepted yet")
        return self._previous.copy()

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The last accepted step over its time: the velocity the servos were told."""
        if self._velocity is None:
            raise RuntimeError("no command accepted yet")
        return self._velocity.copy()

    def _scale(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        with np.errstate(invalid="ignore", over="ignore"):
            size = np.maximum(1.0, np.abs(q))
            if self._previous is not None:
                size = np.maximum(size, np.abs(self._previous))
            return size + self.bounds.velocity * (abs(t) + 1.0)

    def _check_position(self, q: NDArray[np.float64], scale: NDArray[np.float64]) -> None:
        bad = ~np.isfinite(q)
        if bad.any():
            j = int(np.argmax(bad))
            raise GuardTrip(j, "non-finite", float(q[j]), float("nan"))
        b = self.bounds
        allowance = ROUNDING_ULPS * np.finfo(np.float64).eps * scale
        slack = RELATIVE_SLACK * np.maximum(1.0, np.abs(b.high - b.low)) + allowance
        below = q < b.low - slack
        if below.any():
            j = int(np.argmax(below))
            raise GuardTrip(j, "min", float(q[j]), float(b.low[j]))
        above = q > b.high + slack
        if above.any():
            j = int(np.argmax(above))
            raise GuardTrip(j, "max", float(q[j]), float(b.high[j]))
