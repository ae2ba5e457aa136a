"""The deadline loop's clockwork and its mailbox: nothing else.

:class:`DeadlineLoop` sleeps to each slot of a fixed grid, measures how late it woke, and says
how many slots already passed (they are skipped, never sent in a burst). :class:`TickWork`
measures what a tick's deferrable work takes, so that it starts only where it fits before the
next deadline. :class:`Mailbox` carries commands from other threads (or a pipe) to the loop,
which reads it once, at the top of each tick.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable

__all__ = ["DeadlineLoop", "Mailbox", "TickWork"]


class DeadlineLoop:
    """Slots ``origin + n * period`` of a grid, waited for one after the other.

    Parameters
    ----------
    clock : Clock
    period : float
        Seconds between slots.
    """

    def __init__(self, clock, period: float) -> None:
        self.clock, self.period = clock, period
        self.rate = 1.0 / period
        self.origin = 0.0
        self.slot = 0

    def start(self) -> None:
        """The first slot is one period from now."""
        self.origin = self.clock.now() + self.period
        self.slot = 0

    def deadline(self, slot: int | None = None) -> float:
        """When slot ``slot`` (the current one by default) is due."""
        return self.origin + (self.slot if slot is None else slot) * self.period

    def wait(self) -> float:
        """Sleep until the current slot is due."""
        deadline = self.deadline()
        self.clock.sleep_until(deadline)
        return deadline

    def behind(self, now: float) -> int:
        """Whole slots that passed between the current slot's deadline and ``now``."""
        return max(0, int((now - self.deadline()) * self.rate))


class TickWork:
    r"""What a piece of deferrable work (a health poll, a segment built early) takes, measured
    as it runs, and the room a tick must have left for it.

    The room is

    .. math::

        \max\bigl(\text{floor}, \min(\text{factor} \cdot \bar t, \text{cap})\bigr)

    with :math:`\bar t` the running mean of what it took (weight 1/8 on the newest). The
    factor covers its tail; the floor is what is known before anything is measured; the cap
    keeps work that takes most of a tick from waiting for a room no tick has.

    Parameters
    ----------
    floor, factor, cap : float
        Seconds, a multiple of the mean, seconds.
    took : float
        The mean to start from (s).
    """

    def __init__(self, floor: float, factor: float, cap: float, took: float = 0.0) -> None:
        self.floor, self.factor, self.cap, self.took = floor, factor, cap, took

    @property
    def room(self) -> float:
        """Seconds a tick must have left before its next deadline for the work to start."""
        return max(self.floor, min(self.factor * self.took, self.cap))

    def fits(self, left: float) -> bool:
        """Whether ``left`` seconds before the next deadline are room enough."""
        return left >= self.room

    def record(self, took: float) -> None:
        """The work just took ``took`` seconds."""
        self.took += 0.125 * (took - self.took)


class Mailbox:
    """Commands for the loop, posted from any thread, taken at the top of a tick.

    Parameters
    ----------
    poll : callable, optional
        Called when the loop takes its mail, to bring in commands from elsewhere (a pipe).
    """

    def __init__(self, poll: Callable[[], list] | None = None) -> None:
        self._items: deque = deque()
        self._ready = threading.Condition()
        self._poll = poll

    def post(self, command) -> None:
        """Hand ``command`` to the loop; it sees it on its next tick."""
        with self._ready:
            self._items.append(command)
            self._ready.notify()

    def fetch(self) -> None:
        """Bring in the commands waiting elsewhere (a pipe): the loop calls it in a tick's
        slack, after the write, so that the next tick's top only takes them."""
        if self._poll is not None:
            for command in self._poll():
                self._items.append(command)

    def take(self) -> list:
        """Every command posted (or fetched) since the last call, in order."""
        taken = []
        while self._items:
            taken.append(self._items.popleft())
        return taken

    def wait(self, timeout: float | None = None) -> None:
        """Block until a command is posted (a loop on simulated time waits so when idle)."""
        if self._poll is not None:
            return
        with self._ready:
            if not self._items:
                self._ready.wait(timeout)
