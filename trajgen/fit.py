"""The fewest waypoints whose curve reproduces a demonstration within a tolerance.

Pure mathematics: numpy only, no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trajgen.spline import (
    TANGENT_RULES,
    Tangents,
    catmull_rom_velocities,
    monotone_velocities,
    waypoint_spline,
)

__all__ = ["Fit", "curve_error", "fit_waypoints"]


@dataclass(frozen=True, eq=False)
class Fit:
    """Waypoints chosen among a demonstration's samples.

    Attributes
    ----------
    indices : ndarray of int, shape (M,)
        The samples that became waypoints, increasing; the first and the last are always in.
    times : ndarray, shape (M,)
        Their times, in the units of the samples' times.
    positions : ndarray, shape (M, J)
        Their values: the recorded samples themselves.
    max_error : ndarray, shape (J,)
        Largest ``|curve(t_k) - q_k|`` over every sample, per joint; at most the tolerance.
    samples : int
        Number of recorded samples ``K``.
    """

    indices: NDArray[np.intp]
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    max_error: NDArray[np.float64]
    samples: int

    @property
    def compression(self) -> float:
        """Recorded samples per waypoint, ``K / M``."""
        return self.samples / len(self.indices)


def _prepare(
    times: ArrayLike, positions: ArrayLike, tolerance: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(times, dtype=np.float64)
    q = np.asarray(positions, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"`times` must be 1-D with at least 2 samples, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("`times` must be finite and strictly increasing")
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] == 0:
        raise ValueError(f"`positions` must have shape ({t.size}, J), J >= 1, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("`positions` must be finite")
    tol = np.asarray(tolerance, dtype=np.float64)
    if tol.shape not in ((), (1,), (q.shape[1],)):
        raise ValueError(f"`tolerance` must be one number or one per joint ({q.shape[1]})")
    tol = np.broadcast_to(tol, (q.shape[1],)).copy()
    if not (np.all(np.isfinite(tol)) and np.all(tol > 0)):
        raise ValueError(f"`tolerance` must be positive and finite, got {tolerance}")
    return t, q, tol


def curve_error(
    times: ArrayLike,
    positions: ArrayLike,
    indices: ArrayLike,
    *,
    tension: float = 0.5,
    endpoints: Literal["neighbor", "rest"] = "rest",
    tangents: Tangents = "catmull-rom",
) -> NDArray[np.float64]:
    """``|curve(t_k) - q_k|`` at every sample, for the curve through the samples ``indices``.

    The curve is :func:`trajgen.spline.waypoint_spline` through ``(times[indices],
    positions[indices])`` with the given tension, endpoints and tangent rule: the curve a
    waypoint file of those waypoints plans.

    Returns
    -------
    ndarray, shape (K, J)
    """
    t = np.asarray(times, dtype=np.float64)
    q = np.asarray(positions, dtype=np.float64)
    q = q[:, None] if q.ndim == 1 else q
    i = np.asarray(indices, dtype=np.intp)
    spline = waypoint_spline(t[i], q[i], tension=tension, endpoints=endpoints, tangents=tangents)
    return np.abs(spline(t) - q)


def _hermite(
    t: NDArray[np.float64], p: NDArray[np.float64], v: NDArray[np.float64], at: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The cubic Hermite curve through ``(t, p)`` with velocities ``v``, at times ``at`` inside.

    The search's own evaluation, in the Hermite basis with few operations: it ranks candidate
    waypoints. The result is checked on :class:`~trajgen.spline.HermiteSpline` itself.
    """
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = (at - t[i])[:, None] / h
    r = 1.0 - s
    return (
        (1.0 + 2.0 * s) * r * r * p[i]
        + s * s * (3.0 - 2.0 * s) * p[i + 1]
        + s * r * h * (r * v[i] - s * v[i + 1])
    )


