"""A simulated servo follows its control table however it changes: over the bus, in one write
spanning several items, or set directly; and its Present items follow the motor unread."""

import math

import pytest
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from tests.drivers.packets import p2, p2_status
from tests.drivers.sim_port import sdk_port_with_clock

PH = PacketHandler(2.0)
# XL430-W250 control table (ROBOTIS e-manual / dynamixel-sdk xl430_w250.model).
TORQUE, WATCHDOG, PROFILE_ACC, GOAL, PRESENT_VEL, PRESENT = 64, 98, 108, 116, 128, 132
# Profile Velocity 100 x 0.229 rev/min and Profile Acceleration 50 x 214.577 rev/min^2, in
# ticks/s and ticks/s^2 at 4096 ticks per turn.
V = 100 * 0.229 / 60 * 4096
A = 50 * 214.577 / 3600 * 4096
T = 0.3  # s into a 1000-tick move: past the ramp (V / A = 0.18 s), cruising at V


def cruising_position(t: float) -> float:
    """Ticks covered t seconds into a rest-to-rest move that has reached V."""
    ramp = V / A
    return 0.5 * A * ramp**2 + V * (t - ramp)


def start(url: str = "sim://?ids=1,2"):
    port, clock = sdk_port_with_clock(url)
    assert PH.write1ByteTxRx(port, 1, TORQUE, 1) == (COMM_SUCCESS, 0)
    return port, clock, port.ser.sim_bus.servo(1)


def test_goal_and_profile_set_directly_are_followed() -> None:
    port, clock, servo = start()
    servo.set("Profile Velocity", 100)
    servo.set("Profile Acceleration", 50)
    servo.set("Goal Position", 2048 + 1000)
    clock.advance(T)
    present, comm, _ = PH.read4ByteTxRx(port, 1, PRESENT)
    assert comm == COMM_SUCCESS
    assert present - 2048 == pytest.approx(cruising_position(T), abs=1.0)


def test_one_write_over_profile_and_goal() -> None:
    port, clock, _ = start()
    # Profile Acceleration(108), Profile Velocity(112), Goal Position(116): 12 bytes at once.
    block = b"".join(v.to_bytes(4, "little") for v in (50, 100, 2048 + 1000))
    assert PH.writeTxRx(port, 1, PROFILE_ACC, len(block), list(block)) == (COMM_SUCCESS, 0)
    clock.advance(T)
    assert PH.read4ByteTxRx(port, 1, PRESENT)[0] - 2048 == pytest.approx(
        cruising_position(T), abs=1.0
    )
    assert PH.read4ByteTxRx(port, 1, PRESENT_VEL) == (100, COMM_SUCCESS, 0)
    beyond = b"".join(v.to_bytes(4, "little") for v in (50, 100, 5000))
    assert PH.writeTxRx(port, 1, PROFILE_ACC, 12, list(beyond)) == (COMM_SUCCESS, 0x06)
    assert PH.read4ByteTxRx(port, 1, GOAL)[0] == 2048 + 1000  # nothing of it was stored


def test_present_items_follow_the_motor_without_a_read() -> None:
    port, clock, servo = start()
    servo.set("Profile Velocity", 100)
    servo.set("Profile Acceleration", 50)
    assert PH.write4ByteTxRx(port, 1, GOAL, 2048 + 1000) == (COMM_SUCCESS, 0)
    clock.advance(T)
    assert PH.ping(port, 1)[1:] == (COMM_SUCCESS, 0)  # a packet: the motor moves on
    assert servo.get("Present Position") - 2048 == pytest.approx(cruising_position(T), abs=1.0)
    assert servo.get("Moving") == 1
    assert servo.get("Present Velocity") == 100
    assert servo.position == pytest.approx(cruising_position(T) * 2 * math.pi / 4096, abs=1e-3)


