"""One stream, from the port opening to the final hold: the sequence and the control loop.

The only part of trajgen that knows the clock; it is passed in, so tests run without sleeping.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import shlex
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from drivers.control_table import known_models
from drivers.errors import BusError, CommunicationError, GoalOutOfRange, PortLost, ServoError
from trajgen.budget import bus_budget
from trajgen.config import Plan
from trajgen.limits import JointLimits, extrema
from trajgen.motion import (
    DEFAULT_APPROACH_VELOCITY,
    DEFAULT_STOP_ACCELERATION,
    DEFAULT_VELOCITY_BOUND,
    RampError,
    StopProfile,
    join,
    run_in,
    run_out,
)
from trajgen.stream.clock import Clock, MonotonicClock, realtime_priority
from trajgen.stream.errors import MotionFault, SetupError, Stopped, StopRequest
from trajgen.stream.guard import Bounds, CommandGuard, GuardTrip
from trajgen.stream.health import HEALTH_INTERVAL, HealthSchedule
from trajgen.stream.log import TickLog
from trajgen.stream.sources import CurveSource, StopSource
from trajgen.stream.stats import Lateness, Tracking

__all__ = ["StreamOptions", "StreamReport", "run_stream"]

#: With ``--no-approach``, how far from waypoint 0 (rad) a joint may start: the short settling
#: move to waypoint 0 is still planned. Less where one tick at its velocity limit would not
#: cover it.
APPROACH_TOLERANCE = math.radians(0.5)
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
    """What happened, for the summary."""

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

    def approach_tolerance(self) -> NDArray[np.float64]:
        """Per joint (file units), how far from waypoint 0 ``--no-approach`` lets a start be:
        0.5 deg, or less where one tick at the joint's velocity limit would not cover it."""
        default = DEFAULT_APPROACH_VELOCITY / self.rad
        speed = np.array([lim.velocity or default for lim in self.plan.limits])
        return np.minimum(APPROACH_TOLERANCE / self.rad, speed * self.period)

    def jump_tolerance(self) -> NDArray[np.float64]:
        """Per joint, a distance one tick covers within the guard's bounds from rest: a quarter
        of ``a T^2`` keeps the steps into and out of it within the acceleration bound."""
        b = self.bounds
        return np.minimum(0.25 * b.acceleration * self.period**2, b.velocity * self.period)

    def plan_ends(self, start: NDArray[np.float64]):
        """The run-in from ``start`` to the trajectory's first state (None where one tick
        covers it), and the trajectory with its run-out back to rest on the last waypoint when
        it ends moving. Refuses ends that cannot be planned inside the envelope, before
        anything moves."""
        plan, u = self.plan, self.plan.units
        trajectory = plan.spline()
        first, last = trajectory.velocities[0], trajectory.velocities[-1]
        limits = self.stop_limits_with_bounds()
        distance = np.abs(plan.positions[0] - start)
        move = None
        if np.any(first != 0) or np.any(distance > self.jump_tolerance()):
            if np.any(first != 0) and not self.options.approach:
                j = int(np.argmax(np.abs(first)))
                raise SetupError(
                    f"joint '{plan.joints[j].name}' starts moving at {first[j]:.4g} {u}/s, so "
                    f"trajgen runs in to waypoint 0 at that speed, which --no-approach forbids; "
                    f"start the file at rest: endpoints: rest, or a pinned v of 0 at waypoint 0"
                )
            try:
                move = run_in(start, plan.positions[0], first, limits, self.rate, self.rad)
            except RampError as exc:
                raise self._ramp_refused(exc, "starts", first, "waypoint 0") from None
        if np.any(last != 0):
            try:
                trajectory = join(trajectory, run_out(plan.positions[-1], last, limits, self.rad))
            except RampError as exc:
                raise self._ramp_refused(exc, "ends", last, "the last waypoint") from None
        return move, trajectory

    def _ramp_refused(self, exc: RampError, end: str, velocity, where: str) -> SetupError:
        u, j = self.plan.units, exc.joint
        lim = self.stop_limits[j]
        return SetupError(
            f"{self._where(j)}joint '{self.plan.joints[j].name}' {end} moving at "
            f"{velocity[j]:.4g} {u}/s; within its acceleration bound "
            f"{self.bounds.acceleration[j]:.4g} {u}/s^2 that takes it to {exc.position:.4g} "
            f"{u}, outside {_span(lim)} {u} (its limits and its servo's range); {end[:-1]} the "
            f"file at rest (endpoints: rest, or a pinned v of 0 at {where}), or raise the "
            f"acceleration limit"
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

    # -- the control loop ----------------------------------------------------------------------

    def goals(self, positions: NDArray[np.float64]) -> dict[int, float]:
        """File-unit joint positions as the bus takes them: ``{servo id: rad}``."""
        return dict(zip(self.ids, (positions * self.rad).tolist(), strict=True))

    def send(self, goal, velocity, deadline: float) -> CommunicationError | None:
        """Pass ``goal`` through the guard, then one sync write, tried again once if the tick's
        time allows."""
        self.guard.check(goal, self.slot)
        self.state = (goal, velocity)  # what the servos were told, whether or not it arrives
        goals = self.goals(goal)
        error = None
        for _ in range(2):
            try:
                self.bus.write_positions(goals)
            except PortLost:
                raise
            except CommunicationError as exc:
                error = exc
                if self.clock.now() >= deadline + 0.5 * self.period:
                    break
                continue
            except GoalOutOfRange as exc:
                raise MotionFault(f"refused to command {exc}") from None
            return None
        return error

    def feedback(self, goal: NDArray[np.float64]):
        """Read present positions; return ``(measured, None)`` or ``(None, error)``."""
        try:
            measured = self.present()
        except ServoError as exc:
            raise _HardwareFault(exc.servo_id, _what(exc)) from None
        except PortLost:
            raise
        except CommunicationError as exc:
            return None, exc
        self.report.tracking.record(goal, measured)
        return measured, None

    def count_failures(self, write_error, read_error, read: bool) -> None:
        """Consecutive failed writes, and consecutive failed reads (a good read resets them);
        too many end the stream."""
        if write_error is not None:
            self.write_failures += 1
            if self.write_failures >= self.options.max_failures:
                raise MotionFault(
                    f"{self._failures(write_error, self.write_failures)}; "
                    f"the servos keep their last goal"
                )
        else:
            self.write_failures = 0
        if read_error is not None:
            self.read_failures += 1
            if self.read_failures >= self.options.max_failures:
                raise _ReadFault(self._failures(read_error, self.read_failures))
        elif read:
            self.read_failures = 0

    def _failures(self, exc: Exception, count: int) -> str:
        at = self.slot / self.rate
        return f"{self._named(exc)}; {count} consecutive failures at t={at:.3f} s"

    def _named(self, exc: Exception) -> str:
        """The bus's message with the joint's name beside the servo's id."""
        servo_id = getattr(exc, "servo_id", None)
        if servo_id not in self.ids:
            return str(exc)
        joint = self.plan.joints[self.ids.index(servo_id)].name
        return str(exc).replace(f"servo {servo_id}:", f"servo {servo_id} (joint '{joint}'):", 1)

    def poll_health(self, next_deadline: float) -> tuple[bool, CommunicationError | None]:
        """Read the next servos' hardware error status in the slack before the next tick; when
        there is no room, wait for a tick that has some, but never longer than one round.
        Returns whether a read was made, and its error."""
        health = self.health
        if next_deadline - self.clock.now() < 1.5 * self.poll_cost and not health.must(self.tick):
            health.defer(self.tick)
            return False, None
        ids = health.next_ids()
        try:
            errors = self.bus.read_errors(ids)
        except ServoError as exc:
            raise _HardwareFault(exc.servo_id, _what(exc)) from None
        except PortLost:
            raise
        except CommunicationError as exc:
            answered = ids.index(exc.servo_id) if exc.servo_id in ids else 0
            health.done(self.tick, answered)  # the silent servo is asked first next time
            return True, exc
        health.done(self.tick, len(ids))
        for servo_id in ids:
            if errors[servo_id]:
                raise _HardwareFault(servo_id, str(errors[servo_id]))
        return True, None

    def run_phase(self, name: str, source, reads: bool = True, seen: int = 0):
        """Stream ``source`` tick by tick; return the last ``(goal, velocity)`` sent if more
        than ``seen`` stops have been requested, None when it ran to its end."""
        start, k = self.slot, 0
        lateness = self.report.lateness
        every = self.options.feedback if reads else 0
        health = self.health if reads else None
        while k < source.count:
            deadline = self.origin + (start + k) * self.period
            self.clock.sleep_until(deadline)
            if self.stop.count > seen:
                self.slot = start + k
                return self.state
            now = self.clock.now()
            lateness.record(now - deadline)
            behind = int((now - deadline) * self.rate)
            if behind >= 1:  # never a burst of catch-up writes: send the sample for now
                skip = min(behind, source.count - 1 - k)
                lateness.missed += skip
                k += skip
                deadline = self.origin + (start + k) * self.period
            goal, velocity = source.at(k)
            self.slot = start + k
            write_error = self.send(goal, velocity, deadline)
            if write_error is None:
                self.report.ticks += 1
                self.last_sent = now
            measured = read_error = None
            read = False
            if every and self.tick % every == 0:
                measured, read_error = self.feedback(goal)
                read = True
            elif health is not None and health.due(self.tick):
                read, read_error = self.poll_health(deadline + self.period)
            self.count_failures(write_error, read_error, read)
            if self.log is not None:
                try:
                    self.log.write(name, self.slot / self.rate, now - self.origin, goal, measured)
                except OSError as exc:
                    raise _LogFault(exc) from None
            self.tick += 1
            self.show_progress(deadline)
            k += 1
            source.prepare(k)
        self.slot = start + source.count
        return None

    def show_progress(self, deadline: float) -> None:
        if self.progress is None or self.tick % max(1, round(0.25 * self.rate)):
            return
        elapsed = deadline - self.origin
        total = self.report.approach_duration + self.plan.duration
        achieved = self.report.ticks / (elapsed + self.period)
        self.progress.write(f"\r  {elapsed:7.2f} / {total:.2f} s  {achieved:7.1f} Hz ")
        self.progress.flush()

    def controlled_stop(self, state) -> bool:
        """Decelerate from ``state`` to rest within the bounds; False if cut short by a signal."""
        position, velocity = state
        profile = StopProfile.plan(position, velocity, self.stop_limits_with_bounds(), self.rad)
        self.stop_duration = profile.duration
        self.write_failures = self.read_failures = 0
        source = StopSource(profile, self.rate)
        try:
            return self.run_phase("stop", source, reads=False, seen=self.stop.count) is None
        except GuardTrip as trip:
            raise MotionFault(
                f"{self.describe(trip)} during the stop; stopped sending, the servos hold the "
                f"last goal"
            ) from None

    def stop_limits_with_bounds(self) -> list[JointLimits]:
        b = self.bounds
        return [
            JointLimits(m.min, m.max, v, a)
            for m, v, a in zip(self.stop_limits, b.velocity, b.acceleration, strict=True)
        ]

    def describe(self, trip: GuardTrip) -> str:
        """One line for a goal the guard refused."""
        u = self.plan.units
        joint = self.plan.joints[trip.joint].name
        at = f"at t={self.slot / self.rate:.3f} s"
        if trip.kind == "non-finite":
            return f"joint '{joint}': commanded a non-finite position ({trip.value}) {at}"
        if trip.kind in ("min", "max"):
            side = "below its min" if trip.kind == "min" else "above its max"
            return (
                f"joint '{joint}': commanded position {trip.value:.6g} {u} {side} "
                f"{trip.bound:.6g} {u} {at}"
            )
        unit = f"{u}/s" if trip.kind == "velocity" else f"{u}/s^2"
        return (
            f"joint '{joint}': commanded {trip.kind} {trip.value:.6g} {unit} above its bound "
            f"{trip.bound:.6g} {at}"
        )

    # -- the sequence --------------------------------------------------------------------------

    def run(self) -> StreamReport:
        try:
            start, ends = self.set_up()
        except BaseException as exc:
            if self.log is not None:  # nothing was streamed: leave no log behind
                self.log.close()
                os.unlink(self.log.path)
            if isinstance(exc, BusError):
                raise SetupError(f"{exc}; nothing moved") from None
            raise
        try:
            self.check_stop_before_moving()
            self.bus.torque(self.ids, True)
            self.state = (start, np.zeros_like(start))
            self.arm_watchdog()
            self.check_stop_before_moving()
            collecting = gc.isenabled()
            gc.disable()  # a collection pause would make a tick late; the loop makes no cycles
            try:
                if self.options.realtime and isinstance(self.clock, MonotonicClock):
                    with realtime_priority() as raised:
                        self.report.realtime = raised
                        self.stream(*ends)
                else:
                    self.stream(*ends)
            finally:
                if collecting:
                    gc.enable()
        finally:
            if self.log is not None:
                self.log.close()
            self.clear_watchdog()
            if self.options.release:
                self.release()
        self.report.elapsed = max(self.last_sent - self.origin, 0.0) + self.period
        return self.report

    def set_up(self):
        """Everything before torque comes on; raises before anything has moved."""
        plan = self.plan
        self.check_servos()
        self.check_budget()
        if self.options.log_path:
            try:
                self.log = TickLog(self.options.log_path, [j.name for j in plan.joints])
            except OSError as exc:
                raise SetupError(f"{self.options.log_path}: cannot write the log: "
                                 f"{exc.strerror}; nothing was sent") from None  # fmt: skip
        start = self.present()
        self.check_start(start)
        distance = np.abs(plan.positions[0] - start)
        if not self.options.approach and np.any(distance > self.approach_tolerance()):
            j = int(np.argmax(distance - self.approach_tolerance()))
            raise SetupError(
                f"joint '{plan.joints[j].name}' is at {start[j]:.4g} {plan.units}, "
                f"{distance[j]:.4g} {plan.units} from waypoint 0; without "
                f"--no-approach trajgen moves there first"
            )
        ends = self.plan_ends(start)
        self.guard = CommandGuard(self.bounds, self.period)
        try:
            self.guard.start(start, -1)
        except GuardTrip as trip:
            raise SetupError(f"{self.describe(trip)}; nothing was sent") from None
        self.check_stop_before_moving()
        watchdog = [i for i in self.ids if self.bus.has_item(i, "Bus Watchdog")]
        if watchdog:
            self.bus.clear_watchdog(watchdog)  # a watchdog tripped earlier would ignore goals
        self.bus.write_positions(self.goals(start))
        return start, ends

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

    def stream(self, move, trajectory) -> None:
        plan = self.plan
        phases = [("trajectory", CurveSource(trajectory, self.rate))]
        self.report.run_out_duration = float(trajectory.times[-1] - plan.times[-1])
        if move is not None:
            self.report.approach_duration = float(move.times[-1])
            self.report.approach_distance = float(np.abs(plan.positions[0] - move(0.0)[0]).max())
            phases.insert(0, ("approach", CurveSource(move, self.rate)))
            phases[0][1].count -= 1  # its last sample is the trajectory's first
        for _, source in phases:
            source.prepare(0)  # the first samples are ready before the first deadline
        self.origin = self.clock.now() + self.period
        self.slot = 0
        try:
            stopped = None
            for name, source in phases:
                stopped = self.run_phase(name, source)
                if stopped is not None:
                    break
        except GuardTrip as trip:
            message = self.describe(trip)
            self.controlled_stop((self.guard.last, self.guard.velocity))
            raise MotionFault(f"{message}; stopped and {self.end_state}") from None
        except _LogFault as exc:
            log, self.log = self.log, None
            with contextlib.suppress(OSError):
                log.close()
            at = self.slot / self.rate
            self.controlled_stop(self.state)
            raise MotionFault(
                f"{log.path}: the log could not be written ({exc.error.strerror or exc.error}) "
                f"at t={at:.3f} s; stopped and {self.end_state}; the log holds the ticks before"
            ) from None
        except _ReadFault as exc:
            self.controlled_stop(self.state)
            raise MotionFault(f"{exc}; stopped and {self.end_state}") from None
        except _HardwareFault as exc:
            joint = plan.joints[self.ids.index(exc.servo_id)].name
            at = self.slot / self.rate
            self.controlled_stop(self.state)
            raise MotionFault(
                f"servo {exc.servo_id} (joint '{joint}'): hardware error: {exc}; "
                f"stopped at t={at:.3f} s; {self.torque_states()}"
            ) from None
        except PortLost as exc:
            raise MotionFault(
                f"{exc} at t={self.slot / self.rate:.3f} s; the servos keep their last goal"
                + (
                    f" and their bus watchdog stops them within {self.report.watchdog_ms} ms"
                    if self.report.watchdog_ms
                    else ""
                )
            ) from None
        if stopped is None:
            return
        at = self.slot / self.rate
        name = self.stop.name
        if self.stop.count >= 2 or not self.controlled_stop(stopped):
            raise Stopped(
                self.stop.signum,
                f"stopped at once by a second {name} at t={at:.3f} s; "
                + ("torque released" if self.options.release else "holding the last goal"),
            )
        raise Stopped(
            self.stop.signum,
            f"stopped by {name} at t={at:.3f} s: decelerated to rest in "
            f"{self.stop_duration:.3f} s; {self.end_state}",
        )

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
    plan.require_ids()
    return _Session(plan, bus, options, clock, stop or StopRequest(), progress).run()


def _span(limits: JointLimits) -> str:
    low = "-inf" if limits.min is None else f"{limits.min:.4g}"
    high = "inf" if limits.max is None else f"{limits.max:.4g}"
    return f"{low}..{high}"


def _ceil_figure(value: float) -> str:
    """``value`` rounded up to two significant figures, for a suggested limit."""
    scale = 10.0 ** (math.floor(math.log10(value)) - 1)
    return f"{math.ceil(value / scale - 1e-9) * scale:g}"


def _what(exc: ServoError) -> str:
    return str(exc.hardware) if exc.hardware else str(exc)


class _ReadFault(Exception):
    pass


class _LogFault(Exception):
    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class _HardwareFault(Exception):
    def __init__(self, servo_id: int, what: str) -> None:
        super().__init__(what)
        self.servo_id = servo_id
