"""Per-tick cost of DynamixelBus's control-loop path, beside the wire time of the same bytes.

Runs ``python -m drivers.sim --ids 1-12 --model 1060`` in a subprocess (pty bridge, so the
simulator's work is not in this process), opens DynamixelBus on the printed /dev/pts path and
times 2000 ticks of (a) one sync write of 12 goal positions, (b) that plus one sync read of 12
present positions. "cpu" is this process's CPU time per tick (what the backend costs); "wall"
also includes waiting for the simulator's replies.

    PYTHONPATH=. python tests/benchmarks/bench_bus.py [--ticks 2000]
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import time

from drivers.dynamixel import DynamixelBus
from drivers.errors import BusError

IDS = list(range(1, 13))
# Protocol 2.0 packet sizes (ROBOTIS e-manual, Protocol 2.0): header 4, id 1, length 2,
# instruction 1, CRC 2; sync write/read add start address 2 + data length 2.
SYNC_WRITE = 4 + 1 + 2 + 1 + 4 + len(IDS) * (1 + 4) + 2
SYNC_READ = 4 + 1 + 2 + 1 + 4 + len(IDS) + 2
STATUS = 4 + 1 + 2 + 1 + 1 + 4 + 2  # one status packet with 4 data bytes
READ_REPLIES = len(IDS) * STATUS


def wire_us(n_bytes: int, baud: int) -> float:
    return n_bytes * 10 / baud * 1e6  # 8N1: 10 bits per byte


def measure(tick, ticks: int) -> tuple[list[float], list[float], int]:
    """Time ``ticks`` calls; a call the bus fails (a loaded machine starves the simulator) is
    counted, not timed."""
    wall, cpu, failed = [], [], 0
    for k in range(ticks):
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            tick(k)
        except BusError:
            failed += 1
            continue
        cpu.append((time.thread_time() - c0) * 1e6)
        wall.append((time.perf_counter() - w0) * 1e6)
    return wall, cpu, failed


def p99(values: list[float]) -> float:
    return statistics.quantiles(values, n=100)[98]


def report(
    name: str, n_bytes: int, wall: list[float], cpu: list[float], failed: int, target: float
) -> None:
    w1, w4 = wire_us(n_bytes, 1_000_000), wire_us(n_bytes, 4_000_000)
    if len(cpu) < 2:
        print(f"{name:<22} {n_bytes:>5} B  failed: {failed} of {failed + len(cpu)} ticks failed")
        return
    median_cpu = statistics.median(cpu)
    print(
        f"{name:<22} {n_bytes:>5} B  cpu median {median_cpu:7.1f} us  p99 {p99(cpu):7.1f} us  "
        f"wall median {statistics.median(wall):7.1f} us  p99 {p99(wall):7.1f} us  "
        f"wire 1M {w1:6.1f} us  4M {w4:6.1f} us  "
        f"target cpu <= {target * w4:6.1f} us: {'met' if median_cpu <= target * w4 else 'MISSED'}"
        + (f"  ({failed} ticks failed)" if failed else "")
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", "--ids", "1-12", "--model", "1060"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = sim.stdout.readline().strip()
        run(path, args.ticks)
    except BusError as exc:
        print(f"failed: {exc}")
    finally:
        sim.terminate()
        sim.wait(5)
    return 0


def run(path: str, ticks: int) -> None:
    with DynamixelBus(path, 1_000_000) as bus:
        bus.ping(IDS)
        bus.torque(IDS, True)
        goals = [{i: 0.3 * math.sin(k / 50 + i) for i in IDS} for k in range(ticks)]
        bus.write_positions(goals[0])  # first call builds the per-id plan
        bus.read_positions(IDS)

        def write(k):
            bus.write_positions(goals[k])

        def write_read(k):
            bus.write_positions(goals[k])
            bus.read_positions(IDS)

        print(f"{ticks} ticks, 12 x XL430-W250 on {path}")
        report("sync write", SYNC_WRITE, *measure(write, ticks), 0.25)
        time.sleep(0.2)  # let the simulator drain the write-only burst
        bus.serial.reset_input_buffer()
        n = SYNC_WRITE + SYNC_READ + READ_REPLIES
        report("sync write + read", n, *measure(write_read, ticks), 1.0)


if __name__ == "__main__":
    sys.exit(main())
