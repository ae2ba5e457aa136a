"""Arm API benchmarks, printed beside their baseline (``trajgen stream`` alone) in one run.

(a) ``arm.play`` at 1 kHz with 12 servos on the pty bridge (the simulator in another process)
    while a caller thread burns CPU in pure Python: p99 lateness against ``trajgen stream``
    alone on the same bus. Shown for the loop in its own process (the default) and, for the
    record, in a thread of the caller's process. Target: <= 1.5x.
(b) ``follow`` at 1 kHz with targets pushed at 30 Hz: latency from ``push`` to the first goal
    that uses the target, and p99 lateness against the same baseline. Target: <= 1.5x.

4 Mbps and Return Delay Time 0, as ``bench_stream.py``: at 1 kHz with 12 servos the stream
needs room for its health checks. Run: ``python tests/benchmarks/bench_arm.py [--ticks 5000]
[--runs 5] [--only a|b] [--seed 0]``: rounds of every run back to back in a shuffled order,
the baseline twice, so that its ratio to itself shows how far the machine alone moves a ratio,
and a bare deadline loop (the same clock, grid and priority; no bus, no work) that shows how
late the host itself wakes a 1 kHz loop in that round. The machine may be shared: compare the
ratios. A failed run prints as a figure.
"""

from __future__ import annotations

import argparse
import math
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from drivers.dynamixel import DynamixelBus  # noqa: E402
from drivers.errors import BusError  # noqa: E402
from trajgen import Arm  # noqa: E402
from trajgen.config import parse_plan  # noqa: E402
from trajgen.stream import StreamError  # noqa: E402
from trajgen.stream.clock import MonotonicClock, collector_paused, realtime_priority  # noqa: E402
from trajgen.stream.loop import DeadlineLoop  # noqa: E402

IDS = list(range(1, 13))
RATE = 1000
BAUD = 4_000_000


def plan_text(seconds: float) -> str:
    joints = "\n".join(
        f"  - {{name: j{i}, id: {i}, limits: {{min: -90, max: 90, velocity: 200, "
        f"acceleration: 2000}}}}"
        for i in IDS
    )
    zeros, thirties = ", ".join(["0"] * 12), ", ".join(["30"] * 12)
    return (
        f"rate_hz: {RATE}\nunits: deg\nendpoints: rest\njoints:\n{joints}\nwaypoints:\n"
        f"  - {{t: 0, q: [{zeros}]}}\n  - {{t: {seconds / 2}, q: [{thirties}]}}\n"
        f"  - {{t: {seconds}, q: [{zeros}]}}\n"
    )


def start_sim() -> tuple[subprocess.Popen, str]:
    """The simulator, under the real-time scheduler where permitted: real servos use none of
    the host's CPU, and on a 2-core machine a busy caller would otherwise starve it. Its
    priority (5) is below the loop's (10): a servo's own processing never delays the host, so
    the stand-in must not either, on whichever core the two land."""
    command = [sys.executable, "-m", "drivers.sim", "--ids", "1-12", "--model", "1060"]
    chrt = shutil.which("chrt")
    if chrt and subprocess.run([chrt, "-f", "5", "true"], capture_output=True).returncode == 0:
        command = [chrt, "-f", "5", *command]
    sim = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    return sim, sim.stdout.readline().strip()


def no_return_delay(path: str) -> None:
    with DynamixelBus(path, BAUD) as bus:
        bus.torque(IDS, False)  # the previous run left them holding; EEPROM needs torque off
        bus.write_item(IDS, "Return Delay Time", 0)


