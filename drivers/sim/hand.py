"""A scripted hand that turns free joints: positions over time for servos with torque off.

A hand is any callable ``hand(t) -> rad`` of the seconds ``t`` since it was attached; the servo
follows it only while its torque is off (with torque on the motor holds the goal, as a real
servo's would against a hand). The text form, for ``hand=`` in a ``sim://`` URL and ``--hand``
on the command line, is one of:

``ID:sine(AMPLITUDE,FREQUENCY)``
    ``start + AMPLITUDE * sin(2 pi FREQUENCY t)``: rad and Hz, around the servo's start position.
``ID:RAD``
    Holds the joint at RAD.
``FILE.csv``
    Keyframes: rows of ``t,id,rad`` (a header row ``t,id,rad`` is allowed), interpolated
    linearly per ID and held before the first and after the last keyframe. The file is read
    again whenever it changes, so a test can script a hand step by step by rewriting it (a
    single row per ID holds that pose).

Several are joined with ``;``.
"""

from __future__ import annotations

import bisect
import csv
import math
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

Hand = Callable[[float], float]

_SINE = re.compile(r"^sine\(\s*([^,()]+)\s*,\s*([^,()]+)\s*\)$")


@dataclass(frozen=True)
class HandSpec:
    """One ``hand=`` entry: a per-servo motion or a keyframe file.

    Attributes
    ----------
    servo_id : int or None
        Servo moved; None for a keyframe file (which names its servos).
    kind : str
        ``"sine"``, ``"hold"`` or ``"file"``.
    args : tuple
        (amplitude, frequency), (rad,) or (path,).
    """

    servo_id: int | None
    kind: str
    args: tuple


def _finite(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"hand {spec!r}: {what} {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"hand {spec!r}: {what} must be finite")
    return value


def parse_hand(spec: str) -> HandSpec:
    """Parse one hand entry (see module docstring); raise ValueError with one line."""
    text = spec.strip()
    if text.lower().endswith(".csv"):
        keyframes(text)  # refuse a missing or malformed file now, not on the first packet
        return HandSpec(None, "file", (text,))
    key, colon, motion = text.partition(":")
    if not colon or not key.strip().isdigit():
        raise ValueError(f"hand {spec!r} is not ID:sine(A,F), ID:RAD or FILE.csv")
    servo_id = int(key)
    sine = _SINE.match(motion.strip())
    if sine:
        amplitude = _finite(sine[1], "amplitude", spec)
        frequency = _finite(sine[2], "frequency", spec)
        return HandSpec(servo_id, "sine", (amplitude, frequency))
    return HandSpec(servo_id, "hold", (_finite(motion, "position", spec),))


def parse_hands(texts: Iterable[str]) -> list[HandSpec]:
    """Parse ``;``-separated hand entries from each text."""
    return [parse_hand(part) for text in texts for part in text.split(";") if part.strip()]


def keyframes(path: str) -> dict[int, tuple[list[float], list[float]]]:
    """Read a keyframe file into {id: (times, positions)}, times ascending.

    Raises
    ------
    ValueError
        A missing file or a bad row, in one line.
    """
    frames: dict[int, list[tuple[float, float]]] = {}
    try:
        with open(path, newline="", encoding="utf-8") as file:
            for number, row in enumerate(csv.reader(file), start=1):
                cells = [cell.strip() for cell in row]
                if not cells or not any(cells) or cells[0].startswith("#"):
                    continue
                if number == 1 and cells[0].lower() == "t":
                    continue
                try:
                    t, servo_id, rad = float(cells[0]), int(cells[1]), float(cells[2])
                except (ValueError, IndexError):
                    raise ValueError(f"hand file {path}:{number}: expected t,id,rad") from None
                if not (math.isfinite(t) and math.isfinite(rad)):
                    raise ValueError(f"hand file {path}:{number}: t and rad must be finite")
                frames.setdefault(servo_id, []).append((t, rad))
    except OSError as exc:
        raise ValueError(f"hand file {path}: {exc.strerror or exc}") from None
    result = {}
    for servo_id, rows in frames.items():
        rows.sort(key=lambda row: row[0])
        result[servo_id] = ([t for t, _ in rows], [rad for _, rad in rows])
    return result


def interpolate(times: list[float], positions: list[float], t: float) -> float:
    """Piecewise-linear value at ``t``, held outside the keyframes."""
    if t <= times[0]:
        return positions[0]
    if t >= times[-1]:
        return positions[-1]
    i = bisect.bisect_right(times, t)
    t0, t1 = times[i - 1], times[i]
    p0, p1 = positions[i - 1], positions[i]
    return p0 if t1 == t0 else p0 + (p1 - p0) * (t - t0) / (t1 - t0)


class KeyframeFile:
    """The keyframes of one file, read again when its size or modification time changes."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._stamp: tuple[int, int] | None = None
        self._frames: dict[int, tuple[list[float], list[float]]] = {}

    def frames(self) -> dict[int, tuple[list[float], list[float]]]:
        """The present keyframes (the last good read if the file is mid-rewrite)."""
        try:
            stat = os.stat(self.path)
        except OSError:
            return self._frames
        stamp = (stat.st_mtime_ns, stat.st_size)
        if stamp != self._stamp:
            try:
                self._frames = keyframes(self.path)
                self._stamp = stamp
            except ValueError:
                pass  # caught between truncate and write: keep the last complete file
        return self._frames

    def hand(self, servo_id: int) -> Hand:
        """The hand this file describes for ``servo_id`` (NaN, i.e. "let go", if none)."""

        def position(t: float) -> float:
            found = self.frames().get(servo_id)
            return math.nan if found is None else interpolate(*found, t)

        return position


def build_hands(
    specs: Iterable[HandSpec], ids: Iterable[int], start: dict[int, float]
) -> dict[int, Hand]:
    """The hand of each servo ID from parsed specs.

    A keyframe file's hand goes to every ID in ``ids``, so that a rewritten file may name
    servos the first one did not; ``start`` gives the centres of sines (rad).
    """
    hands: dict[int, Hand] = {}
    files: dict[str, KeyframeFile] = {}
    for spec in specs:
        if spec.kind == "file":
            path = spec.args[0]
            source = files.setdefault(path, KeyframeFile(path))
            for servo_id in ids:
                hands[servo_id] = source.hand(servo_id)
        elif spec.kind == "sine":
            amplitude, frequency = spec.args
            centre = start.get(spec.servo_id, 0.0)
            hands[spec.servo_id] = _sine(centre, amplitude, frequency)
        else:
            hands[spec.servo_id] = _hold(spec.args[0])
    return hands


def _sine(centre: float, amplitude: float, frequency: float) -> Hand:
    return lambda t: centre + amplitude * math.sin(2 * math.pi * frequency * t)


def _hold(rad: float) -> Hand:
    return lambda t: rad
