"""When each servo's health is read during a stream: an answer and its hardware-error status.

Pure scheduling on tick numbers; the session does the reads.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["HEALTH_INTERVAL", "HealthSchedule"]

#: Every servo is checked at least this often while it moves (s), or once a tick where a tick
#: is longer.
HEALTH_INTERVAL = 0.1


class HealthSchedule:
    """A round robin of hardware-error reads that visits every servo within the interval.

    With ``n`` servos and ``m = max(1, floor(interval * rate))`` ticks per interval, a poll
    reads ``per_poll = ceil(n / m)`` servos every ``every = max(1, floor(m * per_poll / n))``
    ticks, so each servo is read at least every ``interval`` seconds (every tick where a tick
    is longer). Feedback reads of all servos every ``feedback`` ticks count as checks: where
    they come often enough, there are no polls at all.

    A poll may wait for a tick with room before its deadline, but never longer than one more
    round: then it is read whatever the lateness it costs.

    Parameters
    ----------
    ids : sequence of int
    rate_hz : float
    feedback : int
        Feedback reads every ``feedback`` ticks, 0 for none.
    interval : float
    """

    def __init__(
        self, ids: Sequence[int], rate_hz: float, feedback: int, interval: float = HEALTH_INTERVAL
    ) -> None:
        self.ids = list(ids)
        n = len(self.ids)
        per_interval = max(1, math.floor(interval * rate_hz + 1e-9))
        self.needed = not (feedback and feedback <= per_interval)
        self.per_poll = math.ceil(n / per_interval) if self.needed else 0
        self.every = max(1, math.floor(per_interval * self.per_poll / n)) if self.needed else 0
        self.interval = max(interval, 1.0 / rate_hz)
        self._next = 0  # position in the round robin
        self._due = 0  # tick of the next poll
        self._deferred_since: int | None = None

    def due(self, tick: int) -> bool:
        """Whether a poll is due on this tick."""
        return self.needed and tick >= self._due

    def must(self, tick: int) -> bool:
        """Whether a due poll has waited a whole round and may wait no more."""
        return self._deferred_since is not None and tick - self._deferred_since >= self.every

    def next_ids(self) -> list[int]:
        """The servos the next poll reads."""
        n = len(self.ids)
        return [self.ids[(self._next + i) % n] for i in range(self.per_poll)]

    def defer(self, tick: int) -> None:
        """No room on this tick: try again on the next one."""
        if self._deferred_since is None:
            self._deferred_since = tick
        self._due = tick + 1

    def done(self, tick: int, answered: int) -> None:
        """A poll read its servos; the first ``answered`` of them answered."""
        self._next = (self._next + answered) % len(self.ids)
        self._deferred_since = None
        self._due = tick + self.every
