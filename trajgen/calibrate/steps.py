"""The three hand steps of ``trajgen calibrate``, on a bus whose torque is off.

1. zero pose: one reading of every servo;
2. per joint, a move in its positive direction: the sign of its servo's motion;
3. a sweep of every joint through its whole range: the extremes, polled with a live line.

The bus is read with identity calibration, so every angle here is the servo's own (rad).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drivers.errors import CommunicationError
from trajgen.calibrate.maths import (
    MIN_MOTION,
    JointCalibration,
    Sweep,
    calibrate_joint,
    inverted_from_motion,
    measured_range,
)
from trajgen.config import UNITS, Joint

__all__ = ["Positions", "Prompter", "measure"]

#: Failed polls in a row tolerated while waiting for Enter (a second at 25 Hz): a dropped reply
#: is skipped, a servo that stays silent is an error.
MAX_POLL_FAILURES = 25
#: Attempts of a reading that a step needs (at Enter).
READ_ATTEMPTS = 3


class Positions(Protocol):
    """What the steps need of a bus: present positions, in rad."""

    def read_positions(self, ids: Sequence[int]) -> dict[int, float]: ...


class Prompter(Protocol):
    """What the steps need of a terminal (:class:`trajgen.prompts.Terminal`)."""

    def say(self, text: str = "") -> None: ...

    def wait_for_enter(self, prompt: str, poll: Callable[[], str] | None = None) -> None: ...


def _read(bus: Positions, ids: Sequence[int]) -> dict[int, float]:
    for attempt in range(READ_ATTEMPTS):
        try:
            return bus.read_positions(ids)
        except CommunicationError:
            if attempt == READ_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


class _Poller:
    """Reads every servo for a live line, skipping a few dropped replies."""

    def __init__(self, bus: Positions, ids: Sequence[int], sweep: Sweep) -> None:
        self.bus, self.ids, self.sweep = bus, ids, sweep
        self.failures = 0
        self.last: dict[int, float] = {}

    def __call__(self) -> dict[int, float] | None:
        try:
            angles = self.bus.read_positions(self.ids)
        except CommunicationError:
            self.failures += 1
            if self.failures >= MAX_POLL_FAILURES:
                raise
            return None
        self.failures = 0
        self.sweep.add(angles)
        self.last = angles
        return angles


def measure(
    bus: Positions,
    joints: Sequence[Joint],
    zero: NDArray[np.float64],
    zero_text: str,
    units: str,
    margin: float,
    terminal: Prompter,
) -> list[JointCalibration]:
    """Walk the user through the three steps; return each joint's calibration.

    Parameters
    ----------
    bus
        Read with identity calibration; torque off.
    joints
        The file's joints, each with an id.
    zero : ndarray, shape (J,)
        The joint values (file units) of the zero pose; ``zero_text`` describes it.
    units : {"deg", "rad"}
    margin : float
        Kept inside each end of the measured range (file units).
    terminal
        Where the prompts go.

    Raises
    ------
    drivers.errors.BusError
        If the bus fails (a servo silent for :data:`MAX_POLL_FAILURES` polls).
    trajgen.prompts.InputClosed
        If the input ends.
    """
    ids = [j.id for j in joints]
    sweep = Sweep(ids)
    poller = _Poller(bus, ids, sweep)
    show = _Shown(units)

    terminal.say()
    terminal.say(f"Step 1 of 3: the zero pose ({zero_text}).")
    terminal.wait_for_enter("Put the arm in its zero pose and press Enter")
    at_zero = _read(bus, ids)
    sweep.add(at_zero)

    terminal.say()
    terminal.say(
        "Step 2 of 3: directions. Move each joint the way its angle grows in your waypoints."
    )
    inverted = {j.id: _direction(bus, j, ids, sweep, poller, show, terminal) for j in joints}

    terminal.say()
    terminal.say(f"Step 3 of 3: the range (limits keep {show.angle(margin)} inside each end).")

    def measured(j: Joint, value: float) -> tuple[float, float, float]:
        return measured_range(
            value, at_zero[j.id], inverted[j.id], sweep.low[j.id], sweep.high[j.id], units
        )

    def live() -> str:
        poller()
        parts = []
        for j, value in zip(joints, zero, strict=True):
            _, low, high = measured(j, value)
            parts.append(f"{j.name} {show.number(low)}..{show.number(high)}")
        return "  " + "  ".join(parts) + f" {units}"

    prompt = "Move every joint through its whole range, then press Enter"
    while True:
        terminal.wait_for_enter(prompt, live)
        sweep.add(_read(bus, ids))
        found = {
            j.id: calibrate_joint(
                j.name,
                j.id,
                zero_value=value,
                zero_servo=at_zero[j.id],
                inverted=inverted[j.id],
                servo_min=sweep.low[j.id],
                servo_max=sweep.high[j.id],
                margin=margin,
                units=units,
            )
            for j, value in zip(joints, zero, strict=True)
        }
        short = [j for j in joints if found[j.id] is None]
        if not short:
            return [found[j.id] for j in joints]
        for j in short:
            span = (sweep.high[j.id] - sweep.low[j.id]) / UNITS[units]
            terminal.say(
                f"  '{j.name}' (id {j.id}) moved through {show.angle(span)}: limits need more "
                f"than twice the margin ({show.angle(2 * margin)}); move it through its whole "
                "range"
            )
        prompt = "Move those joints through their whole range, then press Enter"


def _direction(
    bus: Positions,
    joint: Joint,
    ids: Sequence[int],
    sweep: Sweep,
    poller: _Poller,
    show: _Shown,
    terminal: Prompter,
) -> bool:
    """Step 2 for one joint: ``inverted``, asking again until its servo turned enough."""
    start = _read(bus, ids)
    sweep.add(start)
    name = f"'{joint.name}' (id {joint.id})"

    def live() -> str:
        angles = poller()
        if angles is None:
            return f"  {name}: no reply"
        return f"  {name}: servo turned {show.servo(angles[joint.id] - start[joint.id])}"

    while True:
        terminal.wait_for_enter(f"Move {name} in its positive direction and press Enter", live)
        now = _read(bus, ids)
        sweep.add(now)
        motion = now[joint.id] - start[joint.id]
        inverted = inverted_from_motion(motion)
        if inverted is not None:
            break
        terminal.say(
            f"  {name} did not move: its servo turned {show.servo(motion)}, and needs more "
            f"than {math.degrees(MIN_MOTION):g} deg to tell the direction; try again"
        )
    others = [(abs(now[i] - start[i]), i) for i in ids if i != joint.id]
    others = [(turned, i) for turned, i in others if turned > abs(motion)]
    terminal.say(
        f"  {name}: servo turned {show.servo(motion)}: "
        + ("inverted (the joint turns against the servo)" if inverted else "not inverted")
    )
    if others:
        turned, other = max(others)
        terminal.say(
            f"  note: servo id {other} turned more ({math.degrees(turned):.1f} deg); if that was "
            f"{name}, the file's ids are wrong: stop with Ctrl-C"
        )
    return inverted


class _Shown:
    """Angles as the user reads them."""

    def __init__(self, units: str) -> None:
        self.units = units

    def number(self, value: float) -> str:
        digits = 1 if self.units == "deg" else 3
        return f"{round(value, digits) + 0.0:.{digits}f}"  # + 0.0: never show -0.0

    def angle(self, value: float) -> str:
        return f"{self.number(value)} {self.units}"

    @staticmethod
    def servo(rad: float) -> str:
        return f"{math.degrees(rad):+.1f} deg"
