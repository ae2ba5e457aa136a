"""Capturing poses while the user moves the arm: keyframes on Enter, or a demonstration at a
fixed rate.

The loops take the clock and the keys as arguments, so tests can run them on simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan
from trajgen.record.reading import PositionReader, RecordingEnded
from trajgen.record.terminal import Keys, StopFlag
from trajgen.stream.log import TickLog

__all__ = ["Captured", "RawLog", "pose_text", "record_demonstration", "record_keyframes"]

#: Seconds between redraws of the live line in keyframe mode (each is one sync read).
LIVE_PERIOD = 0.1
#: Seconds between redraws of the live line in demonstration mode.
DEMONSTRATION_LIVE_PERIOD = 0.25
KEYFRAME_HELP = "Enter keeps the pose as a waypoint, u + Enter undoes the last, q + Enter finishes"


@dataclass
class Captured:
    """What a recording captured.

    Attributes
    ----------
    times : list of float
        Seconds from the first pose, increasing.
    positions : list of ndarray, shape (J,)
        File units.
    ended : RecordingEnded or None
        Why the recording ended early, when the bus stopped answering.
    missed : int
        Demonstration ticks skipped because the process was late for them.
    """

    times: list[float] = field(default_factory=list)
    positions: list[NDArray[np.float64]] = field(default_factory=list)
    ended: RecordingEnded | None = None
    missed: int = 0

    def __len__(self) -> int:
        return len(self.times)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times, shape (K,), and positions, shape (K, J)."""
        return np.array(self.times), np.array(self.positions)


def pose_text(plan: Plan, q: NDArray[np.float64], digits: int | None = None) -> str:
    """``base 10.0, elbow -35.2 (max -30) deg``: each joint, and a limit it is past."""
    places = digits if digits is not None else (1 if plan.units == "deg" else 3)
    parts = []
    for joint, value in zip(plan.joints, q.tolist(), strict=True):
        text = f"{joint.name} {value:.{places}f}"
        low, high = joint.limits.min, joint.limits.max
        if low is not None and value < low:
            text += f" (min {low:g})"
        elif high is not None and value > high:
            text += f" (max {high:g})"
        parts.append(text)
    return ", ".join(parts) + f" {plan.units}"


def _read_now(reader: PositionReader) -> NDArray[np.float64]:
    """A pose, reading again after each failure until ``reader`` gives up."""
    while True:
        q = reader.read()
        if q is not None:
            return q


def record_keyframes(
    reader: PositionReader,
    keys: Keys,
    clock: Callable[[], float],
    plan: Plan,
    dt: float | None,
    stop: StopFlag,
) -> Captured:
    """Keep a pose at each Enter until ``q``, end of input, or ``stop``.

    A waypoint's time is the time since the first one (so each is the time since the one
    before), or ``dt`` apart. ``u`` undoes the last waypoint. Between keys the live line shows
    the pose, read every :data:`LIVE_PERIOD` seconds.
    """
    captured = Captured()
    pressed: list[float] = []
    keys.say(f"Move the arm to each pose: {KEYFRAME_HELP} (or Ctrl-C).")
    try:
        while not stop:
            key = keys.key(LIVE_PERIOD)
            if key is None:
                q = reader.read()
                if q is not None:
                    keys.live(f"  {pose_text(plan, q)}   [{len(captured)} kept]")
            elif key == "":
                at = clock()
                q = _read_now(reader)
                pressed.append(at)
                captured.positions.append(q)
                t = (len(pressed) - 1) * dt if dt is not None else at - pressed[0]
                captured.times.append(t)
                keys.say(
                    f"waypoint {len(captured) - 1} at t={t:.2f} s: "
                    f"{pose_text(plan, q, 2 if plan.units == 'deg' else 4)}"
                )
            elif key == "u":
                if not captured.times:
                    keys.say("nothing to undo")
                    continue
                pressed.pop()
                captured.times.pop()
                captured.positions.pop()
                keys.say(f"undid waypoint {len(captured)}; {len(captured)} kept")
            elif key == "q":
                break
            else:
                keys.say(f"{key[:20]!r}: {KEYFRAME_HELP}")
    except RecordingEnded as exc:
        captured.ended = exc
    return captured


class RawLog(TickLog):
    """The raw samples as CSV, in the columns of ``trajgen stream --log``, written as they come.

    ``phase`` is ``record``; ``t_plan`` is the sample's time (when its read went out, from the
    first sample), the one a fit uses; ``t_sent`` is when its reply came back; the commanded
    columns are empty (nothing is commanded while recording) and the measured ones hold the
    pose, in the file's units. Line buffered, so a crash keeps what was recorded.
    """

    def write(self, t: float, t_reply: float, q: NDArray[np.float64]) -> None:  # type: ignore[override]
        """Write one sample.

        Raises
        ------
        RecordingEnded
            If the file cannot be written (a full disk): the recording ends there.
        """
        cells = ",".join(map(repr, q.tolist()))
        try:
            self._file.write(f"record,{t!r},{t_reply!r},{self._blank},{cells}\n")
        except OSError as exc:
            raise RecordingEnded(
                f"{self.path}: the raw samples could not be written ({exc.strerror or exc})"
            ) from None

    def close(self) -> None:
        try:
            self._file.close()
        except OSError:
            pass  # the failed write has ended the recording and been reported


def record_demonstration(
    reader: PositionReader,
    keys: Keys,
    clock: Callable[[], float],
    plan: Plan,
    rate_hz: float,
    duration: float | None,
    stop: StopFlag,
    raw: RawLog | None = None,
) -> Captured:
    """Read the pose every ``1 / rate_hz`` seconds until Enter (or ``q``), ``stop`` or
    ``duration`` seconds after the first sample.

    A failed read is left out and the next tick reads again; a tick the process is too late
    for is skipped, never made up in a burst.
    """
    captured = Captured()
    period = 1.0 / rate_hz
    until = f", or after {duration:g} s" if duration is not None else ""
    keys.say(f"Recording at {rate_hz:g} Hz: move the arm; Enter (or Ctrl-C) stops{until}.")
    start = clock()
    origin: float | None = None
    shown = -math.inf
    k = 0
    try:
        while not stop:
            deadline = start + k * period
            key = keys.key(deadline - clock())
            if key in ("", "q"):
                break
            if key is not None:
                keys.say(f"{key[:20]!r}: Enter stops the recording")
                continue
            sent = clock()
            if origin is not None and duration is not None and sent - origin > duration:
                break
            q = reader.read()
            if q is not None:
                origin = sent if origin is None else origin
                captured.times.append(sent - origin)
                captured.positions.append(q)
                if raw is not None:
                    raw.write(sent - origin, clock() - origin, q)
                if sent - shown >= DEMONSTRATION_LIVE_PERIOD:
                    shown = sent
                    keys.live(f"  {sent - origin:6.1f} s  {len(captured):6d} samples  "
                              f"{pose_text(plan, q)}")  # fmt: skip
            due = math.floor((clock() - start) / period) + 1
            captured.missed += max(due - (k + 1), 0)
            k = max(k + 1, due)
    except RecordingEnded as exc:
        captured.ended = exc
    return captured
