"""Servo ID lists (``1,2,5-8``): one parser, shared by the CLI and the simulator."""

import pytest

import drivers.sim.options
from drivers.ids import parse_ids


def test_ids_and_ranges_in_the_order_written():
    assert parse_ids("3, 1-2,7") == (3, 1, 2, 7)
    assert parse_ids("0-252") == tuple(range(253))


@pytest.mark.parametrize(
    "text, message",
    [
        ("1,x", "'x' is not an ID or a range like 1-12"),
        ("1-", "'1-' is not an ID"),
        ("253", "servo id 253 is outside 0-252"),
        ("1,2,1", "servo id 1 is given twice"),
        ("1-3,2", "servo id 2 is given twice"),
    ],
)
def test_bad_ids(text, message):
    with pytest.raises(ValueError, match=f"^ids: {message}"):
        parse_ids(text)


def test_the_simulator_options_still_export_it():
    assert drivers.sim.options.parse_ids is parse_ids
