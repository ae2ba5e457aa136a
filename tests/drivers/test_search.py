"""Finding servos at any rate and protocol, and giving them their settings, on the simulated
bus (real dynamixel-sdk packet code, real bytes)."""

import math

import pytest

from drivers.control_table import load_model
from drivers.dynamixel import DynamixelBus
from drivers.dynamixel.baud import BAUDRATES, SEARCH_ORDER, check_baudrate, register_value
from drivers.dynamixel.search import search, search_seconds
from drivers.errors import CommunicationError, ServoError

TICK = 2 * math.pi / 4096


def where(report):
    return [(s.baudrate, s.protocol, s.id) for s in report.servos]


@pytest.mark.parametrize(
    ("query", "protocol", "ids", "garbled"),
    [
        ("ids=1,2,5", 2, [1, 2, 5], False),
        ("ids=3,4&protocol=1", 1, [3, 4], False),
        ("ids=1*2", 2, [], True),  # two new servos at id 1: their replies collide
        ("ids=1*2&protocol=1", 1, [], True),
        ("ids=1,2&fault=crc:2", 2, [1], True),  # a damaged reply is seen, not dropped
    ],
)
def test_broadcast_ping_names_who_answers_and_sees_garbled_replies(query, protocol, ids, garbled):
    with DynamixelBus(f"sim://?{query}", protocol=protocol) as bus:
        reply = bus.broadcast_ping()
        assert sorted(reply.found) == ids and reply.garbled is garbled
        # One packet, whoever answers; Protocol 1.0 then reads each model (one read per servo).
        assert bus.packets_sent == 1 + (len(ids) if protocol == 1 and not garbled else 0)


def test_broadcast_ping_reads_models_and_firmware():
    with DynamixelBus("sim://?ids=1,3&model=1060,3:1020") as bus:
        found = bus.broadcast_ping().found
    assert (found[1].model_name, found[3].model_name) == ("XL430-W250", "XM430-W350")
    assert found[1].firmware == 52


def test_broadcast_ping_with_nobody_there_tries_again_then_gives_up():
    with DynamixelBus("sim://?ids=1&protocol=1") as bus:  # an AX does not hear Protocol 2.0
        assert bus.broadcast_ping() == ({}, False)
        assert bus.packets_sent == bus.retries + 1


def test_a_search_finds_new_servos_at_their_factory_rates():
    # An XL430 as shipped (57 600, Protocol 2.0) and an AX-12A as shipped (1 M, Protocol 1.0).
    with DynamixelBus("sim://?ids=1*2&model=1060,12&baud=factory&pos=0.5") as bus:
        report = search(bus)
    assert where(report) == [(57600, 2, 1), (1_000_000, 1, 1)]
    xl, ax = report.servos
    assert (xl.model_name, ax.model_name) == ("XL430-W250", "AX-12A")
    assert xl.position == pytest.approx(0.5, abs=TICK) and not xl.hardware and xl.error is None
    assert ax.firmware > 0 and report.places == 2 * len(SEARCH_ORDER)
    assert report.lines == [(57600, 2), (1_000_000, 1)]


def test_a_search_with_nobody_there_sends_one_ping_per_attempt_per_place():
    with DynamixelBus("sim://?ids=1&baud=9600&fault=silence:1") as bus:
        report = search(bus)
    assert report.servos == [] and report.garbled == []
    assert report.packets == 2 * len(SEARCH_ORDER) * (bus.retries + 1)


def test_a_search_narrowed_to_rates_protocols_and_ids():
    with DynamixelBus("sim://?ids=1,2,3&baud=1000000") as bus:
        report = search(bus, [1_000_000, 57600], [2], ids=[2, 3, 4])
    assert where(report) == [(1_000_000, 2, 2), (1_000_000, 2, 3)]
    assert report.places == 2


def test_garbled_replies_are_located_by_pinging_each_id():
    with DynamixelBus("sim://?ids=1*2,3&baud=factory") as bus:
        located = search(bus, [57600], [2])
        assert [(s.id, s.error is None) for s in located.servos] == [(1, False), (3, True)]
        assert "more than one servo may answer" in located.servos[0].error
        quick = search(bus, [57600], [2], locate=False)
    assert quick.garbled == [(57600, 2)]


