"""A scripted hand turns a servo whose torque is off; with torque on the motor holds its goal."""

import math
from pathlib import Path

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from drivers.sim import parse_sim_query
from tests.drivers.sim_port import sdk_port_with_clock

PH = PacketHandler(2.0)
TORQUE, GOAL, PRESENT_VELOCITY, PRESENT = 64, 116, 128, 132
TICKS_PER_RAD = 4096 / (2 * math.pi)


def present(port, servo_id: int = 1) -> int:
    value, comm, _ = PH.read4ByteTxRx(port, servo_id, PRESENT)
    assert comm == COMM_SUCCESS
    return value - (1 << 32) if value >= 1 << 31 else value


def ticks(rad: float) -> int:
    return 2048 + round(rad * TICKS_PER_RAD)


def test_python_hand_moves_a_free_joint_and_not_a_held_one() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1,2")
    bus = port.ser.sim_bus
    bus.set_hand(1, lambda t: 0.2 * t)
    clock.advance(2.0)
    assert present(port) == ticks(0.4)
    assert PH.read4ByteTxRx(port, 1, PRESENT_VELOCITY)[0] == round(0.2 / (0.229 * 2 * math.pi / 60))
    assert present(port, 2) == 2048  # no hand
    assert PH.write4ByteTxRx(port, 1, GOAL, ticks(0.4)) == (COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 1, TORQUE, 1) == (COMM_SUCCESS, 0)
    clock.advance(1.0)
    assert present(port) == ticks(0.4)  # torque on: the motor holds its goal, not the hand
    assert PH.write1ByteTxRx(port, 1, TORQUE, 0) == (COMM_SUCCESS, 0)
    clock.advance(1.0)
    assert present(port) == ticks(0.8)  # free again: the hand has it


def test_hand_never_turns_past_the_range_and_nan_lets_go() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1")
    servo = port.ser.sim_bus.servo(1)
    servo.set_hand(lambda t: 10.0, clock.now)
    clock.advance(0.1)
    assert present(port) == 4095
    servo.set_hand(lambda t: math.nan)
    clock.advance(0.1)
    assert present(port) == 4095


def test_url_sine_hand() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1,2&pos=2:0.1&hand=2:sine(0.5,1.0);1:-0.25")
    clock.advance(0.25)  # a quarter period: the sine's peak
    assert present(port, 2) == ticks(0.1 + 0.5)
    assert present(port, 1) == ticks(-0.25)


def test_keyframe_file_is_interpolated_and_reread(tmp_path: Path) -> None:
    poses = tmp_path / "hand.csv"
    poses.write_text("t,id,rad\n0,1,0.0\n2,1,1.0\n# a comment\n1,3,0.5\n")
    port, clock = sdk_port_with_clock(f"sim://?ids=1,3&hand={poses}")
    clock.advance(0.5)
    assert present(port) == ticks(0.25)
    assert present(port, 3) == ticks(0.5)  # held at its only keyframe
    clock.advance(5.0)
    assert present(port) == ticks(1.0)  # held after the last keyframe
    poses.write_text("t,id,rad\n0,1,-1.0\n")
    clock.advance(0.1)
    assert present(port) == ticks(-1.0)


@pytest.mark.parametrize(
    "hand, message",
    [
        ("2:sine(1)", "is not a number"),
        ("x:1", "is not ID:sine"),
        ("1:inf", "must be finite"),
        ("9:0.1", "servo id 9 is not in ids"),
        ("missing.csv", "hand file missing.csv"),
    ],
)
def test_bad_hand_is_one_line(hand: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as raised:
        parse_sim_query(f"ids=1,2&hand={hand}")
    assert "\n" not in str(raised.value)
