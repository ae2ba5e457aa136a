"""The fault policy of the deadline loop: the write retried within its tick, feedback reads,
health polls at a guaranteed rate, and counters of consecutive failures that reset on success.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.errors import CommunicationError, GoalOutOfRange, PortLost, ServoError
from trajgen.stream.errors import MotionFault
from trajgen.stream.health import HealthSchedule
from trajgen.stream.loop import TickWork

__all__ = ["FaultPolicy", "HardwareFault", "LogFault", "ReadFault"]


class ReadFault(Exception):
    """Too many consecutive failed reads: the motion stops under control."""


class LogFault(Exception):
    """The tick log could not be written."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class HardwareFault(Exception):
    """A servo reported a hardware error."""

    def __init__(self, servo_id: int, what: str) -> None:
        super().__init__(what)
        self.servo_id = servo_id


def _what(exc: ServoError) -> str:
    return str(exc.hardware) if exc.hardware else str(exc)


class FaultPolicy:
    """What the loop does with the bus on each tick besides choosing the goal.

    Parameters
    ----------
    bus : drivers.dynamixel.DynamixelBus
    ids : sequence of int
        The servos, in joint order.
    names : sequence of str
        The joints' names, for messages.
    radians_per_unit : float
    clock : Clock
    period : float
    health : HealthSchedule
    poll_cost : float
        The bus budget's time for one health poll (s): the wire's. What a poll takes end to
        end (the adapter's latency, the host's own scheduling) is measured as polls run
        (``polls``), and the room a poll needs is the larger of the two.
    max_failures : int
        Consecutive failed writes, or reads, that end the motion.
    """

    def __init__(
        self,
        bus,
        ids: Sequence[int],
        names: Sequence[str],
        radians_per_unit: float,
        clock,
        period: float,
        health: HealthSchedule,
        poll_cost: float,
        max_failures: int,
    ) -> None:
        self.bus, self.ids, self.names = bus, list(ids), list(names)
        self.rad, self.clock, self.period = radians_per_unit, clock, period
        self.health, self.max_failures = health, max_failures
        # Room is 1.5 times what a poll takes: the budget's time, or the mean of the polls so
        # far where that is longer, up to half a period: the budget gives a poll no more, and
        # polls that take longer would otherwise wait a round every time, checking the servos
        # half as often for ticks they make late anyway.
        self.polls = TickWork(1.5 * poll_cost, 1.5, 0.75 * period, took=poll_cost)
        self.write_failures = 0
        self.read_failures = 0

    def reset(self) -> None:
        """Forget the failures counted so far (a stop starts afresh)."""
        self.write_failures = self.read_failures = 0

    def goals(self, positions: NDArray[np.float64]) -> dict[int, float]:
        """File-unit joint positions as the bus takes them: ``{servo id: rad}``."""
        return dict(zip(self.ids, (positions * self.rad).tolist(), strict=True))

    def present(self) -> NDArray[np.float64]:
        """The servos' present positions in file units (one sync read)."""
        read = self.bus.read_positions(self.ids)
        return np.array([read[i] for i in self.ids]) / self.rad

    def write(self, goal: NDArray[np.float64], deadline: float) -> CommunicationError | None:
        """One sync write, tried again once if the tick's time allows; the error if it failed.

        Raises
        ------
        PortLost
        MotionFault
            If the bus refuses a goal as out of its range.
        """
        goals = self.goals(goal)
        error = None
        for _ in range(2):
            try:
                self.bus.write_positions(goals)
            except PortLost:
                raise
            except CommunicationError as exc:
                error = exc
                if self.clock.now() >= deadline + 0.5 * self.period:
                    break
                continue
            except GoalOutOfRange as exc:
                raise MotionFault(f"refused to command {exc}") from None
            return None
        return error

    def feedback(self):
        """Read present positions; return ``(measured, None)`` or ``(None, error)``."""
        try:
            return self.present(), None
        except ServoError as exc:
            raise HardwareFault(exc.servo_id, _what(exc)) from None
        except PortLost:
            raise
        except CommunicationError as exc:
            return None, exc

    def poll_health(self, tick: int, next_deadline: float) -> tuple[bool, Exception | None]:
        """Read the next servos' hardware error status in the slack before the next tick; when
        there is no room (``polls``: 1.5 times what a poll takes, measured), wait for a tick
        that has some, but never longer than one round. A poll that starts with less room runs
        into the next tick's deadline. Returns whether a read was made, and its error."""
        health = self.health
        start = self.clock.now()
        if not self.polls.fits(next_deadline - start) and not health.must(tick):
            health.defer(tick)
            return False, None
        try:
            return self._poll(tick)
        finally:
            self.polls.record(self.clock.now() - start)

    def _poll(self, tick: int) -> tuple[bool, Exception | None]:
        health = self.health
        ids = health.next_ids()
        try:
            errors = self.bus.read_errors(ids)
        except ServoError as exc:
            raise HardwareFault(exc.servo_id, _what(exc)) from None
        except PortLost:
            raise
        except CommunicationError as exc:
            answered = ids.index(exc.servo_id) if exc.servo_id in ids else 0
            health.done(tick, answered)  # the silent servo is asked first next time
            return True, exc
        health.done(tick, len(ids))
        for servo_id in ids:
            if errors[servo_id]:
                raise HardwareFault(servo_id, str(errors[servo_id]))
        return True, None

    def count(self, write_error, read_error, read: bool, at: float) -> None:
        """Consecutive failed writes, and consecutive failed reads (a good read resets them);
        too many end the motion.

        Raises
        ------
        MotionFault
            After ``max_failures`` failed writes in a row: the servos keep their last goal.
        ReadFault
            After ``max_failures`` failed reads in a row: the caller stops under control.
        """
        if write_error is not None:
            self.write_failures += 1
            if self.write_failures >= self.max_failures:
                raise MotionFault(
                    f"{self._failures(write_error, self.write_failures, at)}; "
                    f"the servos keep their last goal"
                )
        else:
            self.write_failures = 0
        if read_error is not None:
            self.read_failures += 1
            if self.read_failures >= self.max_failures:
                raise ReadFault(self._failures(read_error, self.read_failures, at))
        elif read:
            self.read_failures = 0

    def _failures(self, exc: Exception, count: int, at: float) -> str:
        return f"{self.named(exc)}; {count} consecutive failures at t={at:.3f} s"

    def named(self, exc: Exception) -> str:
        """The bus's message with the joint's name beside the servo's id."""
        servo_id = getattr(exc, "servo_id", None)
        if servo_id not in self.ids:
            return str(exc)
        joint = self.names[self.ids.index(servo_id)]
        return str(exc).replace(f"servo {servo_id}:", f"servo {servo_id} (joint '{joint}'):", 1)

    def joint_of(self, servo_id: int) -> str:
        """The name of the joint a servo drives."""
        return self.names[self.ids.index(servo_id)]
