"""Injected faults, by URL query and by the bus API, and the bus watchdog."""

import pytest
import serial
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncWrite,
    PacketHandler,
)

from drivers.sim import Fault, parse_fault
from tests.drivers.packets import p2
from tests.drivers.sim_port import sdk_port, sdk_port_with_clock

PH = PacketHandler(2.0)
TORQUE, HW_ERROR, WATCHDOG, PROFILE_VEL, GOAL, PRESENT = 64, 70, 98, 112, 116, 132


def test_silence_from_the_start_and_after_n_packets() -> None:
    port = sdk_port("sim://?ids=1,2,3&fault=silence:2;silence:3@2")
    assert PH.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert PH.ping(port, 3)[1] == COMM_SUCCESS  # packet 2: still answering
    assert PH.ping(port, 3)[1] == COMM_RX_TIMEOUT  # packet 3: silent
    assert PH.ping(port, 1)[1] == COMM_SUCCESS
    found, _ = PH.broadcastPing(port)
    assert set(found) == {1}


def test_silent_servo_also_ignores_writes() -> None:
    port = sdk_port("sim://?ids=1")
    bus = port.ser.sim_bus
    bus.inject("silence:1")
    PH.write4ByteTxOnly(port, 1, PROFILE_VEL, 77)
    bus.clear_faults()
    assert PH.read4ByteTxRx(port, 1, PROFILE_VEL) == (0, COMM_SUCCESS, 0)


def test_bad_crc_replies() -> None:
    port = sdk_port("sim://?ids=1,2&fault=crc:1")
    assert PH.ping(port, 1)[1] == COMM_RX_CORRUPT
    assert PH.ping(port, 2)[1] == COMM_SUCCESS


def test_dropped_bytes() -> None:
    port = sdk_port("sim://?ids=1&fault=drop:1=3")
    port.ser.write(p2(1, 0x01))
    assert len(port.ser.read(100)) == 14 - 3
    assert PH.ping(port, 1)[1] in (COMM_RX_CORRUPT, COMM_RX_TIMEOUT)


def test_instruction_with_bad_crc_gets_crc_error() -> None:
    port = sdk_port("sim://?ids=1")
    bad = bytearray(p2(1, 0x02, bytes([132, 0, 4, 0])))
    bad[-1] ^= 0xFF
    port.ser.write(bytes(bad))
    reply = port.ser.read(100)
    assert reply[4] == 1 and reply[8] == 0x03  # CRC Error


def test_hardware_error_sets_alert_and_shuts_down() -> None:
    port = sdk_port("sim://?ids=1,2")
    PH.write1ByteTxRx(port, 1, TORQUE, 1)
    port.ser.sim_bus.inject("hwerror:1=overheat")
    model, comm, error = PH.ping(port, 1)
    assert (model, comm, error) == (1060, COMM_SUCCESS, 0x80)
    assert PH.read1ByteTxRx(port, 1, HW_ERROR) == (0x04, COMM_SUCCESS, 0x80)
    assert PH.read1ByteTxRx(port, 1, TORQUE)[0] == 0  # overheat is in Shutdown by default
    assert PH.write1ByteTxRx(port, 1, TORQUE, 1) == (COMM_SUCCESS, 0x81)
    assert PH.ping(port, 2)[2] == 0
    assert PH.reboot(port, 1) == (COMM_SUCCESS, 0x80)  # answered before the reboot
    assert PH.read1ByteTxRx(port, 1, HW_ERROR) == (0, COMM_SUCCESS, 0)


def test_voltage_error_keeps_torque() -> None:
    port = sdk_port("sim://?ids=1&fault=hwerror:1=voltage@1")
    PH.write1ByteTxRx(port, 1, TORQUE, 1)
    assert PH.read1ByteTxRx(port, 1, TORQUE) == (1, COMM_SUCCESS, 0x80)
    assert PH.read1ByteTxRx(port, 1, HW_ERROR)[0] == 0x01


def test_disconnect_raises_like_a_yanked_adapter() -> None:
    port = sdk_port("sim://?ids=1&fault=disconnect@2")
    assert PH.ping(port, 1)[1] == COMM_SUCCESS
    assert PH.ping(port, 1)[1] == COMM_SUCCESS
    with pytest.raises(serial.SerialException) as raised:
        port.ser.write(p2(1, 0x01))
    assert isinstance(raised.value, OSError)
    with pytest.raises(OSError):
        port.ser.read(1)
    with pytest.raises(OSError):
        port.ser.in_waiting  # noqa: B018


