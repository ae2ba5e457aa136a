"""Dynamixel control tables, read from the ``.model`` files that dynamixel-sdk ships.

Protocol 2.0 models come from ``dynamixel_easy_sdk/control_table/`` (its ``dynamixel.model``
maps model number to file; every model there speaks Protocol 2.0, the XL-320 included).
Protocol 1.0 models the SDK lacks (AX-12A, AX-18A, AX-12W, and MX-28/64/106 on their 1.0
firmware) ship in the same format under ``drivers/dynamixel/tables/``; each of those files
names its ROBOTIS e-manual source and adds a ``protocol_version`` row to ``[type info]``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.resources import files
from importlib.resources.abc import Traversable
from types import MappingProxyType

__all__ = [
    "ControlTableError",
    "ModelTable",
    "UnknownItemError",
    "UnknownModelError",
    "known_models",
    "load_model",
]


class ControlTableError(KeyError):
    """A model or control-table item that is not known; a KeyError with a readable message."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class UnknownModelError(ControlTableError):
    """No control table exists for a model number."""


class UnknownItemError(ControlTableError):
    """A model's control table has no item of that name."""


@dataclass(frozen=True)
class ModelTable:
    """The control table and position range of one Dynamixel model.

    Attributes
    ----------
    number : int
        Model number, as the servo reports it at address 0.
    name : str
        Product name, e.g. ``"XL430-W250"``.
    protocol : int
        Dynamixel protocol version the model's firmware speaks (1 or 2).
    items : Mapping[str, tuple[int, int]]
        Data name (exactly as in the ``.model`` file) -> (address, size in bytes).
    zero : int
        Position value (ticks) at 0 rad.
    min_value, max_value : int
        Lowest and highest position value (ticks) the servo accepts.
    min_rad, max_rad : float
        Angles (rad) at ``min_value`` and ``max_value`` as the model file states them.
    velocity_unit : float or None
        rad/s per value of the velocity items (Present Velocity, Velocity Limit), where the
        model file's ``[unit info]`` states it.
    """

    number: int
    name: str
    protocol: int
    items: Mapping[str, tuple[int, int]] = field(repr=False)
    zero: int
    min_value: int
    max_value: int
    min_rad: float
    max_rad: float
    velocity_unit: float | None = None

    @property
    def ticks_per_rad(self) -> float:
        """Position resolution: the span of values, counted as bins, over the span of angles.

        For X series this is 4096 ticks per turn (ROBOTIS e-manual, XL430-W250 Present
        Position: 0.088 deg per value); for AX series 1024 ticks over 300 deg.
        """
        return (self.max_value - self.min_value + 1) / (self.max_rad - self.min_rad)

    def item(self, name: str) -> tuple[int, int]:
        """Return ``(address, size)`` of a control-table item.

        Names match exactly first, then case-insensitively (the SDK files spell
        ``Bus Watchdog`` as ``BUS Watchdog`` on some models).

        Raises
        ------
        UnknownItemError
            If the model has no such item.
        """
        found = self.items.get(name)
        if found is not None:
            return found
        folded = name.casefold()
        for key, value in self.items.items():
            if key.casefold() == folded:
                return value
        raise UnknownItemError(
            f"{self.name} (model {self.number}) has no control-table item {name!r}"
        )

    def has(self, name: str) -> bool:
        """Whether the control table has an item of that name (case-insensitive)."""
        try:
            self.item(name)
        except UnknownItemError:
            return False
        return True


def _sdk_dir() -> Traversable:
    return files("dynamixel_easy_sdk") / "control_table"


def _own_dir() -> Traversable:
    # Not files("drivers.dynamixel"): that would import the backend, which imports this module.
    return files("drivers") / "dynamixel" / "tables"


def _read_index(directory: Traversable) -> dict[int, str]:
    index: dict[int, str] = {}
    lines = (directory / "dynamixel.model").read_text(encoding="utf-8").splitlines()
    for line in lines[1:]:  # first line is the "Number<TAB>Name" header
        parts = line.strip().split("\t")
        if len(parts) >= 2 and parts[0].isdigit():
            index[int(parts[0])] = parts[1]
    return index


