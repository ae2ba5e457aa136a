"""The user's side of a recording: lines typed on stdin, a live line and messages on stdout.

stdin stays in the terminal's normal (line) mode: a key counts when Enter is pressed, and
Ctrl-C stays a signal.
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol, TextIO

__all__ = ["Keys", "StopFlag", "Terminal", "stop_on_signals"]

_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class Keys(Protocol):
    """What a recording needs of its user: typed lines, waits, and somewhere to write."""

    def key(self, timeout: float) -> str | None:
        """The next line typed (stripped, lower case; ``q`` at end of input), or None when
        ``timeout`` seconds pass without one."""
        ...

    def live(self, text: str) -> None:
        """Show ``text`` on the live line, replacing what it showed."""
        ...

    def say(self, text: str) -> None:
        """Print ``text`` as a line of its own."""
        ...

    def end_live(self) -> None:
        """Clear the live line, so that what is printed next starts on a clean line."""
        ...


class Terminal:
    """:class:`Keys` on a file descriptor (stdin) and a text stream (stdout).

    Parameters
    ----------
    fd : int or None
        Where keys come from; None reads nothing (waits only pass time).
    out : text stream
        Where messages go.
    live : bool
        Whether to draw the live line (only on a terminal: it redraws with a carriage return).
    """

    def __init__(self, fd: int | None, out: TextIO | None, live: bool) -> None:
        self.fd, self.out, self.show_live = fd, out, live
        self._pending = b""
        self._live_shown = False

    def key(self, timeout: float) -> str | None:
        while b"\n" not in self._pending:
            if self.fd is None:
                time.sleep(max(timeout, 0.0))
                return None
            ready, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
            if not ready:
                return None
            try:
                data = os.read(self.fd, 1024)
            except OSError:  # the terminal hung up
                data = b""
            if not data:  # end of input (Ctrl-D): no more keys will come
                self.fd = None
                self._pending = b""
                return "q"
            self._pending += data
            timeout = 0.0
        line, _, self._pending = self._pending.partition(b"\n")
        return line.decode("utf-8", "replace").strip().lower()

    def live(self, text: str) -> None:
        if self.show_live:
            self._write(f"\r{text}\x1b[K")
            self._live_shown = True

    def say(self, text: str) -> None:
        self.end_live()
        self._write(text + "\n")

    def end_live(self) -> None:
        if self._live_shown:
            self._write("\r\x1b[K")
            self._live_shown = False

    def _write(self, text: str) -> None:
        # A terminal that has gone away must not end the recording before torque is back on.
        if self.out is None:
            return
        try:
            self.out.write(text)
            self.out.flush()
        except (OSError, ValueError):
            self.out = None


class StopFlag:
    """Set by SIGINT, SIGTERM or SIGHUP; the recording loops look at it between reads."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    def set(self, signum: int = signal.SIGINT) -> None:
        self.signum = self.signum or signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""


@contextmanager
def stop_on_signals(stop: StopFlag) -> Iterator[StopFlag]:
    """While the block runs, SIGINT, SIGTERM and SIGHUP (the terminal closed) set ``stop``
    instead of ending the process, so that no signal can cut between a servo's goal and its
    torque, and the recording ends as by ``q``; the handlers before are restored."""
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {
        s: signal.signal(s, lambda signum, _frame: stop.set(signum))
        for s in _SIGNALS
        if signal.getsignal(s) is not signal.SIG_IGN  # as a background job's SIGINT is
    }
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
