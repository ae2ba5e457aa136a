"""End to end: real pyserial on a real pty, the simulated bus behind it in another process."""

import math
import subprocess
import sys

import pytest

from drivers.dynamixel import DynamixelBus, scan


@pytest.fixture(scope="module")
def pty_path():
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", "--ids", "1-3", "--pos", "2:0.75"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        yield sim.stdout.readline().strip()
    finally:
        sim.terminate()
        sim.wait(5)


def test_scan_over_a_pty(pty_path):
    assert pty_path.startswith("/dev/")
    found = scan(pty_path, ids=range(5))
    assert [r.id for r in found] == [1, 2, 3]
    assert found[1].position == pytest.approx(0.75, abs=2 * math.pi / 4096)


def test_goals_and_reads_over_a_pty(pty_path):
    # Sync reads are sent once; the bridge process may be scheduled late on a loaded machine,
    # so this bus waits as if behind a slow adapter (replies still come as fast as they can).
    with DynamixelBus(pty_path, latency_ms=50) as bus:
        assert type(bus.serial).__module__ == "serial.serialposix"
        bus.torque([1, 2, 3], True)
        for _ in range(20):
            bus.write_positions({1: 0.1, 2: 0.75, 3: -0.1})
            positions = bus.read_positions([1, 2, 3])
        assert set(positions) == {1, 2, 3}
        assert bus.read_item([1, 3], "Goal Position") == {1: 2048 + 65, 3: 2048 - 65}
        bus.torque([1, 2, 3], False)


def test_setup_over_a_pty_survives_a_servo_that_misses_packets():
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", "--ids", "1,2", "--fault", "silence:2/3"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = sim.stdout.readline().strip()
        with DynamixelBus(path) as bus:
            for _ in range(6):
                assert sorted(bus.ping([1, 2])) == [1, 2]
            assert bus.operating_modes([1, 2]) == {1: 3, 2: 3}
            bus.torque([1, 2], True)
            bus.set_watchdog([1, 2], 100)
            bus.clear_watchdog([1, 2])
            bus.torque([1, 2], False)
    finally:
        sim.terminate()
        sim.wait(30)
        sim.stdout.close()
