"""The any-rate search behind ``trajgen scan`` against the naive one, on the simulated bus.

Runs ``python -m drivers.sim`` pty bridges in subprocesses and opens DynamixelBus on them, as
``trajgen scan --port /dev/pts/N`` would. A pty has no USB latency timer; the bus is told one
(``latency_ms``), so every reply timeout is what it would be behind a U2D2 with its timer at
that value: where nothing answers, the wait is the timeout, so the figures are those of the
hardware.

- the full search (15 rates x Protocol 2.0 and 1.0, one broadcast ping each) with no servo
  present, at 1 ms (target < 2 s) and 16 ms, beside ``search_seconds``'s estimate;
- the full search of a bus as bring-up meets it: six XL430s at 1 Mbps, a new XL430 (id 1,
  57 600) and a new AX-12A (id 1, 1 Mbps, Protocol 1.0);
- the naive search, every id (0-252) pinged once at every rate in both protocols: one rate
  per protocol is measured, the others follow from the same reply timeouts (the measured
  rate's ratio to its formula is applied to all).

    PYTHONPATH=. python tests/benchmarks/bench_scan.py [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from drivers.dynamixel import DynamixelBus
from drivers.dynamixel.backend import ALL_IDS
from drivers.dynamixel.baud import SEARCH_ORDER
from drivers.dynamixel.port import REPLY_SLACK_MS
from drivers.dynamixel.search import PROTOCOLS, search, search_seconds
from drivers.errors import BusError

_PING = {2: (10, 14), 1: (6, 6)}  # instruction and status bytes of a PING


def bridge(*args: str) -> tuple[subprocess.Popen, str]:
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", *args], stdout=subprocess.PIPE, text=True
    )
    return sim, sim.stdout.readline().strip()


def naive_ms(baudrate: int, protocol: int, latency_ms: float) -> float:
    """One ping of every id with nobody there: one reply timeout each (no retry)."""
    transfer = sum(_PING[protocol]) * 10_000.0 / baudrate
    return len(ALL_IDS) * (transfer + 2 * latency_ms + REPLY_SLACK_MS)


def full_search(path: str, latency_ms: float, runs: int) -> str:
    """Median wall time and packets of the full search, or why it failed."""
    seconds, packets, found = [], 0, 0
    for _ in range(runs):
        try:
            with DynamixelBus(path, 57600, latency_ms=latency_ms) as bus:
                report = search(bus)
        except BusError as exc:
            return f"failed: {exc}"
        seconds.append(report.seconds)
        packets, found = report.packets, len(report.servos)
    return (
        f"{statistics.median(seconds):6.2f} s (runs {min(seconds):.2f}-{max(seconds):.2f}), "
        f"{packets} packets, {found} servos found"
    )


def naive(path: str, latency_ms: float) -> str:
    """The naive search: one rate per protocol measured, the rest by the same timeouts."""
    measured, formula = 0.0, 0.0
    try:
        with DynamixelBus(path, 57600, latency_ms=latency_ms, retries=0) as bus:
            for protocol in PROTOCOLS:
                bus.use_line(57600, protocol)
                started = time.monotonic()
                bus.ping(ALL_IDS)
                measured += time.monotonic() - started
                formula += naive_ms(57600, protocol, latency_ms) / 1000
    except BusError as exc:
        return f"failed: {exc}"
    ratio = measured / formula
    total = ratio * sum(naive_ms(b, p, latency_ms) for b in SEARCH_ORDER for p in PROTOCOLS)
    packets = len(ALL_IDS) * len(SEARCH_ORDER) * len(PROTOCOLS)
    return (
        f"{total / 1000:6.1f} s, {packets} packets (one try per id; 57 600 baud measured "
        f"{measured:.2f} s for both protocols, {ratio:.2f}x its timeouts)"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    places = len(SEARCH_ORDER) * len(PROTOCOLS)
    print(f"full search: {len(SEARCH_ORDER)} rates x {len(PROTOCOLS)} protocols = {places} places")
    empty, empty_path = bridge("--ids", "1", "--fault", "silence:1")
    try:
        for latency in (1.0, 16.0):
            figure = full_search(empty_path, latency, args.runs)
            estimate = f"estimate {search_seconds(latency):.2f} s"
            target = "  target < 2 s" if latency == 1.0 else ""
            print(f"no servo, latency {latency:>4g} ms: {figure}; {estimate}{target}")
        for latency in (1.0, 16.0):
            print(f"naive, no servo, latency {latency:>4g} ms: {naive(empty_path, latency)}")
    finally:
        empty.terminate()
        empty.wait(10)
    ids = "2-7,1*2"  # six set-up XL430s, then two new servos sharing id 1
    models = ",".join(["1060"] * 7 + ["12"])
    bauds = ",".join(["1000000"] * 6 + ["factory", "factory"])
    arm, arm_path = bridge("--ids", ids, "--model", models, "--baud", bauds)
    try:
        print(f"bring-up bus (8 servos), latency 1 ms: {full_search(arm_path, 1.0, args.runs)}")
    finally:
        arm.terminate()
        arm.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
