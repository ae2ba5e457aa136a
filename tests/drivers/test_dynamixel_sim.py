"""DynamixelBus through the simulated bus: real dynamixel-sdk code over the sim's real bytes."""

import math
import os
import sys

import pytest

from drivers.bus import ServoBus
from drivers.dynamixel import DynamixelBus, scan
from drivers.errors import (
    BusError,
    CommunicationError,
    GoalOutOfRange,
    PortOpenError,
    ServoError,
)
from drivers.units import Calibration
from tests.drivers.sim_port import FakeClock

TICK = 2 * math.pi / 4096  # X series position resolution (e-manual XL430-W250, 0.088 deg)


def open_sim(query="ids=1,2,3", **kwargs):
    bus = DynamixelBus(f"sim://?{query}", **kwargs)
    bus.serial.sim_bus.clock = FakeClock()
    return bus


def let_motors_arrive(bus, seconds=10.0):
    """Move the simulated bus's clock forward by ``seconds``."""
    bus.serial.sim_bus.clock.advance(seconds)


def test_is_a_servo_bus():
    with open_sim() as bus:
        assert isinstance(bus, ServoBus)


def test_ping_finds_present_ids_only():
    with open_sim("ids=1,3&model=1060,3:1020") as bus:
        found = bus.ping([1, 2, 3])
    assert sorted(found) == [1, 3]
    assert found[1].model_name == "XL430-W250"
    assert found[3].model_number == 1020 and found[3].model_name == "XM430-W350"


def test_scan_helper_reports_positions():
    results = scan("sim://?ids=2,7&pos=2:0.5,7:-1.25", ids=range(10))
    assert [r.id for r in results] == [2, 7]
    assert results[0].position == pytest.approx(0.5, abs=TICK)
    assert results[1].position == pytest.approx(-1.25, abs=TICK)


def test_scan_helper_retries_a_lost_position_read_but_not_a_servo_error():
    (found,) = scan("sim://?ids=2&pos=0.5&fault=silence:2/2", ids=[2])  # the read's 1st: silent
    assert found.error is None and found.position == pytest.approx(0.5, abs=TICK)
    (faulty,) = scan("sim://?ids=2&fault=hwerror:2=overload", ids=[2])
    assert faulty.position is None and faulty.hardware.overload


def test_goals_reach_the_servos_and_read_back():
    with open_sim("ids=1,2,3") as bus:
        bus.torque([1, 2, 3], True)
        bus.write_positions({1: 0.25, 2: -0.5, 3: 1.0})
        goals = bus.read_item([1, 2, 3], "Goal Position")
        assert goals == {
            1: 2048 + round(0.25 / TICK),
            2: 2048 + round(-0.5 / TICK),
            3: 2048 + round(1.0 / TICK),
        }
        let_motors_arrive(bus)
        positions = bus.read_positions([1, 2, 3])
    assert positions == pytest.approx({1: 0.25, 2: -0.5, 3: 1.0}, abs=TICK)


def test_calibration_offset_and_inversion():
    calibration = {
        1: Calibration(offset=0.5),
        2: Calibration(inverted=True),
        3: Calibration(offset=-0.2, inverted=True),
    }
    with open_sim("ids=1,2,3", calibration=calibration) as bus:
        bus.torque([1, 2, 3], True)
        bus.write_positions({1: 0.75, 2: 0.3, 3: 0.0})
        raw = bus.read_item([1, 2, 3], "Goal Position")
        assert raw[1] == 2048 + round(0.25 / TICK)  # joint 0.75 = offset 0.5 + servo 0.25
        assert raw[2] == 2048 - round(0.3 / TICK)
        assert raw[3] == 2048 - round(0.2 / TICK)  # servo = -(0 - (-0.2))
        let_motors_arrive(bus)
        assert bus.read_positions([1, 2, 3]) == pytest.approx({1: 0.75, 2: 0.3, 3: 0.0}, abs=TICK)


