"""The servo table ``scan`` and ``setup`` print: where each servo answers, what it is, where it
is and whether it reports a fault; with a waypoint file, each joint beside its servo."""

from __future__ import annotations

import math

from drivers.dynamixel.search import Found
from drivers.units import IDENTITY
from trajgen.config import Plan

__all__ = ["line_name", "servo_table"]


def line_name(baudrate: int, protocol: int) -> str:
    """``57600 baud, Protocol 2.0``."""
    return f"{baudrate} baud, Protocol {protocol}.0"


def _position(servo: Found, plan: Plan | None) -> str:
    if servo.position is None:
        return "-"
    if plan is None:
        return f"{servo.position:+.4f} rad {math.degrees(servo.position):+8.2f} deg"
    calibration = plan.calibration().get(servo.id, IDENTITY)
    joint = calibration.offset + (-1 if calibration.inverted else 1) * servo.position
    return f"{joint / plan.radians_per_unit:+.4g} {plan.units}"


def servo_table(servos: list[Found], plan: Plan | None = None) -> list[str]:
    """One row per servo under a header; with ``plan``, joint names and positions in its units
    and calibration."""
    joints = {j.id: j.name for j in plan.joints} if plan is not None else {}
    named = [joints.get(s.id, "-") for s in servos]
    width = max([5, *map(len, named)])
    header = (
        f"  {'baud':>7}  {'proto':>5}  {'id':>3}  "
        + (f"{'joint':<{width}}  " if plan is not None else "")
        + f"{'model':<22}  {'firmware':>8}  {'position':>22}  hardware error"
    )
    rows = [header]
    for servo, joint in zip(servos, named, strict=True):
        model = f"{servo.model_name} ({servo.model_number})" if servo.model_number else "?"
        said = [str(servo.hardware)] if servo.hardware is not None else []
        said += [f"error: {servo.error}"] if servo.error else []
        status = "; ".join(said) or "-"
        rows.append(
            f"  {servo.baudrate:>7}  {servo.protocol:>5.1f}  {servo.id:>3}  "
            + (f"{joint:<{width}}  " if plan is not None else "")
            + f"{model:<22}  {servo.firmware if servo.model_number else '-':>8}  "
            f"{_position(servo, plan):>22}  {status}"
        )
    return rows
