"""The calibration maths: a joint's offset, direction and limits from servo angles measured by hand.

``drivers.units`` relates a joint angle ``q`` to its servo's own angle ``s`` (0 at the model's
zero position value, 2048 on X series; positive where the servo's ticks grow) by

.. math::

    q = \\mathrm{offset} + \\sigma s, \\qquad
    \\sigma = \\begin{cases} -1 & \\text{inverted} \\\\ +1 & \\text{otherwise} \\end{cases}

in radians. The file writes ``q`` and ``offset`` in its units, ``q_u = q / r`` with ``r`` the
radians per unit (``pi / 180`` for ``deg``, 1 for ``rad``), so in file units
``q_u = offset_u + sigma s / r``. Measuring by hand gives, per joint:

direction
    The user turns the joint in its positive direction (``q`` grows) by ``dq > 0``; the servo
    turns by ``ds = sigma dq r``, so ``sigma = sign(ds)``: ``inverted`` is ``ds < 0``. A ``ds``
    within :data:`MIN_MOTION` of 0 tells nothing and is asked again.
offset
    In the zero pose the joint is at ``q0_u`` (0, or a waypoint's value) and the servo reads
    ``s0``, so ``offset_u = q0_u - sigma s0 / r``.
range
    The servo's extreme readings ``s_min``, ``s_max`` bound the joint at
    ``offset_u + sigma s / r``, that is ``[offset_u + s_min / r, offset_u + s_max / r]`` when
    ``sigma = +1`` and ``[offset_u - s_max / r, offset_u - s_min / r]`` when ``sigma = -1``;
    the proposed limits are that range less ``margin`` at each end.

Written values are rounded to :data:`DECIMALS` places of the file's unit (0.01 deg, 0.0001 rad:
a tenth of an X-series tick or less): the offset to the nearest, and the limits inward, so that
they stay inside the measured range less the margin. The range is worked out with the rounded
offset, which is the one the file will hold.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import UNITS, Plan

__all__ = [
    "DECIMALS",
    "MIN_MOTION",
    "JointCalibration",
    "Sweep",
    "calibrate_joint",
    "inverted_from_motion",
    "joint_range",
    "measured_range",
    "offset_from_zero",
    "parse_angle",
    "proposed_limits",
    "zero_pose",
]

#: Smallest servo motion (rad) that tells a direction: 5 deg, well above a hand's tremor and
#: the servo's resolution (0.088 deg on X series, 0.29 deg on AX).
MIN_MOTION = math.radians(5.0)
#: Decimal places written per file unit.
DECIMALS = {"deg": 2, "rad": 4}


@dataclass(frozen=True)
class JointCalibration:
    """What calibration found for one joint, in the file's units.

    Attributes
    ----------
    name : str
    id : int
        Servo id.
    offset : float
        Joint angle at the servo's zero position.
    inverted : bool
        True when the joint turns opposite to the servo.
    min, max : float
        Proposed position limits: the measured range less the margin at each end.
    measured_min, measured_max : float
        The joint's range as measured by hand.
    """

    name: str
    id: int
    offset: float
    inverted: bool
    min: float
    max: float
    measured_min: float
    measured_max: float


def _sign(inverted: bool) -> int:
    return -1 if inverted else 1


def inverted_from_motion(servo_motion: float, threshold: float = MIN_MOTION) -> bool | None:
    """``inverted`` from the servo's motion (rad) while the joint turned positive.

    Returns
    -------
    bool or None
        True if the servo turned negative, False if positive, None if it turned no more than
        ``threshold`` either way (nothing can be told).
    """
    if not abs(servo_motion) > threshold:
        return None
    return servo_motion < 0


def offset_from_zero(
    joint_value: float, servo_rad: float, inverted: bool, radians_per_unit: float
) -> float:
    """The offset (file units) that puts the joint at ``joint_value`` when its servo reads
    ``servo_rad``: ``joint_value - sigma servo_rad / r`` (module docstring)."""
    return joint_value - _sign(inverted) * servo_rad / radians_per_unit


def joint_range(
    servo_min: float, servo_max: float, offset: float, inverted: bool, radians_per_unit: float
) -> tuple[float, float]:
    """The joint's range (file units, low to high) over servo angles ``servo_min..servo_max``."""
    ends = sorted(offset + _sign(inverted) * s / radians_per_unit for s in (servo_min, servo_max))
    return ends[0], ends[1]


def proposed_limits(low: float, high: float, margin: float) -> tuple[float, float] | None:
    """``[low + margin, high - margin]``, or None when that leaves nothing (``low >= high``)."""
    lo, hi = low + margin, high - margin
    return (lo, hi) if lo < hi else None


