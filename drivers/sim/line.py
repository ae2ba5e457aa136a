"""The baud rate and protocol a simulated servo listens with, from its control table.

A real servo applies a new Baud Rate(8) or Protocol Type(13) after the status packet of the
write (ROBOTIS e-manual, X series): ``Line`` keeps what the servo uses now apart from what its
control table holds, and ``settle`` moves to the latter when the bus says the reply is out.

A servo can also follow the port ("auto"): it then hears any rate, and its Baud Rate reads the
port's rate, until the Baud Rate is written or reset (see ``drivers.sim.servo``).
"""

from __future__ import annotations

from collections.abc import Container

from drivers.control_table import ModelTable
from drivers.sim import defaults
from drivers.sim.registers import Registers


class Line:
    """Line settings of one servo.

    Parameters
    ----------
    model : ModelTable
        The servo's control table.
    registers : Registers
        Its memory.

    Attributes
    ----------
    protocol : int
        Protocol spoken now, 1 or 2.
    baudrate : float or None
        Rate listened at now, bit/s; None while following the port (or when the model has no
        Baud Rate item).
    follow : bool
        Whether the servo follows the port's rate.
    """

    def __init__(self, model: ModelTable, registers: Registers) -> None:
        self.model = model
        self.family = defaults.family(model)
        self.registers = registers
        self.baud_name = defaults.baud_item(model)
        self.baud_item = registers.find(self.baud_name) if self.baud_name else None
        self.protocol_item = registers.find("Protocol Type")
        self.protocol = model.protocol
        self.baudrate: float | None = None
        self.follow = False

    def configure(self, baudrate: float | str, protocol: int | None, accepted: frozenset) -> None:
        """Set the start-up line: ``baudrate`` ``"auto"``, ``"factory"`` or bit/s; ``protocol``
        1, 2 or None (the model's), ``accepted`` the Protocol Type values the model takes.

        Raises
        ------
        ValueError
            A rate the Baud Rate cannot hold, a protocol the model cannot speak.
        """
        model = self.model
        if protocol is not None and protocol != model.protocol:
            if self.protocol_item is None or protocol not in accepted:
                raise ValueError(f"{model.name} cannot speak Protocol {protocol}.0")
            self.registers.store(self.protocol_item, protocol)
        self.follow = baudrate == "auto"
        if baudrate not in ("auto", "factory"):
            value = self.family.value_for(float(baudrate))
            if value is None or self.baud_item is None:
                rates = sorted({round(bps) for bps in self.family.rates.values()})
                shown = ", ".join(map(str, rates[:12])) + (", ..." if len(rates) > 12 else "")
                raise ValueError(f"{model.name} has no baud rate {baudrate} (it has {shown})")
            self.registers.store(self.baud_item, value)
        self.settle()

    def wire_protocol(self) -> int:
        """The protocol Protocol Type selects (RC protocols fall back to 2.0, as at boot)."""
        if self.protocol_item is None:
            return self.model.protocol
        return 1 if self.registers.memory[self.protocol_item.address] == 1 else 2

    def register_baud(self) -> float | None:
        """The rate the Baud Rate item selects, bit/s (None if the model has no such item; 0
        for a value that is no rate, which no port matches)."""
        if self.baud_item is None:
            return None
        return self.family.baud(self.registers.value(self.baud_item)) or 0.0

    def settle(self) -> bool:
        """Use the control table's Baud Rate and Protocol Type; return whether that changed."""
        protocol = self.wire_protocol()
        baud = None if self.follow else self.register_baud()
        if (protocol, baud) == (self.protocol, self.baudrate):
            return False
        self.protocol, self.baudrate = protocol, baud
        return True

    def written(self, names: Container[str]) -> None:
        """Note a write to the items ``names``: a written Baud Rate ends following the port."""
        if self.baud_name in names:
            self.follow = False

    def follow_port(self, bps: float | None) -> None:
        """While following the port: make the Baud Rate item read the port's rate ``bps``."""
        if self.follow and bps is not None and self.baud_item is not None:
            value = self.family.value_for(bps)
            if value is not None:
                self.registers.store(self.baud_item, value)

    def hears(self, bps: float | None) -> bool:
        """Whether the servo understands a port at ``bps`` (None: a port of unknown rate)."""
        own = self.baudrate
        return own is None or bps is None or defaults.matches(own, bps)
