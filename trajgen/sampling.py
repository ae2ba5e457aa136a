"""The fixed-rate sampling grid and its fast evaluation on piecewise polynomials.

Pure mathematics: numpy only, no I/O, no clock.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

__all__ = [
    "GRID_RESOLUTION",
    "GRID_SLACK",
    "GRID_SLACK_SECONDS",
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "derivative_coefficients",
    "evaluate_grid",
    "grid_slack",
    "grid_times",
    "sample_count",
]

#: The control rates a waypoint file and ``--rate`` may ask for, in Hz: below 1 Hz the grid
#: says little about the curve, above 10 kHz no serial servo bus keeps up.
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 10_000.0
#: Slack in ``K = ceil((t_end - t_0) * rate - GRID_SLACK)``, in periods: a duration that is a
#: whole number of periods up to rounding gets no extra sample.
GRID_SLACK = 1e-9
#: The same slack's bound in seconds, so that at a slow rate a sample near a knot is never
#: taken from the neighbouring segment's cubic far past that segment's end.
GRID_SLACK_SECONDS = 1e-9
#: Coarsest floating-point spacing of the grid times, in periods: beyond it (times of 1e12 s
#: at 100 Hz) consecutive samples would not be evenly spaced, or not distinct.
GRID_RESOLUTION = 1e-3
#: Most samples per block of the grid evaluation: each block costs a re-expanded cubic, and the
#: block holding a segment start evaluates up to half of it twice.
BLOCK = 32
#: Fewest samples per block that an inner segment may impose. Blocks touching a shorter inner
#: segment are evaluated sample by sample instead, so one close pair of waypoints does not
#: shrink the blocks of the whole trajectory.
MIN_BLOCK = 8
#: Longest block when every segment holds the same number of samples: the blocks are the segments.
EVEN_BLOCK = 512


class _Piecewise(Protocol):
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    coefficients: NDArray[np.float64]

    def __call__(self, t: NDArray[np.float64], nu: int = 0) -> NDArray[np.float64]: ...


def grid_slack(rate_hz: float) -> float:
    """The grid slack in seconds: ``GRID_SLACK`` periods, at most ``GRID_SLACK_SECONDS``."""
    return min(GRID_SLACK / rate_hz, GRID_SLACK_SECONDS)


def sample_count(t0: float, t_end: float, rate_hz: float) -> int:
    """Number of grid samples ``K + 1``, with ``K = ceil((t_end - t0) * rate_hz - slack)``.

    The slack is :func:`grid_slack` in periods: ``1e-9`` at 1 Hz and above.

    Raises
    ------
    ValueError
        When ``rate_hz`` is not a positive number (or so small that a few hundred periods
        overflow), when the count overflows, or when the grid
        times ``t0 + k / rate_hz`` cannot be told apart in floating point (their spacing there
        is coarser than ``GRID_RESOLUTION`` periods).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"`rate_hz` must be a positive number, got {rate_hz}")
    if not math.isfinite(EVEN_BLOCK / rate_hz):
        raise ValueError(f"`rate_hz` {rate_hz:g} is too small: a block of periods overflows")
    t0, t_end = float(t0), float(t_end)
    periods = (t_end - t0) * rate_hz
    if not math.isfinite(periods):
        raise ValueError(f"t={t0:g}..{t_end:g} s at {rate_hz:g} Hz is too many samples to count")
    spacing = math.ulp(max(abs(t0), abs(t_end)))
    if spacing * rate_hz > GRID_RESOLUTION:
        raise ValueError(
            f"times up to {max(abs(t0), abs(t_end)):g} s are {spacing:.3g} s apart in floating "
            f"point, too coarse for a grid of {1.0 / rate_hz:.3g} s periods"
        )
    slack = min(GRID_SLACK, GRID_SLACK_SECONDS * rate_hz)  # grid_slack, in periods
    return max(0, math.ceil(periods - slack)) + 1


def grid_times(t0: float, rate_hz: float, k0: int, k1: int) -> NDArray[np.float64]:
    """Grid times ``t_k = t0 + k / rate_hz`` for ``k0 <= k < k1``, each computed from ``k``."""
    t = np.arange(k0, k1, dtype=np.float64)
    np.divide(t, rate_hz, out=t)
    return np.add(t, t0, out=t)


