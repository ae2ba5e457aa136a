"""The setup sequence of a stream, from the port opening to torque on: every check made
before anything moves, frozen into a :class:`~trajgen.stream.planning.Preflight`.

The loop that follows is :mod:`trajgen.stream.engine`; :func:`run_stream` runs both for one plan.
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from drivers.control_table import known_models
from drivers.errors import BusError
from trajgen.budget import bus_budget
from trajgen.config import Plan
from trajgen.limits import JointLimits, extrema
from trajgen.motion import DEFAULT_STOP_ACCELERATION, DEFAULT_VELOCITY_BOUND
from trajgen.stream.clock import Clock
from trajgen.stream.errors import SetupError, Stopped, StopRequest
from trajgen.stream.guard import Bounds, CommandGuard
from trajgen.stream.health import HEALTH_INTERVAL, HealthSchedule
from trajgen.stream.log import TickLog
from trajgen.stream.planning import Preflight
from trajgen.stream.stats import Lateness, Tracking

__all__ = ["StreamOptions", "StreamReport", "run_stream"]

#: Longest Bus Watchdog the servos take (ROBOTIS e-manual: 127 x 20 ms).
WATCHDOG_MAX_MS = 2540
POSITION_MODES = {3: "position", 4: "extended position", 5: "current-based position"}
MODE_NAMES = {0: "current", 1: "velocity", 2: "position", 16: "PWM"}


@dataclass(frozen=True)
class StreamOptions:
    """How to stream (see ``trajgen stream --help``).

    feedback : read present positions every ``feedback`` ticks (0: never).
    approach : move to waypoint 0 first when a joint is away from it (else refuse).
    release : turn torque off at the end instead of holding.
    realtime : run the loop under the FIFO real-time scheduler where permitted.
    max_failures : consecutive failed ticks before the stream gives up.
    """

    feedback: int = 0
    approach: bool = True
    release: bool = False
    max_failures: int = 5
    log_path: str | None = None
    latency_path: str | None = None
    realtime: bool = True


@dataclass
class StreamReport:
    """What happened during one motion, for the summary.

    Attributes
    ----------
    port : str
    rate_hz : float
    ticks : int
        Goals sent.
    elapsed : float
        From the motion's first tick to one period past its last (s).
    approach_duration, approach_distance, run_out_duration : float
        The planned moves around the plan (s, file units, s).
    lateness : Lateness
    tracking : Tracking
        Peak tracking error over the feedback reads.
    watchdog_ms : int
        The Bus Watchdog while streaming (0: none).
    hardware_polled : bool
        Health checked by hardware-error polls between ticks.
    released : bool
        Torque was turned off at the end.
    realtime : bool
        The loop ran under ``SCHED_FIFO``.
    warnings : list of str
    stopped : str or None
        How the motion was stopped on request (``Motion.stop``), when it was.
    follow : trajgen.stream.follow.FollowStats or None
        For ``follow``: targets received, dropped, clamped, retimed, starvations, latencies.
    """

    port: str
    rate_hz: float
    ticks: int = 0
    elapsed: float = 0.0
    approach_duration: float = 0.0
    approach_distance: float = 0.0
    run_out_duration: float = 0.0
    lateness: Lateness | None = None
    tracking: Tracking | None = None
    watchdog_ms: int = 0
    hardware_polled: bool = False
    released: bool = False
    realtime: bool = False
    warnings: list[str] = field(default_factory=list)
    stopped: str | None = None
    follow: object = None


class _Session:
    def __init__(self, plan: Plan, bus, options: StreamOptions, clock: Clock, stop: StopRequest,
                 progress: TextIO | None) -> None:  # fmt: skip
        self.plan, self.bus, self.options, self.clock, self.stop = plan, bus, options, clock, stop
        self.progress = progress
        self.ids = [j.id for j in plan.joints]
        self.rad = plan.radians_per_unit
        self.rate = plan.rate_hz
        self.period = 1.0 / self.rate
        self.report = StreamReport(bus.port, self.rate)
        self.report.lateness = Lateness(self.period)
        self.report.tracking = Tracking(len(self.ids))
        self.log: TickLog | None = None
        self.write_failures = 0
        self.read_failures = 0
        self.watchdog_ids: list[int] = []
        self.stop_limits: list[JointLimits] = list(plan.limits)
        self.bounds: Bounds | None = None
        self.guard: CommandGuard | None = None
        self.health = HealthSchedule(self.ids, self.rate, options.feedback)
        self.poll_cost = 0.0  # the bus budget's time for one health poll
        self.origin = 0.0
        self.slot = 0  # index of the current tick on the stream's deadline grid
        self.last_sent = 0.0
        self.tick = 0

    # -- setup ---------------------------------------------------------------------------------

    def check_servos(self) -> None:
        found = self.bus.ping(self.ids)
        missing = [i for i in self.ids if i not in found]
        if missing:
            names = ", ".join(
                f"{i} ({j.name})"
                for i, j in zip(self.ids, self.plan.joints, strict=True)
                if i in missing
            )
            raise SetupError(f"{self.bus.port}: no answer from servo id {names}; nothing was sent")
        for j, (joint, servo_id) in enumerate(zip(self.plan.joints, self.ids, strict=True)):
            servo = found[servo_id]
            if joint.model is not None and servo.model_number != joint.model:
                raise SetupError(
                    f"{self._where(j)}joint '{joint.name}' names model "
                    f"{known_models().get(joint.model)} ({joint.model}), but servo {servo_id} is "
                    f"a {servo.model_name} ({servo.model_number}); nothing was sent"
                )
        modes = self.bus.operating_modes(self.ids)
        for joint, servo_id in zip(self.plan.joints, self.ids, strict=True):
            mode = modes[servo_id]
            if mode not in POSITION_MODES:
                raise SetupError(
                    f"servo {servo_id} (joint '{joint.name}') is in {MODE_NAMES.get(mode, 'mode')} "
                    f"mode (Operating Mode {mode}); trajgen streams goal positions, so set it to "
                    f"position mode (3)"
                )
        ex = extrema(self.plan.spline())
        for j, (joint, servo_id) in enumerate(zip(self.plan.joints, self.ids, strict=True)):
            lo, hi = self.bus.goal_range(servo_id)
            self.stop_limits[j] = _within(joint.limits, lo / self.rad, hi / self.rad)
            need_lo, need_hi = ex.low[:, j].min() * self.rad, ex.high[:, j].max() * self.rad
            if need_lo < lo - 1e-9 or need_hi > hi + 1e-9:
                u = self.plan.units
                raise SetupError(
                    f"{self._where(j)}joint '{joint.name}' moves over {need_lo / self.rad:.4g}.."
                    f"{need_hi / self.rad:.4g} {u}, but servo {servo_id} "
                    f"({found[servo_id].model_name}) accepts goals in "
                    f"{lo / self.rad:.4g}..{hi / self.rad:.4g} {u} (its range and position limits)"
                )
        self.bounds = self.envelope()
        self.check_envelope(ex.peak_velocity, ex.peak_acceleration)

    def _where(self, joint: int) -> str:
        """``FILE:LINE: `` of a joint, for a message about it."""
        line = self.plan.joint_line(joint)
        return f"{self.plan.source}:{line}: " if line else f"{self.plan.source}: "

    def envelope(self) -> Bounds:
        """The guard's bounds: the joints' limits within the servos' ranges; where a joint has
        no velocity or acceleration limit, its servo's top speed and the stop's deceleration."""
        top = self.bus.top_speed(self.ids)
        lim = self.stop_limits
        return Bounds(
            low=np.array([-np.inf if m.min is None else m.min for m in lim]),
            high=np.array([np.inf if m.max is None else m.max for m in lim]),
            velocity=np.array(
                [
                    m.velocity or (top.get(i) or DEFAULT_VELOCITY_BOUND) / self.rad
                    for m, i in zip(lim, self.ids, strict=True)
                ]
            ),  # fmt: skip
            acceleration=np.array(
                [m.acceleration or DEFAULT_STOP_ACCELERATION / self.rad for m in lim]
            ),
        )

    def check_envelope(self, peak_velocity, peak_acceleration) -> None:
        """Refuse a trajectory that goes faster than a default bound (the file sets none)."""
        u, b = self.plan.units, self.bounds
        for j, joint in enumerate(self.plan.joints):
            for kind, peak, bound, unit in (
                ("velocity", peak_velocity[j], b.velocity[j], f"{u}/s"),
                ("acceleration", peak_acceleration[j], b.acceleration[j], f"{u}/s^2"),
            ):
                if peak > bound * (1 + 1e-9):
                    raise SetupError(
                        f"{self._where(j)}joint '{joint.name}' reaches {kind} "
                        f"{peak:.6g} {unit}, above the default bound {bound:.6g} {unit} that "
                        f"applies where the file sets no {kind} limit; to allow it, set "
                        f"limits: {{{kind}: {_ceil_figure(peak)}}} on the joint"
                    )

    def check_budget(self) -> None:
        delays = self.bus.return_delay_us(self.ids)
        budget = bus_budget(
            n_servos=len(self.ids),
            protocol=self.bus.protocol,
            baudrate=self.bus.serial.baudrate,
            rate_hz=self.rate,
            feedback_every=self.options.feedback,
            return_delay_us=max(delays.values()),
            latency_ms=self.bus.latency_ms,
            latency_path=self.options.latency_path,
        )
        if budget.verdict == "impossible":
            raise SetupError(budget.message)
        if budget.verdict == "tight":
            self.report.warnings.append(budget.message)
        if self.health.needed:
            self.poll_cost = budget.poll * self.health.per_poll
            if budget.write + self.poll_cost > 0.5 * self.period:
                raise SetupError(
                    f"bus budget: at {self.rate:g} Hz a tick has {self.period * 1e6:.0f} us, "
                    f"but the sync write ({budget.write * 1e6:.0f} us) and a health check "
                    f"({self.poll_cost * 1e6:.0f} us, reading {self.health.per_poll} servo's "
                    f"hardware-error status) need more than half of it; every servo must be "
                    f"checked at least every {HEALTH_INTERVAL * 1e3:.0f} ms; to fix: read "
                    f"positions with --feedback N (N <= {math.floor(HEALTH_INTERVAL * self.rate)})"
                    + (", set the servos' Return Delay Time to 0" if max(delays.values()) else "")
                    + ", lower --rate, or raise the baud rate (servos and --baudrate)"
                )
            self.report.hardware_polled = True

    def present(self) -> NDArray[np.float64]:
        read = self.bus.read_positions(self.ids)
        return np.array([read[i] for i in self.ids]) / self.rad

    def check_start(self, start: NDArray[np.float64]) -> None:
        u = self.plan.units
        for joint, lim, q in zip(self.plan.joints, self.stop_limits, start, strict=True):
            if (lim.min is not None and q < lim.min) or (lim.max is not None and q > lim.max):
                low = "-inf" if lim.min is None else f"{lim.min:.4g}"
                high = "inf" if lim.max is None else f"{lim.max:.4g}"
                raise SetupError(
                    f"joint '{joint.name}' is at {q:.4g} {u}, outside {low}..{high} {u} (its "
                    f"limits and its servo's range); move it inside first"
                )

    def arm_watchdog(self) -> None:
        """Arm the Bus Watchdog where servos have one, if it can outlast a few periods."""
        ms = int(20 * math.ceil(max(0.1, 10 * self.period) * 1000 / 20))
        if ms > WATCHDOG_MAX_MS:
            ms = WATCHDOG_MAX_MS
            if 2 * self.period * 1000 > WATCHDOG_MAX_MS:
                self.report.warnings.append(
                    f"bus watchdog not armed: at {self.rate:g} Hz a tick is longer than its "
                    f"{WATCHDOG_MAX_MS} ms maximum"
                )
                return
        self.watchdog_ids = [i for i in self.ids if self.bus.has_item(i, "Bus Watchdog")]
        if self.watchdog_ids:
            self.bus.set_watchdog(self.watchdog_ids, ms)
            self.report.watchdog_ms = ms

    def clear_watchdog(self) -> None:
        """Disarm (and un-trip) the Bus Watchdog; a failure is reported, not raised."""
        if not self.watchdog_ids:
            return
        try:
            self.bus.clear_watchdog(self.watchdog_ids)
        except BusError as exc:
            self.report.watchdog_ms = 0
            self.report.warnings.append(f"bus watchdog could not be cleared: {exc}")

    # -- the sequence --------------------------------------------------------------------------

    def set_up(self) -> Preflight:
        """Everything before the first write, frozen: raises before anything has moved."""
        self.check_servos()
        self.check_budget()
        start = self.present()
        self.check_start(start)
        return Preflight(
            plan=self.plan,
            port=self.bus.port,
            stop_limits=tuple(self.stop_limits),
            bounds=self.bounds,
            start=start,
            poll_cost=self.poll_cost,
            hardware_polled=self.report.hardware_polled,
        )

    def check_stop_before_moving(self) -> None:
        if self.stop.count:
            raise Stopped(self.stop.signum, f"stopped by {self.stop.name} before moving")

    def release(self) -> None:
        try:
            self.bus.torque(self.ids, False)
            self.report.released = True
        except BusError as exc:
            self.report.warnings.append(f"torque could not be released: {exc}")

    @property
    def end_state(self) -> str:
        return "torque released" if self.options.release else "holding"

    def torque_states(self) -> str:
        """What each servo does after a hardware error: a servo that shut down has no torque."""
        try:
            torque = self.bus.torque_enabled(self.ids)
        except BusError:
            return f"torque state unknown; {self.end_state} where torque is on"
        off = [i for i in self.ids if not torque.get(i)]
        if not off:
            return f"all servos {self.end_state}"
        names = ", ".join(
            f"{i} ({j.name})" for i, j in zip(self.ids, self.plan.joints, strict=True) if i in off
        )
        rest = "the others are " + self.end_state if len(off) < len(self.ids) else ""
        reboot = (
            f"trajgen reboot --port {shlex.quote(self.bus.port)} --ids {','.join(map(str, off))}"
        )
        return (
            f"torque is off on servo {names} (it shut down; to clear the error: {reboot}, or "
            f"power-cycle it)" + (f"; {rest}" if rest else "")
        )


def _within(limits: JointLimits, low: float, high: float) -> JointLimits:
    """The joint's limits narrowed to ``[low, high]`` (its servo's goal range)."""
    return JointLimits(
        low if limits.min is None else max(limits.min, low),
        high if limits.max is None else min(limits.max, high),
        limits.velocity,
        limits.acceleration,
    )


def run_stream(
    plan: Plan,
    bus,
    options: StreamOptions,
    clock: Clock,
    stop: StopRequest | None = None,
    progress: TextIO | None = None,
) -> StreamReport:
    """Stream a plan to an opened servo bus, safely from the first command to the last.

    Parameters
    ----------
    plan : Plan
        Validated waypoint file; every joint needs a servo ``id``.
    bus : drivers.dynamixel.DynamixelBus
        Opened on the servos' port, with the joints' calibration.
    options : StreamOptions
    clock : Clock
        ``MonotonicClock()`` for real time, ``SimulatedClock()`` to run as fast as possible.
    stop : StopRequest, optional
        Set by signal handlers: once for a controlled stop, twice to stop at once.
    progress : text stream, optional
        Where to draw a progress line (a terminal).

    Returns
    -------
    StreamReport

    Raises
    ------
    trajgen.errors.ConfigError
        A joint without a servo ``id``; nothing was opened or sent.
    SetupError
        Before anything moved: a missing servo, a wrong mode or range, the bus budget, a
        trajectory above a default bound, an end that no run-in or run-out reaches in range.
    MotionFault
        During motion: a communication or hardware fault, a lost port, a failing log, or a goal
        the command guard refused; the servos were stopped and hold where the bus allowed.
    Stopped
        A stop was requested by a signal; the servos decelerated and hold.
    """
    from trajgen.stream.host import stream_plan

    plan.require_ids()
    return stream_plan(plan, bus, options, clock, stop or StopRequest(), progress)


def _ceil_figure(value: float) -> str:
    """``value`` rounded up to two significant figures, for a suggested limit."""
    scale = 10.0 ** (math.floor(math.log10(value)) - 1)
    return f"{math.ceil(value / scale - 1e-9) * scale:g}"
