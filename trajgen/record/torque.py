"""Torque while teaching: off on the joints being taught, and back on, holding, at the end.

Holding a servo means its goal becomes its present position, acknowledged, before its torque
comes on: a servo whose torque comes on against an old goal would jump to it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from drivers.errors import BusError, PortLost

__all__ = ["TorqueKeeper"]


class TorqueKeeper:
    """Which servos have had torque turned off or held, and how to put each back to holding.

    Parameters
    ----------
    bus : DynamixelBus
        Needs ``read_item``, ``write_item`` and ``torque`` (acknowledged requests).
    names : Mapping[int, str]
        The joint name of each servo id, for messages.

    Attributes
    ----------
    holding : set of int
        Servos held by this keeper: goal = present, then torque on.
    released : set of int
        Servos told to turn torque off, and not held since.
    failed : dict of int to str
        Servos that could not be held again at the end, and why.
    lost : bool
        The port went away, so the servos' torque is unknown.
    """

    def __init__(self, bus, names: Mapping[int, str]) -> None:
        self.bus, self.names = bus, dict(names)
        self.holding: set[int] = set()
        self.released: set[int] = set()
        self.failed: dict[int, str] = {}
        self.lost = False
        self._unsure: set[int] = set()  # a request failed midway: the torque state is unknown

    def hold(self, ids: Iterable[int]) -> None:
        """Hold each servo where it is: read Present Position, write it as Goal Position, then
        turn torque on, each acknowledged.

        Raises
        ------
        drivers.errors.BusError
            At the first servo that fails; the ones before it are held.
        """
        for servo_id in ids:
            self._unsure.add(servo_id)
            self._hold_one(servo_id)
            self._unsure.discard(servo_id)

    def release(self, ids: Iterable[int]) -> None:
        """Turn torque off on each servo, acknowledged.

        Raises
        ------
        drivers.errors.BusError
            At the first servo that fails; it counts as released (the request may have
            arrived), so :meth:`finish` holds it again.
        """
        for servo_id in ids:
            self.released.add(servo_id)
            self.holding.discard(servo_id)
            self.bus.torque([servo_id], False)

    def _hold_one(self, servo_id: int) -> None:
        bus = self.bus
        present = bus.read_item([servo_id], "Present Position")[servo_id]
        bus.write_item([servo_id], "Goal Position", present)
        bus.torque([servo_id], True)
        self.holding.add(servo_id)
        self.released.discard(servo_id)

    def finish(self, release: bool) -> None:
        """Hold again every servo that was released (all but those when ``release``) or left
        unsure by a failed request; never raises a bus error.

        Each servo is tried on its own, so one that does not answer leaves the others held;
        after a lost port nothing more is tried.
        """
        todo = self._unsure | (set() if release else self.released)
        for servo_id in sorted(todo):
            if self.lost:
                self.failed[servo_id] = "the port is lost"
                continue
            try:
                self._hold_one(servo_id)
                self._unsure.discard(servo_id)
            except PortLost:
                self.lost = True
                self.failed[servo_id] = "the port is lost"
            except BusError as exc:
                self.failed[servo_id] = str(exc)

    def state(self, release: bool) -> str:
        """One line that says the torque of every servo touched, for the end of a recording."""
        named = self._named
        if not (self.holding or self.released or self.failed):
            return "torque: unchanged"
        parts = []
        released = sorted(self.released - set(self.failed))
        if released:
            why = " (--release): support the arm" if release else ""
            parts.append(f"off on {named(released)}{why}")
        if self.holding:
            parts.append(f"on, holding the present pose: {named(sorted(self.holding))}")
        if self.failed:
            first = next(iter(self.failed.values()))
            parts.append(f"NOT back on for {named(sorted(self.failed))} ({first}): support the arm")
        return "torque: " + "; ".join(parts)

    def _named(self, ids: Iterable[int]) -> str:
        return ", ".join(self.names.get(i, f"servo {i}") for i in ids)
