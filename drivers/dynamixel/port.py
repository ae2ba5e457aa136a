"""dynamixel-sdk's PortHandler, opened through pyserial's URL factory.

``serial_for_url`` makes ``sim://...`` (the simulated bus), ``loop://`` and ``/dev/ttyUSB0`` the
same code path; the port is opened exclusively so a second program cannot interleave packets.
"""

from __future__ import annotations

import os
import re

import serial
from dynamixel_sdk import COMM_RX_FAIL, COMM_TX_FAIL, PortHandler

from drivers.dynamixel.baud import check_baudrate
from drivers.errors import PortLost, port_open_error

try:
    import termios as _termios
except ImportError:  # pragma: no cover - Windows has no termios
    _termios = None

try:  # the simulated bus registers the sim:// scheme; drivers work without it
    from drivers import sim as _sim
except ImportError:  # pragma: no cover - only before the simulator exists
    _sim = None

__all__ = [
    "DEFAULT_LATENCY_MS",
    "PORT_ERRORS",
    "REPLY_SLACK_MS",
    "USB_SERIAL_SYSFS",
    "UrlPortHandler",
    "latency_timer_ms",
    "latency_timer_path",
    "lost_reason",
    "open_serial",
]

#: Where the Linux usb-serial driver shows its devices (and FTDI latency timers).
USB_SERIAL_SYSFS = "/sys/bus/usb-serial/devices"
# FTDI adapters (U2D2, USB2Dynamixel) hold received bytes up to their latency timer, 16 ms by
# default on Linux; a reply can arrive that late.
DEFAULT_LATENCY_MS = 16.0
# What pyserial raises when a port goes away: SerialException is an OSError; termios.error,
# from flushing or configuring a tty whose other side closed, is not.
PORT_ERRORS: tuple[type[BaseException], ...] = (
    (OSError,) if _termios is None else (OSError, _termios.error)
)
# Reply timeouts allow this much (ms) beyond transfer time and adapter latency, for the host
# and, on a pty, the process behind it to be scheduled; setup retries wait longer (see slack_ms).
REPLY_SLACK_MS = 2.0
# Each read blocks at most this long (seconds), so waiting for a reply does not spin the CPU.
READ_SLICE_S = 0.001


def latency_timer_path(port: str, sysfs: str = USB_SERIAL_SYSFS) -> str | None:
    """The sysfs file of the FTDI latency timer behind ``port``, or None if it has none.

    ``echo 1 >`` that file speeds up every read (Linux usb-serial driver); ``sysfs`` is where
    the usb-serial devices' directories are.
    """
    if "://" in port:
        return None
    name = os.path.basename(os.path.realpath(port))
    if re.fullmatch(r"ttyUSB\d+", name):
        return f"{sysfs}/{name}/latency_timer"
    return None


def latency_timer_ms(port: str) -> float:
    """The USB adapter's receive latency for ``port`` in ms (0 for URLs and ptys)."""
    if "://" in port:
        return 0.0
    name = os.path.basename(os.path.realpath(port))
    path = latency_timer_path(port)
    if path is not None:
        try:
            with open(path) as f:
                return float(f.read().strip())
        except (OSError, ValueError):
            return DEFAULT_LATENCY_MS
    if re.fullmatch(r"ttyACM\d+", name):
        return 1.0  # USB CDC devices (OpenRB, OpenCR) send every USB frame (1 ms)
    return 0.0


def open_serial(port: str, baudrate: int) -> serial.SerialBase:
    """Open a port or URL exclusively at ``baudrate``, 8N1.

    Raises
    ------
    drivers.errors.PortOpenError
        Missing device, permission denied, port busy, or an unknown URL scheme.
    """
    if _sim is not None:
        _sim.register()
    try:
        return serial.serial_for_url(
            port, baudrate=baudrate, bytesize=serial.EIGHTBITS, timeout=READ_SLICE_S, exclusive=True
        )
    except (OSError, ValueError) as exc:
        raise port_open_error(port, exc) from exc


