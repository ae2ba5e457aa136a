"""One stream, from the port opening to the final hold: the sequence and the control loop.

The only part of trajgen that knows the clock; it is passed in, so tests run without sleeping.
"""

from __future__ import annotations

import gc
import math
import os
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from drivers.errors import BusError, CommunicationError, GoalOutOfRange, ServoError
from trajgen.budget import bus_budget
from trajgen.config import Plan
from trajgen.limits import JointLimits, extrema
from trajgen.motion import DEFAULT_APPROACH_VELOCITY, StopProfile, approach
from trajgen.sampling import evaluate_grid, sample_count
from trajgen.spline import HermiteSpline
from trajgen.stream.clock import Clock, MonotonicClock, realtime_priority
from trajgen.stream.errors import MotionFault, SetupError, Stopped, StopRequest
from trajgen.stream.log import TickLog
from trajgen.stream.stats import Lateness, Tracking

__all__ = ["StreamOptions", "StreamReport", "run_stream"]

#: A joint farther than this from waypoint 0 (rad) gets an approach move first; less if one
#: tick at its velocity limit would not cover it.
APPROACH_TOLERANCE = math.radians(0.5)
#: Longest Bus Watchdog the servos take (ROBOTIS e-manual: 127 x 20 ms).
WATCHDOG_MAX_MS = 2540
POSITION_MODES = {3: "position", 4: "extended position", 5: "current-based position"}
MODE_NAMES = {0: "current", 1: "velocity", 2: "position", 16: "PWM"}
#: Samples computed at once along the trajectory.
CHUNK = 1024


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
    lateness: Lateness | None = None
    tracking: Tracking | None = None
    watchdog_ms: int = 0
    hardware_polled: bool = False
    released: bool = False
    realtime: bool = False
    warnings: list[str] = field(default_factory=list)


