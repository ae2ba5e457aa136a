"""What a write to a simulated servo's control table may touch, worked out once per layout.

The rules follow the ROBOTIS e-manual (Protocol 2.0 status errors; X series control tables):
read-only items refuse writes with an Access Error, a write covering part of an item a Data
Length Error, EEPROM items (below Torque Enable) are locked while torque is on, and a value
outside an item's range (``drivers.sim.defaults.ranges``) gets a Data Range Error and changes
nothing. Protocol 1.0 has no access or length codes: those refusals set its Range Error bit.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple

from drivers.sim.registers import Registers

READ_ONLY = frozenset(
    {
        "Model Number",
        "Model Information",
        "Firmware Version",
        "Registered Instruction",
        "Hardware Error Status",
        "Realtime Tick",
        "Moving",
        "Moving Status",
        "Present PWM",
        "Present Current",
        "Present Load",
        "Present Velocity",
        "Present Speed",
        "Present Position",
        "Velocity Trajectory",
        "Position Trajectory",
        "Present Input Voltage",
        "Present Voltage",
        "Present Temperature",
        "Present Inverter Temperature",
        "Present Motor Temperature",
    }
)
GOALS = frozenset({"Goal PWM", "Goal Current", "Goal Velocity", "Goal Position"})
#: Items that values cached by the servo (goal, watchdog period, ID, motion profile, position
#: limits) are read from.
CACHED_FROM = frozenset(
    {
        "Goal Position",
        "Bus Watchdog",
        "ID",
        "Profile Velocity",
        "Profile Acceleration",
        "Moving Speed",
        "Goal Acceleration",
        "Min Position Limit",
        "Max Position Limit",
        "CW Angle Limit",
        "CCW Angle Limit",
    }
)
#: Items whose new value reaches the wire only after the status packet.
LINE_ITEMS = frozenset({"Baud Rate", "Baud Rate (Bus)", "Protocol Type"})

Allowed = tuple[int, int] | frozenset[int]


class Refusal(Enum):
    """Why a servo refused an instruction; each protocol encodes it differently."""

    RESULT_FAIL = (0x01, 0x08)
    INSTRUCTION = (0x02, 0x40)
    CRC = (0x03, 0x10)
    RANGE = (0x04, 0x08)
    LENGTH = (0x05, 0x08)
    LIMIT = (0x06, 0x02)
    ACCESS = (0x07, 0x08)

    def code(self, protocol: int) -> int:
        """Error number (Protocol 2.0) or error bit (Protocol 1.0)."""
        return self.value[0] if protocol == 2 else self.value[1]


class WritePlan(NamedTuple):
    """What a write of one (address, length) touches.

    ``checks`` holds, per item in control-table order, a refusal that always applies (or
    None), whether the item is in the EEPROM area and whether it is a goal; ``fields`` the
    (name, offset into the data, size) of each item; ``ranged`` the (name, accepted values) of
    the items with a range; ``recache`` whether the write changes an item the servo caches a
    value from; ``line`` whether it changes the baud rate or protocol; ``goal_only`` whether it
    is exactly Goal Position.
    """

    checks: tuple[tuple[Refusal | None, bool, bool], ...]
    fields: tuple[tuple[str, int, int], ...]
    ranged: tuple[tuple[str, Allowed], ...]
    recache: bool
    line: bool
    goal_only: bool


def plan_write(
    registers: Registers,
    address: int,
    length: int,
    torque_at: int,
    ranges: dict[str, Allowed],
) -> WritePlan:
    """Work out what writing ``length`` bytes at ``address`` touches (see ``WritePlan``)."""
    end = address + length
    touched = registers.overlapping(address, length)
    checks = []
    for name, a, s in touched:
        always = None
        if a < address or a + s > end:
            always = Refusal.LENGTH
        elif name in READ_ONLY:
            always = Refusal.ACCESS
        checks.append((always, a < torque_at, name in GOALS))
    goal = registers.item("Goal Position")
    return WritePlan(
        tuple(checks),
        tuple((name, a - address, s) for name, a, s in touched),
        tuple((name, ranges[name]) for name, _, _ in touched if name in ranges),
        any(name in CACHED_FROM for name, _, _ in touched),
        any(name in LINE_ITEMS for name, _, _ in touched),
        len(touched) == 1
        and (address, length) == (goal.address, goal.size)
        and goal.address >= torque_at,
    )


def out_of_range(plan: WritePlan, values: dict[str, int]) -> bool:
    """Whether any ranged item of the write gets a value outside its range."""
    for name, allowed in plan.ranged:
        value = values[name]
        if isinstance(allowed, frozenset):
            if value not in allowed:
                return True
        elif not allowed[0] <= value <= allowed[1]:
            return True
    return False