@pytest.mark.parametrize(
    "spec, message",
    [
        ("explode:1", "unknown kind"),
        ("hwerror:1=melted", "CAUSE one of"),
        ("drop:1=x", "whole number"),
        ("silence:1=3", "takes no value"),
        ("disconnect:2", "takes no ID"),
        ("silence:1@", "KIND[:ID]"),
    ],
)
def test_bad_fault_specs(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[")):
        parse_fault(spec)


def test_watchdog_stops_the_servo_and_locks_goal() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1")
    PH.write4ByteTxRx(port, 1, PROFILE_VEL, 50)
    PH.write1ByteTxRx(port, 1, WATCHDOG, 5)  # 5 x 20 ms
    PH.write1ByteTxRx(port, 1, TORQUE, 1)
    PH.write4ByteTxRx(port, 1, GOAL, 4000)
    clock.advance(0.08)  # within the watchdog period: still moving
    moving, _, _ = PH.read4ByteTxRx(port, 1, PRESENT)
    clock.advance(0.5)  # silence on the bus for 0.5 s > 0.1 s
    stopped, _, _ = PH.read4ByteTxRx(port, 1, PRESENT)
    ticks_per_s = 50 * 0.229 / 60 * 4096  # Profile Velocity 50 in ticks/s
    assert stopped - moving == pytest.approx(0.1 * ticks_per_s, abs=2)  # stopped at the trip
    assert PH.read1ByteTxRx(port, 1, WATCHDOG)[0] == 0xFF  # -1: Bus Watchdog Error
    assert PH.write4ByteTxRx(port, 1, GOAL, 3000) == (COMM_SUCCESS, 0x04)  # Range Error
    clock.advance(1.0)
    assert PH.read4ByteTxRx(port, 1, PRESENT)[0] == stopped
    PH.write1ByteTxRx(port, 1, WATCHDOG, 0)
    assert PH.write4ByteTxRx(port, 1, GOAL, 3000) == (COMM_SUCCESS, 0)


# -- intermittent faults (/N) ---------------------------------------------------------------


def test_intermittent_silence_strikes_one_packet_in_n_to_its_servo() -> None:
    port = sdk_port("sim://?ids=1,2&fault=silence:2/3")
    answers = []
    for _ in range(9):
        answers.append(PH.ping(port, 2)[1] == COMM_SUCCESS)
        assert PH.ping(port, 1)[1] == COMM_SUCCESS  # not counted for servo 2, never struck
    assert answers == [True, True, False] * 3


def test_intermittent_silence_also_skips_a_broadcast() -> None:
    port = sdk_port("sim://?ids=1,2&fault=silence:2/2")
    PH.write1ByteTxRx(port, 2, TORQUE, 1)  # packet 1 to servo 2: answered
    PH.write4ByteTxRx(port, 1, GOAL, 2048)  # not servo 2's
    writer = GroupSyncWrite(port, PH, GOAL, 4)
    writer.addParam(2, list((1000).to_bytes(4, "little")))
    writer.txPacket()  # packet 2 to servo 2 (broadcast): ignored, goal not taken
    assert PH.read4ByteTxRx(port, 2, GOAL)[0] == 2048  # packet 3: answered
    writer.txPacket()  # packet 4: ignored again
    writer.txPacket()  # packet 5: taken
    assert PH.read4ByteTxRx(port, 2, GOAL)[1] == COMM_RX_TIMEOUT  # packet 6: silent
    assert PH.read4ByteTxRx(port, 2, GOAL)[0] == 1000


def test_intermittent_crc_after_m_packets_and_a_permanent_fault_beside_it() -> None:
    port = sdk_port("sim://?ids=1,2&fault=crc:1/2@4;silence:2")
    results = [PH.ping(port, 1)[1] for _ in range(8)]
    ok, bad = COMM_SUCCESS, COMM_RX_CORRUPT
    assert results == [ok, ok, ok, ok, ok, bad, ok, bad]
    assert PH.ping(port, 2)[1] == COMM_RX_TIMEOUT  # the permanent silence stays through it


def test_intermittent_drop_without_id_counts_every_packet() -> None:
    port = sdk_port("sim://?ids=1,2&fault=drop=3/4")
    lengths = []
    for servo_id in (1, 2, 1, 2, 1, 2, 1, 2):
        port.ser.write(p2(servo_id, 0x01))
        lengths.append(len(port.ser.read(100)))
    assert lengths == [14, 14, 14, 11, 14, 14, 14, 11]


def test_clear_faults_ends_intermittent_ones() -> None:
    port = sdk_port("sim://?ids=1")
    port.ser.sim_bus.inject("silence:1/2")
    assert [PH.ping(port, 1)[1] for _ in range(2)] == [COMM_SUCCESS, COMM_RX_TIMEOUT]
    port.ser.sim_bus.clear_faults()
    assert all(PH.ping(port, 1)[1] == COMM_SUCCESS for _ in range(4))


@pytest.mark.parametrize(
    "spec, expected",
    [
        ("silence:2/10", Fault("silence", 2, None, 0, 10)),
        ("crc:1/5@100", Fault("crc", 1, None, 100, 5)),
        ("drop:3=2/4", Fault("drop", 3, 2, 0, 4)),
        ("silence:2@40", Fault("silence", 2, None, 40, 0)),
    ],
)
def test_intermittent_fault_syntax(spec: str, expected: Fault) -> None:
    assert parse_fault(spec) == expected


@pytest.mark.parametrize(
    "spec, message",
    [
        ("silence:2/1", "N must be 2 or more"),
        ("silence:2/0", "N must be 2 or more"),
        ("hwerror:1=overload/3", "only silence, crc, drop"),
        ("disconnect/3", "only silence, crc, drop"),
        ("silence:2@4/3", r"KIND\[:ID\]\[=VALUE\]\[/N\]\[@M\]"),
    ],
)
def test_bad_intermittent_specs(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_fault(spec)
