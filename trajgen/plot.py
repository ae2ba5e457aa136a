"""Plots of a planned trajectory: position, velocity and acceleration per joint, limits drawn and
violations marked.

Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan
from trajgen.files import OutputPathError, atomic_output
from trajgen.limits import Violation
from trajgen.report import findings

__all__ = [
    "JOINTS_PER_FIGURE",
    "Mark",
    "Panel",
    "PlotUnavailable",
    "figure_paths",
    "image_format",
    "joint_label",
    "plan_figure",
    "plan_panels",
    "plot_plan",
    "write_pages",
]

#: Joints drawn in one figure; a plan with more is drawn on pages ``OUT-1.png``, ``OUT-2.png``...
JOINTS_PER_FIGURE = 12


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed."""


@contextmanager
def _quiet_matplotlib() -> Iterator[None]:
    # Missing glyphs (a joint named in a script the font lacks), font lookups and the font
    # cache being built are matplotlib's business: the figure is written all the same.
    font_log = logging.getLogger("matplotlib.font_manager")
    level = font_log.level
    font_log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            yield
    finally:
        font_log.setLevel(level)


def _pyplot() -> ModuleType:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotUnavailable("plotting needs matplotlib: pip install 'trajgen[plot]'") from None
    return plt


def image_format(path: str) -> str:
    """The image format that ``path``'s extension names, if matplotlib can write it.

    Raises
    ------
    OutputPathError
        If the extension is missing or names no format matplotlib writes; the message lists
        those it does.
    PlotUnavailable
        If matplotlib is not installed.
    """
    with _quiet_matplotlib():
        _pyplot()
        from matplotlib.backends.backend_agg import FigureCanvasAgg

    formats = sorted(FigureCanvasAgg.get_supported_filetypes())
    ext = os.path.splitext(path)[1][1:].lower()
    if ext not in formats:
        what = f"'.{ext}' is not an image format" if ext else "the name has no extension"
        raise OutputPathError(f"{path}: {what}; use one of {', '.join(formats)}")
    return ext


