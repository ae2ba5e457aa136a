"""Trajectory-core benchmarks, printed side by side with their baselines in one run.

1. Sampling 1000 waypoints x 12 joints at 1 kHz: ``CatmullRom(...).sample(1000)`` against
   scipy's ``CubicHermiteSpline`` on the same knots and tangents, and against filling an output
   array of the same shape.
2. Validating and planning a 10 000-waypoint x 12-joint file against the YAML parse alone.

Run: ``python tests/benchmarks/bench_trajectory.py``. Figures are medians of repeated runs;
the machine may be shared, so compare the ratios.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.interpolate import CubicHermiteSpline

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from trajgen import CatmullRom  # noqa: E402
from trajgen.config import load_plan  # noqa: E402
from trajgen.sampling import grid_times, sample_count  # noqa: E402

RATE = 1000.0


def median_ms(fn, repeats: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def interleaved_ms(fns: list, repeats: int) -> list[float]:
    """Median time of each function, measured in turn so that noise hits them alike."""
    for fn in fns:
        fn()  # warm up
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, record in zip(fns, times, strict=True):
            start = time.perf_counter()
            fn()
            record.append(time.perf_counter() - start)
    return [statistics.median(record) * 1e3 for record in times]


def bench_sampling(label: str, t: np.ndarray, p: np.ndarray, repeats: int = 61) -> None:
    ours = CatmullRom(t, p)
    n = sample_count(t[0], t[-1], RATE)

    def scipy_sample():
        spline = CubicHermiteSpline(t, p, ours.velocities, axis=0)
        return spline(grid_times(t[0], RATE, 0, n))

    ms_ours, ms_scipy, ms_fill = interleaved_ms(
        [
            lambda: CatmullRom(t, p).sample(RATE),
            scipy_sample,
            lambda: np.full((n, p.shape[1]), 1.0),
        ],
        repeats,
    )
    print(f"sample {p.shape[0]} waypoints x {p.shape[1]} joints at 1 kHz, {label} ({n} samples)")
    print(f"  trajgen CatmullRom.sample   {ms_ours:8.2f} ms")
    print(
        f"  scipy CubicHermiteSpline    {ms_scipy:8.2f} ms   trajgen is "
        f"{ms_scipy / ms_ours:.2f}x faster (target >= 2.5x)"
    )
    print(
        f"  fill output array           {ms_fill:8.2f} ms   trajgen takes "
        f"{ms_ours / ms_fill:.2f}x the fill (target <= 2x)"
    )


def waypoint_file(n: int, joints: int, seed: int = 0) -> str:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.2, 0.4, n)) - 0.2
    q = np.cumsum(rng.normal(0.0, 2.0, (n, joints)), axis=0)
    lines = ["rate_hz: 100", "units: deg", "joints:"]
    for j in range(joints):
        lines += [f"  - name: joint{j}", f"    id: {j + 1}"]
        lines.append("    limits: {min: -3600, max: 3600, velocity: 1000, acceleration: 100000}")
    lines.append("waypoints:")
    for i in range(n):
        values = ", ".join(f"{x:.3f}" for x in q[i])
        lines.append(f"  - {{t: {t[i]:.4f}, q: [{values}]}}")
    return "\n".join(lines) + "\n"


def bench_validate(repeats: int = 7) -> None:
    text = waypoint_file(10_000, 12)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.yaml"
        path.write_text(text)
        ms_plan = median_ms(lambda: load_plan(path), repeats)
        ms_parse = median_ms(lambda: yaml.load(path.read_text(), Loader=yaml.CSafeLoader), repeats)
    print("validate + plan a 10 000-waypoint x 12-joint file")
    print(f"  trajgen load_plan (read, validate, plan, exact limits)  {ms_plan:8.1f} ms")
    print(
        f"  PyYAML CSafeLoader parse alone                        {ms_parse:8.1f} ms   "
        f"trajgen takes {ms_plan / ms_parse:.2f}x the parse (target <= 1.5x)"
    )


def main() -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(1000, 12))
    t_irregular = np.cumsum(rng.uniform(0.05, 0.15, 1000)) - 0.05
    bench_sampling("irregular spacing 0.05-0.15 s", t_irregular, p)
    bench_sampling("uniform spacing 0.1 s", np.arange(1000) * 0.1, p)
    # Ten pauses written as a second waypoint 2 ms after the first: segments of two samples.
    t_pauses = np.sort(np.concatenate([np.arange(990) * 0.1, np.arange(50, 990, 94) * 0.1 + 0.002]))
    bench_sampling("uniform 0.1 s with 10 waypoints 2 ms after another", t_pauses, p)
    bench_validate()


if __name__ == "__main__":
    main()
