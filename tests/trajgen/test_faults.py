"""The fault policy's health polls: room for a poll is what polls actually take, not only the
bus budget's wire time, so a poll does not start where it would run into the next deadline."""

import numpy as np

from drivers.bus import HardwareErrors
from trajgen.stream import SimulatedClock
from trajgen.stream.faults import FaultPolicy
from trajgen.stream.health import HealthSchedule

PERIOD = 1e-3
IDS = list(range(1, 13))


class SlowBus:
    """Health reads that take ``took`` seconds of the clock, whatever the budget said."""

    def __init__(self, clock: SimulatedClock, took: float) -> None:
        self.clock, self.took, self.reads = clock, took, 0

    def read_errors(self, ids):
        self.clock.advance(self.took)
        self.reads += 1
        return {i: HardwareErrors.decode(0, 2) for i in ids}


def policy(took: float, budget: float = 50e-6):
    clock = SimulatedClock()
    bus = SlowBus(clock, took)
    health = HealthSchedule(IDS, 1 / PERIOD, 0)
    faults = FaultPolicy(bus, IDS, [f"j{i}" for i in IDS], 1.0, clock, PERIOD, health, budget, 5)
    return faults, health, bus, clock


def run(faults, health, clock, ticks: range, slack: float) -> list[int]:
    """Ticks whose own work leaves ``slack`` before the next deadline; those on which a poll
    was made."""
    polled = []
    for tick in ticks:
        clock.time = tick * PERIOD + (PERIOD - slack)  # the tick's write and other work done
        if health.due(tick):
            read, error = faults.poll_health(tick, (tick + 1) * PERIOD)
            assert error is None
            if read:
                polled.append(tick)
    return polled


def test_polls_learn_what_they_take_and_wait_for_a_tick_with_room_for_it():
    faults, health, bus, clock = policy(took=400e-6)
    run(faults, health, clock, range(400), slack=900e-6)  # room everywhere: polls take 400 us
    assert faults.polls.took > 350e-6  # measured, far above the 50 us budget
    # Ticks that leave 500 us: the budget alone (1.5 x 50 us) would start a poll there, and a
    # slow one would run into the next deadline. Room is 1.5 x 400 us: the poll waits, and
    # after a whole round it is made anyway, so every servo is still checked.
    reads = bus.reads
    polled = run(faults, health, clock, range(400, 800), slack=500e-6)
    assert bus.reads > reads  # never starved of checks
    gaps = np.diff(polled)
    assert min(gaps) >= 2 * health.every  # each one waited its whole round first


def test_a_budget_that_is_right_lets_polls_use_a_tick_with_little_room():
    faults, health, bus, clock = policy(took=40e-6)
    run(faults, health, clock, range(400), slack=900e-6)
    assert faults.polls.took < 50e-6
    polled = run(faults, health, clock, range(400, 800), slack=100e-6)  # room: 75 us
    gaps = np.diff(polled)
    assert max(gaps) == health.every  # no poll waited


def test_the_measured_time_comes_down_again_when_polls_get_faster():
    faults, health, bus, clock = policy(took=2e-3)  # a slow spell: replies late
    run(faults, health, clock, range(200), slack=900e-6)
    slow = faults.polls.took
    bus.took = 100e-6
    run(faults, health, clock, range(200, 1000), slack=900e-6)
    assert faults.polls.took < 0.2 * slow


def test_polls_slower_than_half_a_tick_keep_their_schedule():
    """Waiting cannot give a poll longer than a tick has: one that takes most of a tick is
    made when the tick has the budget's half period, so the servos are checked as often."""
    faults, health, bus, clock = policy(took=900e-6)
    run(faults, health, clock, range(400), slack=950e-6)
    polled = run(faults, health, clock, range(400, 800), slack=800e-6)  # >= 1.5 x 500 us
    assert max(np.diff(polled)) == health.every