class _Search:
    """The knots being chosen, their tangents and the normalised error at every sample.

    A change of knots changes the tangents of a few knots near it (Catmull-Rom: the two
    neighbours; monotone limiting: rarely more), so only the samples between the knots on
    either side of those are evaluated again.
    """

    def __init__(self, t, q, tol, options, knots):
        self.t, self.q, self.scale = t, q, 1.0 / tol
        self.tension, self.endpoints, self.tangents = (
            options["tension"],
            options["endpoints"],
            options["tangents"],
        )
        self.knots = np.asarray(knots)
        self.v = self._velocities(self.knots)
        self.error = self._window_error(self.knots, self.v, 0, len(self.knots) - 1)
        # Per sample, whether removing the knot there (or merging it with the next knot) is
        # worth trying again: no since it last failed, unless the curve near it has changed.
        self.removable = np.ones(len(t), dtype=bool)
        self.mergeable = np.ones(len(t), dtype=bool)

    def _velocities(self, knots):
        t, p = self.t[knots], self.q[knots]
        if self.tangents == "monotone":
            return monotone_velocities(t, p, self.tension, self.endpoints)
        return catmull_rom_velocities(t, p, self.tension, self.endpoints)

    def _window_error(self, knots, v, first, last):
        """Largest normalised error per sample from knot ``first`` to knot ``last``."""
        window = slice(knots[first], knots[last] + 1)
        span = knots[first : last + 1]
        # A curve that overflows is refused by the final check on the spline: no warning here.
        with np.errstate(over="ignore", invalid="ignore"):
            curve = _hermite(self.t[span], self.q[span], v[first : last + 1], self.t[window])
            return (np.abs(curve - self.q[window]) * self.scale).max(axis=1)

    def propose(self, knots):
        """The tangents of ``knots``, the window of samples they change and its new errors."""
        v = self._velocities(knots)
        # A segment is unchanged when both its knots were neighbours before, with the same
        # tangents: mark the knots that are new, moved next to another, or re-tangented.
        before, n = self.knots, len(self.knots)
        at = np.searchsorted(before, knots)
        same = (at < n) & (before[np.minimum(at, n - 1)] == knots)
        same[same] = np.all(v[same] == self.v[at[same]], axis=1)
        same[1:] &= (at[1:] >= 1) & (before[np.maximum(at[1:] - 1, 0)] == knots[:-1])
        same[:-1] &= (at[:-1] + 1 < n) & (before[np.minimum(at[:-1] + 1, n - 1)] == knots[1:])
        changed = np.nonzero(~same)[0]
        if not changed.size:
            return v, 0, 0, self.error[:1]
        first, last = max(changed[0] - 1, 0), min(changed[-1] + 1, len(knots) - 1)
        return v, first, last, self._window_error(knots, v, first, last)

    def commit(self, knots, v, first, last, window_error):
        self.error[knots[first] : knots[last] + 1] = window_error
        self.knots, self.v = knots, v
        near = knots[max(first - 2, 0) : last + 3]
        self.removable[near] = True
        self.mergeable[near] = True


def fit_waypoints(
    times: ArrayLike,
    positions: ArrayLike,
    tolerance: ArrayLike,
    *,
    tension: float = 0.5,
    endpoints: Literal["neighbor", "rest"] = "rest",
    tangents: Tangents = "catmull-rom",
) -> Fit:
    """The fewest samples to keep as waypoints so that the curve stays within ``tolerance``.

    Parameters
    ----------
    times : array_like, shape (K,)
        Sample times in seconds, strictly increasing, ``K >= 2``.
    positions : array_like, shape (K, J) or (K,)
        Recorded positions.
    tolerance : float or array_like, shape (J,)
        Largest allowed ``|curve(t_k) - q_k|`` per joint, in the positions' units, positive.
    tension, endpoints, tangents
        The curve's, as in a waypoint file (see :func:`trajgen.spline.waypoint_spline`); the
        fit holds for the file that uses the same ones.

    Returns
    -------
    Fit

    Notes
    -----
    The waypoints are samples, first and last always included; the curve is the project's
    spline through them. The search, with ``e_k = max_j |curve(t_k) - q_kj| / tol_j``:

    1. greedy insertion: from the two end samples, add the sample of largest ``e_k`` until
       ``e_k <= 1`` everywhere;
    2. removal: try every waypoint, earliest first, and drop it when ``e_k <= 1`` still holds;
    3. merging: try every two neighbouring waypoints, and replace them by one, the sample of
       largest ``e_k`` without them (or by none), when ``e_k <= 1`` then holds. Dropping
       either alone may break the bound where one waypoint in a better place keeps it;
    4. repeat 2 and 3 until neither changes anything; a trial that failed is tried again only
       when a change reached within two waypoints of it;
    5. steps 1 to 4 again from evenly spaced samples, the widest stride within the bound,
       when those number at most 1.5 times the waypoints found (where the motion is evenly
       hard, even spacing suits the Catmull-Rom tangents better than insertion at the worst
       sample); the fewer waypoints win.

    A change of waypoints changes the tangents of a few knots only, so each step evaluates the
    curve on the samples between the knots around them. The bound is then checked on the
    finished curve at every sample, as built by :func:`curve_error`; should rounding in the
    search's own evaluation disagree, the worst sample is added and the check repeated, so
    ``e_k <= 1`` holds exactly for the curve a waypoint file of the result plans. Cost: about
    ``M`` insertions and a few times ``M`` removal and merge trials for ``M`` waypoints, each
    ``O(M)`` for the tangents and ``O(K / M)`` samples evaluated.

    Raises
    ------
    ValueError
        For inputs of the wrong shape, times not strictly increasing, values that are not
        finite, a tolerance that is not positive, or a curve that overflows (samples too
        close together for the change between them).
    """
    if tangents not in TANGENT_RULES:
        raise ValueError(f"`tangents` must be one of {', '.join(TANGENT_RULES)}, got {tangents!r}")
    t, q, tol = _prepare(times, positions, tolerance)
    options = {"tension": float(tension), "endpoints": endpoints, "tangents": tangents}
    knots = _improved(_Search(t, q, tol, options, [0, len(t) - 1]))
    for start in _even_starts(t, q, tol, options, len(knots)):
        other = _improved(_Search(t, q, tol, options, start))
        if len(other) < len(knots):
            knots = other
    while True:  # the guarantee, on the file's own curve
        error = curve_error(t, q, knots, **options)
        worst = (error / tol).max(axis=1)
        if worst.max() <= 1.0:
            break
        k = int(np.argmax(worst))
        knots = np.insert(knots, np.searchsorted(knots, k), k)
    return Fit(knots.copy(), t[knots], q[knots], error.max(axis=0), len(t))


