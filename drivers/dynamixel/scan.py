"""Find the servos on a port: the data behind ``trajgen scan``."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from drivers.dynamixel.backend import ALL_IDS, DynamixelBus
from drivers.errors import BusError, CommunicationError, PortLost

__all__ = ["ScanResult", "scan"]


@dataclass(frozen=True)
class ScanResult:
    """One servo found on the bus.

    Attributes
    ----------
    id, model_number, model_name, firmware
        As the servo reports them (see :class:`drivers.bus.ServoInfo`); 0 and "?" when it
        answered but its reply could not be used.
    position : float or None
        Present position in servo radians (no calibration); None if it could not be read.
    error : str or None
        What went wrong with this servo (a corrupt reply, a hardware alert), or None.
    """

    id: int
    model_number: int
    model_name: str
    firmware: int
    position: float | None
    error: str | None = None


def scan(
    port: str,
    baudrate: int = 1_000_000,
    protocol: int = 2,
    ids: Iterable[int] | None = None,
) -> list[ScanResult]:
    """Open ``port``, ping ``ids`` (default 0-252) and read each found servo's position.

    Pings and position reads are retried on a lost or corrupt reply (see
    :meth:`DynamixelBus.ping`).

    A servo that answers badly is listed with its error instead of ending the scan: finding
    the faulty one is what a scan is for.

    Each absent id costs the bus's ``retries + 1`` reply timeouts (see
    :meth:`DynamixelBus.ping`): all 253 ids of an empty bus take about 3.6 s on a pty at 1 Mbaud,
    28 s behind an FTDI adapter at its default 16 ms latency, 5 s at 1 ms.

    Raises
    ------
    drivers.errors.PortOpenError
        If the port cannot be opened.
    drivers.errors.PortLost
        If the port goes away during the scan.
    """
    found = []
    with DynamixelBus(port, baudrate, protocol) as bus:
        for servo_id in ALL_IDS if ids is None else ids:
            try:
                info = bus.ping([servo_id]).get(servo_id)
            except PortLost:
                raise  # every later id would fail the same way
            except BusError as exc:
                found.append(ScanResult(servo_id, 0, "?", 0, None, str(exc)))
                continue
            if info is None:
                continue
            position, error = None, None
            if not info.model_name.startswith("unknown"):
                position, error = _position(bus, servo_id)
            found.append(
                ScanResult(
                    info.id, info.model_number, info.model_name, info.firmware, position, error
                )  # fmt: skip
            )
    return found


def _position(bus: DynamixelBus, servo_id: int) -> tuple[float | None, str | None]:
    """Present position, or None and why; retried as a setup request is (a scan is no loop)."""
    for _ in range(bus.retries + 1):
        try:
            return bus.read_positions([servo_id])[servo_id], None
        except PortLost:
            raise
        except CommunicationError as exc:
            error = str(exc)  # no reply or a corrupt one: ask again
        except BusError as exc:
            return None, str(exc)
    return None, error