def test_out_of_range_goal_is_refused_and_nothing_sent():
    with open_sim("ids=1,2") as bus:
        bus.torque([1, 2], True)
        bus.write_positions({1: 0.0, 2: 0.0})
        before = bus.read_item([1, 2], "Goal Position")
        with pytest.raises(
            GoalOutOfRange, match=r"^servo 2: write Goal Position: goal 3\.5000 rad"
        ):
            bus.write_positions({1: 0.1, 2: 3.5})
        with pytest.raises(GoalOutOfRange, match="servo 1"):
            bus.write_positions({1: float("nan"), 2: 0.0})
        assert bus.read_item([1, 2], "Goal Position") == before


def test_position_limits_narrow_the_range():
    with open_sim("ids=1") as bus:
        bus.write_positions({1: 1.0})  # a plan with the factory limits exists first
        bus.write_item([1], "Max Position Limit", 2048 + 100)
        bus.torque([1], True)
        bus.write_positions({1: 100 * TICK})
        with pytest.raises(GoalOutOfRange, match="position values 0 to 2148"):
            bus.write_positions({1: 101 * TICK})


def test_configuration_items():
    with open_sim("ids=1,2") as bus:
        assert bus.operating_modes([1, 2]) == {1: 3, 2: 3}
        bus.write_item([1], "Return Delay Time", 10)
        assert bus.return_delay_us([1, 2])[1] == 20
        bus.set_watchdog([1, 2], 100)
        assert bus.read_item([1, 2], "Bus Watchdog") == {1: 5, 2: 5}
        bus.clear_watchdog([1, 2])
        assert bus.read_item([1, 2], "Bus Watchdog") == {1: 0, 2: 0}
        with pytest.raises(ValueError, match="multiple of 20"):
            bus.set_watchdog([1], 30)
        with pytest.raises(KeyError, match="no control-table item 'Speed'"):
            bus.read_item([1], "Speed")


def test_eeprom_write_with_torque_on_is_a_servo_error():
    with open_sim("ids=1") as bus:
        bus.torque([1], True)
        with pytest.raises(ServoError, match=r"^servo 1: write Return Delay Time: access error"):
            bus.write_item([1], "Return Delay Time", 0)


# -- faults, each one error type ------------------------------------------------------------


def test_silent_servo_is_a_timeout_naming_it():
    with open_sim("ids=1,2,3&fault=silence:2") as bus:
        assert sorted(bus.ping([1, 2, 3])) == [1, 3]
        with pytest.raises(CommunicationError, match=r"^servo 2: read Torque Enable \(ping\)"):
            bus.read_item([2], "Torque Enable")


def test_silence_during_sync_read():
    with open_sim("ids=1,2,3&fault=silence:2@8") as bus:
        bus.ping([1, 2, 3])
        with pytest.raises(CommunicationError) as caught:
            for _ in range(10):
                bus.read_positions([1, 2, 3])
    assert str(caught.value) == "servo 2: sync read Present Position: no reply (timeout)"
    assert caught.value.servo_id == 2


def test_bad_crc_is_a_corrupt_reply():
    with open_sim("ids=1,2&fault=crc:2@6") as bus:
        bus.ping([1, 2])
        with pytest.raises(CommunicationError, match=r"^servo 2: .*corrupt reply"):
            for _ in range(10):
                bus.read_positions([1, 2])


def test_dropped_bytes_after_retries():
    with open_sim("ids=1&fault=drop:1=3") as bus:
        with pytest.raises(CommunicationError, match=r"^servo 1: ping: corrupt reply"):
            bus.ping([1])


def test_hardware_error_is_decoded():
    with open_sim("ids=1,2&fault=hwerror:2=overheat") as bus:
        errors = bus.read_errors([1, 2])
        assert not errors[1]
        assert errors[2].overheating and errors[2].active == ("overheating",)
        with pytest.raises(ServoError) as caught:
            bus.read_positions([1, 2])
    assert str(caught.value).startswith(
        "servo 2: sync read Present Position: hardware alert: overheating"
    )
    assert caught.value.hardware.overheating


def test_disconnect_is_a_bus_error():
    with open_sim("ids=1&fault=disconnect@3") as bus:
        bus.ping([1])
        with pytest.raises(CommunicationError, match=r"^sim://.*: port lost"):
            for _ in range(5):
                bus.write_positions({1: 0.0})
                bus.read_positions([1])