def figure_paths(path: str, joints: int) -> list[str]:
    """The files a plot of ``joints`` joints is written to.

    ``path`` itself up to :data:`JOINTS_PER_FIGURE` joints; beyond, one page per
    :data:`JOINTS_PER_FIGURE` joints, numbered before the extension (``out-1.png``,
    ``out-2.png``...).
    """
    pages = -(-joints // JOINTS_PER_FIGURE)
    if pages <= 1:
        return [path]
    stem, ext = os.path.splitext(path)
    return [f"{stem}-{page}{ext}" for page in range(1, pages + 1)]


@dataclass(frozen=True)
class Mark:
    """A limit violation on a plot: a marker at ``(time, value)`` and its short ``label``."""

    time: float
    value: float
    label: str


@dataclass(frozen=True, eq=False)
class Panel:
    """What one axes of the plan plot shows: a joint's position, velocity or acceleration.

    Attributes
    ----------
    joint : int
    quantity : {"position", "velocity", "acceleration"}
    t, values : ndarray, shape (K,)
        The sampled curve.
    waypoint_times, waypoint_values : ndarray
        The marks at the waypoints. The acceleration of a C1 curve jumps at a waypoint, so its
        column marks both sides: the end of the segment before and the start of the one after.
    limits : tuple of float
        Horizontal lines: ``min``/``max``, or ``-limit``/``+limit``.
    marks : tuple of Mark
        The violations on this axes.
    """

    joint: int
    quantity: Literal["position", "velocity", "acceleration"]
    t: NDArray[np.float64]
    values: NDArray[np.float64]
    waypoint_times: NDArray[np.float64]
    waypoint_values: NDArray[np.float64]
    limits: tuple[float, ...]
    marks: tuple[Mark, ...] = ()


QUANTITIES = ("position", "velocity", "acceleration")
_COLUMN = {"min": 0, "max": 0, "velocity": 1, "acceleration": 2}


def joint_label(name: str, servo_id: int | None) -> str:
    """A joint's name with its servo id beside it: ``"elbow (id 3)"``."""
    return name if servo_id is None else f"{name} (id {servo_id})"


def plan_panels(
    plan: Plan, rate_hz: float | None = None, violations: Sequence[Violation] = ()
) -> list[tuple[Panel, Panel, Panel]]:
    """The data of the plan plot: per joint, its position, velocity and acceleration panels.

    Parameters
    ----------
    plan : Plan
    rate_hz : float, optional
        Sampling rate of the curves; the plan's by default.
    violations : sequence of Violation
        Limit violations to mark, each once (see :func:`trajgen.report.findings`).
    """
    spline = plan.spline()
    t, q, dq, ddq = spline.sample(rate_hz or plan.rate_hz, derivatives=True)
    c = spline.coefficients
    h = np.diff(plan.times)[:, None]
    accel_start, accel_end = 2.0 * c[:, 2], 2.0 * c[:, 2] + 6.0 * c[:, 3] * h
    accel_times = np.repeat(plan.times, 2)[1:-1]
    marks: dict[tuple[int, int], list[Mark]] = {}
    for found in findings(plan, violations):
        v = found.violation
        marks.setdefault((v.joint, _COLUMN[v.kind]), []).append(Mark(v.time, v.value, found.label))
    rows = []
    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        bounds = (
            (lim.min, lim.max),
            (None,) if lim.velocity is None else (-lim.velocity, lim.velocity),
            (None,) if lim.acceleration is None else (-lim.acceleration, lim.acceleration),
        )
        at_waypoints = (
            (plan.times, plan.positions[:, j]),
            (plan.times, spline.velocities[:, j]),
            (accel_times, np.stack([accel_start[:, j], accel_end[:, j]], axis=1).ravel()),
        )
        panels = (
            Panel(
                j,
                QUANTITIES[col],
                t,
                curve[:, j],
                *at_waypoints[col],
                limits=tuple(b for b in bounds[col] if b is not None),
                marks=tuple(marks.get((j, col), ())),
            )  # fmt: skip
            for col, curve in enumerate((q, dq, ddq))
        )
        rows.append(tuple(panels))
    return rows


def write_pages(paths: Sequence[str], fmt: str, page: Callable[[Any, int], Any]) -> None:
    """Draw page ``k`` with ``page(pyplot, k)`` and write it to ``paths[k]``, all atomically
    and together: after a failure none of the files has changed."""
    with _quiet_matplotlib():
        plt = _pyplot()
        with ExitStack() as outputs:
            for k, path in enumerate(paths):
                handle = outputs.enter_context(atomic_output(path, "wb"))
                fig = page(plt, k)
                try:
                    fig.savefig(handle, format=fmt, dpi=110)
                finally:
                    plt.close(fig)


def plot_plan(
    plan: Plan,
    path: str,
    rate_hz: float | None = None,
    violations: Sequence[Violation] = (),
) -> list[str]:
    """Draw every joint's q, dq/dt and d^2q/dt^2, mark the waypoints and draw the limits.

    Parameters
    ----------
    plan : Plan
    path : str
        The image file; its extension names the format (see :func:`image_format`). A plan of
        more than :data:`JOINTS_PER_FIGURE` joints is drawn on several pages, written to
        :func:`figure_paths`.
    rate_hz : float, optional
        Sampling rate of the curves; the plan's by default.
    violations : sequence of Violation
        Limit violations of the plan, each marked and named where it happens.

    Returns
    -------
    list of str
        The files written. They are written atomically and together: after a failure none of
        them has changed.
    """
    fmt = image_format(path)
    paths = figure_paths(path, len(plan.joints))
    with _quiet_matplotlib():
        rows = plan_panels(plan, rate_hz, violations)

    def page(plt: ModuleType, k: int):
        joints = range(k * JOINTS_PER_FIGURE, min((k + 1) * JOINTS_PER_FIGURE, len(rows)))
        title = f"{plan.source}: {len(plan.joints)} joints, {plan.waypoint_count} waypoints, "
        title += f"{plan.duration:g} s"
        if violations:
            shown = sum(len(p.marks) for row in rows for p in row)
            title += f"; {shown} limit violation{'s' if shown > 1 else ''}, marked"
        if len(paths) > 1:
            title += f" (page {k + 1} of {len(paths)}: joints {joints.start + 1}-{joints.stop})"
        return plan_figure(plt, plan, [rows[j] for j in joints], title)

    write_pages(paths, fmt, page)
    return paths


def grid_with_legend(plt: ModuleType, rows: int, columns: int, row_height: float, ratios=None):
    """A constrained figure of ``rows x columns`` axes sharing x per column, under a strip as
    wide as the figure that holds the legend (so that the title and the column headers do not
    crowd each other). Returns ``(figure, legend strip, axes[row][column])``."""
    ratios = ratios or [1] * rows
    fig = plt.figure(figsize=(13, row_height * sum(ratios) + 1.1), layout="constrained")
    grid = fig.add_gridspec(rows + 1, columns, height_ratios=[0.16 * row_height, *ratios])
    strip = fig.add_subplot(grid[0, :])
    strip.axis("off")
    axes: list[list] = []
    for row in range(rows):
        axes.append([])
        for col in range(columns):
            share = axes[0][col] if row else None
            ax = fig.add_subplot(grid[row + 1, col], sharex=share)
            if row < rows - 1:
                ax.tick_params(labelbottom=False)
            ax.grid(alpha=0.3)
            axes[row].append(ax)
    return fig, strip, axes


#: A limit farther from the curve than this many times the curve's own scale is not drawn: it
#: would flatten the curve to a line, and near 1e308 matplotlib's tick arithmetic overflows.
FARTHEST_LIMIT = 1e6


def drawable(bounds: Sequence[float], values: NDArray[np.float64]) -> list[float]:
    """The ``bounds`` near enough to ``values`` to draw (see :data:`FARTHEST_LIMIT`)."""
    seen = values[np.isfinite(values)]
    if not seen.size:
        return list(bounds)
    low, high = float(seen.min()), float(seen.max())
    mid, scale = 0.5 * (low + high), (high - low) + 0.5 * (abs(low) + abs(high)) + 1.0
    return [b for b in bounds if abs(b - mid) <= FARTHEST_LIMIT * scale]


def _label_marks(ax, marks: Sequence[Mark]) -> None:
    """Name each mark beside it, on the side away from the nearer edge of the axes, with
    neighbours staggered so that their labels do not overlap."""
    if not marks:
        return
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for k, mark in enumerate(sorted(marks, key=lambda m: m.time)):
        up = (mark.value - y0) <= 0.6 * (y1 - y0)
        right = (mark.time - x0) <= 0.75 * (x1 - x0)
        dy = (6 + 11 * (k % 2)) * (1 if up else -1)
        ax.annotate(
            mark.label, (mark.time, mark.value), xytext=(6 if right else -6, dy),
            textcoords="offset points", fontsize=8, color="crimson",
            ha="left" if right else "right", va="bottom" if up else "top",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


def plan_figure(plt: ModuleType, plan: Plan, rows: list[tuple[Panel, Panel, Panel]], title: str):
    """The figure of :func:`plot_plan` for ``rows`` (from :func:`plan_panels`), not saved.

    A legend strip sits between the title and the column headers; each joint's row is named
    by the joint and its servo id; violations are marked with an ``X`` and named beside it.
    """
    u = plan.units
    fig, strip, axes = grid_with_legend(plt, len(rows), 3, 2.4)
    headers = (f"position ({u})", f"velocity ({u}/s)", f"acceleration ({u}/s²)")
    handles: dict = {}
    for row, panels in enumerate(rows):
        joint = plan.joints[panels[0].joint]
        for col, panel in enumerate(panels):
            ax = axes[row][col]
            (handles["trajectory"],) = ax.plot(panel.t, panel.values, lw=1.2, color="tab:blue")
            (handles["waypoints"],) = ax.plot(
                panel.waypoint_times, panel.waypoint_values, "o", ms=4 if col < 2 else 3,
                color="tab:orange", ls="none",
            )  # fmt: skip
            for bound in drawable(panel.limits, panel.values):
                handles["limits"] = ax.axhline(bound, color="tab:red", ls="--", lw=0.9)
            for mark in panel.marks:
                (handles["limit broken"],) = ax.plot(
                    mark.time, mark.value, "X", ms=9, color="crimson", mec="white", mew=0.8
                )
            _label_marks(ax, panel.marks)
            if row == 0:
                ax.set_title(headers[col])
            if col == 0:
                ax.set_ylabel(joint_label(joint.name, joint.id))
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    strip.legend(list(handles.values()), list(handles), loc="center", ncol=len(handles),
                 frameon=False)  # fmt: skip
    fig.suptitle(title)
    return fig
