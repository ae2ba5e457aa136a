"""Errors of the servo buses: one hierarchy rooted in OSError, one line per message.

``BusError`` covers everything the bus itself can fail at; bad values from the caller are
``ValueError`` (:class:`GoalOutOfRange`; an unsupported baud rate, see
``drivers.dynamixel.baud``).
"""

from __future__ import annotations

import errno
import sys

from dynamixel_sdk import (
    COMM_NOT_AVAILABLE,
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_FAIL,
    COMM_RX_TIMEOUT,
    COMM_RX_WAITING,
    COMM_TX_ERROR,
    COMM_TX_FAIL,
)

from drivers.bus import HardwareErrors

__all__ = [
    "BusError",
    "CommunicationError",
    "GoalOutOfRange",
    "PortLost",
    "PortOpenError",
    "ServoError",
    "communication_error",
    "port_open_error",
    "servo_error",
]


class BusError(OSError):
    """Anything a servo bus fails at."""


class PortOpenError(BusError):
    """The serial port could not be opened (missing, not permitted, or in use)."""


class CommunicationError(BusError):
    """No valid reply, or the request could not be sent.

    Attributes
    ----------
    servo_id : int | None
        The servo addressed, or None for a broadcast.
    operation : str
        What was attempted, e.g. ``"read Present Position"``.
    result : int
        dynamixel-sdk's ``COMM_*`` result code.
    """

    def __init__(self, message: str, servo_id: int | None, operation: str, result: int):
        super().__init__(message)
        self.servo_id = servo_id
        self.operation = operation
        self.result = result

    def __str__(self) -> str:
        return str(self.args[0])


class PortLost(CommunicationError):
    """The open port went away: its USB adapter was unplugged, or the process behind its pty ended.

    Every port access (read, write, flush, baud rate change) that fails on the system's side
    raises it; once a port is lost, every later request on it raises it again at once, without
    waiting for a reply. Closing a lost port is quiet.

    Parameters
    ----------
    port : str
        The device path or URL, as opened.
    reason : str
        The system's words for the failure, e.g. ``"Input/output error"``.
    operation : str
        The port access that failed: ``"read"``, ``"write"``, ``"flush"`` or ``"set baud rate"``.
    result : int
        dynamixel-sdk's ``COMM_*`` code for it (``COMM_TX_FAIL`` or ``COMM_RX_FAIL``).

    Attributes
    ----------
    port, reason
        As given; ``servo_id`` is None, ``operation`` and ``result`` as given.
    """

    def __init__(self, port: str, reason: str, operation: str, result: int = COMM_RX_FAIL):
        super().__init__(
            f"{port}: port lost ({reason}): the adapter was unplugged or the bus process ended",
            None,
            operation,
            result,
        )
        self.port = port
        self.reason = reason


class ServoError(BusError):
    """The servo answered, and its status packet reports an error.

    Attributes
    ----------
    servo_id : int
    operation : str
    error : int
        The status packet's error byte.
    hardware : HardwareErrors | None
        Decoded hardware faults, when the servo reported any.
    """

    def __init__(
        self,
        message: str,
        servo_id: int,
        operation: str,
        error: int,
        hardware: HardwareErrors | None = None,
    ):
        super().__init__(message)
        self.servo_id = servo_id
        self.operation = operation
        self.error = error
        self.hardware = hardware

    def __str__(self) -> str:
        return str(self.args[0])


class GoalOutOfRange(ValueError):
    """A goal position outside what the servo (or its position limits) allows; nothing was sent."""


# dynamixel-sdk result codes (robotis_def.py) in words.
_COMM_WORDS = {
    COMM_PORT_BUSY: "port busy (another transfer in progress)",
    COMM_TX_FAIL: "could not send the instruction packet (tx fail)",
    COMM_RX_FAIL: "no status packet received (rx fail)",
    COMM_TX_ERROR: "instruction packet too long or malformed (tx error)",
    COMM_RX_WAITING: "status packet incomplete (still receiving)",
    COMM_RX_TIMEOUT: "no reply (timeout)",
    COMM_RX_CORRUPT: "corrupt reply (bad header, length or checksum)",
    COMM_NOT_AVAILABLE: "not available in this protocol",
}

# Protocol 2.0 status packet error numbers, bits 0-6 (ROBOTIS e-manual, Protocol 2.0, Status
# Packet, Error).
_PROTOCOL2_ERRORS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}
PROTOCOL2_ALERT = 0x80


def _who(servo_id: int | None) -> str:
    return "broadcast" if servo_id is None else f"servo {servo_id}"


def communication_error(result: int, servo_id: int | None, operation: str) -> CommunicationError:
    """Build the error for a failed dynamixel-sdk ``COMM_*`` result."""
    words = _COMM_WORDS.get(result, f"communication result {result}")
    return CommunicationError(
        f"{_who(servo_id)}: {operation}: {words}", servo_id, operation, result
    )


def servo_error(
    error: int,
    protocol: int,
    servo_id: int,
    operation: str,
    hardware: HardwareErrors | None = None,
) -> ServoError:
    """Build the error for a status packet whose error byte is not zero.

    For Protocol 2.0 the alert bit means "read Hardware Error Status"; pass what was read as
    ``hardware``. For Protocol 1.0 the error byte itself holds the fault bits.
    """
    if protocol == 1:
        hardware = HardwareErrors.decode(error, 1)
        words = f"servo reports {hardware}"
    else:
        parts = []
        number = error & ~PROTOCOL2_ALERT
        if number:
            parts.append(_PROTOCOL2_ERRORS.get(number, f"error number {number}"))
        if error & PROTOCOL2_ALERT:
            detail = str(hardware) if hardware else "see Hardware Error Status"
            parts.append(f"hardware alert: {detail}")
        words = "; ".join(parts)
    message = f"servo {servo_id}: {operation}: {words} (status error 0x{error:02X})"
    return ServoError(message, servo_id, operation, error, hardware)


def port_open_error(port: str, exc: BaseException) -> PortOpenError:
    """Explain why a port did not open, with the fix where there is a usual one."""
    code = getattr(exc, "errno", None)
    if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
        reason = "no such device (is the USB adapter plugged in?)"
    elif code in (errno.EACCES, errno.EPERM):
        reason = "permission denied"
        if sys.platform.startswith("linux"):
            reason += (
                " (add yourself to the dialout group: sudo usermod -aG dialout $USER,"
                " then log in again)"
            )
    elif code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK):
        reason = "port busy (another program has it open)"
    else:
        reason = " ".join(str(exc).split()) or type(exc).__name__
    error = PortOpenError(f"open {port}: {reason}")
    error.errno = code
    return error