def derivative_coefficients(coefficients: NDArray[np.float64], nu: int) -> NDArray[np.float64]:
    """Coefficients of the ``nu``-th derivative of polynomials in ascending powers.

    ``coefficients`` has shape ``(segments, degree + 1, J)``; d/dt of ``c_k dt^k`` is
    ``k c_k dt^(k-1)``. The result keeps at least one (zero) coefficient.
    """
    c = coefficients
    for _ in range(nu):
        if c.shape[1] == 1:
            return np.zeros_like(c)
        c = c[:, 1:] * np.arange(1, c.shape[1], dtype=np.float64)[None, :, None]
    return c


def _shift(
    c: NDArray[np.float64], segments: NDArray[np.intp], phi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Cubics of ``segments`` re-expanded in powers of ``dt`` about ``dt = phi``: (n, 4, J).

    The Taylor shift by repeated synthetic division: three passes of ``d_k += phi d_{k+1}``.
    """
    # One contiguous (n, J) array per power, so every step below is a single flat loop.
    d = np.take(c.transpose(1, 0, 2), segments, axis=1)
    f = np.repeat(phi, c.shape[2]).reshape(d.shape[1:])
    step = np.empty_like(f)
    for low in range(3):
        for k in range(2, low - 1, -1):
            np.multiply(d[k + 1], f, out=step)
            d[k] += step
    return d.transpose(1, 0, 2)


def _local_bases(u: NDArray[np.float64], derivatives: bool) -> list[NDArray[np.float64]]:
    """Rows ``[1, u, u^2, u^3]`` and, with derivatives, their first and second derivatives."""
    one, zero = np.ones_like(u), np.zeros_like(u)
    bases = [np.stack([one, u, u * u, u * u * u], axis=1)]
    if derivatives:
        bases.append(np.stack([zero, one, 2.0 * u, 3.0 * u * u], axis=1))
        bases.append(np.stack([zero, zero, 2.0 * one, 6.0 * u], axis=1))
    return bases


def evaluate_grid(
    spline: _Piecewise, rate_hz: float, k0: int, k1: int, derivatives: bool = False
) -> tuple[NDArray[np.float64], ...]:
    """Evaluate a piecewise cubic on grid samples ``k0 <= k < k1``.

    Parameters
    ----------
    spline : object with ``times`` (N,), ``positions`` (N, J), ``coefficients`` (N-1, 4, J)
        Cubic coefficients in ascending powers of ``t - t_i`` per segment, and a call
        ``spline(t, nu)`` used for a sample that falls exactly on the last knot.
    rate_hz : float
        Grid rate.
    k0, k1 : int
        Sample index range.
    derivatives : bool
        Also return first and second derivatives.

    Returns
    -------
    t, q[, dq, ddq] : ndarrays of shapes (M,), (M, J)...

    Notes
    -----
    The grid is cut into blocks of ``w`` consecutive samples ``t = t_a + m / rate``,
    ``0 <= m < w``. After re-expanding the cubic that covers a block about its first sample
    ``t_a``, every block shares the local basis ``[1, u, u^2, u^3]``, ``u = m / rate``, so one
    matrix product writes the whole output in place. A block is no longer than any inner segment
    of at least ``MIN_BLOCK`` samples, so away from shorter ones it holds at most one segment
    start. It takes the cubic of the segment that covers most of it, and a second, smaller
    product rewrites the ``floor(w / 2)`` samples on the other side of that start, all in one
    segment. Next to a segment too short for that re-expansion to keep full precision (a first
    or last segment shorter than half a block), the block keeps the earlier segment's cubic and
    the samples from the start on are rewritten. Blocks touching an inner segment shorter than
    a block are evaluated sample by sample. When every segment holds the same number of samples
    the blocks are the segments and nothing is rewritten. Samples past the last knot hold its
    position with zero derivatives.
    """
    t_knots, c = spline.times, spline.coefficients
    t = grid_times(t_knots[0], rate_hz, k0, k1)
    # A sample within the grid slack of the last knot is taken as on it: exactly the waypoint.
    inside = int(np.searchsorted(t, t_knots[-1] - grid_slack(rate_hz), side="left"))
    past = int(np.searchsorted(t, t_knots[-1], side="right"))
    count = 3 if derivatives else 1
    if inside > 0:
        outs = _evaluate_inside(t_knots, c, t, inside, k0, rate_hz, count)
    else:
        outs = [np.empty((t.size, c.shape[2])) for _ in range(count)]
    for nu, out in enumerate(outs):
        out[inside:past] = spline(t_knots[-1:], nu)
        out[past:] = spline.positions[-1] if nu == 0 else 0.0
    return (t, *outs)


def _evaluate_inside(
    t_knots: NDArray[np.float64],
    c: NDArray[np.float64],
    t: NDArray[np.float64],
    m: int,
    k0: int,
    rate_hz: float,
    count: int,
) -> list[NDArray[np.float64]]:
    """Outputs of ``t.size`` rows whose first ``m`` rows hold the curve and its derivatives."""
    n_joints = c.shape[2]
    # A sample within the grid slack before a knot belongs to the next segment (the curve is
    # C1 there, so the difference is rounding), which keeps evenly spaced knots evenly filled.
    slack = grid_slack(rate_hz)
    last = len(t_knots) - 2
    seg_lo = min(max(int(np.searchsorted(t_knots, t[0] + slack, side="right")) - 1, 0), last)
    seg_hi = min(int(np.searchsorted(t_knots, t[m - 1] + slack, side="right")), last + 1)
    starts = np.searchsorted(t[:m], t_knots[seg_lo:seg_hi] - slack, side="left")
    starts[0] = 0
    counts = np.diff(starts, append=m)
    used = counts > 0
    segments, starts, counts = np.arange(seg_lo, seg_hi)[used], starts[used], counts[used]
    inner = counts[1:-1]
    if (
        counts.size > 2
        and counts[0] <= EVEN_BLOCK
        and np.all(counts[:-1] == counts[0])
        and counts[-1] <= counts[0] + 1
    ):
        width = int(counts[0])
    else:
        width = int(min(inner[inner >= MIN_BLOCK].min(initial=BLOCK), BLOCK))
    first = np.arange(0, m, width)
    owner = np.searchsorted(starts, first, side="right") - 1
    # Blocks touching an inner segment shorter than a block may hold several segment starts:
    # every sample of those is evaluated on its own, last.
    crowded = np.zeros(first.size, dtype=bool)
    tight = np.flatnonzero(inner < width) + 1
    crowded[starts[tight] // width] = True
    crowded[(starts[tight] + counts[tight] - 1) // width] = True
    # Segment starts inside the other blocks, at most one each. Runs of samples, each within
    # one segment, are evaluated again over the part of the block its cubic does not cover.
    heads = starts[1:]
    offset = heads % width
    straddled = (offset != 0) & ~crowded[heads // width]
    heads, offset = heads[straddled], offset[straddled]
    following = np.flatnonzero(straddled) + 1
    before, after = segments[following - 1], segments[following]
    half = width // 2

    # Early: the block takes the cubic of the segment after the start, and `half` samples up to
    # the start are redone. That re-expands both cubics a little outside their segments, which
    # keeps full precision only if those segments are long enough: a short first or last
    # segment has large coefficients. Otherwise the samples from the start on are redone.
    def periods(segs: NDArray[np.intp]) -> NDArray[np.float64]:  # durations, in samples
        return (t_knots[segs + 1] - t_knots[segs]) * rate_hz

    early = (offset <= half) & (periods(before) >= half) & (periods(after) >= 2 * offset)
    owner[heads[early] // width] = following[early]
    fits = ~early & (width - offset <= half)  # the rest of the block fits in half a block
    rest = ~early & ~fits
    runs = [
        (heads[early] - half, before[early], half),
        (heads[fits], after[fits], half),
        (heads[rest], after[rest], width),
    ]
    if crowded.any():
        rows = (np.flatnonzero(crowded)[:, None] * width + np.arange(width)).ravel()
        rows = rows[rows < m]
        runs.append((rows, segments[np.searchsorted(starts, rows, side="right") - 1], 1))
    runs = [(start, segs, length) for start, segs, length in runs if start.size]
    owner = segments[owner]
    blocks = _shift(c, owner, t[first] - t_knots[owner])
    # Runs may start before the first sample: their times follow the grid formula.
    redone = [
        (start, _shift(c, segs, t_knots[0] + (k0 + start) / rate_hz - t_knots[segs]), length)
        for start, segs, length in runs
    ]
    pad = width  # the last block and the runs may reach up to a block past either end
    outs = []
    for basis in _local_bases(np.arange(width, dtype=np.float64) / rate_hz, count > 1):
        buffer = np.empty((t.size + 2 * pad, n_joints))
        main = buffer[pad : pad + first.size * width].reshape(first.size, width, n_joints)
        np.matmul(basis, blocks, out=main)
        for start, tails, length in redone:
            # Every run of `length` rows as one item, so each run is a single block copy.
            windows = as_strided(
                buffer,
                shape=(buffer.shape[0] - length + 1, length, n_joints),
                strides=(buffer.strides[0], *buffer.strides),
            )
            windows[start + pad] = np.matmul(basis[:length], tails)
        outs.append(buffer[pad : pad + t.size])
    return outs
