"""Shared pieces of the Arm API tests: a scripted simulated clock, and goal checks."""

import threading

import numpy as np

from tests.trajgen.test_stream import ARM, assert_safe, open_bus  # noqa: F401
from trajgen.config import parse_plan
from trajgen.stream import SimulatedClock


class ScriptClock(SimulatedClock):
    """Simulated time that runs ``(at, action)`` pairs from the loop's thread as it passes
    them; it waits at the first until ``go`` is set, so the test holds its Motion first."""

    def __init__(self, script=()):
        super().__init__()
        self.script = sorted(script, key=lambda item: item[0])
        self.go = threading.Event()
        self.go.set()

    def sleep_until(self, deadline):
        super().sleep_until(deadline)
        while self.script and self.time >= self.script[0][0]:
            self.go.wait(30)
            _, action = self.script.pop(0)
            action()


def arm_plan(text=ARM):
    return parse_plan("arm.yaml", text)


def on_curve(curve, goals):
    """The largest distance of a goal from ``curve`` (goals along it in order): each goal's
    nearest point, found on a dense grid and refined by a ternary search on the curve time."""
    times = np.linspace(curve.times[0], curve.times[-1], 40_001)
    step = times[1] - times[0]
    dense = curve(times)
    worst, start = 0.0, 0
    for goal in goals:
        window = dense[start : start + 4000]
        best = start + int(np.argmin(np.abs(window - goal).max(axis=1)))
        lo, hi = times[best] - step, times[best] + step
        for _ in range(40):
            a, b = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            fa, fb = (np.abs(curve(t)[0] - goal).max() for t in (a, b))
            lo, hi = (lo, b) if fa < fb else (a, hi)
        worst = max(worst, float(np.abs(curve(0.5 * (lo + hi))[0] - goal).max()))
        start = max(best - 1, 0)
    return worst
