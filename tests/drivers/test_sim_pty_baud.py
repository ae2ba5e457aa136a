"""Baud-rate matching on a real pty with real pyserial, and the bridge's command line."""

import os
import subprocess
import sys
import time
import tty
from pathlib import Path

import pytest
import serial

from drivers.sim import PtyBridge, build_bus, sim_options
from drivers.sim.pty_bridge import line_speed
from tests.drivers.packets import p2, p2_status

ROOT = Path(__file__).resolve().parents[2]
PING_XL430 = bytes([0x24, 0x04, 52])
X_BAUD, X_TORQUE, X_PRESENT = 8, 64, 132


@pytest.mark.parametrize("bps", [9600, 57600, 1_000_000, 2_250_000, 4_500_000])
def test_the_master_side_reads_the_speed_a_client_set(bps: int) -> None:
    master, slave = os.openpty()
    try:
        tty.setraw(slave)
        with serial.Serial(os.ttyname(slave), bps) as port:
            assert line_speed(master) == bps
            port.baudrate = 115200
            assert line_speed(master) == 115200
    finally:
        os.close(master)
        os.close(slave)


def exchange(port: serial.Serial, packet: bytes, size: int, timeout: float = 5.0) -> bytes:
    """Send ``packet`` and read up to ``size`` bytes; a reply is waited for generously, silence
    (a short ``timeout``) cannot turn into a reply however loaded the machine."""
    port.reset_input_buffer()
    port.timeout = timeout
    port.write(packet)
    return port.read(size)


def test_a_new_servo_on_a_pty_answers_only_at_its_rate() -> None:
    bus = build_bus(sim_options(ids="1", baud="factory"))
    with PtyBridge(bus) as bridge, serial.Serial(bridge.path, 1_000_000) as port:
        assert exchange(port, p2(1, 0x01), 14, timeout=0.3) == b""
        port.baudrate = 57600
        assert exchange(port, p2(1, 0x01), 14) == p2_status(1, PING_XL430)
        # Baud Rate 3 (1M): the status at 57600, then it listens at 1M only.
        assert exchange(port, p2(1, 0x03, bytes([X_BAUD, 0, 3])), 11) == p2_status(1)
        assert exchange(port, p2(1, 0x01), 14, timeout=0.3) == b""
        port.baudrate = 1_000_000
        assert exchange(port, p2(1, 0x01), 14) == p2_status(1, PING_XL430)


def test_two_new_servos_on_a_pty_garble_each_other() -> None:
    bus = build_bus(sim_options(ids="1*2", baud="factory"))
    with PtyBridge(bus) as bridge, serial.Serial(bridge.path, 57600) as port:
        reply = exchange(port, p2(1, 0x01), 14)
        assert len(reply) == 14 and reply != p2_status(1, PING_XL430)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "drivers.sim", *args]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=60)


@pytest.mark.parametrize("pos", ["1:99", "1:nan", "1e999", "inf"])
def test_bad_start_positions_are_one_line_and_exit_2(pos: str) -> None:
    result = run_cli("--pos", pos)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("python -m drivers.sim: error: ")


def test_help_shows_syntax_that_is_accepted() -> None:
    result = run_cli("--help")
    assert "1:1060,2:12" in result.stdout and "1*3" in result.stdout
    options = sim_options(ids="1,2", model="1:1060,2:12")  # what the help shows is accepted
    assert dict(options.models) == {1: 1060, 2: 12} and options.protocol is None


def test_hand_keyframe_file_moves_a_free_joint_over_a_pty(tmp_path: Path) -> None:
    poses = tmp_path / "poses.csv"
    poses.write_text("t,id,rad\n0,2,0.5\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "drivers.sim", "--ids", "1,2", "--hand", str(poses)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=env) as sim:
        try:
            path = sim.stdout.readline().strip()
            with serial.Serial(path, 1_000_000) as port:
                read = p2(2, 0x02, bytes([X_PRESENT, 0, 4, 0]))
                assert exchange(port, read, 15) == p2_status(2, (2048 + 326).to_bytes(4, "little"))
                poses.write_text("t,id,rad\n0,2,-0.5\n")
                os.utime(poses, ns=(time.time_ns(), time.time_ns() + 10**9))  # a new stamp
                assert exchange(port, read, 15) == p2_status(2, (2048 - 326).to_bytes(4, "little"))
                # Torque on: the motor holds; the hand no longer moves it.
                assert exchange(port, p2(2, 0x03, bytes([X_TORQUE, 0, 1])), 11) == p2_status(2)
                poses.write_text("t,id,rad\n0,2,0.9\n")
                assert exchange(port, read, 15) == p2_status(2, (2048 - 326).to_bytes(4, "little"))
        finally:
            sim.terminate()
            sim.wait(10)


@pytest.mark.parametrize("model", [350, 4000])  # XL-320 (Control Mode), YM (Baud Rate (Bus))
def test_sim_bus_serves_models_whose_tables_differ(model: int) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "drivers.sim", "--model", str(model)]
    with subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    ) as sim:
        try:
            path = sim.stdout.readline().strip()
            with serial.Serial(path, 1_000_000) as port:
                reply = exchange(port, p2(1, 0x01), 14)
            assert reply[:5] == p2_status(1, b"")[:5] and reply[9:11] == model.to_bytes(2, "little")
        finally:
            sim.terminate()
            _, stderr = sim.communicate(timeout=10)
    assert "Traceback" not in stderr
