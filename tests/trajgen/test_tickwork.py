"""Room for a tick's deferrable work: learned from what it takes, within a floor and a cap."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trajgen.stream.loop import TickWork

PERIOD = 1e-3


def test_before_anything_is_measured_the_floor_is_the_room():
    work = TickWork(0.5 * PERIOD, 2.0, 0.75 * PERIOD)
    assert work.room == 0.5 * PERIOD
    assert work.fits(0.5 * PERIOD) and not work.fits(0.49 * PERIOD)


def test_the_room_follows_the_mean_times_the_factor_up_to_the_cap():
    work = TickWork(0.1 * PERIOD, 2.0, 0.75 * PERIOD)
    for _ in range(200):
        work.record(0.3 * PERIOD)
    assert work.took == pytest.approx(0.3 * PERIOD)
    assert work.room == pytest.approx(0.6 * PERIOD)
    for _ in range(200):
        work.record(0.9 * PERIOD)  # most of a tick: the cap, or no tick would ever have room
    assert work.room == 0.75 * PERIOD


def test_one_slow_run_moves_the_mean_by_an_eighth():
    work = TickWork(0.0, 1.5, PERIOD, took=100e-6)
    work.record(900e-6)
    assert work.took == pytest.approx(200e-6)


@given(st.lists(st.floats(0, 5e-3), min_size=1, max_size=50))
def test_the_room_stays_between_the_floor_and_the_cap(took):
    work = TickWork(0.2 * PERIOD, 2.0, 0.75 * PERIOD)
    for t in took:
        work.record(t)
        assert 0.2 * PERIOD <= work.room <= 0.75 * PERIOD
        assert 0.0 <= work.took <= max(took) + 1e-15  # a mean of 0 (the start) and the runs
