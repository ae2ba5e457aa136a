"""A port that goes away while open, on a real pty through real pyserial: one PortLost.

The other side of the pty goes away as a pulled USB adapter would: its master end closed, or
the ``python -m drivers.sim`` bridge process killed. Every driver call then raises PortLost
(never termios.error, never a timeout mistaken for a missing servo), fast, and close() is quiet.
"""

import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from drivers.dynamixel import DynamixelBus, scan
from drivers.errors import CommunicationError, PortLost

CALLS = ("ping", "write_positions", "read_positions", "read_errors", "torque", "clear_watchdog")
QUICK_S = 5.0  # "fails quickly": far above a few reply timeouts, far below a hang


def call(bus: DynamixelBus, name: str) -> None:
    ids = [1, 2]
    {
        "ping": lambda: bus.ping(ids),
        "write_positions": lambda: bus.write_positions({1: 0.1, 2: -0.1}),
        "read_positions": lambda: bus.read_positions(ids),
        "read_errors": lambda: bus.read_errors(ids),
        "torque": lambda: bus.torque(ids, False),
        "clear_watchdog": lambda: bus.clear_watchdog(ids),
    }[name]()


def lost_message(path: str, reason: str = "Input/output error") -> str:
    return (
        f"^{re.escape(path)}: port lost \\({reason}\\): "
        "the adapter was unplugged or the bus process ended$"
    )


def assert_every_call_raises_port_lost(bus: DynamixelBus, path: str, first: str) -> None:
    started = time.monotonic()
    for name in (first, *(c for c in CALLS if c != first)):
        with pytest.raises(PortLost, match=lost_message(path)) as info:
            call(bus, name)
        assert isinstance(info.value, CommunicationError) and info.value.servo_id is None
        assert info.value.port == path and info.value.reason == "Input/output error"
    bus.close()  # quiet on a lost port
    bus.close()
    assert time.monotonic() - started < QUICK_S


@pytest.fixture
def bridge():
    """A simulated bus in another process, on a pty; yields (process, path)."""
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", "--ids", "1,2"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        yield sim, sim.stdout.readline().strip()
    finally:
        if sim.poll() is None:
            sim.kill()
        sim.wait(30)
        sim.stdout.close()


@pytest.mark.parametrize("first", CALLS)
def test_killed_bridge_process_mid_use(bridge, first):
    sim, path = bridge
    with DynamixelBus(path) as bus:
        assert sorted(bus.ping([1, 2])) == [1, 2]
        bus.torque([1, 2], True)
        bus.set_watchdog([1, 2], 100)
        bus.write_positions({1: 0.0, 2: 0.0})  # models and the goal packet are known now
        # (no sync read or health check here: sent once, they may time out on a loaded pty)
        sim.send_signal(signal.SIGKILL)  # the process behind the pty ends, as a pulled adapter
        sim.wait(30)
        assert_every_call_raises_port_lost(bus, path, first)
    # leaving the with block closed the lost port again, quietly


@pytest.mark.parametrize("first", CALLS)
def test_pty_master_closed(first):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.close(slave)
    bus = DynamixelBus(path)
    os.close(master)
    assert_every_call_raises_port_lost(bus, path, first)


def test_port_lost_while_waiting_for_a_reply():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.close(slave)
    bus = DynamixelBus(path, latency_ms=1000)  # would wait seconds for a reply that never comes

    def pull_the_plug_once_asked():
        os.read(master, 100)  # the ping is on the wire; the bus now waits for its status
        os.close(master)

    thread = threading.Thread(target=pull_the_plug_once_asked)
    thread.start()
    started = time.monotonic()
    # the read after select() gets end of file, or EIO, depending on the timing
    with pytest.raises(PortLost, match=lost_message(path, "(device hung up|Input/output error)")):
        bus.ping([1])
    assert time.monotonic() - started < 2.0  # not the three patient attempts (over 6 s)
    thread.join(30)
    bus.close()


def test_baud_rate_change_in_place_then_on_a_lost_port():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.close(slave)
    bus = DynamixelBus(path)
    port, opened = bus._port, bus.serial  # the PortHandler the SDK's setBaudRate is called on
    assert port.setBaudRate(57_600)
    assert bus.serial is opened and opened.baudrate == 57_600  # not reopened
    os.close(master)
    with pytest.raises(PortLost, match=lost_message(path)) as info:
        port.setBaudRate(1_000_000)
    assert info.value.operation == "set baud rate"
    with pytest.raises(PortLost):
        bus.ping([1])
    bus.close()


def test_lost_port_is_not_scanned_id_by_id(bridge):
    sim, path = bridge
    with DynamixelBus(path) as bus:
        assert [s.id for s in bus.scan(range(3))] == [1, 2]
        sim.kill()
        sim.wait(30)
        started = time.monotonic()
        with pytest.raises(PortLost):
            bus.scan()
        assert time.monotonic() - started < QUICK_S


def test_scan_helper_stops_at_a_lost_port():
    with pytest.raises(PortLost, match=r"^sim://\?ids=1,2&fault=disconnect@2: port lost"):
        scan("sim://?ids=1,2&fault=disconnect@2", ids=range(10))


def test_disconnect_fault_is_port_lost_too():
    with DynamixelBus("sim://?ids=1&fault=disconnect@3") as bus:
        bus.ping([1])
        with pytest.raises(PortLost, match=r"port lost \(device disconnected\)"):
            for _ in range(5):
                bus.write_positions({1: 0.0})
                bus.read_positions([1])
        for name in CALLS:
            with pytest.raises(PortLost):
                call(bus, name)
