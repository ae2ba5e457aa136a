"""Questions on the user's terminal: wait for Enter (with a live line), ask yes or no.

Input is read from the terminal's file descriptor directly, a line at a time, so that waiting
for Enter can poll something else (a servo bus) in between; what was typed before a prompt
appeared is discarded, so that every answer answers the prompt on the screen.
"""

from __future__ import annotations

import os
import select
import shutil
import sys
import termios
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["POLL_HZ", "InputClosed", "Terminal", "is_terminal"]

#: How often :meth:`Terminal.wait_for_enter` calls its ``poll`` while waiting.
POLL_HZ = 25.0


class InputClosed(EOFError):
    """The terminal's input ended (Ctrl-D) while a prompt waited for it."""


def is_terminal(stream: TextIO | None) -> bool:
    """Whether ``stream`` is open on a terminal."""
    try:
        return stream is not None and os.isatty(stream.fileno())
    except (AttributeError, OSError, ValueError):
        return False


class Terminal:
    """Prompts on ``stdout`` answered on ``stdin``, which must be a terminal.

    Parameters
    ----------
    stdin, stdout : text streams
        The user's terminal. Live lines (``poll``) are drawn only when ``stdout`` is one too.
    """

    def __init__(self, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout) -> None:
        self._fd = stdin.fileno()
        self._out = stdout
        self._live = is_terminal(stdout)
        self._typed = b""
        self._line_open = False  # the cursor is not at the start of a line

    def say(self, text: str = "") -> None:
        """Print a line (ending a live line first)."""
        self._end_line()
        self._write(text + "\n")

    def ask(self, question: str) -> str:
        """Show ``question`` and return the line typed after it (without its line end).

        Raises
        ------
        InputClosed
            If the input ends first.
        """
        self._discard_typed()
        self._end_line()
        self._write(question + " ")
        self._line_open = True
        line = self._read_line(None)
        self._line_open = False
        return line

    def confirm(self, question: str) -> bool:
        """Ask a yes/no question; only ``y`` or ``yes`` is yes."""
        return self.ask(f"{question} [y/N]").strip().lower() in ("y", "yes")

    def wait_for_enter(
        self, prompt: str, poll: Callable[[], str] | None = None, rate_hz: float = POLL_HZ
    ) -> None:
        """Show ``prompt`` and wait for Enter, calling ``poll()`` ``rate_hz`` times a second.

        The text ``poll`` returns is drawn as a live line under the prompt (cut to the
        terminal's width) when stdout is a terminal.

        Raises
        ------
        InputClosed
            If the input ends first.
        """
        if poll is None:
            self.ask(prompt)
            return
        self._discard_typed()
        self.say(prompt)
        period = 1.0 / rate_hz
        while True:
            deadline = time.monotonic() + period
            self._draw(poll())
            if self._read_line(max(0.0, deadline - time.monotonic())) is not None:
                self._line_open = False  # the echoed Enter ended the live line
                return

    def close(self) -> None:
        """End a live line or an unanswered prompt, so later output starts on its own line."""
        self._end_line()

    def __enter__(self) -> Terminal:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _write(self, text: str) -> None:
        self._out.write(text)
        self._out.flush()

    def _draw(self, text: str) -> None:
        if not self._live:
            return
        width = shutil.get_terminal_size((80, 24)).columns
        self._write("\r" + text[: max(1, width - 1)] + "\x1b[K")
        self._line_open = True

    def _end_line(self) -> None:
        if self._line_open:
            self._write("\n")
            self._line_open = False

    def _discard_typed(self) -> None:
        self._typed = b""
        try:
            termios.tcflush(self._fd, termios.TCIFLUSH)
        except termios.error:
            pass

    def _read_line(self, timeout: float | None) -> str | None:
        """The next line typed, waiting up to ``timeout`` seconds (None: for ever)."""
        end = None if timeout is None else time.monotonic() + timeout
        while b"\n" not in self._typed:
            left = None if end is None else max(0.0, end - time.monotonic())
            readable, _, _ = select.select([self._fd], [], [], left)
            if not readable:
                return None
            data = os.read(self._fd, 4096)
            if not data:
                raise InputClosed("the terminal's input ended")
            self._typed += data
        line, _, self._typed = self._typed.partition(b"\n")
        return line.decode(errors="replace").rstrip("\r")
