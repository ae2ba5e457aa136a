"""Find the servos on a port at one baud rate and protocol (see ``search`` for any rate)."""

from __future__ import annotations

from collections.abc import Iterable

from drivers.dynamixel.backend import DynamixelBus
from drivers.dynamixel.search import Found, search

__all__ = ["ScanResult", "scan"]

#: One servo found (the search's record: rate, protocol, id, model, position, errors).
ScanResult = Found


def scan(
    port: str,
    baudrate: int = 1_000_000,
    protocol: int = 2,
    ids: Iterable[int] | None = None,
) -> list[Found]:
    """Open ``port`` and list the servos at ``baudrate`` and ``protocol``, with positions.

    With ``ids`` each of them is pinged alone (retried on a lost or corrupt reply, see
    :meth:`DynamixelBus.ping`), once anything answers a broadcast ping; without, the broadcast
    ping's answers are taken, and only where they are garbled is every id pinged. A servo that
    answers badly is listed with its error instead of ending the scan: finding the faulty one
    is what a scan is for.

    Raises
    ------
    drivers.errors.PortOpenError
        If the port cannot be opened.
    drivers.errors.PortLost
        If the port goes away during the scan.
    """
    with DynamixelBus(port, baudrate, protocol) as bus:
        return search(bus, [baudrate], [protocol], ids).servos
