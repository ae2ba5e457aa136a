"""Faults the simulated bus can be told to produce, and their one-line text syntax.

A fault is written ``KIND[:ID][=VALUE][/N][@M]``; several are joined with ``;`` (or given as
repeated ``fault=`` URL parameters / ``--fault`` options):

``silence[:ID]``
    The servo (every servo without ID) stops answering and stops executing instructions, as
    if its cable were cut.
``crc[:ID]``
    Its status packets carry a wrong CRC (2.0) or checksum (1.0).
``drop[:ID][=COUNT]``
    COUNT bytes (default 1) go missing from the middle of each of its status packets.
``hwerror:ID=CAUSE``
    A hardware error: CAUSE is ``voltage``, ``overheat``, ``encoder``, ``shock`` or
    ``overload``. Protocol 2.0 sets Hardware Error Status and the alert bit; Protocol 1.0 sets the
    error bit in every status packet. A cause listed in Shutdown turns torque off.
``disconnect``
    The port goes away like a yanked USB adapter: reads and writes raise
    ``serial.SerialException`` (an ``OSError``).

``@M`` delays the fault until M instruction packets have arrived on the bus (counting every
packet, broadcast or not): ``silence:2@40`` answers 40 packets normally and is silent from the
41st on. Without ``@M`` the fault is there from the start.

``/N`` makes ``silence``, ``crc`` and ``drop`` intermittent: the fault strikes one packet in N
that reaches the servo (those addressed to its ID and every broadcast; every packet on the bus
for a fault without ID), the N-th, 2N-th, ... counted from when the fault begins, and leaves
the others alone. ``silence:2/10`` ignores every 10th packet to servo 2; ``crc:1/5@100``
corrupts every 5th reply of servo 1 from the 101st packet on the bus. A silent packet is not
executed either (a sync write's goal for that servo is lost). ``N`` is 2 or more.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from drivers.sim.servo import HARDWARE_ERRORS

KINDS = ("silence", "crc", "drop", "hwerror", "disconnect")
INTERMITTENT_KINDS = ("silence", "crc", "drop")
_SYNTAX = re.compile(
    r"^(?P<kind>[a-z]+)(?::(?P<id>\d+))?(?:=(?P<value>\w+))?(?:/(?P<every>\d+))?"
    r"(?:@(?P<after>\d+))?$"
)


@dataclass(frozen=True)
class Fault:
    """One injected fault.

    Attributes
    ----------
    kind : str
        One of ``KINDS``.
    servo_id : int or None
        Servo it strikes; None for every servo (or the port, for ``disconnect``).
    value : str or int or None
        Byte count for ``drop``, cause for ``hwerror``.
    after : int
        Instruction packets the bus receives before the fault strikes.
    every : int
        0 for a fault that stays; N (2 or more) for one that strikes one packet in N.
    """

    kind: str
    servo_id: int | None = None
    value: str | int | None = None
    after: int = 0
    every: int = 0


def parse_fault(spec: str) -> Fault:
    """Parse one fault written ``KIND[:ID][=VALUE][/N][@M]``.

    Raises
    ------
    ValueError
        With a one-line message naming the bad part.
    """
    text = spec.strip()
    match = _SYNTAX.match(text)
    if match is None:
        raise ValueError(f"fault {spec!r} is not KIND[:ID][=VALUE][/N][@M]")
    kind, raw_id, value = match["kind"], match["id"], match["value"]
    if kind not in KINDS:
        raise ValueError(
            f"fault {spec!r}: unknown kind {kind!r}, expected one of {', '.join(KINDS)}"
        )
    servo_id = int(raw_id) if raw_id is not None else None
    after = int(match["after"] or 0)
    every = int(match["every"] or 0)
    if match["every"] is not None:
        if kind not in INTERMITTENT_KINDS:
            raise ValueError(
                f"fault {spec!r}: only {', '.join(INTERMITTENT_KINDS)} can strike one packet in N"
            )
        if every < 2:
            raise ValueError(
                f"fault {spec!r}: /N strikes one packet in N, so N must be 2 or more "
                "(leave /N out for a fault that stays)"
            )
    if kind == "disconnect":
        if servo_id is not None or value is not None:
            raise ValueError(f"fault {spec!r}: disconnect takes no ID or value")
        return Fault(kind, after=after)
    if kind == "hwerror":
        if servo_id is None or value not in HARDWARE_ERRORS:
            raise ValueError(
                f"fault {spec!r}: expected hwerror:ID=CAUSE with CAUSE one of "
                f"{', '.join(HARDWARE_ERRORS)}"
            )
        return Fault(kind, servo_id, value, after)
    if kind == "drop":
        if value is not None and not value.isdigit():
            raise ValueError(f"fault {spec!r}: drop count must be a whole number of bytes")
        return Fault(kind, servo_id, int(value or 1), after, every)
    if value is not None:
        raise ValueError(f"fault {spec!r}: {kind} takes no value")
    return Fault(kind, servo_id, None, after, every)


def parse_faults(text: str) -> list[Fault]:
    """Parse ``;``-separated faults; empty parts are ignored."""
    return [parse_fault(part) for part in text.split(";") if part.strip()]


class Intermittent:
    """The intermittent faults (``/N``) of one bus, each with its count of packets."""

    def __init__(self) -> None:
        self._faults: list[tuple[Fault, list[int]]] = []

    def __bool__(self) -> bool:
        return bool(self._faults)

    def add(self, fault: Fault) -> None:
        """Start counting for ``fault`` (its ``every`` must be 2 or more)."""
        self._faults.append((fault, [0]))

    def clear(self) -> None:
        """Forget every intermittent fault."""
        self._faults.clear()

    def strike(self, servo_id: int, broadcast: bool) -> list[Fault]:
        """Count one instruction packet addressed to ``servo_id`` (or broadcast); return the
        faults that strike it."""
        struck: list[Fault] = []
        for fault, count in self._faults:
            if broadcast or fault.servo_id is None or fault.servo_id == servo_id:
                count[0] += 1
                if count[0] % fault.every == 0:
                    struck.append(fault)
        return struck