def test_servo_errors_are_reported_per_servo():
    with DynamixelBus("sim://?ids=1,2&fault=hwerror:2=overload") as bus:
        first, second = search(bus, [1_000_000], [2]).servos
    assert not first.hardware and second.hardware.overload
    assert second.position is None and second.error is None  # the status says why


def test_search_time_estimate_grows_with_the_latency_timer():
    assert search_seconds(1.0) < 2.0 < search_seconds(16.0)
    assert search_seconds(16.0, [57600], [2], retries=0) == pytest.approx(
        (24 * 10 / 57.6 + 32 + 2) / 1000
    )


def test_the_standard_rates_and_their_register_values():
    assert SEARCH_ORDER[:2] == (57600, 1_000_000) and set(SEARCH_ORDER) < set(BAUDRATES)
    assert check_baudrate(4_500_000) == 4_500_000
    with pytest.raises(ValueError, match="12345"):
        check_baudrate(12345)
    xl430, ax12, mx28, xl320 = (load_model(n) for n in (1060, 12, 29, 350))
    assert [register_value(xl430, b) for b in (9600, 57600, 1_000_000, 4_500_000)] == [0, 1, 3, 7]
    assert [register_value(ax12, b) for b in (1_000_000, 57600, 9600)] == [1, 34, 207]
    assert register_value(mx28, 2_250_000) == 250
    with pytest.raises(ValueError, match="XL320 cannot run at 2e\\+06 baud"):
        register_value(xl320, 2_000_000)


def test_a_new_id_and_rate_take_effect_after_the_reply():
    with DynamixelBus("sim://?ids=1&baud=factory", 57600) as bus:
        bus.ping([1])
        bus.set_id(1, 3)
        assert sorted(bus.ping([1, 3])) == [3]
        bus.set_baudrate([3], 1_000_000)
        assert bus.ping([3]) == {}  # it listens at 1 M now
        bus.use_line(1_000_000)
        assert sorted(bus.ping([3])) == [3] and bus.baudrate == 1_000_000
        assert bus.serial.sim_bus.servo(3).get("Baud Rate") == 3


def test_settings_are_refused_with_torque_on_and_rates_checked_before_sending():
    with DynamixelBus("sim://?ids=1&model=350") as bus:
        bus.torque([1], True)
        with pytest.raises(ServoError, match="access error"):
            bus.set_id(1, 2)
        sent = bus.packets_sent
        with pytest.raises(ValueError, match="cannot run at"):
            bus.set_baudrate([1], 2_000_000)
        assert bus.packets_sent == sent


@pytest.mark.parametrize(
    ("query", "protocol", "wheel"),
    [
        ("ids=1", 2, {"Operating Mode": 1}),
        ("ids=1&model=350", 2, {"Control Mode": 1}),  # XL-320
        ("ids=1&model=12", 1, {"CW Angle Limit": 0, "CCW Angle Limit": 0}),  # AX: both 0
    ],
)
def test_streaming_settings_return_delay_and_position_mode(query, protocol, wheel):
    with DynamixelBus(f"sim://?{query}", protocol=protocol) as bus:
        for item, value in wheel.items():
            bus.write_item([1], item, value)
        assert bus.operating_modes([1]) == {1: 1}
        bus.set_position_mode([1])
        bus.set_return_delay([1], 0)
        assert bus.operating_modes([1]) == {1: 3} and bus.return_delay_us([1]) == {1: 0}


def test_reboot_clears_a_hardware_error_and_protocol_1_has_none():
    with DynamixelBus("sim://?ids=1,2&fault=hwerror:2=overload") as bus:
        assert bus.read_errors([2])[2].overload
        bus.reboot([2])
        assert not bus.read_errors([2])[2]
    with DynamixelBus("sim://?ids=1&protocol=1", protocol=1) as bus:
        with pytest.raises(CommunicationError, match="not available in this protocol"):
            bus.reboot([1])
        assert bus.packets_sent == 0