def test_protocol1_hardware_error_from_status_byte():
    with open_sim("ids=1&protocol=1&fault=hwerror:1=overload", protocol=1) as bus:
        assert bus.read_errors([1])[1].overload
        with pytest.raises(
            ServoError, match=r"^servo 1: read Present Position: servo reports overload"
        ):
            bus.read_positions([1])


# -- retries: setup requests try again on a lost or corrupt reply ---------------------------


def packets(bus):
    return bus.serial.sim_bus.packets_received


def setup_like_a_stream(bus, ids):
    found = bus.ping(ids)
    assert sorted(found) == sorted(ids)
    assert set(bus.operating_modes(ids).values()) == {3}
    for servo_id in ids:
        bus.goal_range(servo_id)
    bus.return_delay_us(ids)
    watchdogs = [i for i in ids if bus.has_item(i, "Bus Watchdog")]  # none on Protocol 1.0
    bus.set_watchdog(watchdogs, 100)
    bus.torque(ids, True)
    bus.clear_watchdog(watchdogs)
    bus.torque(ids, False)


@pytest.mark.parametrize("protocol", [2, 1])
def test_a_servo_that_misses_one_packet_in_three_is_still_found_and_set_up(protocol):
    # (Protocol 1.0 pings are two packets, a PING and a read of Model Number: one in two
    # would strike the second half of every attempt.)
    query = "ids=1,2&fault=silence:2/3" + ("&protocol=1" if protocol == 1 else "")
    with open_sim(query, protocol=protocol) as bus:
        for _ in range(6):
            assert 2 in bus.ping([2])  # some first attempts go unanswered
        setup_like_a_stream(bus, [1, 2])


def test_the_model_lookup_of_a_first_request_is_retried_too():
    with open_sim("ids=1,2&fault=silence:2/2") as bus:
        bus.write_positions({1: 0.0})  # its sync write (a broadcast) is packet 1 to servo 2
        assert bus.read_item([2], "ID") == {2: 2}  # its model lookup's first ping is silent
        bus.write_positions({1: 0.0, 2: 0.0})


def test_an_absent_servo_is_missing_after_a_bounded_number_of_tries():
    with open_sim("ids=1", retries=2) as bus:
        before = packets(bus)
        assert bus.ping([1, 5]).keys() == {1}
        assert packets(bus) - before == 1 + 3  # servo 1 once, id 5: 3 tries
    with open_sim("ids=1", retries=0) as bus:
        before = packets(bus)
        assert bus.ping([5]) == {}
        assert packets(bus) - before == 1


def test_each_retry_waits_longer_for_a_late_reply():
    with open_sim("ids=1,2") as bus:
        port, slack = bus._port, []
        record = port.setPacketTimeout
        port.setPacketTimeout = lambda n: (slack.append(port.slack_ms), record(n))
        assert bus.ping([1, 2]).keys() == {1, 2}
        assert slack == [2.0, 2.0]
        bus.serial.sim_bus.inject("silence:2")
        slack.clear()
        assert bus.ping([2]) == {}
        assert slack == [2.0, 4.0, 8.0]  # ms beyond transfer time and adapter latency
        slack.clear()
        with pytest.raises(CommunicationError):
            bus.read_errors([2])  # the loop's requests: once, at the normal timeout
        assert slack == [2.0] and port.slack_ms == 2.0


def test_a_servo_that_answered_corrupt_is_not_reported_missing():
    # attempts to servo 2: corrupt, silent (the 2nd packet), corrupt
    with open_sim("ids=1,2&fault=crc:2;silence:2/2") as bus:
        with pytest.raises(CommunicationError, match=r"^servo 2: ping: corrupt reply"):
            bus.ping([2])


def test_a_status_error_is_never_sent_again():
    with open_sim("ids=1") as bus:
        bus.torque([1], True)
        before = packets(bus)
        with pytest.raises(ServoError, match="access error"):
            bus.write_item([1], "Return Delay Time", 0)
        assert packets(bus) - before == 1


# -- the health check: read_errors of one servo is one request --------------------------------


