"""``trajgen setup``: give one servo at a time its id, baud rate and the settings streaming needs.

Exactly one servo may be connected: the search (``drivers.dynamixel.search``) finds it at any
rate and protocol, and anything else answering (another servo, garbled replies of servos that
share an id) is refused before a byte is written. With torque off, setup offers Return Delay
Time 0 and position mode where they differ, writes the id, the baud rate and the protocol
(EEPROM; each takes effect after the servo's reply), and pings the servo at its new settings.
With a waypoint file it does so for each joint in turn, asking the user to connect only that
joint's servo, and scans the whole chain at the end.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

from drivers.bus import ServoInfo
from drivers.control_table import known_models, load_model
from drivers.dynamixel import DynamixelBus
from drivers.dynamixel.baud import register_value
from drivers.dynamixel.search import Found, search
from trajgen.bringup.prompt import EndOfInput, Prompter
from trajgen.bringup.scan import nothing_found, run_scan, search_progress, where_searched
from trajgen.bringup.table import line_name
from trajgen.buses import open_bus
from trajgen.config import DEFAULT_BAUDRATE, Plan
from trajgen.stream.session import MODE_NAMES, POSITION_MODES

__all__ = ["Target", "run_setup_file", "run_setup_one"]

#: How long a servo may take to answer at its new settings (s): an EEPROM write takes a moment.
ANSWER_WITHIN_S = 2.0
_MODES = MODE_NAMES | POSITION_MODES


@dataclass(frozen=True)
class Target:
    """What one servo is to become.

    Attributes
    ----------
    servo_id : int
        Its id.
    baudrate : int
        Its baud rate.
    protocol : int or None
        Its protocol (where the model has Protocol Type), None to keep the one it speaks.
    model : int or None
        The model number it must be (a file's ``model``), None for any.
    joint : str or None
        The joint it drives, for messages.
    """

    servo_id: int
    baudrate: int
    protocol: int | None = None
    model: int | None = None
    joint: str | None = None


class Refused(Exception):
    """What is connected cannot be set up as asked; nothing was written. ``code`` is the exit
    status: 1 when no servo answers, 2 otherwise."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


class NotConfirmed(Exception):
    """The servo did not answer at its new settings (exit 1)."""


def _who(servo: Found) -> str:
    model = f" {servo.model_name}" if servo.model_number else ""
    return f"id {servo.id}{model} at {line_name(servo.baudrate, servo.protocol)}"


def find_one(bus: DynamixelBus, port: str) -> Found:
    """The one servo connected, found at any rate and protocol.

    Raises
    ------
    Refused
        No servo (code 1), or more than one answering: several found, or garbled replies
        (servos sharing an id answer over each other), all named.
    """
    progress = search_progress()
    report = search(bus, locate=False, details=False, progress=progress)
    if progress is not None:
        sys.stderr.write("\r\x1b[K")
    if not report.servos and not report.garbled:
        raise Refused(nothing_found(port, where_searched(None, None)), code=1)
    if len(report.servos) == 1 and not report.garbled:
        return report.servos[0]
    named = [_who(servo) for servo in report.servos]
    named += [
        f"garbled replies at {line_name(*place)} (servos sharing an id answer over each other)"
        for place in report.garbled
    ]
    raise Refused(
        f"setup needs exactly one servo connected, and more than one answers: {'; '.join(named)}"
        "; connect only the servo to set up; nothing was written"
    )


def set_up(bus: DynamixelBus, found: Found, target: Target, prompter: Prompter) -> ServoInfo:
    """Give the servo ``found`` the settings of ``target``; return what answers at them.

    Raises
    ------
    Refused
        A model other than the target's, a rate or protocol the model cannot take (checked
        before anything is written).
    NotConfirmed
        If the servo does not answer at its new settings.
    EndOfInput
        If stdin ends at a confirmation.
    """
    out = prompter.stdout
    bus.use_line(found.baudrate, found.protocol)
    info = bus.ping([found.id]).get(found.id)
    if info is None:
        raise Refused(f"servo {_who(found)} stopped answering; nothing was written", code=1)
    model = load_model(info.model_number)
    if target.model is not None and info.model_number != target.model:
        raise Refused(
            f"{_for(target)}the file names model {known_models().get(target.model)} "
            f"({target.model}), but the servo connected is a {model.name} ({model.number}); "
            "nothing was written"
        )
    protocol = target.protocol or found.protocol
    if protocol != found.protocol and not model.has("Protocol Type"):
        raise Refused(f"{model.name} speaks only Protocol {found.protocol}.0; nothing was written")
    try:
        register_value(model, target.baudrate)
    except ValueError as exc:
        raise Refused(f"{exc}; nothing was written") from None
    servo_id = found.id
    bus.torque([servo_id], False)  # EEPROM items are writable with torque off only
    _streaming_settings(bus, servo_id, prompter)
    changes = []
    if target.servo_id != servo_id:
        bus.set_id(servo_id, target.servo_id)
        changes.append(f"id {servo_id} -> {target.servo_id}")
    if target.baudrate != found.baudrate:
        bus.set_baudrate([target.servo_id], target.baudrate)
        bus.use_line(target.baudrate)
        changes.append(f"{found.baudrate} -> {target.baudrate} baud")
    if protocol != found.protocol:
        bus.write_item([target.servo_id], "Protocol Type", protocol)
        bus.use_line(protocol=protocol)
        changes.append(f"Protocol {found.protocol}.0 -> {protocol}.0")
    answer = _answer(bus, target.servo_id)
    now = f"id {target.servo_id} at {line_name(target.baudrate, protocol)}"
    if answer is None:
        raise NotConfirmed(
            f"{_for(target)}the servo does not answer as {now} after the change; "
            f"trajgen scan --port {bus.port} finds where it is"
        )
    done = ", ".join(changes) if changes else "its id, rate and protocol were already so"
    out.write(f"{_for(target)}{model.name} set ({done}): it answers as {now}\n")
    return answer


def _streaming_settings(bus: DynamixelBus, servo_id: int, prompter: Prompter) -> None:
    """Offer what streaming wants where the servo differs: replies without the factory
    Return Delay Time (500 us on X series, a share of every feedback tick), position mode."""
    delay = bus.return_delay_us([servo_id])[servo_id]
    if delay and prompter.confirm(
        f"servo {servo_id}: Return Delay Time is {delay} us; set it to 0, so that every reply "
        f"comes {delay} us sooner?"
    ):
        bus.set_return_delay([servo_id], 0)
    mode = bus.operating_modes([servo_id])[servo_id]
    if mode != 3 and prompter.confirm(
        f"servo {servo_id}: it is in {_MODES.get(mode, 'another')} mode (Operating Mode {mode}); "
        "set position mode (3), the mode trajgen streams in?"
    ):
        bus.set_position_mode([servo_id])


def _for(target: Target) -> str:
    return f"joint '{target.joint}': " if target.joint else ""


def _answer(bus: DynamixelBus, servo_id: int) -> ServoInfo | None:
    deadline = time.monotonic() + ANSWER_WITHIN_S
    while True:
        info = bus.ping([servo_id]).get(servo_id)
        if info is not None or time.monotonic() > deadline:
            return info
        time.sleep(0.05)


def run_setup_one(port: str, target: Target, prompter: Prompter) -> int:
    """``setup --port P --id N``: the one servo connected gets ``target``'s settings."""
    prompter.require_answers("setup")
    with open_bus(port, DEFAULT_BAUDRATE) as bus:
        try:
            set_up(bus, find_one(bus, port), target, prompter)
        except (Refused, NotConfirmed) as exc:
            print(f"trajgen: error: {exc}", file=sys.stderr)
            return exc.code if isinstance(exc, Refused) else 1
        except EndOfInput:
            print("trajgen: setup: stopped at the end of input", file=sys.stderr)
            return 1
    return 0


def run_setup_file(
    plan: Plan, port: str, baudrate: int | None, protocol: int | None, prompter: Prompter
) -> int:
    """``setup FILE --port P``: each joint's servo in turn, connected alone; then the chain."""
    plan.require_ids()
    prompter.require_answers("setup")
    rate = baudrate or plan.baudrate
    out = prompter.stdout
    with open_bus(port, DEFAULT_BAUDRATE) as bus:
        for joint in plan.joints:
            target = Target(joint.id, rate, protocol, joint.model, joint.name)
            ask = f"connect only '{joint.name}' (id {joint.id}) and press Enter"
            while True:
                try:
                    answered = prompter.wait(ask)
                    set_up(bus, find_one(bus, port), target, prompter)
                    break
                except Refused as exc:
                    if not answered:  # --yes at the end of input: nobody to fix it
                        print(f"trajgen: error: {exc}", file=sys.stderr)
                        return exc.code
                    out.write(f"{exc}\n")
                    ask = f"connect only '{joint.name}' and press Enter to try again"
                except NotConfirmed as exc:
                    print(f"trajgen: error: {exc}", file=sys.stderr)
                    return 1
                except EndOfInput:
                    print(
                        f"trajgen: setup: stopped at the end of input, before joint "
                        f"'{joint.name}' was set",
                        file=sys.stderr,
                    )
                    return 1
    try:
        prompter.wait(f"connect all {len(plan.joints)} servos and press Enter")
    except EndOfInput:
        print("trajgen: setup: stopped at the end of input", file=sys.stderr)
        return 1
    out.flush()
    return run_scan(port, rate, protocol, None, plan)