def test_id_set_directly_moves_the_servo_on_the_bus() -> None:
    port, _, servo = start()
    servo.set("ID", 9)
    assert PH.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert PH.ping(port, 9) == (1060, COMM_SUCCESS, 0)
    assert PH.broadcastPing(port) == ({2: [1060, 52], 9: [1060, 52]}, COMM_SUCCESS)
    assert port.ser.sim_bus.servo(9) is servo


def test_watchdog_armed_by_set_trips() -> None:
    port, clock, servo = start()
    servo.set("Bus Watchdog", 5)  # 5 x 20 ms
    assert PH.write4ByteTxRx(port, 1, GOAL, 4000) == (COMM_SUCCESS, 0)
    clock.advance(0.5)
    assert PH.read1ByteTxRx(port, 1, WATCHDOG)[0] == 0xFF  # -1: Bus Watchdog Error
    assert PH.write4ByteTxRx(port, 1, GOAL, 3000) == (COMM_SUCCESS, 0x04)  # goal locked


def test_profile_and_limits_changed_mid_move() -> None:
    port, clock, servo = start()
    assert PH.write4ByteTxRx(port, 1, GOAL, 4000) == (COMM_SUCCESS, 0)  # default profile
    clock.advance(0.2)
    fast, _, _ = PH.read4ByteTxRx(port, 1, PRESENT_VEL)
    assert fast > 100
    servo.set("Profile Velocity", 100)  # lowered mid-move: slows down to it
    clock.advance(0.3)
    assert PH.read4ByteTxRx(port, 1, PRESENT_VEL) == (100, COMM_SUCCESS, 0)
    servo.set("Max Position Limit", 3000)
    assert PH.write4ByteTxRx(port, 1, GOAL, 3500) == (COMM_SUCCESS, 0x06)  # Data Limit Error


def test_watchdog_trips_on_mx_28_on_protocol_2():
    # The SDK's MX(2.0) tables spell the item "BUS Watchdog"; the servo must still honour it.
    import serial

    import drivers.sim

    drivers.sim.register()
    port = serial.serial_for_url("sim://?ids=1&model=30", timeout=0.05)
    sim = port.sim_bus
    now = [0.0]
    sim.clock = lambda: now[0]
    servo = sim.servo(1)
    servo.set("Torque Enable", 1)
    servo.set("Bus Watchdog", 5)  # 100 ms
    now[0] = 0.5
    servo.update(now[0])
    assert servo.watchdog_tripped
    port.close()


REGISTERED, ID_ADDRESS, LED = 69, 7, 65


def test_registered_write_waits_for_action() -> None:
    port = sdk_port_with_clock("sim://?ids=1,2")[0]
    ph = PacketHandler(2.0)
    assert ph.regWriteTxRx(port, 1, LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, LED)[0] == 0  # held, not written
    assert ph.read1ByteTxRx(port, 1, REGISTERED)[0] == 1
    assert ph.action(port, 1) == COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 1, LED)[0] == 1
    assert ph.read1ByteTxRx(port, 1, REGISTERED)[0] == 0
    # ACTION without a registered write: Instruction Error (0x02) in the status packet.
    assert port.ser.sim_bus.feed(p2(2, 0x05)) == p2_status(2, error=0x02)


def test_broadcast_action_follows_a_servo_whose_id_changed_and_skips_a_silent_one() -> None:
    port = sdk_port_with_clock("sim://?ids=1,2")[0]
    bus = port.ser.sim_bus
    ph = PacketHandler(2.0)
    assert ph.regWriteTxRx(port, 1, LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert ph.regWriteTxRx(port, 2, LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ID_ADDRESS, 5) == (COMM_SUCCESS, 0)
    bus.inject("silence:2")
    ph.action(port, 254)  # broadcast: no status comes back
    bus.clear_faults()
    assert ph.read1ByteTxRx(port, 5, LED)[0] == 1
    assert ph.read1ByteTxRx(port, 2, LED)[0] == 0  # silent: it never heard the ACTION
    assert ph.read1ByteTxRx(port, 2, REGISTERED)[0] == 1