def _rounded(value: float, decimals: int, direction: str = "nearest") -> float:
    scaled = round(value * 10**decimals, 6)  # drop float noise before ceil/floor
    whole = {"nearest": round, "up": math.ceil, "down": math.floor}[direction](scaled)
    return float(whole) / 10**decimals + 0.0  # + 0.0: never write -0.0


def measured_range(
    zero_value: float,
    zero_servo: float,
    inverted: bool,
    servo_min: float,
    servo_max: float,
    units: str,
) -> tuple[float, float, float]:
    """The offset as it will be written, and the joint's range with it (file units).

    Parameters
    ----------
    zero_value : float
        The joint's value in the zero pose (file units).
    zero_servo : float
        Its servo's angle in the zero pose (rad).
    inverted : bool
        From :func:`inverted_from_motion`.
    servo_min, servo_max : float
        The servo's extreme angles seen while the user moved the joint (rad).
    units : {"deg", "rad"}

    Returns
    -------
    offset, low, high : float
    """
    r = UNITS[units]
    offset = _rounded(offset_from_zero(zero_value, zero_servo, inverted, r), DECIMALS[units])
    low, high = joint_range(servo_min, servo_max, offset, inverted, r)
    return offset, low, high


def calibrate_joint(
    name: str,
    servo_id: int,
    *,
    zero_value: float,
    zero_servo: float,
    inverted: bool,
    servo_min: float,
    servo_max: float,
    margin: float,
    units: str,
) -> JointCalibration | None:
    """A joint's calibration from its measurements, rounded as it will be written.

    The measurements are those of :func:`measured_range`; ``margin`` (file units) is kept
    inside each end of the measured range.

    Returns
    -------
    JointCalibration or None
        None when the measured range is no wider than twice the margin.
    """
    offset, low, high = measured_range(
        zero_value, zero_servo, inverted, servo_min, servo_max, units
    )
    limits = proposed_limits(low, high, margin)
    if limits is None:
        return None
    decimals = DECIMALS[units]
    lo, hi = _rounded(limits[0], decimals, "up"), _rounded(limits[1], decimals, "down")
    if not lo < hi:
        return None
    return JointCalibration(name, servo_id, offset, inverted, lo, hi, low, high)


class Sweep:
    """The extreme servo angles (rad) seen per servo id."""

    def __init__(self, ids: Iterable[int]) -> None:
        self.low = {i: math.inf for i in ids}
        self.high = {i: -math.inf for i in ids}

    def add(self, angles: Mapping[int, float]) -> None:
        """Widen the extremes by one reading of some or all servos."""
        for servo_id, angle in angles.items():
            if servo_id in self.low:
                self.low[servo_id] = min(self.low[servo_id], angle)
                self.high[servo_id] = max(self.high[servo_id], angle)


_ANGLE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(deg|rad)\s*$")


def parse_angle(text: str, what: str = "--margin") -> float:
    """An angle written with its unit, ``5deg`` or ``0.1rad``, in radians; 0 or more.

    Raises
    ------
    ValueError
        One line naming ``what`` and the expected form.
    """
    match = _ANGLE.match(text)
    if match is None:
        raise ValueError(
            f"{what} takes an angle with its unit, such as 5deg or 0.1rad, not {text!r}"
        )
    value = float(match[1]) * UNITS[match[2]]
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{what} must be a finite angle of 0 or more, not {text!r}")
    return value


def zero_pose(plan: Plan, which: str) -> tuple[NDArray[np.float64], str]:
    """The joint values (file units) of the pose named by ``--zero``, and its description.

    ``which`` is ``zero`` (every joint at 0), ``first``, ``last`` or a waypoint index (negative
    counts from the end).

    Raises
    ------
    ValueError
        For any other text, or an index the file does not have.
    """
    count = len(plan.times)
    named = {"zero": None, "first": 0, "last": count - 1}
    if which in named:
        index = named[which]
    else:
        try:
            index = int(which)
        except ValueError:
            raise ValueError(
                f"--zero takes zero, first, last or a waypoint index (0 to {count - 1}), "
                f"not {which!r}"
            ) from None
        if not -count <= index < count:
            raise ValueError(
                f"--zero {which}: {plan.source} has waypoints 0 to {count - 1} (or -1 to -{count})"
            )
        index %= count
    if index is None:
        return np.zeros(len(plan.joints)), "every joint at 0"
    values = ", ".join(
        f"{joint.name} {value:g}"
        for joint, value in zip(plan.joints, plan.positions[index], strict=True)
    )
    pose = f"waypoint {index} (t={plan.times[index]:g} s): {values} {plan.units}"
    return plan.positions[index].copy(), pose
