"""Plots of a planned trajectory: position, velocity and acceleration per joint.

Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from types import ModuleType

from trajgen.config import Plan
from trajgen.files import OutputPathError, atomic_output

__all__ = ["JOINTS_PER_FIGURE", "PlotUnavailable", "figure_paths", "image_format", "plot_plan"]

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


def plot_plan(plan: Plan, path: str, rate_hz: float | None = None) -> list[str]:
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

    Returns
    -------
    list of str
        The files written. They are written atomically and together: after a failure none of
        them has changed.
    """
    fmt = image_format(path)
    paths = figure_paths(path, len(plan.joints))
    with _quiet_matplotlib():
        plt = _pyplot()
        t, q, dq, ddq = plan.spline().sample(rate_hz or plan.rate_hz, derivatives=True)
        with ExitStack() as outputs:
            for page, page_path in enumerate(paths):
                handle = outputs.enter_context(atomic_output(page_path, "wb"))
                first = page * JOINTS_PER_FIGURE
                joints = range(first, min(first + JOINTS_PER_FIGURE, len(plan.joints)))
                fig = _figure(plt, plan, joints, (t, q, dq, ddq), (page + 1, len(paths)))
                try:
                    fig.savefig(handle, format=fmt, dpi=110)
                finally:
                    plt.close(fig)
    return paths


def _figure(plt: ModuleType, plan: Plan, joints: range, curves: tuple, page: tuple[int, int]):
    t, q, dq, ddq = curves
    u = plan.units
    fig, axes = plt.subplots(
        len(joints), 3, figsize=(13, 2.4 * len(joints) + 0.6), sharex=True, squeeze=False
    )
    titles = (f"position ({u})", f"velocity ({u}/s)", f"acceleration ({u}/s²)")
    for row, j in enumerate(joints):
        joint = plan.joints[j]
        lim = joint.limits
        bounds = ((lim.min, lim.max), (lim.velocity, lim.velocity), (lim.acceleration,) * 2)
        for col, (values, (lo, hi)) in enumerate(zip((q, dq, ddq), bounds, strict=True)):
            ax = axes[row, col]
            ax.plot(t, values[:, j], lw=1.2)
            if col == 0:
                ax.plot(plan.times, plan.positions[:, j], "o", ms=4, label="waypoints")
            else:
                lo = -lo if lo is not None else None
            for bound in (lo, hi):
                if bound is not None:
                    ax.axhline(bound, color="tab:red", ls="--", lw=0.9)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(titles[col])
            if col == 0:
                ax.set_ylabel(joint.name)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    title = f"{plan.source}: {len(plan.joints)} joints, {len(plan.times)} waypoints, "
    title += f"{plan.duration:g} s"
    if page[1] > 1:
        title += f" (page {page[0]} of {page[1]}: joints {joints.start + 1}-{joints.stop})"
    fig.suptitle(title)
    fig.tight_layout()
    return fig
