"""Which simulated servos are on the cable now: a file a test rewrites to plug and unplug them.

``plugged=FILE`` (``--plugged FILE``) names the servos connected now by their place in ``ids``,
1 for the first given: ``2``, ``1,3`` or ``1-6``; an empty file, none. The file is read again
whenever it changes, as a hand's keyframe file is, so that a test can play "connect only the
elbow's servo" while a program runs against the bus. A servo that is not plugged in hears
nothing and answers nothing; plugging it in powers it up, as a reboot does (torque off, RAM
items back to their defaults; the EEPROM, its id and baud rate among them, kept).
"""

from __future__ import annotations

import os
import re

from drivers.ids import parse_ids

__all__ = ["PluggedFile", "parse_plugged"]


def parse_plugged(text: str, count: int) -> frozenset[int]:
    """The servo numbers (1-based places in ``ids``) a plugged file's text names.

    Raises
    ------
    ValueError
        A part that is no number or range, or a number outside 1..``count``.
    """
    parts = [part for part in re.split(r"[,\s]+", text) if part]
    if not parts:
        return frozenset()
    try:
        numbers = parse_ids(",".join(parts))
    except ValueError as exc:
        raise ValueError(f"plugged: {str(exc).removeprefix('ids: ')}") from None
    for number in numbers:
        if not 1 <= number <= count:
            raise ValueError(f"plugged: servo {number} is not one of the {count} in ids")
    return frozenset(numbers)


class PluggedFile:
    """The servos a plugged file names, read again when its size or modification time changes.

    Parameters
    ----------
    path : str
        The file.
    count : int
        How many servos the bus has.

    Raises
    ------
    ValueError
        If the file cannot be read or names a servo the bus does not have (at start only:
        later, a file caught mid-rewrite keeps the last good contents).
    """

    def __init__(self, path: str, count: int) -> None:
        self.path = path
        self.count = count
        self._stamp: tuple[int, int] | None = None
        self._numbers = self._read()

    def _read(self) -> frozenset[int]:
        try:
            with open(self.path, encoding="utf-8") as file:
                stat = os.fstat(file.fileno())
                text = file.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"plugged file {self.path}: {getattr(exc, 'strerror', exc)}") from None
        numbers = parse_plugged(text, self.count)
        self._stamp = (stat.st_mtime_ns, stat.st_size)
        return numbers

    def numbers(self) -> frozenset[int]:
        """The servo numbers plugged in now (1-based)."""
        try:
            stat = os.stat(self.path)
        except OSError:
            return self._numbers
        if (stat.st_mtime_ns, stat.st_size) != self._stamp:
            try:
                self._numbers = self._read()
            except ValueError:
                pass  # caught between truncate and write: keep the last complete file
        return self._numbers
