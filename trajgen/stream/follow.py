"""Live targets: a Catmull-Rom curve built as targets arrive, played ``lag`` behind them.

Targets ``(t_i, q_i)`` become knots. The arm plays the curve at curve time ``tau = now - lag``,
one committed Hermite segment at a time; a segment ``[T_a, T_b]`` is committed when ``tau``
reaches ``T_a`` at the latest (earlier, in a tick with room to spare, once nothing that could
still arrive would change it), with the tangent at ``T_a`` already fixed by the segment before
(so the curve is C1) and the tangent at ``T_b`` chosen then:

- the Catmull-Rom tangent ``2 kappa (q_b+1 - q_a) / (T_b+1 - T_a)`` when the target after ``b``
  has arrived (always, once ``lag`` is at least two target intervals);
- otherwise the backward estimate ``2 kappa (q_b - q_a) / (T_b - T_a)`` (``lag`` between one and
  two intervals), or 0 when the follower is closing.

Each committed segment is checked exactly against the envelope: the analysis of
:func:`trajgen.limits.extrema` (what ``validate`` uses), written out for one cubic. One that
breaks a bound gets the end tangent nearest the Catmull-Rom one that keeps both ends'
acceleration within bound, else the tangent of constant acceleration (``2 (q_b - q_a) / h -
v_a``, the least peak acceleration); else it is retimed: stretched with its Catmull-Rom
tangent (later knots move by the same time), else ending at rest, else stretched with the
tangent of constant acceleration over its new time; failing all that it is replaced by a
constant deceleration to rest and a rest-to-rest move to ``q_b``, inside the envelope by
construction. The first segment starts where the arm rests, not at a target, so it arrives
at the first target at rest, or with the targets' own tangent there. A target outside the
position range is clamped into it. A tangent is only committed if a full-deceleration ramp
from it stays inside the range, so a stop is always possible.

A retimed segment delays every later target by the time it added (``delay`` in the report: the
arm then runs ``lag + delay`` behind); the next segments catch up, each played in as little as
half its time (tangents scaled to match; the shortest of 50, 60, 70, 80 and 90 % that stays
within the limits and, like every tangent, leaves room to stop inside the range), and the delay
is dropped altogether when the arm next comes to rest. Curve times count from the start of
following (targets are shifted as they arrive), not on the loop's clock, whose times since the
host's boot would round too coarsely for the guard's second differences.

Starvation: when ``tau`` reaches the newest knot and no target is beyond it, the arm
decelerates to rest (a ramp along the tangent, then back to the knot) and holds. A target
arriving then starts a new segment from rest, at least ``lag`` ahead of ``tau``, on the
targets' own times again. Targets not
after the newest one, or already behind ``tau``, are dropped and counted.
"""

from __future__ import annotations

import bisect
import math
import statistics
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from trajgen.motion import approach, run_out
from trajgen.spline import HermiteSpline
from trajgen.stream.guard import Bounds

__all__ = ["FollowSource", "FollowStats"]

#: Retiming stretches a segment by this factor per try, at most ``STRETCH_TRIES`` times.
STRETCH = 1.25
STRETCH_TRIES = 24
#: Shares of its time a segment is played in while the arm catches up after a retime, tried
#: fastest first: the first within the limits is taken.
CATCH_UP = (0.5, 0.6, 0.7, 0.8, 0.9)
#: Latencies kept for the report's percentiles.
KEPT = 20_000
#: A curve time this close past a segment's end (s) is still on it: a target that arrives on
#: the very tick the arm reaches the knot before it is in time, as it is in exact arithmetic,
#: whichever way the rounding of the two times falls. Far below a tick, far above rounding;
#: the segment's own cubic carries on smoothly over the difference. Likewise a tick this close
#: past a segment's start is not yet the first goal that uses its targets.
TIE = 1e-9


def _past(t: float, tau: float) -> bool:
    """Whether curve time ``tau`` is past ``t`` (a segment's end or start) by more than
    :data:`TIE`."""
    return tau > t + TIE


