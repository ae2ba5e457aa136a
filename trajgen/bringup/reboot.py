"""``trajgen reboot``: restart servos that shut down on a hardware error, showing the error
before and after.

A servo that detects overload, overheating, an input voltage out of range, an encoder or an
electrical fault sets Hardware Error Status and (for the causes in its Shutdown item) turns its
torque off until it is rebooted or power-cycled (ROBOTIS e-manual, XL430-W250 Shutdown). The
Reboot instruction exists in Protocol 2.0 only; Protocol 1.0 servos must be power-cycled.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from drivers.dynamixel.search import search
from drivers.errors import BusError, PortLost
from trajgen.bringup.scan import nothing_found, search_progress, where_searched
from trajgen.bringup.table import line_name
from trajgen.buses import open_bus
from trajgen.config import DEFAULT_BAUDRATE
from trajgen.errors import UsageError

__all__ = ["run_reboot"]

#: How long a rebooted servo may take to answer again (s).
BOOT_WITHIN_S = 3.0
POWER_CYCLE = "unplug its power (or the cable) for a second and plug it in again"


def run_reboot(port: str, ids: Sequence[int], baudrate: int | None, protocol: int | None) -> int:
    """Find ``ids`` (at any rate and protocol unless narrowed), reboot them, show their
    hardware-error status before and after; 0 when every one is clear afterwards."""
    baudrates = [baudrate] if baudrate else None
    protocols = [protocol] if protocol else None
    with open_bus(port, baudrate or DEFAULT_BAUDRATE, protocol or 2) as bus:
        progress = search_progress()
        report = search(bus, baudrates, protocols, ids, progress=progress)
        if progress is not None:
            sys.stderr.write("\r\x1b[K")
        found = {s.id: s for s in report.servos if s.model_number}
        missing = [i for i in ids if i not in found]
        if not found:
            print(f"trajgen: {nothing_found(port, where_searched(baudrates, protocols))}",
                  file=sys.stderr)  # fmt: skip
            return 1
        if missing:
            raise UsageError(
                f"{port}: no answer from servo id {', '.join(map(str, missing))} at "
                f"{where_searched(baudrates, protocols)}; nothing was sent"
            )
        old = [found[i] for i in ids if found[i].protocol == 1]
        if old:
            raise UsageError(
                f"servo {', '.join(str(s.id) for s in old)} speaks Protocol 1.0, which has no "
                f"Reboot instruction: to clear a hardware error, {POWER_CYCLE}; nothing was sent"
            )
        after = {}
        for servo in (found[i] for i in ids):
            bus.use_line(servo.baudrate, servo.protocol)
            bus.ping([servo.id])
            bus.reboot([servo.id])
            after[servo.id] = _after_boot(bus, servo.id)
    print(f"{port}: rebooted {len(ids)} servo{'s' if len(ids) > 1 else ''}; torque is off")
    print(f"  {'id':>3}  {'model':<16}  {'where':<28}  {'before':<24}  after")
    clear = True
    for servo in (found[i] for i in ids):
        state = after[servo.id]
        clear = clear and state == "no error"
        before = str(servo.hardware) if servo.hardware is not None else "unknown"
        where = line_name(servo.baudrate, servo.protocol)
        print(f"  {servo.id:>3}  {servo.model_name:<16}  {where:<28}  {before:<24}  {state}")
    if not clear:
        print(
            f"trajgen: a servo still reports a hardware error: remove its cause (load, heat, "
            f"supply voltage), then reboot it again or {POWER_CYCLE}",
            file=sys.stderr,
        )
    return 0 if clear else 1


def _after_boot(bus, servo_id: int) -> str:
    """The hardware-error status once the servo answers again, in words."""
    deadline = time.monotonic() + BOOT_WITHIN_S
    while True:
        try:
            return str(bus.read_errors([servo_id])[servo_id])
        except PortLost:
            raise
        except BusError as exc:
            if time.monotonic() > deadline:
                return f"no answer after the reboot ({exc})"
        time.sleep(0.05)
