"""One recording, from the servos' check to the torque put back: the order that keeps the arm
safe.

Nothing changes on the bus until every servo has answered and the user has confirmed; from the
first torque change on, every way out (the end, Ctrl-C, an error) puts the taught joints back
to holding their pose, unless asked to leave them free.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan
from trajgen.record.capture import Captured, RawLog, record_demonstration, record_keyframes
from trajgen.record.reading import PositionReader
from trajgen.record.terminal import Keys, StopFlag
from trajgen.record.torque import TorqueKeeper

__all__ = ["RecordOptions", "SetupRefused", "Taught", "check_servos", "free_ids", "teach"]

#: Operating modes in which a goal position holds the servo (X-series numbering).
POSITION_MODES = {3: "position", 4: "extended position", 5: "current-based position"}
MODE_NAMES = {0: "current", 1: "velocity", 2: "position", 16: "PWM"}


class SetupRefused(Exception):
    """The recording cannot start; nothing on the bus has changed."""


@dataclass(frozen=True)
class RecordOptions:
    """How to record (see ``trajgen record --help``).

    free : joint names to teach with torque off; None for every joint.
    release : leave the taught joints' torque off at the end.
    confirm : ask before turning torque off.
    continuous : record a demonstration at ``rate_hz`` instead of keyframes.
    dt : keyframes: fixed seconds between waypoints instead of the time between presses.
    duration : demonstration: seconds after which it ends by itself.
    tolerance : demonstration: per joint, in file units, the fit's bound.
    max_failures : failed reads in a row that end the recording.
    """

    free: tuple[str, ...] | None = None
    release: bool = False
    confirm: bool = True
    continuous: bool = False
    dt: float | None = None
    rate_hz: float = 50.0
    duration: float | None = None
    tolerance: NDArray[np.float64] | None = None
    max_failures: int = 5


@dataclass
class Taught:
    """What a recording gave.

    Attributes
    ----------
    captured : Captured or None
        None when it was cancelled before any torque changed.
    failures : int
        Failed reads, each read again.
    """

    captured: Captured | None
    failures: int = 0


def free_ids(plan: Plan, free: tuple[str, ...] | None) -> list[int]:
    """The servo ids of the joints taught with torque off.

    Raises
    ------
    ValueError
        For a name that is not one of the plan's joints.
    """
    names = [j.name for j in plan.joints]
    if free is None:
        return [j.id for j in plan.joints]
    for name in free:
        if name not in names:
            raise ValueError(f"no joint {name!r} in {plan.source} (joints: {', '.join(names)})")
    return [j.id for j in plan.joints if j.name in free]


def check_servos(bus, plan: Plan) -> None:
    """Every joint's servo answers and holds a goal position.

    Raises
    ------
    SetupRefused
        Naming the missing servos, or a servo in a mode that does not hold a position.
    drivers.errors.BusError
        If a servo's answer is corrupt or reports an error.
    """
    ids = [j.id for j in plan.joints]
    found = bus.ping(ids)
    missing = [f"{j.id} ({j.name})" for j in plan.joints if j.id not in found]
    if missing:
        raise SetupRefused(
            f"{bus.port}: no answer from servo id {', '.join(missing)}; nothing was changed"
        )
    modes = bus.operating_modes(ids)
    for joint in plan.joints:
        mode = modes[joint.id]
        if mode not in POSITION_MODES:
            raise SetupRefused(
                f"servo {joint.id} (joint '{joint.name}') is in "
                f"{MODE_NAMES.get(mode, 'mode')} mode (Operating Mode {mode}), where torque "
                f"would not hold it at a pose; set it to position mode (3)"
            )


def _confirmed(keys: Keys, stop: StopFlag, question: str) -> bool:
    keys.say(question)
    while not stop:
        key = keys.key(0.1)
        if key is not None:
            return key != "q"
    keys.say("")  # after the terminal's ^C, so that what follows starts a line
    return False


def teach(
    bus,
    plan: Plan,
    options: RecordOptions,
    keeper: TorqueKeeper,
    keys: Keys,
    clock: Callable[[], float],
    stop: StopFlag,
    raw: RawLog | None = None,
) -> Taught:
    """Record with torque off on the joints taught, the others held where they are.

    Call :func:`check_servos` first. Asks before turning torque off unless
    ``options.confirm`` is False; ``q``, end of input or ``stop`` there cancels with nothing
    changed. ``keeper`` holds the taught joints again however this returns or raises (see
    :meth:`TorqueKeeper.finish`).
    """
    taught = free_ids(plan, options.free)
    held = [j.id for j in plan.joints if j.id not in taught]
    names = ", ".join(j.name for j in plan.joints if j.id in taught)
    if options.confirm and not _confirmed(
        keys, stop, f"torque off on {names}: support the arm, then press Enter (q cancels)"
    ):
        return Taught(None)
    if stop:
        return Taught(None)
    reader = PositionReader(bus, plan, options.max_failures)
    try:
        keeper.hold(held)
        keeper.release(taught)
        keys.say(f"torque off on {names}" + (f"; holding {_names(plan, held)}" if held else ""))
        if options.continuous:
            captured = record_demonstration(
                reader, keys, clock, plan, options.rate_hz, options.duration, stop, raw
            )
        else:
            captured = record_keyframes(reader, keys, clock, plan, options.dt, stop)
    finally:
        keeper.finish(options.release)
        keys.end_live()
    return Taught(captured, reader.failures)


def _names(plan: Plan, ids: list[int]) -> str:
    return ", ".join(j.name for j in plan.joints if j.id in ids)