def stream_alone(path: str, file: Path, busy: bool = False) -> float | str:
    """p99 lateness (ms) of ``trajgen stream``, from its summary, or why it failed; with
    ``busy``, beside a process that burns CPU (the same load as the busy caller thread, but
    no GIL to share)."""
    no_return_delay(path)
    burner = None
    if busy:
        burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    proc = subprocess.run(
        [sys.executable, "-m", "trajgen", "stream", str(file), "--port", path,
         "--baudrate", str(BAUD)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    if burner is not None:
        burner.kill()
        burner.wait()
    match = re.search(r"p99 ([\d.]+) ms", proc.stdout)
    if proc.returncode or not match:
        return (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-1][:160]
    return float(match[1])


def bare_loop(ticks: int) -> None:
    """Print the p99 lateness (ms) of a deadline loop that does nothing but wake: the engine's
    clock, grid, priority and collector pause, without a bus or a source."""
    clock = MonotonicClock()
    loop = DeadlineLoop(clock, 1.0 / RATE)
    late = []
    with collector_paused(), realtime_priority():
        loop.start()
        for _ in range(ticks):
            deadline = loop.wait()
            now = clock.now()
            late.append(now - deadline)
            loop.slot += 1 + loop.behind(now)
    print(f"{statistics.quantiles(late, n=100)[98] * 1e3:.6f}")


def machine_alone(ticks: int) -> float | str:
    """p99 lateness (ms) of :func:`bare_loop` in a process of its own, or why it failed."""
    proc = subprocess.run(
        [sys.executable, __file__, "--bare-loop", str(ticks)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    try:
        return float(proc.stdout.strip())
    except ValueError:
        return (proc.stderr.strip() or "no figure").splitlines()[-1][:160]


class Burner:
    """A caller thread running a CPU-heavy pure-Python loop."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.loops = 0

    def run(self) -> None:
        x = 0
        while not self.stop.is_set():
            for i in range(1000):
                x += i * i % 7
            self.loops += 1

    def __enter__(self) -> Burner:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()


def arm_play(path: str, plan, isolate: str) -> float | str:
    no_return_delay(path)
    try:
        with Arm.open(plan, port=path, baudrate=BAUD, isolate=isolate) as arm, Burner():
            report = arm.play(plan)
    except (StreamError, BusError) as exc:
        return str(exc)[:160]
    return report.lateness.percentile(99) * 1e3


def arm_follow(path: str, plan, seconds: float):
    no_return_delay(path)
    try:
        with Arm.open(plan, port=path, baudrate=BAUD) as arm:
            arm.move_to({j.name: 0.0 for j in arm.plan.joints})  # where the targets start
            with arm.follow(lag=0.1) as follower:
                start = time.perf_counter()
                k = 0
                while (now := time.perf_counter()) - start < seconds:
                    t = k / 30
                    q = [20 * (1 - math.cos(math.pi * t))] * 12
                    follower.push(q)
                    k += 1
                    time.sleep(max(0.0, start + k / 30 - time.perf_counter()))
                    del now
            report = follower.report
    except (StreamError, BusError) as exc:
        return str(exc)[:160]
    stats = report.follow
    print(f"    follow: {stats.targets} targets, retimed {stats.retimed}, starved "
          f"{stats.starved}, dropped {stats.dropped}")  # fmt: skip
    return report.lateness.percentile(99) * 1e3, stats.latency(50) * 1e3, stats.latency(99) * 1e3


def ratio(ours: list, base: list, target: str) -> str:
    """Medians over the rounds, and the median of each round's own ratio: a round's runs are
    back to back, so a shared machine's slow spell weighs on both sides of its ratio."""
    pairs = [(o, b) for o, b in zip(ours, base, strict=True) if o is not None and b is not None]
    if not pairs:
        return "no completed rounds"
    o = statistics.median(p[0] for p in pairs)
    b = statistics.median(p[1] for p in pairs)
    each = statistics.median(p[0] / p[1] for p in pairs)
    return (
        f"median p99 {o:.3f} ms against {b:.3f} ms ({o / b:.2f}x); median of the "
        f"{len(pairs)} rounds' ratios {each:.2f}x{target}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--runs", type=int, default=5, help="rounds of every run, back to back")
    parser.add_argument("--skip-thread", action="store_true")
    parser.add_argument("--only", choices=["a", "b"], help="only benchmark (a) or (b)")
    parser.add_argument("--seed", type=int, default=0, help="of the runs' order in each round")
    parser.add_argument("--bare-loop", type=int, metavar="TICKS", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.bare_loop:
        bare_loop(args.bare_loop)
        return 0
    seconds = args.ticks / RATE
    text = plan_text(seconds)
    plan = parse_plan("bench.yaml", text)
    sim, path = start_sim()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            file = Path(tmp) / "bench.yaml"
            file.write_text(text)
            print(f"1 kHz, 12 servos on the pty bridge ({path}), {args.ticks} ticks, "
                  f"{args.runs} rounds")  # fmt: skip
            runs = {
                "bare loop, no bus (the host alone)": lambda: machine_alone(args.ticks),
                "trajgen stream alone": lambda: stream_alone(path, file),
                "trajgen stream alone, again": lambda: stream_alone(path, file),
                "trajgen stream + busy process": lambda: stream_alone(path, file, busy=True),
                "arm.play + busy caller, own process": lambda: arm_play(path, plan, "process"),
                "arm.play + busy caller, thread": lambda: arm_play(path, plan, "thread"),
                "follow 30 Hz targets": lambda: arm_follow(path, plan, seconds),
            }
            if args.skip_thread or args.only == "b":
                del runs["arm.play + busy caller, thread"]
            if args.only == "b":
                del runs["trajgen stream + busy process"]
                del runs["arm.play + busy caller, own process"]
            if args.only == "a":
                del runs["follow 30 Hz targets"]
            figures: dict[str, list] = {name: [] for name in runs}
            stream_alone(path, file)  # a warm-up run, not counted: the first is often slow
            shuffle = random.Random(args.seed).shuffle
            for _ in range(args.runs):
                order = list(runs.items())
                shuffle(order)  # the host's slow spells come and go: no run always first
                for name, run in order:
                    result = run()
                    time.sleep(0.3)
                    if isinstance(result, str):
                        print(f"  {name:38} failed: {result}")
                        figures[name].append(None)
                        continue
                    if isinstance(result, tuple):
                        p99, l50, l99 = result
                        figures[name].append(p99)
                        print(f"  {name:38} p99 lateness {p99:8.3f} ms; push to first use "
                              f"p50 {l50:.1f} ms, p99 {l99:.1f} ms")  # fmt: skip
                        continue
                    figures[name].append(result)
                    print(f"  {name:38} p99 lateness {result:8.3f} ms")
            print("  each run's rounds, sorted (ms):")
            for name, values in figures.items():
                shown = " ".join(f"{v:.3f}" for v in sorted(v for v in values if v is not None))
                print(f"    {name:38} {shown}")
            base, target = "trajgen stream alone", " (target <= 1.5x)"
            comparisons = [
                ("the baseline against itself (how far this machine moves the ratio)",
                 "trajgen stream alone, again", base, ""),
                ("(a) arm.play, busy caller, loop in its own process",
                 "arm.play + busy caller, own process", base, target),
                ("    the same against stream beside a busy process",
                 "arm.play + busy caller, own process", "trajgen stream + busy process", target),
                ("    the same with the loop in a thread", "arm.play + busy caller, thread", base,
                 target),
                ("(b) follow at 30 Hz", "follow 30 Hz targets", base, target),
            ]  # fmt: skip
            for label, ours, theirs, goal in comparisons:
                if ours in figures and theirs in figures:
                    print(f"  {label}: {ratio(figures[ours], figures[theirs], goal)}")
    finally:
        sim.terminate()
        sim.wait(5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
