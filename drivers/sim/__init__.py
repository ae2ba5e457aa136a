"""Simulated Dynamixel servo bus: virtual servos that answer real protocol bytes.

Two ways in: the ``sim://`` pyserial URL handler (call ``register()`` first, then
``serial.serial_for_url("sim://?ids=1,2,3")``), and a pty bridge that exposes a bus as a
``/dev/pts/N`` serial device (``PtyBridge``, or ``python -m drivers.sim``). Servos hear only
their own baud rate and protocol, may share an ID (new servos), and can be turned by a scripted
hand while their torque is off (``SimBus.set_hand``); see ``drivers.sim.options`` for the
settings.
"""

from __future__ import annotations

import serial

from drivers.sim.bus import SimBus
from drivers.sim.faults import Fault, parse_fault, parse_faults
from drivers.sim.hand import HandSpec, parse_hand
from drivers.sim.options import (
    ServoSpec,
    SimOptions,
    build_bus,
    parse_servo_ids,
    parse_sim_query,
    sim_options,
)
from drivers.sim.pty_bridge import PtyBridge
from drivers.sim.serve import serve
from drivers.sim.servo import SimServo

__all__ = [
    "Fault",
    "HandSpec",
    "PtyBridge",
    "ServoSpec",
    "SimBus",
    "SimOptions",
    "SimServo",
    "build_bus",
    "parse_fault",
    "parse_faults",
    "parse_hand",
    "parse_servo_ids",
    "parse_sim_query",
    "register",
    "serve",
    "sim_options",
]


def register() -> None:
    """Make ``sim://`` URLs known to ``serial.serial_for_url`` (safe to call repeatedly)."""
    if "drivers.sim" not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append("drivers.sim")
