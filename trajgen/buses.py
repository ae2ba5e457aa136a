"""Opening a servo bus for a command: the one way the command line does it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from drivers.dynamixel import DynamixelBus
from drivers.errors import PortOpenError
from drivers.units import Calibration
from trajgen.errors import UsageError

if TYPE_CHECKING:
    from trajgen.stream.clock import Clock

__all__ = ["open_bus"]


def open_bus(
    port: str | None,
    baudrate: int,
    protocol: int = 2,
    calibration: Mapping[int, Calibration] | None = None,
    *,
    clock: Clock | None = None,
) -> DynamixelBus:
    """Open ``port`` as a Dynamixel bus; a simulated bus (``sim://``) follows ``clock``.

    Raises
    ------
    UsageError
        No port, a port that cannot be opened (missing, busy, not permitted), or a rate or
        protocol the bus does not take: one line, nothing sent.
    """
    if not port:
        raise UsageError("--port is empty; give a serial device (/dev/ttyUSB0) or a sim:// URL")
    try:
        bus = DynamixelBus(port, baudrate, protocol, calibration)
    except (PortOpenError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    sim_bus = getattr(bus.serial, "sim_bus", None)
    if sim_bus is not None and clock is not None:
        sim_bus.clock = clock.now
    return bus
