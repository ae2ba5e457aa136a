"""Streaming benchmarks, printed side by side with their baselines in one run.

1. Timing at 1 kHz with 12 servos on the simulated bus in another process (the pty bridge):
   lateness p50/p99 of ``trajgen stream``'s loop against a bare deadline loop measured in the
   same run (dynamixel-sdk GroupSyncWrite, sleep then spin), write-only and with a sync read of
   all 12 present positions every tick.
2. Memory: ``trajgen stream --fast`` of a 20-joint trajectory at 1 kHz on simulated servos set
   up as ``trajgen setup`` leaves them (``sim://?ids=1-20&delay=0``), for 10 minutes
   and for one hour: peak resident memory, and resident memory early and late in the run.

Run: ``python tests/benchmarks/bench_stream.py [--ticks 5000] [--skip-memory]``.
The machine may be shared: compare the ratios, and rerun on an idle machine for missed ticks.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler  # noqa: E402

from drivers.dynamixel import DynamixelBus  # noqa: E402
from drivers.errors import BusError  # noqa: E402
from drivers.units import Calibration  # noqa: E402
from trajgen.config import parse_plan  # noqa: E402
from trajgen.stream import MonotonicClock, StreamError, StreamOptions, run_stream  # noqa: E402

IDS = list(range(1, 13))
RATE = 1000.0
BAUD = 4_000_000  # the pty ignores it; at 1 Mbps a 12-servo write+read does not fit 1 ms
GOAL, PRESENT = 116, 132  # X-series Goal / Present Position (ROBOTIS e-manual, XL430-W250)


def start_sim(ids: str, *extra: str) -> tuple[subprocess.Popen, str]:
    sim = subprocess.Popen(
        [sys.executable, "-m", "drivers.sim", "--ids", ids, "--model", "1060", *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    return sim, sim.stdout.readline().strip()


def quantile(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=1000)[int(q * 10) - 1] if len(values) > 1 else 0.0


def bare_loop(path: str, ticks: int, read: bool) -> tuple[list[float], int]:
    """The loop people write by hand around dynamixel-sdk, with a proper sleep-then-spin."""
    port = PortHandler(path)
    port.openPort()
    port.setBaudRate(BAUD)
    handler = PacketHandler(2.0)
    writer = GroupSyncWrite(port, handler, GOAL, 4)
    reader = GroupSyncRead(port, handler, PRESENT, 4)
    for i in IDS:
        writer.addParam(i, (2048).to_bytes(4, "little"))
        reader.addParam(i)
    lateness, missed = [], 0
    period = 1.0 / RATE
    start = time.perf_counter() + 0.01
    k = 0
    while k < ticks:
        deadline = start + k * period
        remaining = deadline - time.perf_counter()
        if remaining > 2e-4:
            time.sleep(remaining - 2e-4)
        while time.perf_counter() < deadline:
            pass
        now = time.perf_counter()
        lateness.append(now - deadline)
        behind = int((now - deadline) * RATE)
        if behind:
            missed += behind
            k += behind
        goal = 2048 + int(300 * math.sin(k / 200))
        for i in IDS:
            writer.changeParam(i, goal.to_bytes(4, "little"))
        writer.txPacket()
        if read:
            reader.txRxPacket()
        k += 1
    port.closePort()
    return lateness, missed


def trajgen_loop(path: str, ticks: int, read: bool):
    joints = "\n".join(
        f"  - {{name: j{i}, id: {i}, limits: {{min: -90, max: 90, velocity: 200}}}}" for i in IDS
    )
    seconds = ticks / RATE
    text = (
        f"rate_hz: {RATE}\nunits: deg\nendpoints: rest\njoints:\n{joints}\nwaypoints:\n"
        f"  - {{t: 0, q: [{', '.join(['0'] * 12)}]}}\n"
        f"  - {{t: {seconds / 2}, q: [{', '.join(['30'] * 12)}]}}\n"
        f"  - {{t: {seconds}, q: [{', '.join(['0'] * 12)}]}}\n"
    )
    plan = parse_plan("bench.yaml", text)
    calibration = {i: Calibration() for i in IDS}
    try:
        with DynamixelBus(path, BAUD, calibration=calibration) as bus:
            bus.torque(IDS, False)  # the previous run left them holding; EEPROM needs torque off
            bus.write_item(IDS, "Return Delay Time", 0)
            options = StreamOptions(feedback=1 if read else 0)
            report = run_stream(plan, bus, options, MonotonicClock())
    except (StreamError, BusError) as exc:  # a loaded machine starves the simulator
        return str(exc)
    return report.lateness


def bench_timing(ticks: int, runs: int) -> None:
    sim, path = start_sim("1-12")
    try:
        print(
            f"timing at 1 kHz, 12 servos, simulated bus in another process ({path}), "
            f"{ticks} ticks, {runs} alternating runs each"
        )
        print(f"  {'':24} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'missed':>7}")
        for read in (False, True):
            what = "write + read" if read else "write only"
            bare_p99, ours_p99 = [], []
            for _ in range(runs):
                bare, bare_missed = bare_loop(path, ticks, read)
                time.sleep(0.3)
                ours = trajgen_loop(path, ticks, read)
                time.sleep(0.3)
                b50, b99 = quantile(bare, 50) * 1e3, quantile(bare, 99) * 1e3
                bare_p99.append(b99)
                label = f"{what}, bare loop"
                print(f"  {label:24} {b50:8.3f} {b99:8.3f} {max(bare) * 1e3:8.3f} {bare_missed:7d}")
                label = f"{what}, trajgen"
                if isinstance(ours, str):
                    print(f"  {label:24} failed: {ours}")
                    continue
                o50, o99 = ours.percentile(50) * 1e3, ours.percentile(99) * 1e3
                ours_p99.append(o99)
                print(f"  {label:24} {o50:8.3f} {o99:8.3f} {ours.max * 1e3:8.3f} {ours.missed:7d}")
            if not ours_p99:
                print(f"  {what}: every trajgen run failed")
                continue
            b99, o99 = statistics.median(bare_p99), statistics.median(ours_p99)
            print(
                f"  {what}: median p99 trajgen {o99:.3f} ms, bare loop {b99:.3f} ms: "
                f"{o99 / b99:.2f}x (target <= 1.5x; {len(ours_p99)} of {runs} runs completed)"
            )
    finally:
        sim.terminate()
        sim.wait(5)


def waypoint_file(path: Path, seconds: int, joints: int = 20) -> None:
    lines = ["rate_hz: 1000", "units: deg", "endpoints: rest", "joints:"]
    lines += [
        f"  - {{name: j{j}, id: {j + 1}, limits: {{min: -170, max: 170, velocity: 200}}}}"
        for j in range(joints)
    ]
    lines.append("waypoints:")
    for t in range(0, seconds + 1, 2):
        q = [0.0 if t in (0, seconds) else 60 * math.sin(t / 7 + j) for j in range(joints)]
        lines.append(f"  - {{t: {t}, q: [{', '.join(f'{x:.3f}' for x in q)}]}}")
    path.write_text("\n".join(lines) + "\n")


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def bench_memory() -> None:
    print("memory: trajgen stream --fast on sim://?ids=1-20&delay=0, 20 joints at 1 kHz")
    with tempfile.TemporaryDirectory() as tmp:
        for minutes in (10, 60):
            f = Path(tmp) / f"long{minutes}.yaml"
            waypoint_file(f, minutes * 60)
            start = time.perf_counter()
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "trajgen",
                    "stream",
                    str(f),
                    "--port",
                    "sim://?ids=1-20&delay=0",
                    "--fast",
                    "--baudrate",
                    str(BAUD),
                ],  # fmt: skip
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
            )
            samples = []
            while proc.poll() is None:
                samples.append(rss_mb(proc.pid))
                time.sleep(0.5)
            wall = time.perf_counter() - start
            if proc.returncode:
                why = proc.stderr.read().strip().splitlines()
                print(f"  {minutes:3d} min: failed (exit {proc.returncode}): "
                      f"{why[-1][:160] if why else ''}")  # fmt: skip
                continue
            early = samples[len(samples) // 10] if samples else 0.0
            late = samples[-2] if len(samples) > 1 else 0.0
            print(
                f"  {minutes:3d} min ({minutes * 60_000} ticks): "
                f"peak {max(samples, default=0):6.1f} MB"
                f"  at 10% {early:6.1f} MB  at the end {late:6.1f} MB  (target < 150 MB, flat)"
                f"  took {wall:.0f} s, exit {proc.returncode}"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--skip-memory", action="store_true")
    args = parser.parse_args()
    bench_timing(args.ticks, args.runs)
    if not args.skip_memory:
        bench_memory()
    return 0


if __name__ == "__main__":
    sys.exit(main())
