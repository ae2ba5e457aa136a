"""What a simulated bus holds, from the text a URL query or the command line gives.

One syntax for both (``sim://?ids=1-3&model=1060&pos=1:0.5`` and
``python -m drivers.sim --ids 1-3 --model 1060 --pos 1:0.5``):

``ids``
    Servo IDs: ``1,2,3``, ranges ``1-12``, or both ``1-4,7``; ``ID*N`` is N servos sharing an
    ID (``1*3``: three new servos, all ID 1). Default ``1``.
``model``
    Model number for every servo (``1060``), per ID (``1:1060,2:1020``), a default plus
    overrides (``1060,3:1020``), or one per servo in order (``1060,12`` with ``ids=1*2``).
    Default 1060 (XL430-W250), or 12 (AX-12A) with ``protocol=1``. A bus may mix models and
    protocols.
``protocol``
    ``1`` or ``2``, for all, per ID or per servo as ``model``; default: the model's. An X-series
    servo told ``1`` starts with Protocol Type 1 (Protocol 1.0, X control table).
``baud``
    The rate each servo listens at: ``auto`` (the default: it follows the port's rate until its
    Baud Rate is written, so ``sim://`` ports and ptys work at any rate), ``factory`` (the
    model's factory rate: 57600 for X series, 1000000 for AX and XL-320, 57600 for MX-28), or
    a rate in bit/s the model supports (``57600``). For all, per ID or per servo as ``model``.
``pos``
    Start positions in radians: one value for all (``0.5``) or per ID (``1:0.5,2:-0.3``).
``delay``
    Return Delay Time in microseconds, 0 to 508 in steps of 2: for all, per ID or per servo as
    ``model``. Default: the model's factory value (500 us for most). ``delay=0`` gives servos
    as ``trajgen setup`` leaves them, whose answers fit a fast control loop.
``hand``
    Scripted hands that turn servos while their torque is off, see ``drivers.sim.hand``:
    ``2:sine(0.5,1.0)`` (0.5 rad at 1 Hz around the start), ``2:0.3`` or ``poses.csv``
    (``t,id,rad`` keyframes, re-read when the file changes); several joined by ``;``.
``plugged``
    A file naming the servos on the cable now, by their place in ``ids`` (1 = the first):
    ``2``, ``1,3``, ``1-6``, or empty for none; read again whenever it changes, so that a test
    can plug servos in one at a time (see ``drivers.sim.plugged``). Default: all plugged in.
``fault``
    Faults to inject, ``KIND[:ID][=VALUE][/N][@M]`` joined by ``;``, see ``drivers.sim.faults``:
    ``silence:2@40;crc:3`` (servo 2 silent after 40 packets, servo 3's replies corrupt), or
    ``silence:2/10`` (servo 2 ignores one packet in 10).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TypeVar
from urllib.parse import parse_qs

from drivers.control_table import ControlTableError, ModelTable, load_model
from drivers.ids import parse_ids  # re-exported: parse_ids lived here first
from drivers.sim.bus import SimBus
from drivers.sim.faults import Fault, parse_faults
from drivers.sim.hand import HandSpec, build_hands, parse_hands
from drivers.sim.plugged import PluggedFile
from drivers.sim.servo import SimServo

DEFAULT_MODEL = {2: 1060, 1: 12}
_KEYS = ("ids", "model", "protocol", "baud", "pos", "delay", "hand", "plugged", "fault")
_REPEATABLE = ("fault", "hand")
_T = TypeVar("_T")


@dataclass(frozen=True)
class ServoSpec:
    """One simulated servo as the options describe it.

    Attributes
    ----------
    servo_id : int
        Its ID (several servos may share one).
    model : int
        Model number.
    protocol : int
        Protocol it starts in.
    baud : str or float
        ``"auto"``, ``"factory"`` or bit/s (see ``drivers.sim.servo.SimServo``).
    position : float
        Start position, rad.
    return_delay : int or None
        Return Delay Time register value (2 us units), None for the model's factory value.
    """

    servo_id: int
    model: int
    protocol: int
    baud: str | float = "auto"
    position: float = 0.0
    return_delay: int | None = None


@dataclass(frozen=True)
class SimOptions:
    """Servos, hands and faults of one simulated bus.

    Attributes
    ----------
    ids : tuple of int
        Servo IDs in the order given (repeated for servos that share one).
    models : Mapping[int, int]
        Servo ID -> model number (of the first servo with that ID).
    protocol : int or None
        1 or 2 when every servo starts in it; None on a mixed bus.
    positions : Mapping[int, float]
        Servo ID -> start position, rad (IDs not listed start at 0).
    faults : tuple of Fault
        Faults to inject when the bus is built.
    servos : tuple of ServoSpec
        Every servo, in the order given.
    hands : tuple of HandSpec
        Hands to attach when the bus is built.
    plugged : str or None
        The file naming the servos on the cable, None for all of them.
    """

    ids: tuple[int, ...]
    models: Mapping[int, int]
    protocol: int | None
    positions: Mapping[int, float] = field(default_factory=lambda: MappingProxyType({}))
    faults: tuple[Fault, ...] = ()
    servos: tuple[ServoSpec, ...] = ()
    hands: tuple[HandSpec, ...] = ()
    plugged: str | None = None


def parse_servo_ids(text: str) -> tuple[int, ...]:
    """Parse the IDs of simulated servos: ``parse_ids`` syntax plus ``ID*N`` for N servos
    sharing one ID (``1*2,3-5``), in the order written."""
    ids: list[int] = []
    for part in text.split(","):
        servo_id, star, count = part.strip().partition("*")
        if not star:
            try:
                given = parse_ids(part)
            except ValueError as exc:
                raise ValueError(f"{exc} (ID*N gives N servos that share an ID)") from None
            twice = next((i for i in given if i in ids), None)
            if twice is not None:
                raise ValueError(f"ids: servo id {twice} is given twice")
            ids.extend(given)
            continue
        try:
            servo_id_n, copies = int(servo_id), int(count)
        except ValueError:
            raise ValueError(f"ids: {part.strip()!r} is not ID*COUNT like 1*3") from None
        if not 0 <= servo_id_n <= 252 or copies < 1:
            raise ValueError(f"ids: {part.strip()!r} needs an ID in 0-252 and a count >= 1")
        if servo_id_n in ids:
            raise ValueError(f"ids: servo id {servo_id_n} is given twice")
        ids.extend([servo_id_n] * copies)
    return tuple(ids)


def _per_servo(
    name: str, text: str, ids: tuple[int, ...], convert: Callable[[str], _T]
) -> list[_T | None]:
    """Parse ``V`` / ``ID:V,...`` / ``V,ID:V`` / ``V1,V2,...`` (one per servo) over ``ids``.

    Returns one value per servo (None where the text gives none).
    """
    keyed: dict[int, _T] = {}
    bare: list[_T] = []
    for part in text.split(","):
        key, colon, raw = part.strip().rpartition(":")
        try:
            value = convert(raw.strip())
            servo_id = int(key) if colon else None
        except ValueError as exc:
            detail = str(exc) if str(exc).startswith(name) else ""
            message = detail or f"{name}: {part.strip()!r} is not VALUE or ID:VALUE"
            raise ValueError(message) from None
        if servo_id is None:
            bare.append(value)
        elif servo_id not in ids:
            raise ValueError(f"{name}: servo id {servo_id} is not in ids")
        else:
            keyed[servo_id] = value
    if len(bare) > 1 and len(bare) != len(ids):
        raise ValueError(
            f"{name}: {len(bare)} values for {len(ids)} servos; give one value, one per servo, "
            "or ID:VALUE"
        )
    if len(bare) > 1:
        return [keyed.get(servo_id, value) for servo_id, value in zip(ids, bare, strict=True)]
    default = bare[0] if bare else None
    return [keyed.get(servo_id, default) for servo_id in ids]


def _protocol(text: str) -> int:
    if text not in ("1", "2"):
        raise ValueError(f"protocol: {text!r} is not 1 or 2")
    return int(text)


def _position(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"pos: {text!r} is not a finite number of radians")
    return value


def _baud(text: str) -> str | float:
    if text in ("auto", "factory"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"baud: {text!r} is not auto, factory or a rate in bit/s") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"baud: {text!r} is not a rate in bit/s")
    return value


def _delay(text: str) -> int:
    """Microseconds to the Return Delay Time register (2 us units)."""
    try:
        us = int(text)
    except ValueError:
        raise ValueError(f"delay: {text!r} is not a whole number of microseconds") from None
    if not 0 <= us <= 508 or us % 2:
        raise ValueError(f"delay: {us} us is not an even number of microseconds from 0 to 508")
    return us // 2


def _table(servo_id: int, number: int) -> ModelTable:
    try:
        return load_model(number)
    except ControlTableError as exc:
        raise ValueError(f"model: servo {servo_id}: {exc}") from None


def sim_options(
    ids: str | None = None,
    model: str | None = None,
    protocol: str | None = None,
    pos: str | None = None,
    faults: list[str] | tuple[str, ...] = (),
    baud: str | None = None,
    hands: list[str] | tuple[str, ...] = (),
    plugged: str | None = None,
    delay: str | None = None,
) -> SimOptions:
    """Build ``SimOptions`` from the text of each setting (None: the default).

    Raises
    ------
    ValueError
        One line naming the setting and what is wrong with it.
    """
    servo_ids = parse_servo_ids(ids) if ids is not None else (1,)
    n = len(servo_ids)
    wanted = _per_servo("protocol", protocol, servo_ids, _protocol) if protocol else [None] * n
    numbers = _per_servo("model", model, servo_ids, int) if model is not None else [None] * n
    rates = _per_servo("baud", baud, servo_ids, _baud) if baud is not None else [None] * n
    starts = _per_servo("pos", pos, servo_ids, _position) if pos is not None else [None] * n
    delays = _per_servo("delay", delay, servo_ids, _delay) if delay is not None else [None] * n
    servos = []
    for servo_id, want, number, rate, start, return_delay in zip(
        servo_ids, wanted, numbers, rates, starts, delays, strict=True
    ):
        table = _table(servo_id, number if number is not None else DEFAULT_MODEL[want or 2])
        speaks = want or table.protocol
        if speaks != table.protocol and "Protocol Type" not in table.items:
            raise ValueError(
                f"model: servo {servo_id} ({table.name}) speaks Protocol {table.protocol}.0, "
                f"not {speaks}.0"
            )
        if return_delay is not None and "Return Delay Time" not in table.items:
            raise ValueError(f"delay: servo {servo_id} ({table.name}) has no Return Delay Time")
        servos.append(
            ServoSpec(servo_id, table.number, speaks, rate or "auto", start or 0.0, return_delay)
        )
    fault_list = [fault for text in faults for fault in parse_faults(text)]
    for fault in fault_list:
        if fault.servo_id is not None and fault.servo_id not in servo_ids:
            raise ValueError(f"fault: servo id {fault.servo_id} is not in ids")
    hand_list = parse_hands(hands)
    for hand in hand_list:
        if hand.servo_id is not None and hand.servo_id not in servo_ids:
            raise ValueError(f"hand: servo id {hand.servo_id} is not in ids")
    if plugged is not None:
        PluggedFile(plugged, n)  # refuse a missing or wrong file now, not on the first packet
    first: dict[int, ServoSpec] = {}
    positions: dict[int, float] = {}
    for spec, start in zip(servos, starts, strict=True):
        first.setdefault(spec.servo_id, spec)
        if start is not None:
            positions.setdefault(spec.servo_id, start)
    spoken = {spec.protocol for spec in servos}
    return SimOptions(
        ids=servo_ids,
        models=MappingProxyType({i: spec.model for i, spec in first.items()}),
        protocol=spoken.pop() if len(spoken) == 1 else None,
        positions=MappingProxyType(positions),
        faults=tuple(fault_list),
        servos=tuple(servos),
        hands=tuple(hand_list),
        plugged=plugged,
    )


def parse_sim_query(query: str) -> SimOptions:
    """Parse a ``sim://`` URL query (``ids=1,2&model=1060&...``) into ``SimOptions``."""
    fields = parse_qs(query, keep_blank_values=True, strict_parsing=False)
    unknown = sorted(set(fields) - set(_KEYS))
    if unknown:
        raise ValueError(f"sim URL: unknown setting {unknown[0]!r}; known: {', '.join(_KEYS)}")
    for key, values in fields.items():
        if key not in _REPEATABLE and len(values) > 1:
            raise ValueError(f"sim URL: {key} is given more than once")
    single = {key: values[0] for key, values in fields.items() if key not in _REPEATABLE}
    return sim_options(**single, faults=fields.get("fault", []), hands=fields.get("hand", []))


