"""A simulated bus behind a pseudo-terminal, so any program can open it as ``/dev/pts/N``.

The bridge holds both ends of a pty in raw mode (no echo, no line editing); a thread reads what
the client writes to ``path``, feeds it to the bus and writes the status packets back. When the
bus is disconnected by a fault the bridge closes the pty, and the client sees the I/O errors of
a yanked USB adapter.

The servos hear the line at the speed the client set on the pty (pyserial's ``baudrate``): on
Linux the master side reports the slave's termios, and ``TCGETS2`` gives the exact rate even for
the non-standard ones (4.5 M, 2.25 M) that plain ``tcgetattr`` shows only as ``BOTHER``.
"""

from __future__ import annotations

import array
import fcntl
import os
import select
import struct
import sys
import termios
import threading
import tty
from types import TracebackType

from drivers.sim.bus import SimBus

_POLL_S = 0.05
# Linux ioctl reading struct termios2 (asm-generic; the same number pyserial uses), whose
# c_ispeed / c_ospeed follow four flag words, the line discipline byte and 19 control chars.
_TCGETS2 = 0x802C542A
_OSPEED_OFFSET = 4 * 4 + 1 + 19 + 4
_SPEEDS = {
    getattr(termios, name): int(name[1:])
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit()
}


def line_speed(fd: int) -> int | None:
    """The output speed, bit/s, set on the tty ``fd`` (either end of a pty), None if unknown."""
    if sys.platform.startswith("linux"):
        buffer = array.array("B", bytes(64))
        try:
            fcntl.ioctl(fd, _TCGETS2, buffer, True)
            return struct.unpack_from("I", buffer, _OSPEED_OFFSET)[0] or None
        except OSError:
            pass
    try:
        return _SPEEDS.get(termios.tcgetattr(fd)[5])
    except termios.error:
        return None


class PtyBridge:
    """Serve ``bus`` on a new pseudo-terminal.

    Parameters
    ----------
    bus : SimBus
        The simulated servos.

    Attributes
    ----------
    path : str
        Device path for clients (``/dev/pts/N``); set by ``start()``.
    """

    def __init__(self, bus: SimBus) -> None:
        self.bus = bus
        self.path = ""
        self._master = -1
        self._slave = -1
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> str:
        """Open the pty and start serving; return its path."""
        if self._thread is not None:
            raise RuntimeError(f"pty bridge {self.path} is already started")
        self._master, self._slave = os.openpty()
        # The bridge keeps the client end open too, so the pty survives clients reopening it.
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.path = os.ttyname(self._slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name=f"sim-pty {self.path}")
        self._thread.daemon = True
        self._thread.start()
        return self.path

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([self._master], [], [], _POLL_S)
                if not readable:
                    continue
                data = os.read(self._master, 4096)
            except OSError:
                break
            self.bus.baudrate = line_speed(self._master)
            replies = self.bus.feed(data)
            if self.bus.disconnected:
                break
            if replies:
                try:
                    os.write(self._master, replies)
                except OSError:
                    break
        self._close_fds()

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def close(self) -> None:
        """Stop serving and close the pty (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._close_fds()

    def __enter__(self) -> PtyBridge:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
