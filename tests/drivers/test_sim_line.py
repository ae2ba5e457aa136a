"""What a simulated servo hears: its baud rate, its ID (shared by new servos), its protocol.

Baud Rate values and defaults are the ROBOTIS e-manual's, written out here independently of the
simulator: X series (XL430-W250 page, include control_table_baudrate_2) 0-7 = 9600, 57600,
115200, 1M, 2M, 3M, 4M, 4.5M, factory 1; MX-28 Protocol 1.0 2 000 000 / (value + 1), 250-252 =
2.25M, 2.5M, 3M, factory 34; AX-12A the same formula, factory 1.
"""

import pytest
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from tests.drivers.packets import p1, p1_status, p2, p2_status
from tests.drivers.sim_port import sdk_port

PH2, PH1 = PacketHandler(2.0), PacketHandler(1.0)
X_ID, X_BAUD, X_MODE, X_PROTOCOL, X_LED, X_PRESENT = 7, 8, 11, 13, 65, 132
P1_BAUD = 4  # AX / MX Protocol 1.0 Baud Rate address
X_RATES = [9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000]
PING_XL430 = bytes([0x24, 0x04, 52])  # model 1060, firmware 52


def at(port, bps: int):
    port.ser.baudrate = bps
    return port


def test_new_x_servo_answers_only_at_57600() -> None:
    port = sdk_port("sim://?ids=1&baud=factory")
    for bps in (9600, 115200, 1_000_000):
        assert PH2.ping(at(port, bps), 1)[1] == COMM_RX_TIMEOUT, bps
    assert PH2.ping(at(port, 57600), 1) == (1060, COMM_SUCCESS, 0)
    assert PH2.read1ByteTxRx(port, 1, X_BAUD) == (1, COMM_SUCCESS, 0)


@pytest.mark.parametrize("value", range(8))
def test_x_baud_rate_register_values(value: int) -> None:
    port = sdk_port("sim://?ids=1&baud=57600")
    at(port, 57600)
    # The status comes back at the old rate; the new one applies after it.
    assert PH2.write1ByteTxRx(port, 1, X_BAUD, value) == (COMM_SUCCESS, 0)
    wrong = 57600 if value != 1 else 1_000_000
    assert PH2.ping(at(port, wrong), 1)[1] == COMM_RX_TIMEOUT
    assert PH2.ping(at(port, X_RATES[value]), 1)[1] == COMM_SUCCESS


@pytest.mark.parametrize(
    "value, bps", [(1, 1_000_000), (34, 57600), (207, 9600), (250, 2_250_000), (252, 3_000_000)]
)
def test_mx28_protocol1_baud_rate_formula_and_special_values(value: int, bps: int) -> None:
    port = sdk_port("sim://?ids=1&model=29&baud=factory")
    assert PH1.read1ByteTxRx(at(port, 57600), 1, P1_BAUD) == (34, COMM_SUCCESS, 0)
    assert PH1.write1ByteTxRx(port, 1, P1_BAUD, value) == (COMM_SUCCESS, 0)
    assert PH1.ping(at(port, bps), 1)[1] == COMM_SUCCESS
    assert PH1.ping(at(port, bps * 2), 1)[1] == COMM_RX_TIMEOUT


def test_new_ax12a_answers_at_1m() -> None:
    port = sdk_port("sim://?ids=1&model=12&baud=factory")
    assert PH1.ping(at(port, 57600), 1)[1] == COMM_RX_TIMEOUT
    assert PH1.ping(at(port, 1_000_000), 1)[1] == COMM_SUCCESS


def test_default_servos_follow_the_port_until_their_baud_rate_is_written() -> None:
    port = sdk_port("sim://?ids=1")
    for bps, value in ((1_000_000, 3), (57600, 1), (4_500_000, 7)):
        assert PH2.read1ByteTxRx(at(port, bps), 1, X_BAUD) == (value, COMM_SUCCESS, 0)
    assert PH2.write1ByteTxRx(port, 1, X_BAUD, 3) == (COMM_SUCCESS, 0)
    assert PH2.ping(port, 1)[1] == COMM_RX_TIMEOUT  # still at 4.5M: now it listens at 1M
    assert PH2.ping(at(port, 1_000_000), 1)[1] == COMM_SUCCESS


def test_a_rate_the_model_lacks_is_refused_in_the_url() -> None:
    with pytest.raises(ValueError, match="XL430-W250 has no baud rate 12345"):
        sdk_port("sim://?baud=12345")


