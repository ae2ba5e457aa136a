"""``trajgen calibrate``: each joint's offset, direction and limits, measured by hand.

With torque off the user puts the arm in its zero pose, turns each joint in its positive
direction, and moves every joint through its whole range (:mod:`trajgen.calibrate.steps`);
the maths is in :mod:`trajgen.calibrate.maths`, the file edit in
:mod:`trajgen.calibrate.yamlfile`. Everything that can be refused (the file, the output, a
missing terminal, the port, a missing servo) is refused before torque goes off.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TextIO

from drivers.dynamixel import DynamixelBus
from drivers.errors import PortOpenError
from trajgen.calibrate.maths import DECIMALS, JointCalibration, parse_angle, zero_pose
from trajgen.calibrate.steps import measure
from trajgen.calibrate.yamlfile import (
    EditError,
    backup_path,
    calibrated_text,
    check_writable,
    write_calibrated,
)
from trajgen.config import UNITS, Plan, load_plan, parse_plan
from trajgen.errors import ConfigError
from trajgen.files import MAX_SOURCE_BYTES
from trajgen.prompts import Terminal, is_terminal

__all__ = ["CalibrationRefused", "Request", "calibrate_file", "open_bus", "table_lines"]


class CalibrationRefused(Exception):
    """Calibration cannot start or its result cannot be written; one line, nothing written."""


@dataclass(frozen=True)
class Request:
    """What the user asked for (the command line's options).

    Attributes
    ----------
    path : str
        The waypoint file.
    port : str
        Serial device or pyserial URL.
    baudrate, protocol : int
        The bus's speed and Dynamixel protocol.
    zero : str
        The zero pose: ``zero``, ``first``, ``last`` or a waypoint index.
    margin : str
        Kept inside each end of the measured range, with its unit (``5deg``).
    output : str or None
        A new file to write instead of editing ``path`` in place.
    yes : bool
        Write without asking.
    """

    path: str
    port: str
    baudrate: int | None = None
    protocol: int = 2
    zero: str = "zero"
    margin: str = "5deg"
    output: str | None = None
    yes: bool = False


def open_bus(port: str, baudrate: int, protocol: int) -> DynamixelBus:
    """The bus that calibration reads, with identity calibration: servo angles in rad."""
    return DynamixelBus(port, baudrate, protocol)


def _load(path: str) -> tuple[Plan, bytes, str]:
    """The plan, and the file's bytes and text exactly as they will be edited."""
    load_plan(path)  # every problem with the file, as trajgen validate reports it
    with open(path, "rb") as handle:
        original = handle.read(MAX_SOURCE_BYTES + 1)
    try:
        source = original.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError:
        raise CalibrationRefused(f"{path}: changed while it was being read; try again") from None
    return parse_plan(path, source), original, source


def _placeholders(plan: Plan) -> list[JointCalibration]:
    """The file's present calibration as results, for the dry edit made before starting."""
    return [
        JointCalibration(j.name, j.id, j.offset, j.inverted, -1.0, 1.0, -1.0, 1.0)
        for j in plan.joints
    ]


def calibrate_file(request: Request, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout) -> int:
    """Run the whole command: checks, the three steps, the table, the confirmation, the write.

    Returns
    -------
    int
        0 when written or when the user answered no.

    Raises
    ------
    CalibrationRefused
        For anything refused, before torque goes off or after (nothing written).
    trajgen.errors.ConfigError, trajgen.files.OutputPathError
        For a bad waypoint file or output path.
    drivers.errors.BusError
        If the bus fails during the steps.
    trajgen.prompts.InputClosed
        If the terminal's input ends.
    """
    if not request.port:
        raise CalibrationRefused(
            "--port is empty; give a serial device (/dev/ttyUSB0) or a sim:// URL"
        )
    plan, original, source = _load(request.path)
    for index, joint in enumerate(plan.joints):
        if joint.id is None:
            raise ConfigError(
                plan.source,
                plan.joint_line(index),
                f"joint '{joint.name}' has no servo id; give it an 'id' to calibrate it",
            )
    try:
        margin = parse_angle(request.margin) / UNITS[plan.units]
        zero, zero_text = zero_pose(plan, request.zero)
    except ValueError as exc:
        raise CalibrationRefused(str(exc)) from None
    check_writable(plan.source, request.output)
    try:
        calibrated_text(plan.source, source, _placeholders(plan))
    except EditError as exc:
        raise CalibrationRefused(f"{exc}; nothing was sent to the servos") from None
    if not is_terminal(stdin):
        raise CalibrationRefused(
            "calibrate needs a terminal: you move the arm and press Enter at each step, and "
            "stdin is not a terminal; nothing was sent to the servos"
        )
    try:
        bus = open_bus(request.port, request.baudrate or plan.baudrate, request.protocol)
    except (PortOpenError, ValueError) as exc:
        raise CalibrationRefused(str(exc)) from None
    terminal = Terminal(stdin, stdout)
    torque_off = False
    try:
        with bus:
            torque_off = _release(bus, plan, terminal)
            results = measure(bus, plan.joints, zero, zero_text, plan.units, margin, terminal)
        return _finish(request, plan, original, source, results, terminal)
    finally:
        if torque_off:
            terminal.say(
                "Torque is off on every joint and stays off: the arm is in your hands "
                "(trajgen stream turns it on)."
            )
        terminal.close()


def _release(bus: DynamixelBus, plan: Plan, terminal: Terminal) -> bool:
    """Find every joint's servo, then turn torque off (asking first where it is on)."""
    ids = [j.id for j in plan.joints]
    found = bus.ping(ids)
    for joint in plan.joints:
        info = found.get(joint.id)
        if info is None:
            raise CalibrationRefused(
                f"{bus.port}: no answer from servo id {joint.id} ({joint.name}); nothing was sent"
            )
        if info.firmware < 0:
            raise CalibrationRefused(
                f"servo id {joint.id} ({joint.name}): {info.model_name} has no known control "
                "table; nothing was sent"
            )
    holding = [i for i, on in bus.torque_enabled(ids).items() if on]
    if holding:
        terminal.wait_for_enter(
            f"Torque is on (ids {', '.join(map(str, holding))}). Hold the arm: it goes limp "
            "when torque goes off. Press Enter to turn it off"
        )
    bus.torque(ids, False)
    terminal.say(f"Torque is off on every joint (ids {', '.join(map(str, ids))}): the arm is free.")
    return True


def table_lines(results: list[JointCalibration], units: str) -> list[str]:
    """The calibration as a table, in the file's units."""
    width = max(5, *(len(r.name) for r in results))
    decimals = DECIMALS[units]
    lines = [
        f"  {'joint':<{width}}  {'id':>3}  {'offset':>9}  {'inverted':>8}  {'min':>9}  "
        f"{'max':>9}  measured ({units})"
    ]
    for r in results:
        lines.append(
            f"  {r.name:<{width}}  {r.id:>3}  {r.offset:>9.{decimals}f}  "
            f"{str(r.inverted).lower():>8}  {r.min:>9.{decimals}f}  {r.max:>9.{decimals}f}  "
            f"{r.measured_min:.{decimals}f}..{r.measured_max:.{decimals}f}"
        )
    return lines


def _finish(
    request: Request,
    plan: Plan,
    original: bytes,
    source: str,
    results: list[JointCalibration],
    terminal: Terminal,
) -> int:
    terminal.say()
    terminal.say(f"Calibration of {plan.source} (offset, min, max in {plan.units}):")
    for line in table_lines(results, plan.units):
        terminal.say(line)
    try:
        text = calibrated_text(plan.source, source, results)
        parse_plan(plan.source, text)
    except EditError as exc:
        raise CalibrationRefused(f"{exc}; nothing written") from None
    except ConfigError as exc:
        raise CalibrationRefused(
            f"{plan.source}: with these limits the file would not load: {exc.message}; nothing "
            "written (move the joint further in step 3, take a smaller --margin, or change the "
            "waypoints)"
        ) from None
    target = request.output or plan.source
    kept = "" if request.output else f" (the original kept as {backup_path(plan.source)})"
    if not request.yes and not terminal.confirm(f"Write them into {target}{kept}?"):
        terminal.say("Nothing written.")
        return 0
    try:
        written = write_calibrated(plan.source, original, text, request.output)
    except EditError as exc:
        raise CalibrationRefused(str(exc)) from None
    except OSError as exc:
        raise CalibrationRefused(f"{target}: cannot write: {exc.strerror or exc}") from None
    terminal.say(f"Wrote {written[0]}{kept}. Check it: trajgen validate {written[0]}")
    return 0