class UrlPortHandler(PortHandler):
    """A PortHandler that opens with ``serial_for_url`` and times replies by the real latency.

    Every access to the opened port (read, write, flush, baud rate change) turns the errors of
    a port that went away (``OSError``, ``serial.SerialException``, ``termios.error``) into
    :class:`drivers.errors.PortLost`; after the first, every access raises it again without
    touching the port. ``closePort`` never raises.

    Parameters
    ----------
    port : str
        Device path or pyserial URL.
    latency_ms : float
        Adapter receive latency; reply timeouts are transfer time + 2 x latency + ``slack_ms``.

    Attributes
    ----------
    slack_ms : float
        Allowance in reply timeouts for scheduling, ``REPLY_SLACK_MS`` unless a retry raised it.
    lost : drivers.errors.PortLost or None
        The first loss, once the port has gone away.
    packets_sent, bytes_read : int
        Packets written (each write is one instruction packet) and bytes read since opening.
    """

    def __init__(self, port: str, latency_ms: float):
        super().__init__(port)
        self.latency_ms = latency_ms
        self.slack_ms = REPLY_SLACK_MS
        self.lost: PortLost | None = None
        self.packets_sent = 0
        self.bytes_read = 0

    def getCFlagBaud(self, baudrate: int) -> int:  # noqa: N802 - SDK method name
        # The SDK's list lacks Dynamixel rates (4.5 M, 2.25 M, 400 000, ...); pyserial sets any.
        try:
            return check_baudrate(baudrate)
        except ValueError:
            return -1

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - SDK method name
        if self.is_open:
            # Change the line speed in place: reopening would let another program take the port.
            self._check("set baud rate")
            try:
                self.ser.baudrate = self.baudrate
                self.ser.reset_input_buffer()
            except PORT_ERRORS as exc:
                raise self._lose("set baud rate", exc) from exc
        else:
            self.ser = open_serial(self.port_name, self.baudrate)
            self.is_open = True
            self.lost = None
            self.clearPort()
        self.tx_time_per_byte = 10_000.0 / self.baudrate  # ms per byte, 10 bits per byte
        return True

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 - SDK method name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (
            self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + self.slack_ms
        )

    def readPort(self, length: int) -> bytes:  # noqa: N802 - SDK method name
        self._check("read")
        try:
            data = self.ser.read(length)
        except PORT_ERRORS as exc:
            raise self._lose("read", exc) from exc
        self.bytes_read += len(data)
        return data

    def writePort(self, packet) -> int:  # noqa: N802 - SDK method name
        self._check("write")
        self.packets_sent += 1
        try:
            return self.ser.write(packet)
        except PORT_ERRORS as exc:
            raise self._lose("write", exc) from exc

    def clearPort(self) -> None:  # noqa: N802 - SDK method name
        self._check("flush")
        try:
            self.ser.reset_input_buffer()
        except PORT_ERRORS as exc:
            raise self._lose("flush", exc) from exc

    def getBytesAvailable(self) -> int:  # noqa: N802 - SDK method name
        self._check("read")
        try:
            return self.ser.in_waiting
        except PORT_ERRORS as exc:
            raise self._lose("read", exc) from exc

    def _check(self, operation: str) -> None:
        if self.lost is not None:
            raise self._error(operation, self.lost.reason)

    def _lose(self, operation: str, exc: BaseException) -> PortLost:
        self.lost = self._error(operation, lost_reason(exc))
        return self.lost

    def _error(self, operation: str, reason: str) -> PortLost:
        self.is_using = False  # the SDK would otherwise report every later request as busy
        result = COMM_RX_FAIL if operation == "read" else COMM_TX_FAIL
        return PortLost(self.port_name, reason, operation, result)

    def closePort(self) -> None:  # noqa: N802 - SDK method name
        if self.ser is not None:
            try:
                self.ser.close()
            except PORT_ERRORS:
                pass  # already gone; closing is best effort
        self.is_open = False


def lost_reason(exc: BaseException) -> str:
    """The system's words for why a port access failed (``"Input/output error"``).

    pyserial wraps the ``OSError`` it got in a ``SerialException`` whose text repeats the
    call; the wrapped error's ``strerror`` is the part a user can act on.
    """
    for error in (exc, exc.__cause__, exc.__context__):
        if isinstance(error, OSError) and error.strerror:
            return error.strerror
        if _termios is not None and isinstance(error, _termios.error):
            if len(error.args) == 2 and isinstance(error.args[1], str):
                return error.args[1]
    text = " ".join(str(exc).split())
    if "returned no data" in text:
        # pyserial's words when select() says readable and read() gets end of file: hangup
        return "device hung up"
    return text.rpartition(": ")[2] or type(exc).__name__
