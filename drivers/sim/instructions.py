"""Factory Reset and Clear on a simulated servo (ROBOTIS e-manual, Protocol 2.0 / 1.0).

Factory Reset returns the control table to its factory values and the servo reboots. Its option
(Protocol 2.0) keeps some items: 0xFF resets all, 0x01 all but the ID, 0x02 all but the ID and
the baud rate; Protocol 1.0's Reset has no option and resets all. A broadcast Factory Reset with
0xFF is ignored (from MX(2.0) / X-series firmware 42). The status packet goes out under the old
ID at the old rate; the new ones apply after it.

Clear with option 0x01 and the fixed bytes 44 58 4C 22 brings a multi-turn Present Position back
within one turn; it fails with Result Fail while the servo moves. It exists on MX(2.0) and X
series (firmware 42 and later); other models answer an Instruction Error.
"""

from __future__ import annotations

from drivers.sim.servo import SimServo
from drivers.sim.writes import Refusal

RESET_ALL, RESET_KEEP_ID, RESET_KEEP_ID_BAUD = 0xFF, 0x01, 0x02
CLEAR_POSITION = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])


def factory_reset(servo: SimServo, option: int | None, now: float) -> Refusal | None:
    """Reset ``servo`` (``option`` None: Protocol 1.0's Reset); None when done.

    An option other than the three gets a Data Range Error (the simulator's choice: the
    e-manual lists no others). The new ID, baud rate and protocol apply at ``servo.settle()``.
    """
    if option not in (None, RESET_ALL, RESET_KEEP_ID, RESET_KEEP_ID_BAUD):
        return Refusal.RANGE
    servo.update(now)
    line = servo.line
    keep_id = option in (RESET_KEEP_ID, RESET_KEEP_ID_BAUD)
    kept_baud = None
    if option == RESET_KEEP_ID_BAUD and line.baud_item is not None:
        kept_baud = servo.registers.value(line.baud_item)
    servo.restore_factory(servo.servo_id if keep_id else 1, servo.get("Firmware Version"))
    if kept_baud is not None:
        servo.registers.store(line.baud_item, kept_baud)
    else:
        line.follow = False  # back at the factory rate, whatever the port runs at
    servo.reboot(now)
    return None


def has_clear(servo: SimServo) -> bool:
    """Whether the model knows the Clear instruction (MX(2.0) and X series; the XL-320 has a
    Protocol 2.0 firmware of its own, without it)."""
    name, protocol = servo.model.name, servo.model.protocol
    return protocol == 2 and name.startswith(("X", "2X", "MX")) and not name.startswith("XL320")


def clear(servo: SimServo, params: bytes, now: float) -> Refusal | None:
    """Clear: see the module docstring; anything but option 0x01 gets a Data Range Error."""
    if not has_clear(servo):
        return Refusal.INSTRUCTION
    if params != CLEAR_POSITION:
        return Refusal.RANGE
    servo.update(now)
    motor, model = servo.motor, servo.model
    if motor.velocity != 0.0:
        return Refusal.RESULT_FAIL
    turn = model.max_value - model.min_value + 1
    motor.position = (motor.position - model.min_value) % turn + model.min_value
    return None
