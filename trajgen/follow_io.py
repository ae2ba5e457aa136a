"""``trajgen follow``: targets as JSON lines on stdin, followed live; bad lines are skipped.

Each line is ``{"q": [..]}`` (every joint, in order) or ``{"q": {"elbow": 30}}`` (the joints
named; the others keep the previous target), optionally with ``"t"``: the target's time in
seconds on the producer's own clock (the first such time is taken as its arrival, so the
producer's spacing is kept, free of the pipe's jitter). Without ``"t"``, a target is for the
moment it is read.
"""

from __future__ import annotations

import json
import math
import os
import select
from collections.abc import Iterator
from typing import TextIO

from trajgen.stream.session import StreamReport

__all__ = ["follow_lines", "parse_target", "summary"]

#: Longest line read (bytes): a target for a few hundred joints fits many times over.
MAX_LINE = 65536


def parse_target(line: str) -> tuple[object, float | None]:
    """``(q, t)`` of one line.

    Raises
    ------
    ValueError
        Not JSON, not an object with ``"q"``, or a ``"t"`` that is not a finite number.
    """
    try:
        item = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON ({exc.msg})") from None
    if not isinstance(item, dict) or "q" not in item:
        raise ValueError('expected an object with "q", e.g. {"q": [0, 30]}')
    q = item["q"]
    if isinstance(q, dict):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q.values()):
            raise ValueError('"q" must map joint names to numbers')
    elif isinstance(q, list):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q):
            raise ValueError('"q" must be a list of numbers')
    else:
        raise ValueError('"q" must be a list of numbers or an object of joint: number')
    t = item.get("t")
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float))
                          or not math.isfinite(t)):  # fmt: skip
        raise ValueError('"t" must be a number of seconds')
    return q, t


def _lines(stream, follower) -> Iterator[str]:
    """Lines of ``stream`` as they come, giving up when the follower has ended."""
    fd = stream.fileno()
    buffer = b""
    while not follower.done:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if not ready:
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        buffer += chunk
        *lines, buffer = buffer.split(b"\n")
        for line in lines:
            yield line.decode("utf-8", "replace")
        if len(buffer) > MAX_LINE:
            yield buffer[:200].decode("utf-8", "replace")  # reported as a bad line
            buffer = b""
    if buffer.strip():
        yield buffer.decode("utf-8", "replace")


def follow_lines(arm, stream, lag: float, errors: TextIO) -> StreamReport:
    """Follow the targets of ``stream`` until its end; one line on ``errors`` per bad line.

    Raises
    ------
    trajgen.stream.MotionFault, trajgen.stream.Stopped
        As :meth:`trajgen.follow.Follower.wait`.
    """
    with arm.follow(lag=lag) as follower:
        offset = None
        for number, line in enumerate(_lines(stream, follower), 1):
            if not line.strip():
                continue
            try:
                q, t = parse_target(line)
                if t is not None:
                    if offset is None:
                        offset = follower.now() - t
                    t = t + offset
                follower.push(q, t)
            except ValueError as exc:
                print(f"trajgen: follow: line {number}: {exc}; skipped", file=errors, flush=True)
    return follower.report


def summary(report: StreamReport, units: str) -> list[str]:
    """The lines ``trajgen follow`` prints at the end."""
    stats = report.follow
    lines = [
        f"trajgen: followed {stats.targets} targets on {report.port}: {report.ticks} ticks in "
        f"{report.elapsed:.3f} s at {report.rate_hz:g} Hz",
        f"  lag: {stats.lag:g} s asked, {stats.lag + stats.delay:.3f} s at the end; targets "
        f"every {stats.interval * 1e3:.1f} ms (median); latency to first use p50 "
        f"{stats.latency(50) * 1e3:.1f} ms, p99 {stats.latency(99) * 1e3:.1f} ms",
        f"  dropped {stats.dropped} (out of order or late), clamped {stats.clamped}, retimed "
        f"{stats.retimed}, starved {stats.starved}",
    ]
    if stats.last_clamp:
        lines.append(f"  last clamp: {stats.last_clamp}")
    if stats.last_retime:
        lines.append(f"  last retime: {stats.last_retime}")
    late = report.lateness
    if late is not None and late.ticks:
        lines.append(
            f"  lateness: p50 {late.percentile(50) * 1e3:.3f} ms, p99 "
            f"{late.percentile(99) * 1e3:.3f} ms, max {late.max * 1e3:.3f} ms; late ticks "
            f"{late.late}, missed ticks {late.missed}"
        )
    for warning in report.warnings:
        lines.append(f"  warning: {warning}")
    return lines
