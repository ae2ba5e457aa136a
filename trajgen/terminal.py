"""Keys on a terminal while a motion plays: space pauses and resumes, ``-``/``+`` change speed.

The terminal is put in cbreak mode (keys arrive one by one, unechoed; Ctrl-C still signals)
and restored on every way out of the block.
"""

from __future__ import annotations

import os
import select
import sys
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["SPEED_STEP", "KeyControl", "keys"]

#: Speed change per ``-`` or ``+``.
SPEED_STEP = 0.1


@contextmanager
def keys(stream=None) -> Iterator[KeyReader | None]:
    """A :class:`KeyReader` on ``stream`` (stdin) when it is a terminal, else None."""
    stream = sys.stdin if stream is None else stream
    try:
        fd = stream.fileno()
        interactive = os.isatty(fd)
    except (AttributeError, OSError, ValueError):
        interactive = False
    if not interactive:
        yield None
        return
    import termios
    import tty

    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield KeyReader(fd)
    finally:
        termios.tcsetattr(fd, termios.TCSAFLUSH, saved)


class KeyReader:
    """Single keys from a terminal in cbreak mode."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def read(self, timeout: float) -> str | None:
        """The next key, or None if none came within ``timeout`` seconds."""
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return None
        data = os.read(self.fd, 1)
        return data.decode("ascii", "replace") if data else None


class KeyControl:
    """What the keys do to a motion: space toggles pause, ``-``/``+`` step the speed.

    Parameters
    ----------
    motion : trajgen.arm.Motion
    speed : float
        The speed it started at.
    """

    def __init__(self, motion, speed: float) -> None:
        self.motion, self.speed, self.paused = motion, speed, False

    def press(self, key: str) -> None:
        """Apply one key; others are ignored."""
        if key == " ":
            self.paused = not self.paused
            (self.motion.pause if self.paused else self.motion.resume)()
        elif key in "-_+=" and key:
            step = -SPEED_STEP if key in "-_" else SPEED_STEP
            speed = min(1.0, max(0.1, round(self.speed + step, 1)))
            if speed != self.speed:
                self.speed = speed
                self.motion.set_speed(speed)
