"""The servo-bus interface the streamer talks to, and the plain values it passes.

A bus speaks in joint units (radians, after calibration); every backend and every test double
implements the few methods of :class:`ServoBus` and nothing more.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import NamedTuple, Protocol, runtime_checkable

__all__ = ["Broadcast", "HardwareErrors", "ServoBus", "ServoInfo"]


@dataclass(frozen=True)
class ServoInfo:
    """What a servo says about itself when pinged.

    Attributes
    ----------
    id : int
        Bus id (0-252).
    model_number : int
        Model number from the control table (e.g. 1060 for XL430-W250).
    model_name : str
        Product name, or ``"unknown model N"`` when no control table is known.
    firmware : int
        Firmware version byte.
    """

    id: int
    model_number: int
    model_name: str
    firmware: int


class Broadcast(NamedTuple):
    """What answered one ping sent to every servo at once.

    Attributes
    ----------
    found : dict of int to ServoInfo
        The servos whose reply arrived whole, by id.
    garbled : bool
        Whether bytes came back that were no valid reply: servos talking over each other (two
        at one id always do) or a damaged reply. Someone answered who is not in ``found``, or
        is in it twice.
    """

    found: dict[int, ServoInfo]
    garbled: bool


# Bit -> field name. Protocol 2.0: "Hardware Error Status" (ROBOTIS e-manual, XL430-W250 control
# table, address 70). Protocol 1.0: the status packet's error byte (ROBOTIS e-manual, Protocol 1.0,
# Status Packet).
_HARDWARE_STATUS_BITS = {
    0: "input_voltage",
    2: "overheating",
    3: "motor_encoder",
    4: "electrical_shock",
    5: "overload",
}
_PROTOCOL1_ERROR_BITS = {
    0: "input_voltage",
    1: "angle_limit",
    2: "overheating",
    3: "range",
    4: "checksum",
    5: "overload",
    6: "instruction",
}


@dataclass(frozen=True)
class HardwareErrors:
    """Decoded hardware error flags of one servo; false when the servo reports no fault.

    Attributes
    ----------
    raw : int
        The byte as read (Hardware Error Status in Protocol 2.0, status error byte in 1.0).
    protocol : int
        Which layout ``raw`` follows (1 or 2).
    input_voltage, overheating, motor_encoder, electrical_shock, overload : bool
        Faults both layouts can report (``motor_encoder``/``electrical_shock``: 2.0 only).
    angle_limit, range, checksum, instruction : bool
        Protocol 1.0 only: goal outside the angle limits, value out of range, bad checksum,
        undefined instruction.
    """

    raw: int
    protocol: int
    input_voltage: bool = False
    overheating: bool = False
    motor_encoder: bool = False
    electrical_shock: bool = False
    overload: bool = False
    angle_limit: bool = False
    range: bool = False
    checksum: bool = False
    instruction: bool = False

    @classmethod
    def decode(cls, raw: int, protocol: int) -> HardwareErrors:
        """Decode a Hardware Error Status byte (protocol 2) or a status error byte (protocol 1)."""
        bits = _PROTOCOL1_ERROR_BITS if protocol == 1 else _HARDWARE_STATUS_BITS
        flags = {name: bool(raw >> bit & 1) for bit, name in bits.items()}
        return cls(raw=raw, protocol=protocol, **flags)

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the set flags, in words (e.g. ``("overheating", "overload")``)."""
        bits = _PROTOCOL1_ERROR_BITS if self.protocol == 1 else _HARDWARE_STATUS_BITS
        return tuple(name.replace("_", " ") for name in bits.values() if getattr(self, name))

    def __bool__(self) -> bool:
        return bool(self.active)

    def __str__(self) -> str:
        return ", ".join(self.active) if self else "no error"


@runtime_checkable
class ServoBus(Protocol):
    """A serial bus of position-controlled servos, in joint units (radians).

    Used as a context manager; leaving it closes the port (it does not release torque).
    """

    def __enter__(self) -> ServoBus: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def ping(self, ids: Iterable[int]) -> dict[int, ServoInfo]:
        """Ask each id for its model; ids that do not answer are absent from the result."""
        ...

    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        """Find the servos present among ``ids`` (default: every id), sorted by id."""
        ...

    def torque(self, ids: Iterable[int], on: bool) -> None:
        """Enable or release holding torque, acknowledged by every servo."""
        ...

    def write_positions(self, goals: Mapping[int, float]) -> None:
        """Command goal positions (rad) in one broadcast; no reply is awaited."""
        ...

    def read_positions(self, ids: Iterable[int]) -> dict[int, float]:
        """Read present positions (rad)."""
        ...

    def read_errors(self, ids: Iterable[int]) -> dict[int, HardwareErrors]:
        """Read and decode each servo's hardware error flags."""
        ...

    # -- bring-up: finding servos and giving them their settings ------------------------------

    @property
    def port(self) -> str:
        """The port name or URL the bus was opened on."""
        ...

    @property
    def protocol(self) -> int:
        """The protocol spoken now (1 or 2)."""
        ...

    @property
    def baudrate(self) -> int:
        """The port's line speed now, bit/s."""
        ...

    def use_line(self, baudrate: int | None = None, protocol: int | None = None) -> None:
        """Switch the port's rate and the protocol spoken (None: keep); forgets known servos."""
        ...

    def broadcast_ping(self) -> Broadcast:
        """Ping every servo with one packet; who answered, and whether replies were garbled."""
        ...

    def reboot(self, ids: Iterable[int]) -> None:
        """Restart each servo, clearing its hardware error (Protocol 2.0 only)."""
        ...

    def set_id(self, servo_id: int, new_id: int) -> None:
        """Give one servo a new id (torque off)."""
        ...

    def set_baudrate(self, ids: Iterable[int], baudrate: int) -> None:
        """Set each servo's rate (torque off); it applies after the reply, the port keeps its."""
        ...
