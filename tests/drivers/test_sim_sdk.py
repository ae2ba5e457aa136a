"""Protocol 2.0 servos on sim:// driven by the real dynamixel-sdk, and raw e-manual bytes."""

import pytest
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
)

from tests.drivers.sim_port import sdk_port

PH = PacketHandler(2.0)
# XL430-W250 (model 1060) addresses, ROBOTIS e-manual control table.
ID, BAUD, OPERATING_MODE, TORQUE, SRL, HW_ERROR = 7, 8, 11, 64, 68, 70
PROFILE_VELOCITY, GOAL, PRESENT, INDIRECT_DATA = 112, 116, 132, 224
TICKS_PER_RAD = 4096 / (2 * 3.14159265)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


def ok(result: tuple) -> tuple:
    *values, comm, error = result if len(result) == 3 else (None, *result)
    assert comm == COMM_SUCCESS and error == 0, (comm, error)
    return values[0] if values else None


def test_emanual_ping_and_read_bytes_on_the_wire() -> None:
    # e-manual, Protocol 2.0 Ping/Read examples: an XM430-W210 (1030), firmware 38, at tick 166.
    port = sdk_port(f"sim://?ids=1&model=1030&pos={(166 - 2048) / TICKS_PER_RAD!r}")
    port.ser.sim_bus.servo(1).set("Firmware Version", 38)
    port.ser.write(h("FF FF FD 00 01 03 00 01 19 4E"))
    assert port.ser.read(100) == h("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
    port.ser.write(h("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"))
    assert port.ser.read(100) == h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")


def test_ping_read_write_through_sdk() -> None:
    port = sdk_port("sim://?ids=1,2&model=1060&pos=1:0.5,2:-0.3")
    assert ok(PH.ping(port, 1)) == 1060
    assert ok(PH.read4ByteTxRx(port, 1, PRESENT)) == 2048 + round(0.5 * TICKS_PER_RAD)
    assert ok(PH.read4ByteTxRx(port, 2, PRESENT)) == 2048 + round(-0.3 * TICKS_PER_RAD)
    ok(PH.write4ByteTxRx(port, 2, PROFILE_VELOCITY, 123))
    assert ok(PH.read4ByteTxRx(port, 2, PROFILE_VELOCITY)) == 123
    assert ok(PH.read1ByteTxRx(port, 1, OPERATING_MODE)) == 3
    assert ok(PH.read1ByteTxRx(port, 1, SRL)) == 2
    _, comm, _ = PH.ping(port, 9)
    assert comm == COMM_RX_TIMEOUT


def test_broadcast_ping_lists_every_servo() -> None:
    port = sdk_port("sim://?ids=3,1,2&model=1060,2:1020")
    found, comm = PH.broadcastPing(port)
    assert comm == COMM_SUCCESS
    assert found == {1: [1060, 52], 2: [1020, 52], 3: [1060, 52]}
    port.ser.write(h("FF FF FD 00 FE 03 00 01 31 42"))  # e-manual broadcast ping
    replies = port.ser.read(100)
    assert [replies[i + 4] for i in range(0, len(replies), 14)] == [1, 2, 3]


def test_sync_write_then_sync_read_in_request_order() -> None:
    port = sdk_port("sim://?ids=1-3&model=1060")
    writer = GroupSyncWrite(port, PH, PROFILE_VELOCITY, 4)
    for servo_id in (1, 2, 3):
        assert writer.addParam(servo_id, (100 * servo_id).to_bytes(4, "little"))
    assert writer.txPacket() == COMM_SUCCESS
    assert port.ser.in_waiting == 0  # sync write is never answered
    reader = GroupSyncRead(port, PH, PROFILE_VELOCITY, 4)
    for servo_id in (3, 1, 2):
        reader.addParam(servo_id)
    assert reader.txPacket() == COMM_SUCCESS
    replies = port.ser.read(1000)
    assert [replies[i + 4] for i in range(0, len(replies), 15)] == [3, 1, 2]
    port.is_using = False  # the replies were taken raw, not by the SDK's rxPacket
    assert reader.txRxPacket() == COMM_SUCCESS
    assert [reader.getData(i, PROFILE_VELOCITY, 4) for i in (1, 2, 3)] == [100, 200, 300]
    assert reader.fastSyncRead() == COMM_SUCCESS
    assert [reader.getData(i, PROFILE_VELOCITY, 4) for i in (1, 2, 3)] == [100, 200, 300]


def test_bulk_read_different_items() -> None:
    port = sdk_port("sim://?ids=1,2&model=1060&pos=2:1.0")
    reader = GroupBulkRead(port, PH)
    reader.addParam(1, SRL, 1)
    reader.addParam(2, PRESENT, 4)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert reader.getData(1, SRL, 1) == 2
    assert reader.getData(2, PRESENT, 4) == 2048 + round(TICKS_PER_RAD)


def test_byte_stuffing_round_trip() -> None:
    # 0x00FDFFFF puts FF FF FD into both the write instruction and the read's status packet.
    # Indirect Data 1-4 (224, one byte each, 0-255) take it; Profile Velocity (0-32767) would
    # answer a Data Range Error.
    port = sdk_port("sim://?ids=1")
    ok(PH.write4ByteTxRx(port, 1, INDIRECT_DATA, 0x00FDFFFF))
    port.ser.write(
        h("FF FF FD 00 01 07 00 02 E0 00 04 00") + crc_of("FF FF FD 00 01 07 00 02 E0 00 04 00")
    )
    raw = port.ser.read(100)
    assert raw[9:14] == h("FF FF FD FD 00") and raw[5] == 9  # stuffed, length counts it
    assert ok(PH.read4ByteTxRx(port, 1, INDIRECT_DATA)) == 0x00FDFFFF


def crc_of(text: str) -> bytes:
    from tests.drivers.packets import crc16

    return crc16(h(text)).to_bytes(2, "little")


def test_status_return_level() -> None:
    port = sdk_port("sim://?ids=1")
    ok(PH.write1ByteTxRx(port, 1, SRL, 1))
    assert PH.write4ByteTxRx(port, 1, PROFILE_VELOCITY, 7) == (COMM_RX_TIMEOUT, 0)
    assert ok(PH.read4ByteTxRx(port, 1, PROFILE_VELOCITY)) == 7  # write did happen; reads answer
    PH.write1ByteTxOnly(port, 1, SRL, 0)
    assert PH.read1ByteTxRx(port, 1, SRL)[1] == COMM_RX_TIMEOUT
    assert ok(PH.ping(port, 1)) == 1060  # ping is always answered


def test_broadcast_write_is_silent_and_applies_to_all() -> None:
    port = sdk_port("sim://?ids=1,2")
    assert PH.write4ByteTxOnly(port, 0xFE, PROFILE_VELOCITY, 55) == COMM_SUCCESS
    assert port.ser.in_waiting == 0
    assert [ok(PH.read4ByteTxRx(port, i, PROFILE_VELOCITY)) for i in (1, 2)] == [55, 55]


@pytest.mark.parametrize(
    "address, size, value", [(ID, 1, 2), (BAUD, 1, 2), (OPERATING_MODE, 1, 4), (48, 4, 2)]
)
def test_eeprom_is_locked_while_torque_is_on(address: int, size: int, value: int) -> None:
    # Each value is in its item's range (e-manual XL430-W250: Operating Mode 4 is Extended
    # Position; 2 is no mode of an XL430 and would be a Data Range Error).
    port = sdk_port("sim://?ids=1")
    write = PH.write1ByteTxRx if size == 1 else PH.write4ByteTxRx
    before = ok(PH.read1ByteTxRx(port, 1, address)) if size == 1 else None
    ok(PH.write1ByteTxRx(port, 1, TORQUE, 1))
    assert write(port, 1, address, value) == (COMM_SUCCESS, 0x07)  # Access Error
    if before is not None:
        assert ok(PH.read1ByteTxRx(port, 1, address)) == before
    ok(PH.write1ByteTxRx(port, 1, TORQUE, 0))
    assert write(port, 1, address, value) == (COMM_SUCCESS, 0)


def test_read_only_partial_and_out_of_limit_writes_are_refused() -> None:
    port = sdk_port("sim://?ids=1")
    assert PH.write4ByteTxRx(port, 1, PRESENT, 5) == (COMM_SUCCESS, 0x07)
    assert PH.write2ByteTxRx(port, 1, GOAL, 5) == (COMM_SUCCESS, 0x05)  # half of a 4-byte item
    assert PH.write4ByteTxRx(port, 1, GOAL, 5000) == (COMM_SUCCESS, 0x06)  # beyond 4095
    ok(PH.write4ByteTxRx(port, 1, 48, 3000))  # Max Position Limit
    assert PH.write4ByteTxRx(port, 1, GOAL, 3001) == (COMM_SUCCESS, 0x06)
    assert PH.readTxRx(port, 1, 1000, 4)[1:] == (COMM_SUCCESS, 0x07)  # past the table


def test_id_change_and_reboot() -> None:
    port = sdk_port("sim://?ids=1")
    ok(PH.write1ByteTxRx(port, 1, ID, 5))
    assert ok(PH.ping(port, 5)) == 1060
    ok(PH.write4ByteTxRx(port, 5, PROFILE_VELOCITY, 99))
    ok(PH.write1ByteTxRx(port, 5, TORQUE, 1))
    assert PH.reboot(port, 5) == (COMM_SUCCESS, 0)
    assert ok(PH.read1ByteTxRx(port, 5, TORQUE)) == 0  # RAM back to defaults, ID kept
    assert ok(PH.read4ByteTxRx(port, 5, PROFILE_VELOCITY)) == 0
