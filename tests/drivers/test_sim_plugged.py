"""Plugging simulated servos in and out: by ``SimBus.plug`` and by a ``plugged=`` file."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from drivers.sim import parse_sim_query, sim_options
from drivers.sim.plugged import parse_plugged
from tests.drivers.packets import p2, p2_status
from tests.drivers.sim_port import sdk_port

ROOT = Path(__file__).resolve().parents[2]
PH = PacketHandler(2.0)
ID, TORQUE = 7, 64


def answers(port, servo_id: int) -> bool:
    _, result, _ = PH.ping(port, servo_id)
    assert result in (COMM_SUCCESS, COMM_RX_TIMEOUT)
    return result == COMM_SUCCESS


def restamp(path: Path, text: str) -> None:
    path.write_text(text)
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))  # a new stamp, however fast


def test_an_unplugged_servo_hears_nothing_and_powers_up_when_plugged_again():
    port = sdk_port("sim://?ids=1*3")
    bus = port.ser.sim_bus
    bus.plug([2])
    assert PH.write1ByteTxRx(port, 1, ID, 5) == (COMM_SUCCESS, 0)  # only the second hears it
    assert PH.write1ByteTxRx(port, 5, TORQUE, 1) == (COMM_SUCCESS, 0)
    bus.plug(None)
    assert [servo.servo_id for servo in bus.servos] == [1, 5, 1]
    assert bus.servos[1].get("Torque Enable") == 1  # it stayed powered
    bus.plug([1, 3])
    bus.plug([2])
    assert answers(port, 5) and bus.servos[1].get("Torque Enable") == 0  # a power-up
    with pytest.raises(ValueError, match="servo 4 is not one of the 3"):
        bus.plug([4])


def test_a_plugged_file_is_read_again_when_it_changes(tmp_path):
    plugged = tmp_path / "plugged"
    plugged.write_text("1\n")
    port = sdk_port(f"sim://?ids=1,2&plugged={plugged}")
    assert answers(port, 1) and not answers(port, 2)
    restamp(plugged, "2")
    assert not answers(port, 1) and answers(port, 2)
    restamp(plugged, "")
    assert not answers(port, 2)
    restamp(plugged, "1-2")
    assert answers(port, 1) and answers(port, 2)
    restamp(plugged, "7")  # a bad rewrite keeps the last good one
    assert answers(port, 1)


@pytest.mark.parametrize(
    ("text", "numbers"), [("", set()), ("2", {2}), ("1, 3\n", {1, 3}), ("1-3", {1, 2, 3})]
)
def test_plugged_text(text, numbers):
    assert parse_plugged(text, 3) == numbers


def test_bad_plugged_settings_are_one_line(tmp_path):
    with pytest.raises(ValueError, match="plugged file .*missing.*No such file"):
        parse_sim_query(f"ids=1&plugged={tmp_path / 'missing'}")
    (tmp_path / "p").write_text("x")
    with pytest.raises(ValueError, match=r"^plugged: 'x' is not an ID"):
        sim_options(ids="1", plugged=str(tmp_path / "p"))


def test_a_pty_bridge_plugs_servos_from_its_file(tmp_path):
    plugged = tmp_path / "plugged"
    plugged.write_text("")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "drivers.sim", "--ids", "1,2", "--plugged", str(plugged)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=env) as sim:
        try:
            path = sim.stdout.readline().strip()
            with serial.Serial(path, 1_000_000, timeout=0.3) as port:
                port.write(p2(2, 0x01))
                assert port.read(14) == b""
                restamp(plugged, "2")
                port.timeout = 5.0
                port.write(p2(2, 0x01))
                assert port.read(14) == p2_status(2, bytes([0x24, 0x04, 52]))
        finally:
            sim.terminate()
            sim.wait(10)