@functools.cache
def _index() -> dict[int, tuple[Traversable, str]]:
    combined = {n: (_own_dir(), f) for n, f in _read_index(_own_dir()).items()}
    for number, filename in _read_index(_sdk_dir()).items():
        combined[number] = (_sdk_dir(), filename)
    return combined


def known_models() -> dict[int, str]:
    """Return every model number with a control table, mapped to its product name."""
    return {number: _product_name(*entry) for number, entry in sorted(_index().items())}


@functools.cache
def _product_name(directory: Traversable, filename: str) -> str:
    name = filename.removesuffix(".model").upper().replace("_", "-")
    if directory != _own_dir() and filename in _read_index(_own_dir()).values():
        name += "(2.0)"  # ROBOTIS's name for MX servos on the Protocol 2.0 firmware
    return name


#: Names some SDK files spell differently from the rest (the MX(2.0) files: "BUS Watchdog"),
#: so that every model's table answers to the e-manual's name.
_SPELLING = {"BUS Watchdog": "Bus Watchdog"}


def _parse(text: str) -> tuple[dict[str, str], dict[str, tuple[int, int]]]:
    type_info: dict[str, str] = {}
    # "[unit info]" rows are folded into type_info as "unit:<Data Name>" -> value.
    items: dict[str, tuple[int, int]] = {}
    section = ""
    header_pending = False
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
            header_pending = True
            continue
        if header_pending:  # each section's first row names its columns
            header_pending = False
            continue
        parts = [p.strip() for p in line.split("\t")]
        if section == "type info" and len(parts) >= 2:
            type_info[parts[0]] = parts[1]
        elif section == "unit info" and len(parts) >= 3 and parts[2] == "rad/s":
            type_info[f"unit:{parts[0]}"] = parts[1]
        elif section == "control table" and len(parts) >= 3:
            # Later duplicates are aliases (e.g. "Indirect Address Write"); keep the first.
            name = _SPELLING.get(parts[2], parts[2])
            items.setdefault(name, (int(parts[0]), int(parts[1])))
    return type_info, items


@functools.cache
def load_model(number: int) -> ModelTable:
    """Return the control table of a Dynamixel model (cached).

    Parameters
    ----------
    number : int
        Model number as the servo reports it (e.g. 1060 for XL430-W250, 12 for AX-12A).

    Raises
    ------
    UnknownModelError
        If neither dynamixel-sdk nor this package has a table for that number.
    """
    entry = _index().get(number)
    if entry is None:
        raise UnknownModelError(
            f"unknown Dynamixel model number {number}: no control table in dynamixel-sdk "
            "or in drivers/dynamixel/tables"
        )
    directory, filename = entry
    type_info, items = _parse((directory / filename).read_text(encoding="utf-8"))
    try:
        protocol = int(type_info.get("protocol_version", "2"))
        min_rad = float(type_info["min_radian"])
        max_rad = float(type_info["max_radian"])
        zero = int(type_info["value_of_zero_radian_position"])
        min_value = int(type_info["value_of_min_radian_position"])
        max_value = int(type_info["value_of_max_radian_position"])
        velocity_unit = type_info.get("unit:Present Velocity")
        velocity_unit = float(velocity_unit) if velocity_unit is not None else None
    except (KeyError, ValueError) as exc:
        raise UnknownModelError(
            f"model file {filename} has a bad [type info] section: {exc}"
        ) from None
    if protocol not in (1, 2) or not (min_value < max_value and min_rad < max_rad):
        raise UnknownModelError(f"model file {filename} has an inconsistent [type info] section")
    if not math.isfinite(min_rad + max_rad):
        raise UnknownModelError(f"model file {filename} has non-finite radian limits")
    return ModelTable(
        number=number,
        name=_product_name(directory, filename),
        protocol=protocol,
        items=MappingProxyType(items),
        zero=zero,
        min_value=min_value,
        max_value=max_value,
        min_rad=min_rad,
        max_rad=max_rad,
        velocity_unit=velocity_unit,
    )
