"""The sim:// URL handler: query syntax, registration, and pyserial port behaviour."""

import time

import pytest
import serial

import drivers.sim
from drivers.sim import parse_sim_query


def test_register_is_idempotent() -> None:
    drivers.sim.register()
    drivers.sim.register()
    assert serial.protocol_handler_packages.count("drivers.sim") == 1


def test_query_options() -> None:
    options = parse_sim_query("ids=1-3,7&model=1060,7:1020&pos=0.25,2:-0.5&fault=crc:3;silence:7@9")
    assert options.ids == (1, 2, 3, 7)
    assert dict(options.models) == {1: 1060, 2: 1060, 3: 1060, 7: 1020}
    assert dict(options.positions) == {1: 0.25, 2: -0.5, 3: 0.25, 7: 0.25}
    assert options.protocol == 2
    assert [(f.kind, f.servo_id, f.after) for f in options.faults] == [
        ("crc", 3, 0),
        ("silence", 7, 9),
    ]
    assert parse_sim_query("protocol=1").models == {1: 12}
    assert parse_sim_query("").ids == (1,)


def test_return_delay_for_all_per_id_and_refused_when_not_even_microseconds() -> None:
    bus = drivers.sim.build_bus(parse_sim_query("ids=1-3&delay=0,3:100"))
    assert [bus.servo(i).get("Return Delay Time") for i in (1, 2, 3)] == [0, 0, 50]  # 2 us units
    assert drivers.sim.build_bus(parse_sim_query("ids=1")).servo(1).get("Return Delay Time") == 250
    for bad, message in (("7", "even number"), ("510", "from 0 to 508"), ("x", "whole number")):
        with pytest.raises(ValueError, match=message):
            parse_sim_query(f"ids=1&delay={bad}")


@pytest.mark.parametrize(
    "query, message",
    [
        ("ids=1,1", "given twice"),
        ("ids=a", "not an ID"),
        ("ids=300", "outside 0-252"),
        ("model=99999", "unknown Dynamixel model"),
        ("model=12&protocol=2", "speaks Protocol 1.0"),
        ("model=1060,12,29&ids=1,2", "3 values for 2 servos"),
        ("pos=5:0.1", "not in ids"),
        ("pos=x", "not VALUE or ID:VALUE"),
        ("protocol=3", "not 1 or 2"),
        ("speed=9", "unknown setting 'speed'"),
        ("ids=1&ids=2", "more than once"),
        ("fault=crc:4", "not in ids"),
    ],
)
def test_bad_query_is_one_line_value_error(query: str, message: str) -> None:
    drivers.sim.register()
    with pytest.raises(ValueError, match=message) as raised:
        serial.serial_for_url(f"sim://?{query}")
    assert "\n" not in str(raised.value)


def test_start_position_outside_range_is_refused() -> None:
    with pytest.raises(ValueError, match="servo 1: start position 4.0 rad is outside"):
        drivers.sim.build_bus(parse_sim_query("pos=4.0"))


def test_port_checks_open_and_honours_timeout() -> None:
    drivers.sim.register()
    port = serial.serial_for_url("sim://?ids=1", timeout=0.05)
    assert port.sim_bus.servo(1).model.number == 1060
    started = time.monotonic()
    assert port.read(10) == b""
    assert 0.04 <= time.monotonic() - started < 1.0
    port.close()
    for action in (lambda: port.read(1), lambda: port.write(b"\xff"), port.reset_input_buffer):
        with pytest.raises(serial.PortNotOpenError):
            action()
    with pytest.raises(serial.PortNotOpenError):
        port.in_waiting  # noqa: B018


@pytest.mark.parametrize(
    ("ids", "order"),
    [("2-4,1*2", (2, 3, 4, 1, 1)), ("1*2,3", (1, 1, 3)), ("5,1*2,2-3", (5, 1, 1, 2, 3))],
)
def test_shared_ids_keep_their_place_among_ranges(ids: str, order: tuple) -> None:
    # A per-servo list (model=..., baud=...) follows this order.
    options = parse_sim_query(f"ids={ids}&model={','.join(['1060'] * (len(order) - 1))},12")
    assert options.ids == order and options.servos[-1].model == 12


@pytest.mark.parametrize("ids", ["1*2,1", "1,1*2", "1-3,2"])
def test_an_id_given_twice_is_refused(ids: str) -> None:
    with pytest.raises(ValueError, match="is given twice"):
        parse_sim_query(f"ids={ids}")
