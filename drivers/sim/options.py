"""What a simulated bus holds, from the text a URL query or the command line gives.

One syntax for both (``sim://?ids=1-3&model=1060&pos=1:0.5`` and
``python -m drivers.sim --ids 1-3 --model 1060 --pos 1:0.5``):

``ids``
    Servo IDs: ``1,2,3``, ranges ``1-12``, or both ``1-4,7``. Default ``1``.
``model``
    Model number for every servo (``1060``), per ID (``1:1060,2:1020``), or a default plus
    overrides (``1060,3:1020``). Default 1060 (XL430-W250), or 12 (AX-12A) with ``protocol=1``.
``protocol``
    ``1`` or ``2``; default: the one the models speak. It must agree with the models.
``pos``
    Start positions in radians: one value for all (``0.5``) or per ID (``1:0.5,2:-0.3``).
``fault``
    Faults to inject, ``KIND[:ID][=VALUE][/N][@M]`` joined by ``;``, see ``drivers.sim.faults``:
    ``silence:2@40;crc:3`` (servo 2 silent after 40 packets, servo 3's replies corrupt), or
    ``silence:2/10`` (servo 2 ignores one packet in 10).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from urllib.parse import parse_qs

from drivers.control_table import ControlTableError, load_model
from drivers.ids import parse_ids  # re-exported: parse_ids lived here first
from drivers.sim.bus import SimBus
from drivers.sim.faults import Fault, parse_faults
from drivers.sim.servo import SimServo

DEFAULT_MODEL = {2: 1060, 1: 12}
_KEYS = ("ids", "model", "protocol", "pos", "fault")


@dataclass(frozen=True)
class SimOptions:
    """Servos and faults of one simulated bus.

    Attributes
    ----------
    ids : tuple of int
        Servo IDs in the order given.
    models : Mapping[int, int]
        Servo ID -> model number.
    protocol : int
        1 or 2.
    positions : Mapping[int, float]
        Servo ID -> start position, rad (IDs not listed start at 0).
    faults : tuple of Fault
        Faults to inject when the bus is built.
    """

    ids: tuple[int, ...]
    models: Mapping[int, int]
    protocol: int
    positions: Mapping[int, float] = field(default_factory=lambda: MappingProxyType({}))
    faults: tuple[Fault, ...] = ()


def _per_id(name: str, text: str, ids: tuple[int, ...], convert: Callable[[str], float]) -> dict:
    """Parse ``V`` / ``ID:V,...`` / ``V,ID:V`` into {id: value} over ``ids``."""
    values: dict[int, float] = {}
    default = None
    for part in text.split(","):
        key, colon, raw = part.strip().rpartition(":")
        try:
            value = convert(raw)
            servo_id = int(key) if colon else None
        except ValueError:
            raise ValueError(f"{name}: {part.strip()!r} is not VALUE or ID:VALUE") from None
        if servo_id is None:
            default = value
        elif servo_id not in ids:
            raise ValueError(f"{name}: servo id {servo_id} is not in ids")
        else:
            values[servo_id] = value
    if default is not None:
        values = {servo_id: values.get(servo_id, default) for servo_id in ids}
    return values


def sim_options(
    ids: str | None = None,
    model: str | None = None,
    protocol: str | None = None,
    pos: str | None = None,
    faults: list[str] | tuple[str, ...] = (),
) -> SimOptions:
    """Build ``SimOptions`` from the text of each setting (None: the default).

    Raises
    ------
    ValueError
        One line naming the setting and what is wrong with it.
    """
    servo_ids = parse_ids(ids) if ids is not None else (1,)
    if protocol is not None and protocol.strip() not in ("1", "2"):
        raise ValueError(f"protocol: {protocol!r} is not 1 or 2")
    wanted = int(protocol) if protocol is not None else None
    models = _per_id("model", model, servo_ids, int) if model is not None else {}
    fallback = DEFAULT_MODEL[wanted or 2]
    models = {servo_id: int(models.get(servo_id, fallback)) for servo_id in servo_ids}
    spoken = set()
    for servo_id, number in models.items():
        try:
            table = load_model(number)
        except ControlTableError as exc:
            raise ValueError(f"model: servo {servo_id}: {exc}") from None
        if wanted is not None and table.protocol != wanted:
            raise ValueError(
                f"model: servo {servo_id} ({table.name}) speaks Protocol {table.protocol}.0, "
                f"not {wanted}.0"
            )
        spoken.add(table.protocol)
    if len(spoken) > 1:
        raise ValueError("model: the models speak different protocols; one bus needs one")
    positions = _per_id("pos", pos, servo_ids, float) if pos is not None else {}
    fault_list = [fault for text in faults for fault in parse_faults(text)]
    for fault in fault_list:
        if fault.servo_id is not None and fault.servo_id not in servo_ids:
            raise ValueError(f"fault: servo id {fault.servo_id} is not in ids")
    return SimOptions(
        ids=servo_ids,
        models=MappingProxyType(models),
        protocol=spoken.pop(),
        positions=MappingProxyType(positions),
        faults=tuple(fault_list),
    )


def parse_sim_query(query: str) -> SimOptions:
    """Parse a ``sim://`` URL query (``ids=1,2&model=1060&...``) into ``SimOptions``."""
    fields = parse_qs(query, keep_blank_values=True, strict_parsing=False)
    unknown = sorted(set(fields) - set(_KEYS))
    if unknown:
        raise ValueError(f"sim URL: unknown setting {unknown[0]!r}; known: {', '.join(_KEYS)}")
    for key, values in fields.items():
        if key != "fault" and len(values) > 1:
            raise ValueError(f"sim URL: {key} is given more than once")
    single = {key: values[0] for key, values in fields.items() if key != "fault"}
    return sim_options(**single, faults=fields.get("fault", []))


def build_bus(options: SimOptions, clock: Callable[[], float] = time.monotonic) -> SimBus:
    """Create the servos and the bus ``options`` describe, with its faults injected."""
    now = clock()
    servos = [
        SimServo(
            load_model(options.models[servo_id]),
            servo_id,
            options.positions.get(servo_id, 0.0),
            now=now,
        )
        for servo_id in options.ids
    ]
    bus = SimBus(servos, clock)
    for fault in options.faults:
        bus.inject(fault)
    return bus
