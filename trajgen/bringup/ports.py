"""``trajgen ports``: the serial ports, the Dynamixel adapters among them, and their latency."""

from __future__ import annotations

import sys
import time

from drivers.dynamixel.adapters import SerialPort, latency_fix, list_ports

__all__ = ["run_ports"]

#: How often ``--wait`` looks at the ports again (s).
POLL_S = 0.25
NO_PORTS = (
    "no serial ports found: plug in the USB adapter (U2D2, OpenRB-150) and check its cable; "
    "on Linux, `sudo dmesg | tail` shows whether the system saw it"
)


def _rows(ports: list[SerialPort]) -> list[str]:
    width = max(len(p.device) for p in ports)
    rows = []
    for port in ports:
        serial = port.serial_number or "-"
        known = f"  [{port.adapter}]" if port.adapter else ""
        rows.append(
            f"{port.device:<{width}}  {port.usb_id:<9}  {serial:<12}  {port.description}{known}"
        )
        if port.latency_ms is not None:
            fix = latency_fix(port)
            note = (
                f"every reply waits up to {port.latency_ms:g} ms; for 1 ms: {fix}"
                if fix
                else "good"
            )
            rows.append(f"{'':<{width}}  latency timer {port.latency_ms:g} ms: {note}")
    return rows


def run_ports(wait: bool = False) -> int:
    """List the ports (exit 1 if there are none), or with ``wait`` print the first that
    appears or disappears."""
    ports = list_ports()
    if not wait:
        if not ports:
            print(f"trajgen: {NO_PORTS}", file=sys.stderr)
            return 1
        print("\n".join(_rows(ports)))
        return 0
    if ports:
        print("\n".join(_rows(ports)))
    else:
        print("no serial ports now")
    print("waiting for a port to appear or disappear (plug or unplug the adapter; Ctrl-C stops)",
          file=sys.stderr, flush=True)  # fmt: skip
    before = {port.device: port for port in ports}
    while True:
        time.sleep(POLL_S)
        now = {port.device: port for port in list_ports()}
        appeared = [now[d] for d in sorted(now.keys() - before.keys())]
        gone = [before[d] for d in sorted(before.keys() - now.keys())]
        if appeared or gone:
            for verb, changed in (("appeared", appeared), ("disappeared", gone)):
                if changed:
                    print(f"{verb}:")
                    print("\n".join("  " + row for row in _rows(changed)))
            return 0
