"""pyserial URL handler for ``sim://``: a serial port with simulated Dynamixel servos behind it.

After ``drivers.sim.register()``, ``serial.serial_for_url("sim://?ids=1,2&model=1060")`` returns
this port; the query syntax is described in ``drivers.sim.options``. Whatever is written is
parsed as instruction packets and the servos' status packets become readable at once. The port
object's ``sim_bus`` attribute is the ``SimBus``, for injecting faults or setting its clock.
The port's ``baudrate`` (set when opening it, or later) is the rate the servos hear: a servo
answers only at its own rate (or at any, with the default ``baud=auto``, see
``drivers.sim.options``). Other line settings are accepted and ignored.
"""

from __future__ import annotations

import threading
import time
from urllib.parse import urlsplit

from serial.serialutil import PortNotOpenError, SerialBase, SerialException, to_bytes

from drivers.sim.bus import SimBus
from drivers.sim.options import build_bus, parse_sim_query


class Serial(SerialBase):
    """A ``sim://`` port (see module docstring)."""

    def __init__(self, *args, **kwargs) -> None:
        self.sim_bus: SimBus | None = None
        self._incoming = bytearray()
        self._ready = threading.Condition()
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        """Build the simulated bus from the URL and open the port."""
        if self.is_open:
            raise SerialException("sim port is already open")
        if self._port is None:
            raise SerialException("sim port: a sim:// URL must be set before opening")
        parts = urlsplit(self._port)
        if parts.scheme != "sim":
            raise ValueError(f"sim port: expected a sim:// URL, got {self._port!r}")
        self.sim_bus = build_bus(parse_sim_query(parts.query))
        self.sim_bus.baudrate = self._baudrate
        self._incoming.clear()
        self.is_open = True

    def close(self) -> None:
        """Close the port; the simulated servos are kept in ``sim_bus``."""
        with self._ready:
            self.is_open = False
            self._ready.notify_all()

    def _reconfigure_port(self) -> None:
        """Pass the baud rate on to the servos; other line settings mean nothing to them."""
        if self.sim_bus is not None:
            self.sim_bus.baudrate = self._baudrate

    def _check(self) -> SimBus:
        if not self.is_open or self.sim_bus is None:
            raise PortNotOpenError()
        if self.sim_bus.disconnected:
            raise SerialException(f"sim port {self._port}: device disconnected")
        return self.sim_bus

    @property
    def in_waiting(self) -> int:
        """Bytes of status packets waiting to be read."""
        self._check()
        return len(self._incoming)

    def read(self, size: int = 1) -> bytes:
        """Read up to ``size`` bytes, waiting at most ``timeout`` seconds (None: forever)."""
        self._check()
        deadline = None if self._timeout is None else time.monotonic() + self._timeout
        with self._ready:
            while len(self._incoming) < size and self.is_open:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    break
                self._ready.wait(left)
            self._check()
            data = bytes(self._incoming[:size])
            del self._incoming[:size]
        return data

    def write(self, data: bytes) -> int:
        """Send instruction bytes to the servos; their replies become readable at once."""
        bus = self._check()
        payload = to_bytes(data)
        with self._ready:
            replies = bus.feed(payload)
            self._check()
            self._incoming += replies
            self._ready.notify_all()
        return len(payload)

    def reset_input_buffer(self) -> None:
        """Discard status bytes not yet read."""
        self._check()
        with self._ready:
            self._incoming.clear()

    def reset_output_buffer(self) -> None:
        """Nothing is ever pending on the way out."""
        self._check()

    @property
    def out_waiting(self) -> int:
        """Always 0: writes reach the servos immediately."""
        self._check()
        return 0

    def _update_break_state(self) -> None:
        """Break conditions do not reach the simulation."""

    def _update_rts_state(self) -> None:
        """RTS is not wired to the simulation."""

    def _update_dtr_state(self) -> None:
        """DTR is not wired to the simulation."""

    @property
    def cts(self) -> bool:
        self._check()
        return True

    @property
    def dsr(self) -> bool:
        self._check()
        return True

    @property
    def ri(self) -> bool:
        self._check()
        return False

    @property
    def cd(self) -> bool:
        self._check()
        return True
