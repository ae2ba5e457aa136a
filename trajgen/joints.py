"""The arm's joints by name: servo ids, calibration, and positions in the file's units."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.units import Calibration
from trajgen.config import Plan

__all__ = ["Joints", "sim_url"]


@dataclass(frozen=True)
class Joints:
    """One object mapping joint names, servo ids and calibration, in joint order.

    Attributes
    ----------
    names : tuple of str
    ids : tuple of int
    units : str
        ``"deg"`` or ``"rad"``: the unit of every position given or returned.
    calibration : dict
        Per servo id, the :class:`drivers.units.Calibration` from the file's ``offset`` and
        ``inverted`` (the bus turns servo angles into joint angles with it).
    """

    names: tuple[str, ...]
    ids: tuple[int, ...]
    units: str
    calibration: dict[int, Calibration]

    @classmethod
    def from_plan(cls, plan: Plan) -> Joints:
        """The joints of a waypoint file; every joint needs a servo ``id``.

        Raises
        ------
        trajgen.errors.ConfigError
            A joint without an ``id``.
        """
        plan.require_ids()
        rad = plan.radians_per_unit
        return cls(
            tuple(j.name for j in plan.joints),
            tuple(j.id for j in plan.joints),
            plan.units,
            {j.id: Calibration(j.offset * rad, j.inverted) for j in plan.joints},
        )

    def by_name(self, positions: Sequence[float] | NDArray[np.float64]) -> dict[str, float]:
        """``{name: position}`` of positions in joint order."""
        return {n: float(q) for n, q in zip(self.names, positions, strict=True)}

    def in_order(self, positions: Mapping[str, float] | Sequence[float]) -> NDArray[np.float64]:
        """Positions by name (every joint) or in joint order, as an array in joint order.

        Raises
        ------
        ValueError
            A missing or unknown name, or the wrong number of positions.
        """
        if isinstance(positions, Mapping):
            unknown = [n for n in positions if n not in self.names]
            if unknown:
                raise ValueError(
                    f"no joint named {unknown[0]!r}; the joints are {list(self.names)}"
                )
            missing = [n for n in self.names if n not in positions]
            if missing:
                raise ValueError(f"no position for joint {missing[0]!r}")
            return np.array([float(positions[n]) for n in self.names])
        values = np.asarray(positions, dtype=np.float64).reshape(-1)
        if values.size != len(self.names):
            raise ValueError(
                f"{values.size} positions for {len(self.names)} joints {list(self.names)}"
            )
        return values


def sim_url(plan: Plan, protocol: int = 2, model: int | None = None) -> str:
    """The ``sim://`` URL of simulated servos for a plan's ids (XL430-W250 by default)."""
    ids = ",".join(str(j.id) for j in plan.joints if j.id is not None)
    return f"sim://?ids={ids}&protocol={protocol}&model={model or (1060 if protocol == 2 else 12)}"
