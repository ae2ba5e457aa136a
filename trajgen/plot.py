"""Plots of a planned trajectory: position, velocity and acceleration per joint.

Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

from trajgen.config import Plan
from trajgen.files import atomic_output


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed."""


def plot_plan(plan: Plan, path: str, rate_hz: float | None = None) -> None:
    """Draw every joint's q, dq/dt and d^2q/dt^2, mark the waypoints and draw the limits.

    The image format follows ``path``'s extension (PNG, SVG, PDF...). The file is written
    atomically.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotUnavailable("plotting needs matplotlib: pip install 'trajgen[plot]'") from None
    spline = plan.spline()
    t, q, dq, ddq = spline.sample(rate_hz or plan.rate_hz, derivatives=True)
    u = plan.units
    n = len(plan.joints)
    fig, axes = plt.subplots(n, 3, figsize=(13, 2.4 * n + 0.6), sharex=True, squeeze=False)
    titles = (f"position ({u})", f"velocity ({u}/s)", f"acceleration ({u}/s²)")
    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        bounds = ((lim.min, lim.max), (lim.velocity, lim.velocity), (lim.acceleration,) * 2)
        for col, (values, (lo, hi)) in enumerate(zip((q, dq, ddq), bounds, strict=True)):
            ax = axes[j, col]
            ax.plot(t, values[:, j], lw=1.2)
            if col == 0:
                ax.plot(plan.times, plan.positions[:, j], "o", ms=4, label="waypoints")
            else:
                lo = -lo if lo is not None else None
            for bound in (lo, hi):
                if bound is not None:
                    ax.axhline(bound, color="tab:red", ls="--", lw=0.9)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_title(titles[col])
            if col == 0:
                ax.set_ylabel(joint.name)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(f"{plan.source}: {n} joints, {len(plan.times)} waypoints, {plan.duration:g} s")
    fig.tight_layout()
    fmt = path.rsplit(".", 1)[-1].lower() if "." in path else "png"
    with atomic_output(path, "wb") as handle:
        fig.savefig(handle, format=fmt, dpi=110)
    plt.close(fig)
