"""Speed override and pause: a curve played with its time scaled, the scale changing smoothly.

The source plays ``q(t) = p(tau(t))``, where ``p`` is a planned curve (C1, within the envelope
at full speed) and the curve time ``tau`` advances at the speed ``s(t)`` per second of real time,
``0 <= s <= 1``. The speed moves towards a target (``set_speed``; 0 to pause) at a rate
``r = ds/dt`` bounded so that the envelope still holds. With ``s`` piecewise linear between
grid ticks (slope ``r_k`` on ``[t_k, t_k+1]``) ``tau`` is its exact integral,
``tau_k+1 = tau_k + T (s_k + s_k+1) / 2``, so the goals are samples of one C1 curve, and:

- velocity ``dq/dt = p'(tau) s``: within the bound for any ``s <= 1``, since ``|p'| <= V``;
- acceleration ``d^2q/dt^2 = p''(tau) s^2 + p'(tau) r``, so
  ``|d^2q/dt^2| <= A_p s_hi^2 + V_p |r|`` where ``A_p`` and ``V_p`` are the exact peaks of
  ``|p''|`` and ``|p'|`` over the stretch of curve time the tick covers (``p''`` is linear on a
  segment, so its peak is at an end of the stretch; ``p'`` is quadratic, so at an end or at its
  vertex; the same analysis as :func:`trajgen.limits.extrema`, on the stretch instead of the
  segment), and ``s_hi`` the larger speed of the tick. The rate is therefore held to
  ``|r| <= min_j (A_j - A_p,j s_hi^2) / V_p,j`` (``A_j`` the joint's acceleration bound), and at
  most ``MAX_SPEED_RATE``. Where a plan uses its whole acceleration bound, the change waits
  for the next tick with room: the path never leaves the envelope.

At full speed, unchanged, the source is the grid sampling of the curve itself (exactly the
samples ``trajgen sample`` prints); the first speed change switches to the scaled clock.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

from trajgen.spline import HermiteSpline
from trajgen.stream.sources import CurveSource, State

__all__ = ["MAX_SPEED_RATE", "MIN_SPEED", "ScaledSource"]

#: Fastest change of the speed, per second: from full speed to a pause in half a second at
#: the least, however slow the motion.
MAX_SPEED_RATE = 2.0
#: Slowest speed a motion plays at other than a pause.
MIN_SPEED = 0.1
#: Share of each acceleration bound kept back from the speed's rate of change, for rounding.
MARGIN = 1e-6


class ScaledSource:
    """A curve played at a speed that changes within the envelope; see the module's notes.

    Parameters
    ----------
    curve : HermiteSpline
        Starting at rest at ``t_0`` and ending at rest; within ``acceleration`` at full speed.
    rate_hz : float
    acceleration : ndarray, shape (J,)
        The acceleration bound of each joint (the command guard's).
    speed : float
        Initial speed, ``0 < speed <= 1``.
    phases : sequence of (float, str)
        ``(t, name)``: the phase name of curve times before ``t`` (the last applies after).

    Attributes
    ----------
    count : int or None
        Number of samples: known at full speed from the start, else once the end is reached.
    """

    def __init__(
        self,
        curve: HermiteSpline,
        rate_hz: float,
        acceleration: NDArray[np.float64],
        speed: float = 1.0,
        phases=((math.inf, "trajectory"),),
    ) -> None:
        self.curve, self.rate, self.period = curve, rate_hz, 1.0 / rate_hz
        self.acceleration = np.asarray(acceleration, dtype=np.float64) * (1.0 - MARGIN)
        self.phases = list(phases)
        self._grid = CurveSource(curve, rate_hz)
        self._times = curve.times.tolist()
        self._c = curve.coefficients  # (segments, 4, J)
        self.t0, self.t_end = float(curve.times[0]), float(curve.times[-1])
        self.speed = self.target = float(speed)
        self.resume_speed = float(speed)
        self.scaled = speed != 1.0
        self.count: int | None = None if self.scaled else self._grid.count
        self._k, self._tau = 0, self.t0
        self.tau = self.t0

    # -- commands (from any thread; read on the next tick) --------------------------------------

    def set_speed(self, speed: float) -> None:
        """Move the speed towards ``speed`` (0 < speed <= 1), or keep it for the resume when
        paused."""
        self.resume_speed = speed
        if not self.paused:
            self._aim(speed)

    def pause(self) -> None:
        """Decelerate along the path to rest, then hold."""
        self._aim(0.0)

    def resume(self) -> None:
        """Back to the speed before the pause, along the path."""
        self._aim(self.resume_speed)

    @property
    def paused(self) -> bool:
        """Whether a pause was asked (the speed may still be on its way to 0)."""
        return self.target == 0.0

    def _aim(self, speed: float) -> None:
        if not self.scaled and speed != 1.0:
            self.scaled, self.count = True, None
            self._k = -1  # start integrating from the grid at the next sample
        self.target = speed

    # -- samples --------------------------------------------------------------------------------

    def prepare(self, k: int) -> None:
        """Have sample ``k`` ready (on the grid; scaled samples are a closed form)."""
        if not self.scaled:
            self._grid.prepare(k)

    def phase(self, k: int) -> str:
        """The phase name of sample ``k``."""
        tau = self.t0 + k / self.rate if not self.scaled else self._tau
        for until, name in self.phases:
            if tau < until:
                return name
        return self.phases[-1][1]

    def at(self, k: int) -> State:
        """Position and velocity of sample ``k`` (``k`` never goes back)."""
        if not self.scaled:
            self.tau = self.t0 + k / self.rate
            return self._grid.at(k)
        if self._k < 0:  # the switch from the grid: the previous sample was on it
            self._k, self._tau = k - 1, self.t0 + (k - 1) / self.rate
        while self._k < k:
            self._step()
        self.tau = self._tau
        q, v, _ = self._evaluate(self._tau)
        return q, v * self.speed

    def _step(self) -> None:
        """Advance the speed and the curve time by one tick."""
        s, goal, T = self.speed, self.target, self.period
        if goal != s:
            up = goal > s
            s_hi = max(s, min(goal, s + MAX_SPEED_RATE * T)) if up else s
            tau_hi = min(self.t_end, self._tau + T * s_hi)
            rate = min(MAX_SPEED_RATE, self._rate_bound(self._tau, tau_hi, s_hi))
            step = rate * T
            s_next = goal if abs(goal - s) <= step else s + (step if up else -step)
        else:
            s_next = s
        tau = self._tau + T * 0.5 * (s + s_next)
        self._k += 1
        self.speed = s_next
        if tau >= self.t_end:
            self._tau = self.t_end
            if self.count is None:
                self.count = self._k + 1
        else:
            self._tau = tau

    def _segment(self, tau: float) -> int:
        return min(max(bisect.bisect_right(self._times, tau) - 1, 0), len(self._times) - 2)

    def _evaluate(self, tau: float):
        i = self._segment(tau)
        c = self._c[i]
        dt = tau - self._times[i]
        q = ((c[3] * dt + c[2]) * dt + c[1]) * dt + c[0]
        v = (3.0 * c[3] * dt + 2.0 * c[2]) * dt + c[1]
        a = 6.0 * c[3] * dt + 2.0 * c[2]
        if tau >= self.t_end:
            return self.curve.positions[-1], np.zeros_like(q), np.zeros_like(q)
        return q, v, a

    def _peaks(self, tau_a: float, tau_b: float):
        """Exact peaks of ``|p'|`` and ``|p''|`` per joint over curve times ``[tau_a, tau_b]``."""
        vpeak = apeak = 0.0
        i0, i1 = self._segment(tau_a), self._segment(tau_b)
        for i in range(i0, i1 + 1):
            c = self._c[i]
            lo = max(tau_a, self._times[i]) - self._times[i]
            hi = min(tau_b, self._times[i + 1]) - self._times[i]
            points = [lo, hi]
            for dt in points:
                v = np.abs((3.0 * c[3] * dt + 2.0 * c[2]) * dt + c[1])
                a = np.abs(6.0 * c[3] * dt + 2.0 * c[2])
                vpeak, apeak = np.maximum(vpeak, v), np.maximum(apeak, a)
            with np.errstate(divide="ignore", invalid="ignore"):
                vertex = np.where(c[3] != 0, -c[2] / (3.0 * c[3]), lo)
            inside = (vertex > lo) & (vertex < hi)
            if inside.any():
                dt = np.where(inside, vertex, lo)
                v = np.abs((3.0 * c[3] * dt + 2.0 * c[2]) * dt + c[1])
                vpeak = np.maximum(vpeak, v)
        return vpeak, apeak

    def _rate_bound(self, tau_a: float, tau_b: float, s_hi: float) -> float:
        """Largest ``|ds/dt|`` over the tick that keeps every joint within its bound."""
        vpeak, apeak = self._peaks(tau_a, tau_b)
        room = self.acceleration - apeak * s_hi * s_hi
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            bound = np.where(vpeak > 0, np.maximum(room, 0.0) / vpeak, math.inf)
        return float(bound.min(initial=math.inf))