class _Source:
    """Samples of one phase on the control grid, computed a chunk at a time."""

    def __init__(self, spline: HermiteSpline, rate_hz: float) -> None:
        self.spline, self.rate = spline, rate_hz
        self.count = sample_count(spline.times[0], spline.times[-1], rate_hz)
        self._k0, self._q, self._v = 0, None, None

    def prepare(self, k: int) -> None:
        """Have sample ``k`` ready; called in a tick's slack so the next tick finds it."""
        if k < self.count and (self._q is None or not self._k0 <= k < self._k0 + len(self._q)):
            end = min(k + CHUNK, self.count)
            _, self._q, self._v, _ = evaluate_grid(self.spline, self.rate, k, end, derivatives=True)
            self._k0 = k

    def at(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        self.prepare(k)
        return self._q[k - self._k0], self._v[k - self._k0]


class _StopSource:
    """The stop profile one tick on from the last command sent, so velocity carries on."""

    def __init__(self, profile: StopProfile, rate_hz: float) -> None:
        self.profile, self.rate = profile, rate_hz
        self.count = max(1, math.ceil(profile.duration * rate_hz - 1e-9))

    def prepare(self, k: int) -> None:
        pass

    def at(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = (k + 1) / self.rate
        return self.profile(t), self.profile.velocity_at(t)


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
        self.origin = 0.0
        self.slot = 0  # index of the current tick on the stream's deadline grid
        self.last_sent = 0.0
        self.tick = 0
        self.poll_every = 0
        self.poll_next = 0  # which servo is polled next
        self.poll_next_tick = 0
        self.poll_cost = 0.0  # seconds the last hardware poll took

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
                    f"joint '{joint.name}' moves over {need_lo / self.rad:.4g}.."
                    f"{need_hi / self.rad:.4g} {u}, but servo {servo_id} "
                    f"({found[servo_id].model_name}) accepts goals in "
                    f"{lo / self.rad:.4g}..{hi / self.rad:.4g} {u} (its range and position limits)"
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
        if not self.options.feedback and budget.poll_fits:
            self.poll_every = max(1, round(0.2 * self.rate))
            self.poll_cost = budget.poll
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
        """Per joint (file units), how far from waypoint 0 a start may be without an approach:
        0.5 deg, or less where one tick at the joint's velocity limit would not cover it."""
        default = DEFAULT_APPROACH_VELOCITY / self.rad
        speed = np.array([lim.velocity or default for lim in self.plan.limits])
        return np.minimum(APPROACH_TOLERANCE / self.rad, speed * self.period)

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

    def send(self, goal: NDArray[np.float64], deadline: float) -> CommunicationError | None:
        """One sync write of ``goal``, tried again once if the tick's time allows."""
        goals = self.goals(goal)
        error = None
        for _ in range(2):
            try:
                self.bus.write_positions(goals)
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
        except CommunicationError as exc:
            return None, exc
        self.report.tracking.record(goal, measured)
        return measured, None

    def count_failures(self, write_error, read_error) -> None:
        """Consecutive failed writes, and consecutive failed reads; too many end the stream."""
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

    def _failures(self, exc: Exception, count: int) -> str:
        return f"{exc}; {count} consecutive failures at t={self.slot / self.rate:.3f} s"

    def poll_hardware(self, next_deadline: float) -> CommunicationError | None:
        """Read one servo's hardware error status, in the slack before the next tick only."""
        before = self.clock.now()
        if next_deadline - before < 1.5 * self.poll_cost:
            self.poll_next_tick = self.tick + 1
            return None
        servo_id = self.ids[self.poll_next % len(self.ids)]
        self.poll_next_tick = self.tick + self.poll_every
        try:
            errors = self.bus.read_errors([servo_id])[servo_id]
        except ServoError as exc:
            raise _HardwareFault(servo_id, _what(exc)) from None
        except CommunicationError as exc:
            return exc  # the same servo is asked again next time
        finally:
            self.poll_cost = max(0.5 * self.poll_cost, self.clock.now() - before)
        self.poll_next += 1
        if errors:
            raise _HardwareFault(servo_id, str(errors))
        return None

    def run_phase(self, name: str, source, reads: bool = True, seen: int = 0):
        """Stream ``source`` tick by tick; return the last ``(goal, velocity)`` sent if more
        than ``seen`` stops have been requested, None when it ran to its end."""
        start, k = self.slot, 0
        lateness = self.report.lateness
        every = self.options.feedback if reads else 0
        poll = self.poll_every if reads else 0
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
            write_error = self.send(goal, deadline)
            if write_error is None:
                self.state = (goal, velocity)
                self.report.ticks += 1
                self.last_sent = now
            measured = read_error = None
            if every and self.tick % every == 0:
                measured, read_error = self.feedback(goal)
            elif poll and self.tick >= self.poll_next_tick:
                read_error = self.poll_hardware(deadline + self.period)
            self.count_failures(write_error, read_error)
            if self.log is not None:
                self.log.write(name, self.slot / self.rate, now - self.origin, goal, measured)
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
        """Decelerate from ``state`` to rest within the limits; False if cut short by a signal."""
        position, velocity = state
        profile = StopProfile.plan(position, velocity, self.stop_limits, self.rad)
        self.stop_duration = profile.duration
        self.write_failures = self.read_failures = 0
        source = _StopSource(profile, self.rate)
        return self.run_phase("stop", source, reads=False, seen=self.stop.count) is None

    # -- the sequence --------------------------------------------------------------------------

    def run(self) -> StreamReport:
        try:
            start, needs_approach = self.set_up()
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
                        self.stream(start, needs_approach)
                else:
                    self.stream(start, needs_approach)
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

    def set_up(self) -> tuple[NDArray[np.float64], bool]:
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
        needs_approach = bool(np.any(distance > self.approach_tolerance()))
        if needs_approach and not self.options.approach:
            j = int(np.argmax(distance - self.approach_tolerance()))
            raise SetupError(
                f"joint '{plan.joints[j].name}' is at {start[j]:.4g} {plan.units}, "
                f"{distance[j]:.4g} {plan.units} from waypoint 0; without "
                f"--no-approach trajgen moves there first"
            )
        self.check_stop_before_moving()
        watchdog = [i for i in self.ids if self.bus.has_item(i, "Bus Watchdog")]
        if watchdog:
            self.bus.clear_watchdog(watchdog)  # a watchdog tripped earlier would ignore goals
        self.bus.write_positions(self.goals(start))
        return start, needs_approach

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

    def stream(self, start: NDArray[np.float64], needs_approach: bool) -> None:
        plan = self.plan
        phases = [("trajectory", _Source(plan.spline(), self.rate))]
        if needs_approach:
            move = approach(start, plan.positions[0], plan.limits, self.rad)
            self.report.approach_duration = move.duration
            self.report.approach_distance = float(np.abs(plan.positions[0] - start).max())
            phases.insert(0, ("approach", _Source(move, self.rate)))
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
        except _ReadFault as exc:
            self.controlled_stop(self.state)
            raise MotionFault(f"{exc}; stopped and {self.end_state}") from None
        except _HardwareFault as exc:
            joint = plan.joints[self.ids.index(exc.servo_id)].name
            self.controlled_stop(self.state)
            raise MotionFault(
                f"servo {exc.servo_id} (joint '{joint}'): hardware error: {exc}; "
                f"stopped at t={self.slot / self.rate:.3f} s and {self.end_state}"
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
    SetupError
        Before anything moved: a missing servo, a wrong mode or range, the bus budget.
    MotionFault
        A communication or hardware fault during motion; the servos were stopped and hold.
    Stopped
        A stop was requested by a signal; the servos decelerated and hold.
    """
    plan.require_ids()
    return _Session(plan, bus, options, clock, stop or StopRequest(), progress).run()


def _what(exc: ServoError) -> str:
    return str(exc.hardware) if exc.hardware else str(exc)


class _ReadFault(Exception):
    pass


class _HardwareFault(Exception):
    def __init__(self, servo_id: int, what: str) -> None:
        super().__init__(what)
        self.servo_id = servo_id
