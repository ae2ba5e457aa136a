"""What the engine plays, planned before it is handed over: the setup's frozen record, and the
motions planned against it (a plan with its run-in and run-out, a rest-to-rest move).

Pure computation on the record: no bus, no clock. Everything here raises before anything moves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan
from trajgen.limits import JointLimits, extrema
from trajgen.motion import DEFAULT_APPROACH_VELOCITY, RampError, approach, join, run_in, run_out
from trajgen.spline import HermiteSpline
from trajgen.stream.errors import SetupError
from trajgen.stream.guard import Bounds

__all__ = ["APPROACH_TOLERANCE", "PlannedMotion", "Preflight", "plan_move", "plan_play"]

#: With ``--no-approach``, how far from waypoint 0 (rad) a joint may start: the short settling
#: move to waypoint 0 is still planned. Less where one tick at its velocity limit would not
#: cover it.
APPROACH_TOLERANCE = math.radians(0.5)


@dataclass(frozen=True, eq=False)
class Preflight:
    """What the setup found, frozen: every motion is planned against it.

    Attributes
    ----------
    plan : Plan
        The arm's file: its joints, units, rate and limits.
    port : str
    stop_limits : tuple of JointLimits
        Each joint's limits narrowed to its servo's goal range (file units).
    bounds : Bounds
        The command guard's envelope.
    start : ndarray, shape (J,)
        The servos' present positions when the setup read them (file units).
    poll_cost : float
        Bus time of one health poll (s); 0 when feedback reads check health.
    hardware_polled : bool
        Whether health is checked by hardware-error polls between ticks.
    warnings : tuple of str
        What the setup found worth saying (a tight bus budget).
    """

    plan: Plan
    port: str
    stop_limits: tuple[JointLimits, ...]
    bounds: Bounds
    start: NDArray[np.float64]
    poll_cost: float
    hardware_polled: bool
    warnings: tuple[str, ...] = ()

    @property
    def ids(self) -> list[int]:
        """Servo ids in joint order."""
        return [j.id for j in self.plan.joints]

    @property
    def names(self) -> list[str]:
        """Joint names in order."""
        return [j.name for j in self.plan.joints]

    @property
    def rate(self) -> float:
        """Control rate (Hz)."""
        return self.plan.rate_hz

    @property
    def period(self) -> float:
        """Seconds between ticks."""
        return 1.0 / self.plan.rate_hz

    @property
    def rad(self) -> float:
        """Radians per file unit."""
        return self.plan.radians_per_unit

    @property
    def units(self) -> str:
        """The file's angle unit (``deg`` or ``rad``)."""
        return self.plan.units

    def limits_with_bounds(self) -> list[JointLimits]:
        """The stop limits with the guard's velocity and acceleration bounds filled in."""
        b = self.bounds
        return [
            JointLimits(m.min, m.max, v, a)
            for m, v, a in zip(self.stop_limits, b.velocity, b.acceleration, strict=True)
        ]

    def jump_tolerance(self) -> NDArray[np.float64]:
        """Per joint, a distance one tick covers within the guard's bounds from rest: a quarter
        of ``a T^2`` keeps the steps into and out of it within the acceleration bound."""
        b = self.bounds
        return np.minimum(0.25 * b.acceleration * self.period**2, b.velocity * self.period)

    def approach_tolerance(self) -> NDArray[np.float64]:
        """Per joint (file units), how far from waypoint 0 ``--no-approach`` lets a start be:
        0.5 deg, or less where one tick at the joint's velocity limit would not cover it."""
        default = DEFAULT_APPROACH_VELOCITY / self.rad
        speed = np.array([lim.velocity or default for lim in self.plan.limits])
        return np.minimum(APPROACH_TOLERANCE / self.rad, speed * self.period)


@dataclass(frozen=True, eq=False)
class PlannedMotion:
    """A motion ready for the engine: one C1 curve from rest at ``start`` to rest at its end.

    Attributes
    ----------
    kind : str
        ``"play"`` or ``"move"``.
    curve : HermiteSpline
        From ``t = 0`` (rest at ``start``) to its last knot (rest), in file units.
    approach_end : float
        Curve time (s) where the approach ends and the plan begins (0: no approach).
    approach_distance : float
        Largest distance of a joint from waypoint 0 at the start.
    run_out_duration : float
        Time after the last waypoint that the run-out takes (s).
    source : str
        What is played, for the summary (the file's name).
    origin : ndarray, optional
        Where the arm rested when the motion was planned, where that differs from the curve's
        first position by less than one tick covers within the bounds (no approach needed).
    """

    kind: str
    curve: HermiteSpline
    approach_end: float = 0.0
    approach_distance: float = 0.0
    run_out_duration: float = 0.0
    source: str = ""
    origin: NDArray[np.float64] | None = None

    @property
    def start(self) -> NDArray[np.float64]:
        """Where the arm rests when the motion starts (file units)."""
        return self.curve.positions[0] if self.origin is None else self.origin

    @property
    def duration(self) -> float:
        """Seconds from start to rest at the end, at full speed."""
        return float(self.curve.times[-1] - self.curve.times[0])