def test_out_of_range_writes_get_a_data_range_error_and_change_nothing() -> None:
    port = sdk_port("sim://?ids=1")
    assert PH2.write1ByteTxRx(port, 1, X_MODE, 99) == (COMM_SUCCESS, 0x04)
    assert PH2.write1ByteTxRx(port, 1, X_BAUD, 200) == (COMM_SUCCESS, 0x04)
    assert PH2.read1ByteTxRx(port, 1, X_MODE) == (3, COMM_SUCCESS, 0)
    assert PH2.read1ByteTxRx(port, 1, X_BAUD)[1:] == (COMM_SUCCESS, 0)
    assert PH2.ping(port, 1)[1] == COMM_SUCCESS  # still at the port's rate
    # Protocol 1.0: the Range Error bit (0x08); AX-12A Baud Rate 255 is past its 0-254.
    port = sdk_port("sim://?ids=1&model=12")
    assert PH1.write1ByteTxRx(port, 1, P1_BAUD, 255) == (COMM_SUCCESS, 0x08)
    assert PH1.write1ByteTxRx(port, 1, 24, 2) == (COMM_SUCCESS, 0x08)  # Torque Enable 2


def test_written_id_is_the_one_answered() -> None:
    port = sdk_port("sim://?ids=1")
    port.ser.write(p2(1, 0x03, bytes([X_ID, 0, 5])))
    assert port.ser.read(100) == p2_status(1)  # answered under the ID it was sent to
    assert PH2.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert PH2.ping(port, 5) == (1060, COMM_SUCCESS, 0)


def test_servos_sharing_an_id_all_act_and_their_replies_collide() -> None:
    port = sdk_port("sim://?ids=1*2,3")
    bus = port.ser.sim_bus
    port.ser.write(p2(1, 0x01))
    garbled = port.ser.read(100)
    assert garbled and garbled != p2_status(1, PING_XL430)
    port.ser.write(p2(1, 0x01))
    assert port.ser.read(100) == garbled  # deterministic
    assert PH2.ping(port, 1)[1] == COMM_RX_CORRUPT
    assert PH2.write1ByteTxRx(port, 1, X_LED, 1) == (COMM_RX_CORRUPT, 0)
    assert [servo.get("LED") for servo in bus.servos] == [1, 1, 0]
    assert PH2.broadcastPing(port) == ({3: [1060, 52]}, COMM_SUCCESS)
    # Giving one of them its own ID (as trajgen setup will, one servo at a time) parts them.
    bus.servos[1].set("ID", 2)
    assert PH2.broadcastPing(port)[0] == {1: [1060, 52], 2: [1060, 52], 3: [1060, 52]}


def test_shared_ids_collide_in_sync_reads_too() -> None:
    port = sdk_port("sim://?ids=1*2,2")
    port.ser.write(p2(0xFE, 0x82, bytes([X_PRESENT, 0, 4, 0, 2, 1])))
    replies = port.ser.read(1000)
    second = p2_status(2, (2048).to_bytes(4, "little"))
    assert replies.startswith(second) and replies[len(second) :] != p2_status(1, replies[9:13])


def test_protocol_type_switches_after_the_status_packet() -> None:
    port = sdk_port("sim://?ids=1,2")
    port.ser.write(p2(1, 0x03, bytes([X_PROTOCOL, 0, 1])))
    assert port.ser.read(100) == p2_status(1)  # the reply still in Protocol 2.0
    assert PH2.ping(port, 1)[1] == COMM_RX_TIMEOUT
    port.ser.write(p1(1, 0x01))
    assert port.ser.read(100) == p1_status(1)
    # On Protocol 1.0 an X servo keeps the X control table (one-byte addresses).
    assert PH1.read4ByteTxRx(port, 1, X_PRESENT) == (2048, COMM_SUCCESS, 0)
    assert PH1.write1ByteTxRx(port, 1, X_PROTOCOL, 2) == (COMM_SUCCESS, 0)
    assert PH2.ping(port, 1)[1] == COMM_SUCCESS
    assert PH2.ping(port, 2)[1] == COMM_SUCCESS  # servo 2 never changed


def test_a_bus_mixes_protocols_and_each_servo_hears_its_own() -> None:
    port = sdk_port("sim://?ids=1,2,3&model=1060,12,1060&protocol=2,1,1")
    assert PH2.ping(port, 1) == (1060, COMM_SUCCESS, 0)
    assert PH1.ping(port, 2)[1] == COMM_SUCCESS
    assert PH1.ping(port, 3)[1] == COMM_SUCCESS  # an XL430 on Protocol Type 1
    assert PH1.read1ByteTxRx(port, 3, X_PROTOCOL) == (1, COMM_SUCCESS, 0)
    assert PH2.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert PH1.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert PH2.broadcastPing(port)[0] == {1: [1060, 52]}


def test_protocol_a_model_cannot_speak_is_refused() -> None:
    with pytest.raises(ValueError, match="speaks Protocol 2.0, not 1.0"):
        sdk_port("sim://?model=350&protocol=1")  # XL-320: no Protocol Type
