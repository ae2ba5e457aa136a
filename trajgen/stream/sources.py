"""What a stream plays, one grid sample at a time: a curve, or a stop.

Each source gives ``count`` samples ``at(k)`` as ``(position, velocity)`` in the plan's units;
``prepare(k)`` computes ahead in a tick's slack so that the next ``at`` finds its sample ready.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from trajgen.motion import StopProfile
from trajgen.sampling import GRID_SLACK, evaluate_grid, sample_count
from trajgen.spline import HermiteSpline

__all__ = ["CHUNK", "CurveSource", "HoldSource", "StopSource"]

#: Samples computed at once along a curve.
CHUNK = 1024

State = tuple[NDArray[np.float64], NDArray[np.float64]]


class CurveSource:
    """A piecewise cubic on the grid ``t0 + k / rate``; samples past its end hold it."""

    def __init__(self, spline: HermiteSpline, rate_hz: float) -> None:
        self.spline, self.rate = spline, rate_hz
        self.count = sample_count(spline.times[0], spline.times[-1], rate_hz)
        self._k0, self._q, self._v = 0, None, None

    def prepare(self, k: int) -> None:
        """Have sample ``k`` ready."""
        if k < self.count and (self._q is None or not self._k0 <= k < self._k0 + len(self._q)):
            end = min(k + CHUNK, self.count)
            _, self._q, self._v, _ = evaluate_grid(self.spline, self.rate, k, end, derivatives=True)
            self._k0 = k

    def at(self, k: int) -> State:
        """Position and velocity of sample ``k``."""
        self.prepare(k)
        return self._q[k - self._k0], self._v[k - self._k0]


class StopSource:
    """The stop profile one tick on from the last command sent, so velocity carries on."""

    def __init__(self, profile: StopProfile, rate_hz: float) -> None:
        self.profile, self.rate = profile, rate_hz
        self.count = max(1, math.ceil(profile.duration * rate_hz - GRID_SLACK))

    def prepare(self, k: int) -> None:
        """Nothing to compute ahead: each sample is a closed form."""

    def at(self, k: int) -> State:
        """Position and velocity ``k + 1`` ticks after the stop began."""
        t = (k + 1) / self.rate
        return self.profile(t), self.profile.velocity_at(t)


class HoldSource:
    """The same position at rest on every tick, without end: what the loop sends between
    motions, so that the servos' Bus Watchdog stays fed and their health is still checked."""

    count = None

    def __init__(self, position: NDArray[np.float64]) -> None:
        self.position = np.array(position, dtype=np.float64)
        self._rest = np.zeros_like(self.position)

    def prepare(self, k: int) -> None:
        """Nothing to compute ahead."""

    def at(self, k: int) -> State:
        """The held position, at rest."""
        return self.position, self._rest
