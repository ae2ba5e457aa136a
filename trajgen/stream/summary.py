"""The lines a user reads at the end of a stream."""

from __future__ import annotations

from trajgen.config import Plan
from trajgen.stream.health import HEALTH_INTERVAL
from trajgen.stream.session import StreamReport


def summary_lines(report: StreamReport, plan: Plan) -> list[str]:
    """Ticks, achieved rate, lateness percentiles, late/missed ticks and tracking error."""
    u = plan.units
    achieved = report.ticks / report.elapsed if report.elapsed > 0 else 0.0
    lines = [
        f"trajgen: streamed {plan.source} on {report.port}: {report.ticks} ticks in "
        f"{report.elapsed:.3f} s, {achieved:.1f} Hz achieved of {report.rate_hz:g} Hz planned"
    ]
    if report.approach_duration:
        lines.append(
            f"  approach: {report.approach_duration:.3f} s to waypoint 0 "
            f"(a joint was {report.approach_distance:.4g} {u} away)"
        )
    if report.run_out_duration:
        lines.append(
            f"  run-out: {report.run_out_duration:.3f} s from the last waypoint's velocity back "
            f"to rest on it"
        )
    late = report.lateness
    if late is not None and late.ticks:
        lines.append(
            f"  lateness: p50 {late.percentile(50) * 1e3:.3f} ms, "
            f"p99 {late.percentile(99) * 1e3:.3f} ms, max {late.max * 1e3:.3f} ms; "
            f"late ticks {late.late}, missed ticks {late.missed}"
        )
    track = report.tracking
    if track is not None and track.reads:
        peaks = ", ".join(
            f"{j.name} {p:.3g} {u}" for j, p in zip(plan.joints, track.peak, strict=True)
        )
        lines.append(f"  tracking error (peak over {track.reads} reads): {peaks}")
    how = "hardware-error reads between ticks" if report.hardware_polled else "feedback reads"
    every = f"{HEALTH_INTERVAL * 1e3:.0f} ms"
    lines.append(f"  health: every servo checked at least every {every} ({how})")
    if report.realtime:
        lines.append("  scheduling: real-time (SCHED_FIFO) while streaming")
    if report.watchdog_ms:
        lines.append(f"  bus watchdog: {report.watchdog_ms} ms while streaming, cleared at the end")
    for warning in report.warnings:
        lines.append(f"  warning: {warning}")
    return lines