@dataclass
class FollowStats:
    """What the follower did, for its report.

    Attributes
    ----------
    targets : int
        Targets received.
    dropped : int
        Targets dropped: out of order, or behind the arm's curve time.
    clamped : int
        Targets clamped into the position range.
    retimed : int
        Segments slowed down (or replanned) to stay within the limits.
    starved : int
        Times the arm ran out of targets and came to rest.
    last_case : str or None
        The last clamp or retime, in words (``last_clamp``, ``last_retime``: of each kind).
    interval : float
        Median time between targets (s).
    lag : float
        The lag asked for (s).
    delay : float
        Extra delay the retimed segments added (s): the arm runs ``lag + delay`` behind.
    latencies : list of float
        Per target, from its time to the first goal sent on a segment that uses it (s).
    """

    targets: int = 0
    dropped: int = 0
    clamped: int = 0
    retimed: int = 0
    starved: int = 0
    last_case: str | None = None
    last_clamp: str | None = None
    last_retime: str | None = None
    interval: float = 0.0
    lag: float = 0.0
    delay: float = 0.0
    latencies: list[float] = field(default_factory=list)

    def latency(self, q: float) -> float:
        """The ``q``-th percentile (0-100) of the latencies (s), 0 with none."""
        return float(np.percentile(self.latencies, q)) if self.latencies else 0.0


class _Envelope:
    """The bounds as the live check uses them: with the check's relative slack, once."""

    __slots__ = ("v_top", "a_top", "low", "high")

    def __init__(self, bounds: Bounds) -> None:
        self.v_top = bounds.velocity * (1 - 1e-9)
        self.a_top = bounds.acceleration * (1 - 1e-9)
        self.low, self.high = bounds.low - 1e-9, bounds.high + 1e-9


def first_fit(
    envelope: _Envelope,
    h: NDArray[np.float64],
    q_a: NDArray[np.float64],
    v_a: NDArray[np.float64],
    q_b: NDArray[np.float64],
    v_b: NDArray[np.float64],
) -> int | None:
    """The first of ``C`` candidate segments that is exactly within the envelope, or None.

    Candidate ``c`` is the cubic Hermite segment from ``(q_a, v_a)`` to ``(q_b, v_b[c])`` over
    ``h[c]`` seconds, ``q(s) = c0 + c1 s + c2 s^2 + c3 s^3`` with ``c0 = q_a``, ``c1 = v_a``,

    .. math::

        c_2 = \\frac{3 d - (2 v_a + v_b) h}{h^2}, \\qquad
        c_3 = \\frac{-2 d + (v_a + v_b) h}{h^3}, \\qquad d = q_b - q_a .

    It fits when, per joint: the acceleration ``2 c2 + 6 c3 s`` (linear) is within bound at
    both ends; the speed is within bound at both ends and at the vertex ``s* = -c2 / (3 c3)``
    of ``q'`` when inside, where ``q'(s*) = c1 + c2 s*``; the position is within range at the
    ends and at the roots of ``q' = 3 c3 s^2 + 2 c2 s + c1`` inside ``(0, h)``, taken in the
    cancellation-free form ``r1 = w / (3 c3)``, ``r2 = c1 / w`` with
    ``w = -c2 - sign(c2) sqrt(c2^2 - 3 c3 c1)`` (``r2`` is also the one root when ``c3 = 0``).
    These are the tests of :func:`trajgen.limits.extrema`, for one cubic. All candidates are
    tested at once: a few array operations, whatever ``C`` (the loop builds segments live).

    Parameters
    ----------
    envelope : _Envelope
    h : ndarray, shape (C,)
    q_a, v_a, q_b : ndarray, shape (J,)
    v_b : ndarray, shape (C, J)

    Returns
    -------
    int or None
        The index of the first candidate that fits.
    """
    e = envelope
    h = h[:, None]
    d = q_b - q_a
    hh = h * h
    c2 = (3.0 * d - (2.0 * v_a + v_b) * h) / hh
    c3 = (-2.0 * d + (v_a + v_b) * h) / (hh * h)
    a0 = 2.0 * c2
    ok = (np.abs(a0) <= e.a_top) & (np.abs(a0 + 6.0 * c3 * h) <= e.a_top)
    ok &= (np.abs(v_b) <= e.v_top) & (np.abs(v_a) <= e.v_top)
    ok &= (q_b >= e.low) & (q_b <= e.high)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        vertex = -c2 / (3.0 * c3)
        ok &= ~((vertex > 0.0) & (vertex < h) & (np.abs(v_a + c2 * vertex) > e.v_top))
        disc = c2 * c2 - 3.0 * c3 * v_a
        w = -c2 - np.copysign(np.sqrt(disc), c2)
        for root in (w / (3.0 * c3), v_a / w):
            inside = (root > 0.0) & (root < h)
            s = np.where(inside, root, 0.0)
            q = ((c3 * s + c2) * s + v_a) * s + q_a
            ok &= (q >= e.low) & (q <= e.high)
    fitting = ok.all(axis=1)
    index = int(fitting.argmax())
    return index if fitting[index] else None


