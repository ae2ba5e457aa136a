"""Sampled trajectories as CSV (files go through :func:`trajgen.files.atomic_output`)."""

from __future__ import annotations

from typing import TextIO

import numpy as np

from trajgen.config import Plan
from trajgen.spline import HermiteSpline


def header(plan: Plan, derivatives: bool) -> list[str]:
    """``t``, the joint names, then ``<name>.vel`` and ``<name>.acc`` with derivatives."""
    names = [j.name for j in plan.joints]
    if derivatives:
        return ["t", *names, *(f"{n}.vel" for n in names), *(f"{n}.acc" for n in names)]
    return ["t", *names]


def write_samples(
    out: TextIO, plan: Plan, spline: HermiteSpline, rate_hz: float, derivatives: bool
) -> int:
    """Write the sampled trajectory in file units at full float precision; return the rows."""
    out.write(",".join(header(plan, derivatives)) + "\n")
    rows = 0
    for chunk in spline.iter_samples(rate_hz, chunk=8192, derivatives=derivatives):
        table = np.column_stack(chunk).tolist()
        out.write("\n".join(",".join(map(repr, row)) for row in table) + "\n")
        rows += len(table)
    return rows
