"""Factory Reset, Reboot and Clear, against the ROBOTIS e-manual's byte examples and rules.

Protocol 2.0 (e-manual "Protocol 2.0"): Factory Reset 0x06 with option 0xFF (all), 0x01 (all
but ID), 0x02 (all but ID and baud rate), a broadcast 0xFF ignored; Reboot 0x08; Clear 0x10 with
0x01 44 58 4C 22, Result Fail while moving. Protocol 1.0: Reset 0x06 without parameters, no
Reboot (an undefined instruction: Instruction Error bit 0x40).
"""

import pytest
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from tests.drivers.packets import p1, p1_status, p2, p2_status
from tests.drivers.sim_port import sdk_port, sdk_port_with_clock

PH2, PH1 = PacketHandler(2.0), PacketHandler(1.0)
X_ID, X_BAUD, X_PROTOCOL, X_TORQUE, X_LED, X_HW = 7, 8, 13, 64, 65, 70
X_PROFILE_VELOCITY, X_GOAL, X_PRESENT, X_VELOCITY_LIMIT = 112, 116, 132, 44
OK = p2_status(1)  # e-manual: FF FF FD 00 01 04 00 55 00 A1 0C


def h(text: str) -> bytes:
    return bytes.fromhex(text)


def configured(port):
    """A new servo (57600) given Velocity Limit 100, ID 5 and Baud Rate 3 (1M); port at 1M."""
    port.ser.baudrate = 57600
    assert PH2.write4ByteTxRx(port, 1, X_VELOCITY_LIMIT, 100) == (COMM_SUCCESS, 0)
    assert PH2.write1ByteTxRx(port, 1, X_ID, 5) == (COMM_SUCCESS, 0)
    assert PH2.write1ByteTxRx(port, 5, X_BAUD, 3) == (COMM_SUCCESS, 0)
    port.ser.baudrate = 1_000_000
    return port


def test_emanual_factory_reset_example_keeps_the_id() -> None:
    port = configured(sdk_port("sim://?ids=1&baud=factory"))
    port.ser.write(h("FF FF FD 00 05 04 00 06 01") + p2(5, 0x06, b"\x01")[-2:])
    assert port.ser.read(100) == p2_status(5)
    assert OK == h("FF FF FD 00 01 04 00 55 00 A1 0C")
    assert p2(1, 0x06, b"\x01") == h("FF FF FD 00 01 04 00 06 01 A1 E6")  # the e-manual's bytes
    assert PH2.ping(port, 5)[1] == COMM_RX_TIMEOUT  # back at 57600
    port.ser.baudrate = 57600
    assert PH2.read4ByteTxRx(port, 5, X_VELOCITY_LIMIT) == (265, COMM_SUCCESS, 0)


def test_factory_reset_all_returns_id_1_at_57600() -> None:
    port = configured(sdk_port("sim://?ids=1&baud=factory"))
    assert PH2.factoryReset(port, 5, 0xFF) == (COMM_SUCCESS, 0)  # answered at 1M, as ID 5
    port.ser.baudrate = 57600
    assert PH2.ping(port, 5)[1] == COMM_RX_TIMEOUT
    assert PH2.ping(port, 1) == (1060, COMM_SUCCESS, 0)
    assert PH2.read1ByteTxRx(port, 1, X_BAUD) == (1, COMM_SUCCESS, 0)


def test_factory_reset_keeping_id_and_baud_rate() -> None:
    port = configured(sdk_port("sim://?ids=1&baud=factory"))
    assert PH2.factoryReset(port, 5, 0x02) == (COMM_SUCCESS, 0)
    assert PH2.read4ByteTxRx(port, 5, X_VELOCITY_LIMIT) == (265, COMM_SUCCESS, 0)
    assert PH2.read1ByteTxRx(port, 5, X_BAUD) == (3, COMM_SUCCESS, 0)


