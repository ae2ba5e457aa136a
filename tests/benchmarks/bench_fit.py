"""Fitting waypoints to a demonstration, figures side by side.

1. A 60 s demonstration of 6 joints at 50 Hz (3000 samples), 0.5 deg tolerance: the time
   (median of a few runs), the waypoints against the samples (the compression ratio), for each
   tangent rule, on a smooth motion, the same quantised as an XL430 reads it (0.088 deg), and a
   pick-and-place (moves between rests).
2. Shortened cases (14 samples each, cut from the same motions at 10 Hz): the waypoints found
   against the fewest, by exhaustive search over every subset.

Run: ``python tests/benchmarks/bench_fit.py [--repeats 5]``. The machine may be shared: the
times are medians, and a run that fails prints as a figure, not a traceback.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.trajgen.fit_reference import fewest_waypoints  # noqa: E402
from trajgen import CatmullRom  # noqa: E402
from trajgen.fit import fit_waypoints  # noqa: E402

RATE = 50.0
SAMPLES = 3000
JOINTS = 6
TOLERANCE = 0.5
#: Position resolution of an XL430 (4096 steps a turn), in degrees.
XL430_STEP = 360.0 / 4096


def smooth(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    """A few slow sines per joint, tens of degrees: a hand moving an arm about."""
    q = np.zeros((t.size, JOINTS))
    for column in q.T:
        for _ in range(4):
            f, a, phase = rng.uniform(0.02, 0.3), rng.uniform(5, 30), rng.uniform(0, 2 * np.pi)
            column += a * np.sin(2 * np.pi * f * t + phase)
    return q


def pick_and_place(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    """Moves of 1-3 s between poses held for 0.5-2 s, as the project's own curve plays them."""
    times, poses = [0.0], [np.zeros(JOINTS)]
    while times[-1] < t[-1]:
        pose = rng.uniform(-60, 60, JOINTS)
        times += [times[-1] + rng.uniform(1, 3)]
        times += [times[-1] + rng.uniform(0.5, 2)]
        poses += [pose, pose]
    velocities = np.zeros((len(times), JOINTS))
    return CatmullRom(times, poses, endpoints="rest", velocities=velocities)(t)


def median_s(fn, repeats: int) -> tuple[float, object]:
    result, runs = None, []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs), result


def bench_full(repeats: int) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(SAMPLES) / RATE
    motions = {"smooth": smooth(rng, t)}
    motions["smooth, read by an XL430"] = np.round(motions["smooth"] / XL430_STEP) * XL430_STEP
    motions["pick and place"] = pick_and_place(rng, t)
    print(
        f"fit {SAMPLES} samples x {JOINTS} joints ({SAMPLES / RATE:g} s at {RATE:g} Hz), "
        f"tolerance {TOLERANCE} deg, endpoints rest; median of {repeats} runs"
    )
    print(f"  {'motion':<26} {'tangents':<12} {'time':>9} {'waypoints':>10} {'compression':>12}")
    for label, q in motions.items():
        for tangents in ("catmull-rom", "monotone"):
            try:
                seconds, fit = median_s(
                    lambda q=q, tangents=tangents: fit_waypoints(
                        t, q, TOLERANCE, tangents=tangents
                    ),
                    repeats,
                )
            except Exception as exc:  # a figure, not a traceback
                print(f"  {label:<26} {tangents:<12} failed: {type(exc).__name__}: {exc}")
                continue
            n = len(fit.indices)
            print(
                f"  {label:<26} {tangents:<12} {seconds * 1e3:7.0f} ms {n:>10} "
                f"{SAMPLES / n:>10.1f}x"
            )
    print("  target: well under 1 s")


def bench_against_exhaustive(cases: int = 12, length: int = 14) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(SAMPLES) / RATE
    q = smooth(rng, t)
    print(
        f"shortened cases: {cases} stretches of {length} samples at 10 Hz, 6 joints, "
        f"{TOLERANCE} deg; the fit against the fewest waypoints (every subset)"
    )
    for tangents in ("catmull-rom", "monotone"):
        ratios, found, fewest, spent = [], 0, 0, 0.0
        try:
            for start in rng.choice(SAMPLES - 5 * length, cases, replace=False):
                rows = np.arange(start, start + 5 * length, 5)
                tc, qc = t[rows] - t[rows[0]], q[rows]
                ours = len(fit_waypoints(tc, qc, TOLERANCE, tangents=tangents).indices)
                began = time.perf_counter()
                best = len(fewest_waypoints(tc, qc, TOLERANCE, endpoints="rest", tangents=tangents))
                spent += time.perf_counter() - began
                ratios.append(ours / best)
                found, fewest = found + ours, fewest + best
        except Exception as exc:  # a figure, not a traceback
            print(f"  {tangents:<12} failed: {type(exc).__name__}: {exc}")
            continue
        print(
            f"  {tangents:<12} fit {found} waypoints, fewest {fewest} in all; ratio per case "
            f"mean {statistics.mean(ratios):.3f}, worst {max(ratios):.3f} "
            f"(target <= 1.5); exhaustive search {spent:.1f} s"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per timing (default 5)")
    args = parser.parse_args()
    bench_full(max(args.repeats, 1))
    bench_against_exhaustive()


if __name__ == "__main__":
    main()
