"""One simulated Dynamixel: its control-table memory, the rules on writing it, and its motor.

The servo never sees bytes: the bus hands it decoded instructions and frames what it returns.
Behaviour follows the ROBOTIS e-manual (X series control table: Torque Enable(64) locks the
EEPROM area, Hardware Error Status(70), Shutdown(63), Bus Watchdog(98), Profile Velocity(112),
Profile Acceleration(108), Baud Rate(8), Protocol Type(13); AX/MX Protocol 1.0 control tables
for the 1.0 models; Protocol 2.0 Factory Reset, Reboot and Clear). A new servo's values come
from ``drivers.sim.defaults``; write rules from ``drivers.sim.writes``.

Where the e-manual is silent the simulator chooses, and says so here:

- Return Delay Time is stored but replies are immediate.
- A goal outside the position limits is refused: Data Limit Error (2.0) / Angle Limit bit (1.0).
- After a shutdown (a hardware error whose bit is set in Shutdown) Torque Enable cannot be set
  to 1 again until a reboot: the write fails with Result Fail (2.0) / Range Error bit (1.0).
- Factory Reset (which reboots the servo) works whatever the torque; an option other than
  0xFF, 0x01, 0x02 gets a Data Range Error. Protocol 1.0's Reset (no option) resets all.
- Clear with anything but option 0x01 and its fixed bytes gets a Data Range Error.
- A servo made to "follow the port" (``baudrate="auto"``, the default of ``sim://`` URLs)
  answers at whatever rate the port runs and its Baud Rate reads that rate, until the Baud
  Rate is written or reset: the stand-in for servos already set to the rate one uses.
- A hand (``set_hand``) turns a servo only while torque is off, and never past the model's
  position range; a hand value that is not finite leaves the joint where it is.

A servo does per packet only what the packet needs: the Present/Moving items are brought up to
date with the motor when something can see them (a read, ``get``, ``set``), the values it reads
from its control table on every packet (goal, watchdog period, limits, profile) are cached and
renewed whenever those items change, and each write's layout is worked out once.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from drivers.control_table import ModelTable
from drivers.sim import defaults
from drivers.sim.hand import Hand
from drivers.sim.line import Line
from drivers.sim.motor import Motor
from drivers.sim.profile import present_speed, present_velocity, profile_limits
from drivers.sim.registers import Registers
from drivers.sim.writes import Refusal, WritePlan, out_of_range, plan_write

__all__ = ["ALERT", "HARDWARE_ERRORS", "Refusal", "SimServo"]

# Hardware Error Status bits (ROBOTIS e-manual, X series, Hardware Error Status(70)); Protocol 1.0
# puts the same causes at the same bit positions of the status packet's error byte.
HARDWARE_ERRORS = {"voltage": 0, "overheat": 2, "encoder": 3, "shock": 4, "overload": 5}
_PROTOCOL1_HARDWARE_BITS = 0b0010_0101
ALERT = 0x80

# What _publish writes; each model lacks some of them.
_PUBLISHED = (
    "Present Position",
    "Moving",
    "Present Velocity",
    "Present Speed",
    "Hardware Error Status",
)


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
    baudrate : float or str
        ``"auto"``: follow the port's rate until the Baud Rate is written; ``"factory"``: the
        model's factory rate (57 600 for X series, 1 M for AX and XL-320, ...); or a rate in
        bit/s that the model's Baud Rate can hold (within 3%).
    protocol : int, optional
        1 or 2: the protocol it starts in (sets Protocol Type where the model has one).

    Attributes
    ----------
    memory : bytearray
        The control table's bytes. Change them through ``set`` or the instructions, which keep
        the servo's cached values in step.
    line : Line
        The baud rate and protocol it listens with.
    hand : callable or None
        What turns it while torque is off (see ``set_hand``).

    Raises
    ------
    ValueError
        A start position outside the model's range, a rate or protocol the model cannot use.
    """

    def __init__(
        self,
        model: ModelTable,
        servo_id: int,
        position: float = 0.0,
        *,
        firmware_version: int = 52,
        now: float = 0.0,
        baudrate: float | str = "auto",
        protocol: int | None = None,
    ) -> None:
        if not 0 <= servo_id <= 252:
            raise ValueError(f"servo id {servo_id} is outside 0-252")
        ticks = model.zero + position * model.ticks_per_rad
        if not math.isfinite(ticks) or not model.min_value <= round(ticks) <= model.max_value:
            raise ValueError(
                f"servo {servo_id}: start position {position} rad is outside "
                f"{model.min_rad:.3f}..{model.max_rad:.3f} rad of {model.name}"
            )
        self.model = model
        self.registers = registers = Registers(model)
        self.memory = registers.memory
        self.motor = Motor(float(round(ticks)))
        self.hardware_error = 0
        self.shutdown = False
        self.watchdog_tripped = False
        self.last_packet = now
        self.last_update = now
        self.hand: Hand | None = None
        self._hand_epoch = 0.0
        self._boot = now
        self._ticks_per_rad = model.ticks_per_rad
        self._torque_at = registers.item("Torque Enable").address
        self._id_at = registers.item("ID").address
        self._level_at = registers.item("Status Return Level").address
        self._goal = registers.item("Goal Position")
        self._watchdog = registers.find("Bus Watchdog")
        self._registered_at = registers.find("Registered Instruction")
        self._ranges = defaults.ranges(model)
        self.line = line = Line(model, registers)
        #: Write held by REG_WRITE until ACTION: (address, data), or None.
        self.registered: tuple[int, bytes] | None = None
        self._published = tuple(map(registers.find, _PUBLISHED))
        self._tick = registers.find("Realtime Tick")
        self._plans: dict[tuple[int, int], WritePlan] = {}
        self._stale = False  # Present/Moving items behind the motor
        # Cached from the control table (see _recache).
        self._id = -1
        self._watchers: list[Callable[[], None]] = []
        self._goal_ticks = 0
        self._watchdog_period = 0.0  # s; 0 when disarmed or tripped
        self._limits: tuple[int, int] | None = None
        self._profile_limits: tuple[float, float] | None = None
        self.restore_factory(servo_id, firmware_version)
        try:
            line.configure(baudrate, protocol, self._ranges.get("Protocol Type", frozenset()))
        except ValueError as exc:
            raise ValueError(f"servo {servo_id}: {exc}") from None
        #: The protocol it speaks on the wire now (1 or 2); follows ``line`` at ``settle``.
        self.protocol = line.protocol

    # ---- control-table access -------------------------------------------------------------

    def get(self, name: str) -> int:
        """Value of a control-table item (signed items sign-extended), without motor update."""
        if self._stale:
            self._publish()
        self._publish_tick()
        return self.registers.value(self.registers.item(name))

    def set(self, name: str, value: int) -> None:
        """Store a control-table item directly (no write rules), e.g. for test setup.

        A Baud Rate or Protocol Type set this way applies at once.
        """
        if self._stale:
            self._publish()
        item = self.registers.item(name)
        self.registers.store(item, value)
        self._recache()
        if item in (self.line.baud_item, self.line.protocol_item):
            if item == self.line.baud_item:
                self.line.follow = False
            self.settle()

    @property
    def servo_id(self) -> int:
        """Present ID (the ID item can be rewritten over the bus)."""
        return self._id

    def watch(self, callback: Callable[[], None]) -> None:
        """Have ``callback()`` called whenever the ID, the baud rate or the protocol the servo
        answers to changes (an ID at once, the other two after the status packet)."""
        self._watchers.append(callback)

    def _changed(self) -> None:
        for callback in self._watchers:
            callback()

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
            self._changed()

    # ---- the line: baud rate and protocol ----------------------------------------------------

    @property
    def baudrate(self) -> float | None:
        """The rate it listens at, bit/s; None while it follows the port."""
        return self.line.baudrate

    def settle(self) -> None:
        """Start using the Baud Rate and Protocol Type in the control table (the bus calls it
        after the status packet of the instruction that changed them)."""
        if self.line.settle():
            self.protocol = self.line.protocol
            self._changed()

    # ---- power-up values -----------------------------------------------------------------------

    def restore_factory(self, servo_id: int, firmware_version: int) -> None:
        """Every control-table item to its factory value, with ``servo_id`` as the ID (the
        motor stays where it is; the bus line changes only at ``settle``)."""
        self.memory[:] = bytes(len(self.memory))
        values = defaults.power_up_values(
            self.model, servo_id, firmware_version, round(self.motor.position)
        )
        for name, value in values.items():
            self.registers.store(self.registers.item(name), value)
        self._recache()
        self._stale = True
        self._changed()  # the baud rate and protocol may be new

    def _position_limits(self) -> tuple[int, int]:
        if self._limits is None:
            find, value = self.registers.find, self.registers.value
            low = find("Min Position Limit") or find("CW Angle Limit")
            high = find("Max Position Limit") or find("CCW Angle Limit")
            model = self.model
            self._limits = (
                value(low) if low else model.min_value,
                value(high) if high else model.max_value,
            )
        return self._limits

    # ---- motion ------------------------------------------------------------------------------

    def set_hand(self, hand: Hand | None, epoch: float | None = None) -> None:
        """Let ``hand(t) -> rad`` turn the joint while torque is off (None: let go).

        Parameters
        ----------
        hand : callable or None
            Position, rad, at ``t`` seconds since ``epoch``.
        epoch : float, optional
            Bus time at which ``t`` is 0; default the servo's last update.
        """
        self.hand = hand
        self._hand_epoch = self.last_update if epoch is None else epoch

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
            self._free(until, dt)
            return
        goal = self._goal_ticks
        if motor.velocity == 0.0 and motor.position == goal:
            return  # resting on the goal: the profile would leave it there
        velocity, acceleration = self._profile_limits or self._profile()
        motor.advance(goal, dt, velocity, acceleration)

    def _free(self, until: float, dt: float) -> None:
        """Torque off: the joint stays put, or goes where the hand takes it."""
        motor = self.motor
        rad = self.hand(until - self._hand_epoch) if self.hand is not None else math.nan
        if not math.isfinite(rad):
            motor.stop()
            return
        model = self.model
        ticks = min(max(model.zero + rad * self._ticks_per_rad, model.min_value), model.max_value)
        motor.velocity = (ticks - motor.position) / dt
        motor.position = ticks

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
        torque = self.memory[self._torque_at] == 1
        if moving is not None:
            in_motion = motor.velocity != 0 or position != self._goal_ticks
            store(moving, int(in_motion and torque))
        rad_s = motor.velocity / self._ticks_per_rad
        if velocity is not None:
            store(velocity, present_velocity(rad_s))
        elif speed is not None:
            store(speed, present_speed(self.model.name, rad_s))
        if error_status is not None:
            store(error_status, self.hardware_error)

    def _publish_tick(self) -> None:
        """Realtime Tick: ms since power-up, modulo 32 768 (e-manual, Realtime Tick); stored
        only when something reads it, as no instruction depends on it."""
        tick = self._tick
        if tick is not None:
            self.registers.store(tick, int((self.last_update - self._boot) * 1000 + 1e-6) % 32768)

    def continue_at(self, now: float) -> None:
        """Carry on from bus time ``now`` on a new clock, as if no time had passed: the hand's
        time and Realtime Tick go on from where they were."""
        shift = now - self.last_update
        self._hand_epoch += shift
        self._boot += shift
        self.last_update = self.last_packet = now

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
        return code | (self.hardware_error & _PROTOCOL1_HARDWARE_BITS)

    def ping_params(self) -> bytes:
        """Protocol 2.0 ping reply: model number (LE) and firmware version."""
        return self.memory[0:2] + bytes([self.get("Firmware Version")])

    def read(self, address: int, length: int, now: float) -> tuple[Refusal | None, bytes]:
        """Read ``length`` bytes from ``address`` after bringing the motor up to ``now``."""
        if length < 1 or address + length > len(self.memory):
            return Refusal.ACCESS, b""
        self.update(now)
        self._publish()
        tick = self._tick
        if (
            tick is not None
            and address < tick.address + tick.size
            and tick.address < address + length
        ):
            self._publish_tick()
        return None, bytes(self.memory[address : address + length])

    def write(self, address: int, data: bytes, now: float) -> Refusal | None:
        """Write ``data`` at ``address`` following the servo's rules; None when accepted."""
        if now != self.last_update or now != self.last_packet:  # else update() has no work
            self.update(now)
        end = address + len(data)
        if not data or end > len(self.memory):
            return Refusal.ACCESS
        plan = self._plans.get((address, len(data)))
        if plan is None:
            plan = self._plans[address, len(data)] = plan_write(
                self.registers, address, len(data), self._torque_at, self._ranges
            )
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
        refusal = Refusal.RANGE if out_of_range(plan, values) else self._check(values)
        if refusal is not None:
            return refusal
        self.memory[address:end] = data
        if plan.recache:
            self._recache()
        if plan.line:
            self.line.written(values)
            self._changed()  # the bus settles the new line after the status packet
        self._react(values)
        return None

    def _check(self, values: dict[str, int]) -> Refusal | None:
        if "Goal Position" in values:
            goal = values["Goal Position"]
            if self._goal.signed and goal >= 1 << 31:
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
        if "Torque Enable" in values:
            self.motor.stop()  # off: let go; on: hold from rest, whatever a hand was doing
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
        """Reboot: RAM area (from Torque Enable up) back to defaults, hardware error cleared,
        torque off, Realtime Tick from 0."""
        self.update(now)
        self.registered = None
        self.hardware_error = 0
        self.shutdown = False
        self.watchdog_tripped = False
        self.motor.stop()
        ram = self._torque_at
        values = defaults.power_up_values(
            self.model, self.servo_id, self.get("Firmware Version"), round(self.motor.position)
        )
        self.memory[ram:] = bytes(len(self.memory) - ram)
        for name, value in values.items():
            item = self.registers.item(name)
            if item.address >= ram:
                self.registers.store(item, value)
        self._recache()
        self._boot = self.last_packet = now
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
        if self.model.protocol == 1 and not bit & _PROTOCOL1_HARDWARE_BITS:
            raise ValueError(f"servo {self.servo_id}: Protocol 1.0 has no {cause!r} error bit")
        self.hardware_error |= bit
        shutdown = self.registers.find("Shutdown")
        if shutdown is None or bit & self.registers.value(shutdown):
            self.shutdown = True
            self.set("Torque Enable", 0)
            self.motor.stop()
        self._stale = True
