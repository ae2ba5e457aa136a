"""Clocks for the control loop: the real monotonic one, and a simulated one for --fast and tests."""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol

__all__ = ["Clock", "MonotonicClock", "SimulatedClock", "collector_paused", "realtime_priority"]


class Clock(Protocol):
    """What the control loop needs of time: read it, and wait for a deadline."""

    def now(self) -> float: ...

    def sleep_until(self, deadline: float) -> None: ...


class MonotonicClock:
    """``time.perf_counter`` (monotonic); sleeps until close to a deadline, then spins.

    Parameters
    ----------
    spin : float
        The last stretch before a deadline, in seconds, that is busy-waited instead of slept,
        because the scheduler may wake a sleeper that much late.
    """

    def __init__(self, spin: float = 2e-4) -> None:
        self.spin = spin

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, deadline: float) -> None:
        remaining = deadline - time.perf_counter()
        if remaining > self.spin:
            time.sleep(remaining - self.spin)
        while time.perf_counter() < deadline:
            pass


class SimulatedClock:
    """Time that passes only when the loop waits: every deadline is met at once."""

    #: The loop waits for commands, not for time, when it has nothing to play.
    simulated = True

    def __init__(self, start: float = 0.0) -> None:
        self.time = start

    def now(self) -> float:
        return self.time

    def sleep_until(self, deadline: float) -> None:
        self.time = max(self.time, deadline)

    def advance(self, seconds: float) -> None:
        """Let time pass, as a slow operation would."""
        self.time += seconds


@contextmanager
def collector_paused(pause: bool = True) -> Iterator[None]:
    """Keep the cyclic garbage collector off for the block (when ``pause``), then restore it.

    A collection pauses every thread of the process for as long as it takes, which would make
    a tick late; the loop makes no cycles. The switch is process-wide: only the process's owner
    (the engine's own process, the CLI) should pause it, not a loop in someone else's program.
    """
    collecting = pause and gc.isenabled()
    if collecting:
        gc.disable()
    try:
        yield
    finally:
        if collecting:
            gc.enable()


@contextmanager
def realtime_priority(priority: int = 10) -> Iterator[bool]:
    """Run the block under the FIFO real-time scheduler where the system allows it.

    A deadline loop that the scheduler can preempt for a few milliseconds misses ticks; under
    ``SCHED_FIFO`` it runs whenever it is ready. Needs root or ``CAP_SYS_NICE`` (on Linux,
    ``sudo setcap cap_sys_nice+ep`` on the Python binary, or an rtprio limit); elsewhere the
    block runs as before. Yields whether the priority was raised.
    """
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        yield False
        return
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        yield False
        return
    try:
        yield True
    finally:
        setter(0, policy, param)