class _Cubic:
    """One Hermite segment, built without the spline class's checks (the loop builds them
    live); the same ``times``, ``positions``, ``velocities`` and ``coefficients`` layout."""

    __slots__ = ("times", "positions", "velocities", "coefficients")

    def __init__(self, t_a: float, h: float, q_a, v_a, q_b, v_b) -> None:
        d = q_b - q_a
        c2 = (3.0 * d - (2.0 * v_a + v_b) * h) / (h * h)
        c3 = (-2.0 * d + (v_a + v_b) * h) / (h * h * h)
        self.times = np.array([t_a, t_a + h])
        self.positions = np.stack([q_a, q_b])
        self.velocities = np.stack([v_a, v_b])
        self.coefficients = np.stack([q_a, v_a, c2, c3])[None]

    def fits(self, bounds: Bounds) -> bool:
        """Exactly within the envelope (see :func:`first_fit`)."""
        h = self.times[1:] - self.times[:1]
        q_a, q_b = self.positions
        v_a, v_b = self.velocities
        return first_fit(_Envelope(bounds), h, q_a, v_a, q_b, v_b[None]) == 0


class _Knot:
    """A target waiting for its segment: its own time ``t`` (on the curve at ``t + delay``)."""

    __slots__ = ("t", "q", "used")

    def __init__(self, t: float, q: NDArray[np.float64]) -> None:
        self.t, self.q = t, q
        self.used = False  # whether a committed segment depends on it yet