def _where(plan: Plan, joint: int) -> str:
    """``FILE:LINE: `` of a joint, for a message about it."""
    line = plan.joint_line(joint)
    return f"{plan.source}:{line}: " if line else f"{plan.source}: "


def _span(limits: JointLimits) -> str:
    low = "-inf" if limits.min is None else f"{limits.min:.4g}"
    high = "inf" if limits.max is None else f"{limits.max:.4g}"
    return f"{low}..{high}"


def check_compatible(pre: Preflight, plan: Plan) -> None:
    """Refuse a plan for other joints, another rate or other units than the arm's file, or
    one that leaves the envelope the arm was set up with.

    Raises
    ------
    ValueError
        Other joints, rate or units.
    SetupError
        A trajectory outside a servo's range or above a bound.
    """
    if plan is pre.plan:
        return
    mine = [(j.name, j.id) for j in pre.plan.joints]
    theirs = [(j.name, j.id) for j in plan.joints]
    if mine != theirs:
        raise ValueError(
            f"{plan.source}: its joints {theirs} are not the arm's {mine} ({pre.plan.source})"
        )
    if plan.rate_hz != pre.rate:
        raise ValueError(f"{plan.source}: rate_hz {plan.rate_hz:g}, the arm runs at {pre.rate:g}")
    if plan.units != pre.units:
        raise ValueError(f"{plan.source}: units {plan.units}, the arm's are {pre.units}")
    ex = extrema(plan.spline())
    u, b = pre.units, pre.bounds
    for j, joint in enumerate(plan.joints):
        low, high = ex.low[:, j].min(), ex.high[:, j].max()
        if low < b.low[j] - 1e-9 or high > b.high[j] + 1e-9:
            raise SetupError(
                f"{_where(plan, j)}joint '{joint.name}' moves over {low:.4g}..{high:.4g} {u}, "
                f"outside {_span(pre.stop_limits[j])} {u} (the arm's limits and its servo's range)"
            )
        for kind, peak, bound in (
            ("velocity", ex.peak_velocity[j], b.velocity[j]),
            ("acceleration", ex.peak_acceleration[j], b.acceleration[j]),
        ):
            if peak > bound * (1 + 1e-9):
                raise SetupError(
                    f"{_where(plan, j)}joint '{joint.name}' reaches {kind} {peak:.6g}, above "
                    f"the arm's bound {bound:.6g}"
                )


def _ramp_refused(
    pre: Preflight, plan: Plan, exc: RampError, end: str, velocity, where: str
) -> SetupError:
    u, j = plan.units, exc.joint
    lim = pre.stop_limits[j]
    return SetupError(
        f"{_where(plan, j)}joint '{plan.joints[j].name}' {end} moving at "
        f"{velocity[j]:.4g} {u}/s; within its acceleration bound "
        f"{pre.bounds.acceleration[j]:.4g} {u}/s^2 that takes it to {exc.position:.4g} "
        f"{u}, outside {_span(lim)} {u} (its limits and its servo's range); {end[:-1]} the "
        f"file at rest (endpoints: rest, or a pinned v of 0 at {where}), or raise the "
        f"acceleration limit"
    )