def _improved(search: _Search) -> NDArray[np.intp]:
    """Steps 1 to 4 of :func:`fit_waypoints` from the search's knots; the knots found."""
    _insert_worst(search)
    while _remove_spare(search) | _merge_pairs(search):
        pass
    return search.knots


def _evenly(k: int, stride: int, from_end: bool) -> NDArray[np.intp]:
    """Every ``stride``-th of ``k`` samples, counted from the first or the last, with both."""
    every = np.arange(k - 1, -1, -stride)[::-1] if from_end else np.arange(0, k, stride)
    return np.unique(np.concatenate([[0], every, [k - 1]]))


def _even_starts(t, q, tol, options, fewest: int):
    """Evenly spaced knots to start step 1 from, when they are few enough to compete.

    The widest stride within the bound (found by bisection, as if the bound held for every
    narrower stride), counted from either end, when its knots number at most 1.5 times the
    fewest found so far: the passes from there then cost about as much as the first search.
    Where the motion is evenly hard, evenly spaced knots suit the spline's tangents, which
    insertion at the worst sample may miss.
    """
    k = len(t)
    if fewest <= 3:
        return
    narrowest = -(-(k - 1) // max(int(1.5 * fewest) - 1, 1))

    def holds(stride: int, from_end: bool) -> bool:
        error = curve_error(t, q, _evenly(k, stride, from_end), **options)
        return bool(np.all(error <= tol))

    for from_end in (False, True):
        if not holds(narrowest, from_end):
            continue
        good, bad = narrowest, k - 1
        while bad - good > 1:
            middle = (good + bad) // 2
            good, bad = (middle, bad) if holds(middle, from_end) else (good, middle)
        yield _evenly(k, good, from_end)


def _insert_worst(search: _Search) -> None:
    while search.error.max() > 1.0:
        k = int(np.argmax(search.error))
        knots = np.insert(search.knots, np.searchsorted(search.knots, k), k)
        search.commit(knots, *search.propose(knots))


def _remove_spare(search: _Search) -> bool:
    """Drop single waypoints while the bound holds; whether any was dropped."""
    removed = False
    r = 1
    while r < len(search.knots) - 1:
        if not search.removable[search.knots[r]]:
            r += 1
            continue
        knots = np.delete(search.knots, r)
        proposal = search.propose(knots)
        if proposal[-1].max() <= 1.0:
            search.commit(knots, *proposal)
            removed = True
        else:
            search.removable[search.knots[r]] = False
            r += 1
    return removed


def _merge_pairs(search: _Search) -> bool:
    """Replace two neighbouring waypoints by the one sample between their neighbours that the
    bound is worst at without them, where the bound then holds; whether any pair merged.

    Removing either of two waypoints alone can break the bound where one well-placed
    waypoint instead of both keeps it: removal one at a time cannot find that.
    """
    merged = False
    r = 1
    while r < len(search.knots) - 2:
        if not search.mergeable[search.knots[r]]:
            r += 1
            continue
        search.mergeable[search.knots[r]] = False
        without = np.delete(search.knots, [r, r + 1])
        _, first, _, window_error = search.propose(without)
        k = int(without[first] + np.argmax(window_error))
        knots = (
            np.insert(without, np.searchsorted(without, k), k)
            if window_error.max() > 1.0
            else without
        )
        proposal = search.propose(knots)
        if proposal[-1].max() <= 1.0:
            search.commit(knots, *proposal)
            merged = True
        r += 1
    return merged