@pytest.mark.parametrize("protocol", [2, 1])
def test_health_check_of_one_servo_is_one_packet(protocol):
    query = "ids=1,2&fault=hwerror:2=overload" + ("&protocol=1" if protocol == 1 else "")
    with open_sim(query, protocol=protocol) as bus:
        bus.ping([1, 2])
        for servo_id, overload in ((1, False), (2, True)):
            before = packets(bus)
            errors = bus.read_errors([servo_id])
            assert packets(bus) - before == 1
            assert errors[servo_id].overload is overload


@pytest.mark.parametrize("protocol", [2, 1])
@pytest.mark.parametrize("fault, words", [("silence:2", "no reply"), ("crc:2", "corrupt reply")])
def test_health_check_is_not_retried_so_its_cost_is_one_timeout(protocol, fault, words):
    query = "ids=1,2" + ("&protocol=1" if protocol == 1 else "")
    with open_sim(query, protocol=protocol) as bus:
        bus.ping([1, 2])
        bus.serial.sim_bus.inject(fault)
        before = packets(bus)
        with pytest.raises(CommunicationError, match=f"^servo 2: read .*: {words}"):
            bus.read_errors([2])
        assert packets(bus) - before == 1  # the caller counts failures and asks again


# -- protocol 1.0 ---------------------------------------------------------------------------


def test_ax12a_round_trip_protocol1():
    per_tick = math.radians(300) / 1024
    with open_sim("ids=1,2&protocol=1&model=12", protocol=1) as bus:
        assert {i.model_name for i in bus.scan(range(4))} == {"AX-12A"}
        bus.torque([1, 2], True)
        bus.write_positions({1: 0.5, 2: -2.0})
        assert bus.read_item([1, 2], "Goal Position") == {
            1: 512 + round(0.5 / per_tick),
            2: 512 + round(-2.0 / per_tick),
        }
        let_motors_arrive(bus)
        assert bus.read_positions([1, 2]) == pytest.approx({1: 0.5, 2: -2.0}, abs=per_tick)
        assert bus.operating_modes([1]) == {1: 3}
        with pytest.raises(GoalOutOfRange):
            bus.write_positions({1: math.radians(151)})


# -- opening ports --------------------------------------------------------------------------


def test_missing_device():
    with pytest.raises(PortOpenError, match=r"^open /dev/ttyUSB97: no such device"):
        DynamixelBus("/dev/ttyUSB97")


def test_busy_port(tmp_path):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    try:
        with DynamixelBus(path):
            with pytest.raises(PortOpenError, match=f"^open {path}: port busy"):
                DynamixelBus(path)
    finally:
        os.close(master)
        os.close(slave)


def test_unknown_url_scheme():
    with pytest.raises(PortOpenError, match="^open nope://x: invalid URL"):
        DynamixelBus("nope://x")


def test_unsupported_baudrate_lists_the_supported():
    with pytest.raises(ValueError, match=r"baud rate 12345 is not supported; use one of .*1000000"):
        DynamixelBus("sim://?ids=1", baudrate=12345)


def test_port_errors_are_bus_errors_are_oserrors():
    assert issubclass(PortOpenError, BusError) and issubclass(BusError, OSError)
    assert issubclass(GoalOutOfRange, ValueError)


def test_permission_denied_suggests_the_dialout_group():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.chmod(path, 0o000 if os.geteuid() else 0o600)
    root = os.geteuid() == 0
    try:
        if root:
            os.seteuid(65534)  # nobody: the root-owned device is now out of reach
        with pytest.raises(PortOpenError, match=f"^open {path}: permission denied") as info:
            DynamixelBus(path)
    finally:
        if root:
            os.seteuid(0)
        os.close(master)
        os.close(slave)
    if sys.platform.startswith("linux"):
        assert "dialout group" in str(info.value)


def test_latency_timer_path_only_for_usb_serial_adapters():
    from drivers.dynamixel.port import latency_timer_path

    assert latency_timer_path("sim://?ids=1") is None
    assert latency_timer_path("/dev/ttyACM0") is None
    assert latency_timer_path("/dev/ttyUSB3") == "/sys/bus/usb-serial/devices/ttyUSB3/latency_timer"