class FollowSource:
    """The follower inside the loop: ``push`` adds a target, ``at(k)`` samples the curve.

    Parameters
    ----------
    start : ndarray, shape (J,)
        Where the arm rests when following begins (file units).
    bounds : Bounds
        The command guard's envelope.
    limits : list of JointLimits
        The stop limits with the bounds filled in (for ramps).
    approach_limits : list of JointLimits
        The file's limits (for rest-to-rest moves).
    rate_hz, lag, tension : float
    names : sequence of str
    units : str
    radians_per_unit : float
    """

    count = None

    def __init__(
        self,
        start,
        bounds: Bounds,
        limits,
        approach_limits,
        rate_hz: float,
        lag: float,
        tension: float,
        names,
        units: str,
        radians_per_unit: float,
    ) -> None:
        self.bounds, self.limits, self.approach_limits = bounds, limits, approach_limits
        self.rate, self.lag, self.kappa = rate_hz, lag, tension
        self.names, self.units, self.rad = list(names), units, radians_per_unit
        self.stats = FollowStats(lag=lag)
        self._envelope = _Envelope(bounds)
        self._limit = 0.999 * bounds.velocity
        self.rest = np.array(start, dtype=np.float64)
        self.state = "waiting"
        self.closing = False
        self.origin = 0.0  # the loop's clock at tick 0: the curve's times are from there
        self.tau0 = -lag  # curve time of tick 0: the arm plays lag behind the targets
        self._pending: deque[_Knot] = deque()  # targets not yet reached by a segment
        self._segments: list[HermiteSpline] = []  # committed pieces, played in order
        self._uses: deque[tuple[float, _Knot]] = deque()  # (when first played, target)
        self._end: tuple[float, NDArray, NDArray] | None = None  # (time, q, v) of the last
        self._newest_t = -math.inf
        self._first = True  # no segment yet: the curve starts where the arm rests
        self._gaps: deque[float] = deque(maxlen=64)
        self._k = 0
        self._tau = -lag

    # -- from the mailbox -----------------------------------------------------------------------

    def start(self, first_deadline: float) -> None:
        """Tick 0 is due at ``first_deadline`` (the loop's clock).

        The curve keeps its times from there, not on the loop's clock: that clock counts from
        the host's boot, and after a day (``1e5`` s) a float64 time is only good to ``1e-11``
        s, which the second difference of goals 1 ms apart turns into a few ``1e-3`` deg/s^2
        of acceleration at 200 deg/s: enough to cross the guard's bound on a segment planned
        right at it.
        """
        self.origin = first_deadline
        self._end = (self.tau0, self.rest.copy(), np.zeros_like(self.rest))

    def push(self, q, t: float) -> None:
        """A target ``q`` (file units, joint order) for time ``t`` on the loop's clock."""
        self.stats.targets += 1
        t -= self.origin
        tau_now = self._curve_time(self._k)
        if not t > self._newest_t or t + self.stats.delay <= tau_now:
            self.stats.dropped += 1
            return
        if self._newest_t > -math.inf:
            self._gaps.append(t - self._newest_t)
            if len(self._gaps) < 8 or self.stats.targets % 16 == 0:
                self.stats.interval = statistics.median(self._gaps)
        self._newest_t = t
        q = np.array(q, dtype=np.float64)
        clamped = np.clip(q, self.bounds.low, self.bounds.high)
        if np.any(clamped != q):
            j = int(np.argmax(clamped != q))
            self.stats.clamped += 1
            self.stats.last_case = self.stats.last_clamp = (
                f"target for joint '{self.names[j]}' {q[j]:.6g} {self.units} clamped to "
                f"{clamped[j]:.6g} (its limits and its servo's range) at t={t:.3f} s"
            )
        self._pending.append(_Knot(t, clamped))

    def close(self) -> None:
        """No more targets: come to rest at the last one and end."""
        self.closing = True
        if self._gaps:
            self.stats.interval = statistics.median(self._gaps)

    # -- samples --------------------------------------------------------------------------------

    def prepare(self, k: int) -> None:
        """Commit the segment tick ``k`` enters, in the slack after the previous tick's write,
        so that the exact check's cost is not paid between a deadline and its write."""
        self._k = k
        self._reach(self._curve_time(k))

    def _curve_time(self, k: int) -> float:
        """The curve time of tick ``k``: ``lag`` behind the targets."""
        return self.tau0 + k / self.rate

    def _reach(self, tau: float) -> None:
        """Commit segments until the curve reaches curve time ``tau`` (or nothing is left)."""
        while not self._segments or _past(self._segments[-1].times[-1], tau):
            if not self._extend(tau):
                break

    def ahead(self, k: int) -> bool:
        """Commit the next segment now, before tick ``k`` needs it, if that is already
        decided: the curve is moving at its end (so no restart from rest) and the target after
        the next one has arrived (so its tangent is the Catmull-Rom one). The loop calls it in
        a tick with room to spare, so that a commit never lands in a tick busy with a read.
        Returns whether it committed one."""
        if len(self._pending) < 2 or self._end is None or not self._end[2].any():
            return False
        self._k = k
        return self._extend(self._curve_time(k))

    def phase(self, k: int) -> str:
        """The log's phase name: ``follow``."""
        return "follow"

    @property
    def speed(self) -> float:
        """Always full speed: the follower's time is the targets'."""
        return 1.0

    @property
    def tau(self) -> float:
        """Seconds since following began, at the last tick sampled."""
        return self._tau + self.lag

    def at(self, k: int):
        """Position and velocity at tick ``k`` (curve time ``tau0 + k / rate``)."""
        self._k = k
        tau = self._tau = self._curve_time(k)
        self._reach(tau)
        while len(self._segments) > 1 and _past(self._segments[0].times[-1], tau):
            self._segments.pop(0)
        # The first goal past a segment's start is the first to use the targets it depends on.
        while self._uses and _past(self._uses[0][0], tau):
            _, knot = self._uses.popleft()
            if len(self.stats.latencies) < KEPT:
                self.stats.latencies.append(max(0.0, tau + self.lag - knot.t))
        for segment in self._segments:
            if not _past(segment.times[-1], tau):
                return self._evaluate(segment, tau)
        _, q, _ = self._end
        if self.closing and not self._pending and self.count is None:
            self.count = k + 1
        return q, np.zeros_like(q)

    @staticmethod
    def _evaluate(segment, tau: float):
        times = segment.times
        i = (
            0
            if len(times) == 2
            else min(max(bisect.bisect_right(times, tau) - 1, 0), len(times) - 2)
        )
        c = segment.coefficients[i]
        dt = tau - segment.times[i]
        q = ((c[3] * dt + c[2]) * dt + c[1]) * dt + c[0]
        v = (3.0 * c[3] * dt + 2.0 * c[2]) * dt + c[1]
        return q, v

    # -- building the curve ---------------------------------------------------------------------

    def _extend(self, tau: float) -> bool:
        """Commit what follows the last committed segment; False when there is nothing."""
        end_time, q_a, v_a = self._end
        moving = np.any(v_a != 0)
        if not self._pending:
            if moving:  # starved (or closing) while moving: to rest, back on the last knot
                self._commit_rest_from(end_time, q_a, v_a)
                if not self.closing:
                    self.stats.starved += 1
                    self.state = "starved"
                return True
            if self.state != "waiting":
                self.state = "starved" if not self.closing else "closed"
            return False
        tick = 1.0 / self.rate
        delay = self.stats.delay
        if not moving and (end_time < tau - tick or self._pending[0].t + delay <= end_time + tick):
            # At rest past the curve's end, or with targets that came while it stopped:
            # restart from here, at least lag ahead. The delay of earlier retimes is dropped:
            # the targets' own times again, later only where they came while it stopped.
            end_time = max(end_time, tau - tick)
            delay = self.stats.delay = max(0.0, end_time + self.lag - self._pending[0].t)
            self._end = (end_time, q_a, v_a)
        knot = self._pending.popleft()
        after = self._pending[0] if self._pending else None
        if after is not None:
            # The first segment starts where the arm rests, not at a target: the tangent at
            # the first target is the targets' own (forward from it), not one pointing back at
            # the arm, which would overshoot it by as much as the arm was away.
            before_q, before_time = (knot.q, knot.t + delay) if self._first else (q_a, end_time)
            v_b = 2 * self.kappa * (after.q - before_q) / (after.t + delay - before_time)
            self._used(after, end_time)
        elif self.closing or self._first:  # the first: no estimate from the arm's own rest
            v_b = np.zeros_like(q_a)
        else:
            v_b = 2 * self.kappa * (knot.q - q_a) / (knot.t + delay - end_time)
        self._commit(end_time, q_a, v_a, knot, v_b)
        self.state = "following"
        return True

    def _stops_inside(self, q: NDArray[np.float64], v: NDArray[np.float64]):
        """Whether a full-deceleration ramp from ``(q, v)`` (the longest joint's time) stays
        inside the range: for one tangent ``(J,)``, or each row of a batch ``(C, J)``."""
        e = self._envelope
        tau = (np.abs(v) / self.bounds.acceleration).max(axis=-1, keepdims=True)
        turn = q + v * (0.5 * tau)
        return ((turn >= e.low) & (turn <= e.high)).all(axis=-1)

    def _commit(self, t_a: float, q_a, v_a, knot: _Knot, v_b) -> None:
        h = knot.t + self.stats.delay - t_a
        limit = self._limit
        # At the targets' pace: catching up (when behind), the Catmull-Rom tangent, the
        # nearest one in bound, the tangent of constant acceleration (``2 (q_b - q_a) / h -
        # v_a``: the least peak acceleration); then slower (``_retimings``). Each group is
        # tested in one batch. A tangent with no room to stop inside the range ends at rest.
        pair = np.clip(np.stack([v_b, 2 * (knot.q - q_a) / h - v_a]), -limit, limit)
        pair[~self._stops_inside(knot.q, pair)] = 0.0
        v_b, even = pair
        # The tangent nearest the Catmull-Rom one that keeps the acceleration at both ends
        # within bound (each end's acceleration is linear in it): it bends the path least.
        d, a_top = knot.q - q_a, self._envelope.a_top
        low = np.maximum((3 * d - 2 * v_a * h) / h - a_top * h / 2,
                         (6 * d - 2 * v_a * h - a_top * h * h) / (4 * h))  # fmt: skip
        high = np.minimum((3 * d - 2 * v_a * h) / h + a_top * h / 2,
                          (6 * d - 2 * v_a * h + a_top * h * h) / (4 * h))  # fmt: skip
        nearest = np.clip(np.where(low <= high, np.clip(v_b, low, high), even), -limit, limit)
        if not self._stops_inside(knot.q, nearest):
            nearest = even
        first = [
            (v_b, h, None),
            (nearest, h, "given another end tangent"),
            (even, h, "given another end tangent"),
        ]
        if self.stats.delay > 0:  # behind after a retime: first try catching up
            shares = sorted({max(c, (h - self.stats.delay) / h) for c in CATCH_UP})
            faster = np.clip(v_b / np.array(shares)[:, None], -limit, limit)
            # A faster tangent is as bound as any other to leave room to stop in the range.
            room = self._stops_inside(knot.q, faster)
            first[:0] = [(faster[i], h * shares[i], None) for i in np.flatnonzero(room)]
        tangents = np.stack([v for v, _, _ in first])
        durations = np.array([d for _, d, _ in first])
        index = first_fit(self._envelope, durations, q_a, v_a, knot.q, tangents)
        if index is not None:
            v_end, duration, how = first[index]
        else:  # slower: built only when needed
            tangents, durations = self._retimings(h, q_a, v_a, knot.q, v_b)
            index = first_fit(self._envelope, durations, q_a, v_a, knot.q, tangents)
            if index is not None:
                v_end, duration = tangents[index], float(durations[index])
                how = (
                    f"ended at rest over {duration:.4g} s"
                    if STRETCH_TRIES - 1 <= index < 2 * STRETCH_TRIES - 1
                    else f"stretched from {h:.4g} s to {duration:.4g} s"
                )
        if index is not None:
            if how is not None:
                self._retimed(knot, how)
            self._add(_Cubic(t_a, duration, q_a, v_a, knot.q, v_end), knot, t_a)
            return
        # Replanned: decelerate to rest within the bounds, then a rest-to-rest move.
        head = self._rest_ramp(t_a, q_a, v_a)
        start = head.positions[-1] if head is not None else q_a
        t0 = head.times[-1] if head is not None else t_a
        move = approach(start, knot.q, self.approach_limits, self.rad)
        move = HermiteSpline(move.times + t0, move.positions, move.velocities)
        if head is not None:
            self._segments.append(head)
        self._retimed(knot, "replanned through rest")
        self._add(move, knot, t_a)

    def _retimings(self, h: float, q_a, v_a, q_b, v_b):
        """The slower candidates (tangents ``(C, J)``, durations ``(C,)``), in order of
        preference: the Catmull-Rom tangent over each stretched time (it keeps to the targets'
        path), then ending at rest, then the constant-acceleration tangent of each stretched
        time (``2 (q_b - q_a) / d - v_a``, which may arrive faster than the targets move)."""
        stretched = h * STRETCH ** np.arange(1, STRETCH_TRIES)
        rests = h * STRETCH ** np.arange(STRETCH_TRIES)
        even = np.clip(2 * (q_b - q_a) / stretched[:, None] - v_a, -self._limit, self._limit)
        even[~self._stops_inside(q_b, even)] = 0.0
        tangents = np.concatenate(
            [np.broadcast_to(v_b, (len(stretched), len(v_b))), np.zeros((len(rests), len(v_b))),
             even]
        )  # fmt: skip
        return tangents, np.concatenate([stretched, rests, stretched])

    def _rest_ramp(self, t_a: float, q_a, v_a) -> HermiteSpline | None:
        a = self.bounds.acceleration
        tau = float(np.max(np.abs(v_a) / a, initial=0.0))
        if tau == 0.0:
            return None
        tau = max(tau, 1e-3)
        turn = q_a + v_a * tau / 2
        return HermiteSpline([t_a, t_a + tau], np.stack([q_a, turn]), np.stack([v_a, 0 * v_a]))

    def _retimed(self, knot: _Knot, how: str) -> None:
        self.stats.retimed += 1
        self.stats.last_case = self.stats.last_retime = (
            f"segment to the target of t={knot.t:.3f} s {how} to stay within the limits"
        )

    def _add(self, spline: HermiteSpline, knot: _Knot, start: float) -> None:
        end = float(spline.times[-1])
        extra = end - (knot.t + self.stats.delay)
        if abs(extra) > 1e-12:  # stretched (or caught up): later targets move by as much
            self.stats.delay = max(0.0, self.stats.delay + extra)
        self._segments.append(spline)
        self._end = (end, spline.positions[-1].copy(), spline.velocities[-1].copy())
        self._first = False
        self._used(knot, start)

    def _used(self, knot: _Knot, start: float) -> None:
        """A committed segment played from curve time ``start`` on depends on ``knot``: its
        latency is taken at the first goal sampled after ``start``."""
        if knot.used:
            return
        knot.used = True
        self._uses.append((start, knot))

    def _commit_rest_from(self, t_a: float, q_a, v_a) -> None:
        """Decelerate from ``(q_a, v_a)`` within the bounds and come back to rest on ``q_a``."""
        tail = run_out(q_a, v_a, self.limits, self.rad)
        tail = HermiteSpline(tail.times + t_a, tail.positions, tail.velocities)
        self._segments.append(tail)
        self._end = (float(tail.times[-1]), tail.positions[-1].copy(), np.zeros_like(q_a))