def test_factory_reset_protocol_type_and_unknown_option() -> None:
    port = sdk_port("sim://?ids=1&model=1060&protocol=1")  # an XL430 on Protocol 1.0
    port.ser.write(p1(1, 0x06))  # Protocol 1.0 Reset: no option, resets all
    assert port.ser.read(100) == p1_status(1)
    port.ser.baudrate = 57600  # the factory rate
    assert PH2.read1ByteTxRx(port, 1, X_PROTOCOL) == (2, COMM_SUCCESS, 0)
    assert PH2.factoryReset(port, 1, 0x03) == (COMM_SUCCESS, 0x04)  # Data Range Error


def test_broadcast_reset_all_is_ignored_but_reset_keeping_id_is_not() -> None:
    port = sdk_port("sim://?ids=1,2")
    for servo_id in (1, 2):
        assert PH2.write4ByteTxRx(port, servo_id, X_VELOCITY_LIMIT, 100) == (COMM_SUCCESS, 0)
    port.ser.write(p2(0xFE, 0x06, b"\xff"))
    assert PH2.read4ByteTxRx(port, 2, X_VELOCITY_LIMIT) == (100, COMM_SUCCESS, 0)
    port.ser.write(p2(0xFE, 0x06, b"\x01"))
    assert port.ser.read(100) == b""
    port.ser.baudrate = 57600  # the reset baud rate is the factory one
    assert [PH2.read4ByteTxRx(port, i, X_VELOCITY_LIMIT)[0] for i in (1, 2)] == [265, 265]


def test_protocol1_reset_example_and_no_reboot() -> None:
    port = sdk_port("sim://?ids=0&model=12")
    port.ser.write(h("FF FF 00 02 06 F7"))  # e-manual, Protocol 1.0 Factory Reset example
    assert port.ser.read(100) == h("FF FF 00 02 00 FD")
    port.ser.baudrate = 1_000_000  # the AX-12A's factory rate
    assert PH1.ping(port, 1)[1] == COMM_SUCCESS  # ID back to 1
    port.ser.write(p1(1, 0x08))
    assert port.ser.read(100) == p1_status(1, error=0x40)


def test_reboot_clears_the_hardware_error_and_turns_torque_off() -> None:
    port = sdk_port("sim://?ids=1&fault=hwerror:1=overload")
    assert PH2.read1ByteTxRx(port, 1, X_HW) == (0x20, COMM_SUCCESS, 0x80)
    assert PH2.write1ByteTxRx(port, 1, X_TORQUE, 1) == (COMM_SUCCESS, 0x81)  # Result Fail
    port.ser.write(p2(1, 0x08))
    assert port.ser.read(100) == p2_status(1, error=0x80)  # the reply precedes the reboot
    assert PH2.read1ByteTxRx(port, 1, X_HW) == (0, COMM_SUCCESS, 0)
    assert PH2.write1ByteTxRx(port, 1, X_TORQUE, 1) == (COMM_SUCCESS, 0)
    assert PH2.reboot(port, 1) == (COMM_SUCCESS, 0)
    assert PH2.read1ByteTxRx(port, 1, X_TORQUE) == (0, COMM_SUCCESS, 0)


def test_clear_example_and_result_fail_while_moving() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1")
    port.ser.write(h("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"))  # e-manual example
    assert port.ser.read(100) == OK
    assert PH2.write1ByteTxRx(port, 1, X_TORQUE, 1) == (COMM_SUCCESS, 0)
    assert PH2.write4ByteTxRx(port, 1, X_GOAL, 3000) == (COMM_SUCCESS, 0)
    clock.advance(0.05)
    port.ser.write(p2(1, 0x10, h("01 44 58 4C 22")))
    assert port.ser.read(100) == p2_status(1, error=0x01)
    port.ser.write(p2(1, 0x10, h("01 00 00 00 00")))
    assert port.ser.read(100) == p2_status(1, error=0x04)


@pytest.mark.parametrize("query", ["model=350", "model=29"])
def test_models_without_clear_answer_an_instruction_error(query: str) -> None:
    port = sdk_port(f"sim://?ids=1&{query}")
    if "29" in query:
        port.ser.write(p1(1, 0x10, h("01 44 58 4C 22")))
        assert port.ser.read(100) == p1_status(1, error=0x40)
    else:
        port.ser.write(p2(1, 0x10, h("01 44 58 4C 22")))
        assert port.ser.read(100) == p2_status(1, error=0x02)