def plan_play(
    pre: Preflight, plan: Plan, start: NDArray[np.float64], approach_allowed: bool = True
) -> PlannedMotion:
    """The run-in from ``start`` (at rest) to the plan's first state, the plan, and its run-out
    back to rest on the last waypoint when it ends moving, as one C1 curve.

    The run-in is left out where one tick covers the distance from rest; it enters a plan that
    starts moving at the plan's own velocity on a grid tick (:func:`trajgen.motion.run_in`).

    Raises
    ------
    SetupError
        ``--no-approach`` with a start away from waypoint 0 or a moving start, or ends that
        no ramp inside the envelope reaches. Nothing has moved.
    ValueError
        A plan for other joints, rate or units than the arm's.
    """
    check_compatible(pre, plan)
    u = plan.units
    start = np.asarray(start, dtype=np.float64)
    distance = np.abs(plan.positions[0] - start)
    if not approach_allowed and np.any(distance > pre.approach_tolerance()):
        j = int(np.argmax(distance - pre.approach_tolerance()))
        raise SetupError(
            f"joint '{plan.joints[j].name}' is at {start[j]:.4g} {u}, "
            f"{distance[j]:.4g} {u} from waypoint 0; without "
            f"--no-approach trajgen moves there first"
        )
    trajectory = plan.spline()
    first, last = trajectory.velocities[0], trajectory.velocities[-1]
    limits = pre.limits_with_bounds()
    move = None
    if np.any(first != 0) or np.any(distance > pre.jump_tolerance()):
        if np.any(first != 0) and not approach_allowed:
            j = int(np.argmax(np.abs(first)))
            raise SetupError(
                f"joint '{plan.joints[j].name}' starts moving at {first[j]:.4g} {u}/s, so "
                f"trajgen runs in to waypoint 0 at that speed, which --no-approach forbids; "
                f"start the file at rest: endpoints: rest, or a pinned v of 0 at waypoint 0"
            )
        try:
            move = run_in(start, plan.positions[0], first, limits, pre.rate, pre.rad)
        except RampError as exc:
            raise _ramp_refused(pre, plan, exc, "starts", first, "waypoint 0") from None
    if np.any(last != 0):
        try:
            trajectory = join(trajectory, run_out(plan.positions[-1], last, limits, pre.rad))
        except RampError as exc:
            raise _ramp_refused(pre, plan, exc, "ends", last, "the last waypoint") from None
    shifted = HermiteSpline(
        trajectory.times - trajectory.times[0], trajectory.positions, trajectory.velocities
    )
    run_out_duration = float(trajectory.times[-1] - plan.times[-1])
    if move is None:
        return PlannedMotion("play", shifted, 0.0, 0.0, run_out_duration, plan.source, start)
    return PlannedMotion(
        "play",
        join(move, shifted),
        float(move.times[-1]),
        float(np.abs(plan.positions[0] - start).max()),
        run_out_duration,
        plan.source,
    )


Target = Mapping[str, float] | Sequence[float]


def target_positions(
    pre: Preflight, start: NDArray[np.float64], target: Target
) -> NDArray[np.float64]:
    """``target`` (by joint name, or a sequence in joint order; file units) as an array, the
    joints it leaves out where they are.

    Raises
    ------
    ValueError
        An unknown joint, a sequence of the wrong length, a value that is not finite or
        outside the joint's limits and its servo's range.
    """
    names = pre.names
    goal = np.array(start, dtype=np.float64)
    if isinstance(target, Mapping):
        for name, value in target.items():
            if name not in names:
                raise ValueError(f"no joint named {name!r}; the arm's joints are {names}")
            goal[names.index(name)] = float(value)
    else:
        values = [float(v) for v in target]
        if len(values) != len(names):
            raise ValueError(f"{len(values)} positions for {len(names)} joints {names}")
        goal[:] = values
    u = pre.units
    for j, (name, lim, q) in enumerate(zip(names, pre.stop_limits, goal, strict=True)):
        if not math.isfinite(q):
            raise ValueError(f"joint '{name}': position {q} is not a finite number")
        if (lim.min is not None and q < lim.min) or (lim.max is not None and q > lim.max):
            raise ValueError(
                f"joint '{name}': {q:.6g} {u} is outside {_span(lim)} {u} (its limits and its "
                f"servo's range)"
            )
        goal[j] = q
    return goal


def plan_move(
    pre: Preflight, start: NDArray[np.float64], target: Target, duration: float | None = None
) -> PlannedMotion:
    """A rest-to-rest move from ``start`` to ``target`` within every joint's limits.

    The cubic ``q = start + d (3 s^2 - 2 s^3)`` (:func:`trajgen.motion.approach`), fastest
    within the velocity and acceleration limits when ``duration`` is None, else over
    ``duration`` seconds.

    Raises
    ------
    ValueError
        A bad target (see :func:`target_positions`), or a ``duration`` shorter than the
        limits allow (the message gives the shortest).
    """
    start = np.asarray(start, dtype=np.float64)
    goal = target_positions(pre, start, target)
    fastest = approach(start, goal, pre.plan.limits, pre.rad)
    if duration is None:
        return PlannedMotion("move", fastest, source="move_to")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, not {duration}")
    shortest = float(fastest.times[-1])
    if np.any(goal != start) and duration < shortest * (1 - 1e-12):
        raise ValueError(
            f"duration {duration:g} s is too short: within the joints' velocity and "
            f"acceleration limits this move takes at least {shortest:.4g} s"
        )
    rest = np.zeros((2, start.size))
    curve = HermiteSpline([0.0, duration], np.stack([start, goal]), rest)
    return PlannedMotion("move", curve, source="move_to")
