"""One simulated Dynamixel: its control-table memory, the rules on writing it, and its motor.

The servo never sees bytes: the bus hands it decoded instructions and frames what it returns.
Behaviour follows the ROBOTIS e-manual (X series control table: Torque Enable(64) locks the
EEPROM area, Hardware Error Status(70), Shutdown(63), Bus Watchdog(98), Profile Velocity(112),
Profile Acceleration(108); AX/MX Protocol 1.0 control tables for the 1.0 models).

Where the e-manual is silent the simulator chooses, and says so here:

- Return Delay Time is stored but replies are immediate.
- Protocol 1.0 has no access-error code; refused writes there set the Range Error bit (0x08).
- A goal outside the position limits is refused: Data Limit Error (2.0) / Angle Limit bit (1.0).
- After a shutdown (a hardware error whose bit is set in Shutdown) Torque Enable cannot be set
  to 1 again until a reboot: the write fails with Result Fail (2.0) / Range Error bit (1.0).

A servo does per packet only what the packet needs: the Present/Moving items are brought up to
date with the motor when something can see them (a read, ``get``, ``set``), the values it reads
from its control table on every packet (goal, watchdog period, limits, profile) are cached and
renewed whenever those items change, and each write's layout is worked out once.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum
from typing import NamedTuple

from drivers.control_table import ModelTable
from drivers.sim.motor import Motor
from drivers.sim.profile import present_speed, present_velocity, profile_limits
from drivers.sim.registers import Registers

# Hardware Error Status bits (ROBOTIS e-manual, X series, Hardware Error Status(70)); Protocol 1.0
# puts the same causes at the same bit positions of the status packet's error byte.
HARDWARE_ERRORS = {"voltage": 0, "overheat": 2, "encoder": 3, "shock": 4, "overload": 5}
_PROTOCOL1_HARDWARE_BITS = 0b0010_0101
ALERT = 0x80

_READ_ONLY = (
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
)
_GOALS = ("Goal PWM", "Goal Current", "Goal Velocity", "Goal Position")
# What _publish writes; each model lacks some of the last three.
_PUBLISHED = (
    "Present Position",
    "Moving",
    "Present Velocity",
    "Present Speed",
    "Hardware Error Status",
)
# Items that values cached by the servo (goal, watchdog period, ID, motion profile, position
# limits) are read from.
_CACHED_FROM = frozenset(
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


class _WritePlan(NamedTuple):
    """What a write of one (address, length) touches, worked out once per servo.

    ``checks`` holds, per item in control-table order, a refusal that always applies (or
    None), whether the item is in the EEPROM area and whether it is a goal; ``fields`` the
    (name, offset into the data, size) of each item; ``recache`` whether the write changes an
    item the servo caches a value from; ``goal_only`` whether it is exactly Goal Position.
    """

    checks: tuple[tuple[Refusal | None, bool, bool], ...]
    fields: tuple[tuple[str, int, int], ...]
    recache: bool
    goal_only: bool


class SimServo:
    """A simulated servo of one model.

    Parameters
    ----------
    model : ModelTable
        Control table and position range.
    servo_id : int
        Bus ID, 0-252.
    position : float
        Start position, rad (0 is the model's centre).
    firmware_version : int
        Value reported at Firmware Version and by ping.
    now : float
        Bus time, s, at power-up.

    Attributes
    ----------
    memory : bytearray
        The control table's bytes. Change them through ``set`` or the instructions, which keep
        the servo's cached values in step.
    """

    def __init__(
        self,
        model: ModelTable,
        servo_id: int,
        position: float = 0.0,
        *,
        firmware_version: int = 52,
        now: float = 0.0,
    ) -> None:
        if not 0 <= servo_id <= 252:
            raise ValueError(f"servo id {servo_id} is outside 0-252")
        ticks = model.zero + position * model.ticks_per_rad
        if not model.min_value <= round(ticks) <= model.max_value:
            raise ValueError(
                f"servo {servo_id}: start position {position} rad is outside "
                f"{model.min_rad:.3f}..{model.max_rad:.3f} rad of {model.name}"
            )
        self.model = model
        self.protocol = model.protocol
        self.registers = registers = Registers(model)
        self.memory = registers.memory
        self.motor = Motor(float(round(ticks)))
        self.hardware_error = 0
        self.shutdown = False
        self.watchdog_tripped = False
        self.last_packet = now
        self.last_update = now
        self._ticks_per_rad = model.ticks_per_rad
        self._torque_at = registers.item("Torque Enable").address
        self._id_at = registers.item("ID").address
        self._level_at = registers.item("Status Return Level").address
        self._goal = registers.item("Goal Position")
        self._watchdog = registers.find("Bus Watchdog")
        self._registered_at = registers.find("Registered Instruction")
        #: Write held by REG_WRITE until ACTION: (address, data), or None.
        self.registered: tuple[int, bytes] | None = None
        self._published = tuple(map(registers.find, _PUBLISHED))
        self._plans: dict[tuple[int, int], _WritePlan] = {}
        self._stale = False  # Present/Moving items behind the motor
        # Cached from the control table (see _recache).
        self._id = -1
        self._id_watchers: list[Callable[[int], None]] = []
        self._goal_ticks = 0
        self._watchdog_period = 0.0  # s; 0 when disarmed or tripped
        self._limits: tuple[int, int] | None = None
        self._profile_limits: tuple[float, float] | None = None
        self._factory_reset(servo_id, firmware_version)

    # ---- control-table access -------------------------------------------------------------

    def get(self, name: str) -> int:
        """Value of a control-table item (signed items sign-extended), without motor update."""
        if self._stale:
            self._publish()
        return self.registers.value(self.registers.item(name))

    def set(self, name: str, value: int) -> None:
        """Store a control-table item directly (no write rules), e.g. for test setup."""
        if self._stale:
            self._publish()
        self.registers.store(self.registers.item(name), value)
        self._recache()

    @property
    def servo_id(self) -> int:
        """Present ID (the ID item can be rewritten over the bus)."""
        return self._id

    def watch_id(self, callback: Callable[[int], None]) -> None:
        """Have ``callback(new_id)`` called whenever the ID item changes."""
        self._id_watchers.append(callback)

    @property
    def status_return_level(self) -> int:
        """0: answer ping only; 1: ping and read; 2: every instruction."""
        return self.memory[self._level_at]

    @property
    def position(self) -> float:
        """Present position, rad, as of the last update."""
        return (self.motor.position - self.model.zero) / self._ticks_per_rad

    def _recache(self) -> None:
        """Renew the values cached from the control table; follow a changed ID."""
        registers = self.registers
        self._limits = self._profile_limits = None
        self._goal_ticks = registers.value(self._goal)
        if self._watchdog is not None:
            self._watchdog_period = max(0.0, registers.value(self._watchdog) * 0.020)
        servo_id = self.memory[self._id_at]
        if servo_id != self._id:
            self._id = servo_id
            for callback in self._id_watchers:
                callback(servo_id)

    def _defaults(self, servo_id: int, firmware_version: int) -> dict[str, int]:
        model = self.model
        values = {
            "Model Number": model.number,
            "Firmware Version": firmware_version,
            "ID": servo_id,
            "Baud Rate": 1,
            "Return Delay Time": 250,
            "Status Return Level": 2,
            "Goal Position": round(self.motor.position),
        }
        if self.protocol == 2:
            values.update(
                {
                    "Operating Mode": 3,
                    "Max Position Limit": model.max_value,
                    "Min Position Limit": model.min_value,
                    "Shutdown": 0x34,  # overheat, electrical shock, overload (X series default)
                }
            )
        else:
            values.update(
                {
                    "CW Angle Limit": model.min_value,
                    "CCW Angle Limit": model.max_value,
                    "Shutdown": 0x24,  # overheat, overload (AX/MX "Alarm Shutdown" default)
                }
            )
        return values

    def _factory_reset(self, servo_id: int, firmware_version: int) -> None:
        for name, value in self._defaults(servo_id, firmware_version).items():
            self.set(name, value)
        self._stale = True

    def _position_limits(self) -> tuple[int, int]:
        if self._limits is None:
            names = ("Min", "Max") if self.protocol == 2 else ("CW", "CCW")
            suffix = " Position Limit" if self.protocol == 2 else " Angle Limit"
            low, high = (self.registers.value(self.registers.item(n + suffix)) for n in names)
            self._limits = low, high
        return self._limits

    # ---- motion ------------------------------------------------------------------------------

    def _profile(self) -> tuple[float, float]:
        """Velocity (ticks/s) and acceleration (ticks/s^2) limits from the profile items."""
        if self._profile_limits is None:
            registers = self.registers

            def value(name: str) -> int | None:
                item = registers.find(name)
                return None if item is None else registers.value(item)

            velocity, acceleration = profile_limits(self.model.name, value)
            scale = self._ticks_per_rad
            self._profile_limits = velocity * scale, acceleration * scale
        return self._profile_limits

    def update(self, now: float) -> None:
        """Advance the motor (and the bus watchdog) to bus time ``now``."""
        self._stale = True
        last_packet = self.last_packet
        if now == self.last_update and now == last_packet:
            return  # nothing has happened since: no time to move, no silence to time out
        period = self._watchdog_period
        if period and now - last_packet > period and not self.watchdog_tripped:
            if self.memory[self._torque_at] == 1:
                self._run(last_packet + period)
                self._trip_watchdog()
        self._run(now)

    def _run(self, until: float) -> None:
        dt = until - self.last_update
        if dt <= 0:
            return
        self.last_update = until
        motor = self.motor
        if self.memory[self._torque_at] != 1:
            motor.stop()
            return
        goal = self._goal_ticks
        if motor.velocity == 0.0 and motor.position == goal:
            return  # resting on the goal: the profile would leave it there
        velocity, acceleration = self._profile_limits or self._profile()
        motor.advance(goal, dt, velocity, acceleration)

    def _trip_watchdog(self) -> None:
        # ROBOTIS e-manual, Bus Watchdog(98): the servo stops (profile applied as 0, i.e. at
        # once), Bus Watchdog reads -1 and the goal items turn read-only until it is cleared.
        self.watchdog_tripped = True
        self.motor.stop()
        self.registers.store(self._goal, round(self.motor.position))
        self.registers.store(self._watchdog, -1)
        self._recache()

    def _publish(self) -> None:
        """Copy the motor state into the Present/Moving items."""
        self._stale = False
        store, motor = self.registers.store, self.motor
        present, moving, velocity, speed, error_status = self._published
        position = round(motor.position)
        store(present, position)
        in_motion = motor.velocity != 0 or position != self._goal_ticks
        store(moving, int(in_motion and self.memory[self._torque_at] == 1))
        rad_s = motor.velocity / self._ticks_per_rad
        if velocity is not None:
            store(velocity, present_velocity(rad_s))
        elif speed is not None:
            store(speed, present_speed(self.model.name, rad_s))
        if error_status is not None:
            store(error_status, self.hardware_error)

    def note_packet(self, now: float) -> None:
        """Record that an instruction packet for this servo arrived (feeds the watchdog)."""
        self.update(now)
        self.last_packet = now

    # ---- instructions ------------------------------------------------------------------------

    def error_byte(self, refusal: Refusal | None = None) -> int:
        """Status-packet error byte: the refusal plus the alert / hardware error bits."""
        code = refusal.code(self.protocol) if refusal else 0
        if self.protocol == 2:
            return code | (ALERT if self.hardware_error else 0)
        return code | self.hardware_error

    def ping_params(self) -> bytes:
        """Protocol 2.0 ping reply: model number (LE) and firmware version."""
        return self.memory[0:2] + bytes([self.get("Firmware Version")])

    def read(self, address: int, length: int, now: float) -> tuple[Refusal | None, bytes]:
        """Read ``length`` bytes from ``address`` after bringing the motor up to ``now``."""
        if length < 1 or address + length > len(self.memory):
            return Refusal.ACCESS, b""
        self.update(now)
        self._publish()
        return None, bytes(self.memory[address : address + length])

    def write(self, address: int, data: bytes, now: float) -> Refusal | None:
        """Write ``data`` at ``address`` following the servo's rules; None when accepted."""
        if now != self.last_update or now != self.last_packet:  # else update() has no work
            self.update(now)
        end = address + len(data)
        if not data or end > len(self.memory):
            return Refusal.ACCESS
        plan = self._plans.get((address, len(data))) or self._plan(address, len(data))
        if plan.goal_only:  # the control loop's write: the rules below, for this one item
            if self.watchdog_tripped:
                return Refusal.RANGE
            goal = int.from_bytes(data, "little", signed=self._goal.signed)
            low, high = self._limits or self._position_limits()
            if not low <= goal <= high:
                return Refusal.LIMIT
            self.memory[address:end] = data
            self._goal_ticks = goal
            self._stale = True
            return None
        torque = self.memory[self._torque_at] == 1
        for refusal, eeprom, goal_item in plan.checks:
            if refusal is not None:
                return refusal
            if eeprom and torque:
                return Refusal.ACCESS  # EEPROM area is locked while torque is on
            if goal_item and self.watchdog_tripped:
                return Refusal.RANGE
        values = {
            name: int.from_bytes(data[offset : offset + size], "little")
            for name, offset, size in plan.fields
        }
        refusal = self._check(values)
        if refusal is not None:
            return refusal
        self.memory[address:end] = data
        if plan.recache:
            self._recache()
        self._react(values)
        return None

    def _plan(self, address: int, length: int) -> _WritePlan:
        end = address + length
        touched = self.registers.overlapping(address, length)
        checks = []
        for name, a, s in touched:
            always = None
            if a < address or a + s > end:
                always = Refusal.LENGTH
            elif name in _READ_ONLY:
                always = Refusal.ACCESS
            checks.append((always, a < self._torque_at, name in _GOALS))
        goal = self._goal
        plan = _WritePlan(
            tuple(checks),
            tuple((name, a - address, s) for name, a, s in touched),
            any(name in _CACHED_FROM for name, _, _ in touched),
            len(touched) == 1
            and (address, length) == (goal.address, goal.size)
            and goal.address >= self._torque_at,
        )
        self._plans[address, length] = plan
        return plan

    def _check(self, values: dict[str, int]) -> Refusal | None:
        if "Goal Position" in values:
            goal = values["Goal Position"]
            if self.protocol == 2 and goal >= 1 << 31:
                goal -= 1 << 32
            low, high = self._position_limits()
            if not low <= goal <= high:
                return Refusal.LIMIT
        if values.get("Torque Enable", 0) > 1 or values.get("Status Return Level", 0) > 2:
            return Refusal.RANGE
        if values.get("Torque Enable") == 1 and self.shutdown:
            return Refusal.RESULT_FAIL
        if "ID" in values and values["ID"] > 252:
            return Refusal.RANGE
        return None

    def _react(self, values: dict[str, int]) -> None:
        if values.get("Bus Watchdog") == 0:
            self.watchdog_tripped = False
        if values.get("Torque Enable") == 0:
            self.motor.stop()
        self._stale = True

    def register(self, address: int, data: bytes) -> None:
        """REG_WRITE: hold a write until ACTION, and show it at Registered Instruction."""
        self.registered = (address, data)
        self._show_registered(1)

    def act(self, now: float) -> Refusal | None:
        """ACTION: carry out the registered write; without one it is an instruction error."""
        if self.registered is None:
            return Refusal.INSTRUCTION
        (address, data), self.registered = self.registered, None
        self._show_registered(0)
        return self.write(address, data, now)

    def _show_registered(self, value: int) -> None:
        if self._registered_at is not None:
            self.registers.store(self._registered_at, value)

    def reboot(self, now: float) -> None:
        """Reboot: RAM area (from Torque Enable up) back to defaults, hardware error cleared."""
        self.update(now)
        self.registered = None
        self.hardware_error = 0
        self.shutdown = False
        self.watchdog_tripped = False
        self.motor.stop()
        ram = self._torque_at
        defaults = self._defaults(self.servo_id, self.get("Firmware Version"))
        self.memory[ram:] = bytes(len(self.memory) - ram)
        for name, value in defaults.items():
            if self.registers.item(name).address >= ram:
                self.set(name, value)
        self._recache()
        self.last_packet = now
        self._stale = True

    def raise_hardware_error(self, cause: str) -> None:
        """Set a hardware error bit (``voltage``, ``overheat``, ``encoder``, ``shock``,
        ``overload``); a cause listed in Shutdown turns torque off."""
        if cause not in HARDWARE_ERRORS:
            raise ValueError(
                f"servo {self.servo_id}: unknown hardware error {cause!r}; "
                f"expected one of {', '.join(HARDWARE_ERRORS)}"
            )
        bit = 1 << HARDWARE_ERRORS[cause]
        if self.protocol == 1 and not bit & _PROTOCOL1_HARDWARE_BITS:
            raise ValueError(f"servo {self.servo_id}: Protocol 1.0 has no {cause!r} error bit")
        self.hardware_error |= bit
        if bit & self.get("Shutdown"):
            self.shutdown = True
            self.set("Torque Enable", 0)
            self.motor.stop()
        self._stale = True
