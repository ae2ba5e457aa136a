"""The fewest waypoints by exhaustive search, the reference the fit is measured against."""

import itertools

import numpy as np

from trajgen.spline import waypoint_spline


def within(t, q, tolerance, indices, **options) -> bool:
    """Whether the file's curve through the samples ``indices`` is within ``tolerance`` of
    every sample (the project's spline, evaluated at every sample time)."""
    i = list(indices)
    curve = waypoint_spline(t[i], q[i], **options)(t)
    return bool(np.all(np.abs(curve - q) <= tolerance))


def fewest_waypoints(t, q, tolerance, **options) -> tuple[int, ...]:
    """The smallest set of sample indices, with the first and the last, whose curve is within
    ``tolerance`` of every sample: every subset, smallest first (2^(K-2) curves at most)."""
    k = len(t)
    for size in range(k - 1):
        for inner in itertools.combinations(range(1, k - 1), size):
            indices = (0, *inner, k - 1)
            if within(t, q, tolerance, indices, **options):
                return indices
    return tuple(range(k))