def build_bus(options: SimOptions, clock: Callable[[], float] = time.monotonic) -> SimBus:
    """Create the servos and the bus ``options`` describe, with its hands and faults.

    Raises
    ------
    ValueError
        A start position outside a model's range, or a rate a model cannot use (one line).
    """
    now = clock()
    specs = options.servos or tuple(
        ServoSpec(i, options.models[i], options.protocol or 2, position=options.positions.get(i, 0))
        for i in options.ids
    )
    servos = [
        SimServo(
            load_model(spec.model),
            spec.servo_id,
            spec.position,
            now=now,
            baudrate=spec.baud,
            protocol=spec.protocol,
        )
        for spec in specs
    ]
    for servo, spec in zip(servos, specs, strict=True):
        if spec.return_delay is not None:
            servo.set("Return Delay Time", spec.return_delay)
    bus = SimBus(servos, clock)
    starts = {spec.servo_id: spec.position for spec in specs}
    for servo_id, hand in build_hands(options.hands, list(starts), starts).items():
        bus.set_hand(servo_id, hand)
    for fault in options.faults:
        bus.inject(fault)
    if options.plugged is not None:
        bus.plugged_file = PluggedFile(options.plugged, len(servos))
        bus.plug(bus.plugged_file.numbers())
    return bus
