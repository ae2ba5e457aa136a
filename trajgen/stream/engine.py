"""The motion engine: one deadline loop, one command guard, one fault policy, from torque on
to close, for every face (``trajgen stream``, the ``Arm`` API, ``follow``).

Between motions the loop holds the last goal, written every ``IDLE_PERIOD`` (10 ms) rather
than on every slot, so the servos' Bus Watchdog stays fed, their health is still checked on its
schedule, and an open arm at rest costs its host little. A motion (a *job*) arrives in the
mailbox, already planned from where the arm rests; the loop samples its source once per tick,
passes each goal through the guard, writes it, reads what the fault policy asks for, and logs.
Speed, pause and stop commands reach the current job through the mailbox too. The loop is
driven by :meth:`Engine.serve` in whatever thread or process hosts it.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from drivers.errors import BusError, CommunicationError, PortLost
from trajgen.motion import StopProfile
from trajgen.stream.clock import MonotonicClock, collector_paused, realtime_priority
from trajgen.stream.errors import MotionFault, SetupError, Stopped, StopRequest
from trajgen.stream.faults import FaultPolicy, HardwareFault, LogFault, ReadFault
from trajgen.stream.guard import CommandGuard, GuardTrip
from trajgen.stream.health import HealthSchedule
from trajgen.stream.log import TickLog
from trajgen.stream.loop import DeadlineLoop, Mailbox, TickWork
from trajgen.stream.planning import PlannedMotion, Preflight
from trajgen.stream.session import StreamOptions, StreamReport
from trajgen.stream.sources import HoldSource, StopSource
from trajgen.stream.stats import Lateness, Tracking
from trajgen.stream.timescale import ScaledSource

__all__ = ["IDLE_PERIOD", "Command", "Engine", "describe_trip"]

#: Between motions the loop holds the last goal with a write about this often (s), not on
#: every slot: the Bus Watchdog needs one within its 100 ms, and an open arm that is not moving
#: should cost its host next to nothing. Health checks keep their own interval.
IDLE_PERIOD = 0.01


@dataclass
class Command:
    """One mailbox entry: ``kind`` with its ``payload``, and the request it answers to."""

    kind: str
    request: int = 0
    payload: object = None


def describe_trip(trip: GuardTrip, names, units: str, at: float) -> str:
    """One line for a goal the guard refused."""
    joint = names[trip.joint]
    when = f"at t={at:.3f} s"
    if trip.kind == "non-finite":
        return f"joint '{joint}': commanded a non-finite position ({trip.value}) {when}"
    if trip.kind in ("min", "max"):
        side = "below its min" if trip.kind == "min" else "above its max"
        return (
            f"joint '{joint}': commanded position {trip.value:.6g} {units} {side} "
            f"{trip.bound:.6g} {units} {when}"
        )
    unit = f"{units}/s" if trip.kind == "velocity" else f"{units}/s^2"
    return (
        f"joint '{joint}': commanded {trip.kind} {trip.value:.6g} {unit} above its bound "
        f"{trip.bound:.6g} {when}"
    )


class _Job:
    """A motion in the loop: its source, its report, and how it ends."""

    def __init__(self, request: int, source, report: StreamReport, total: float) -> None:
        self.request, self.source, self.report, self.total = request, source, report, total
        self.played = source  # the source asked for (``source`` becomes the stop's)
        self.k = 0
        self.start_slot = 0
        self.stopping: str | None = None  # "user", "signal" or "fault" once a stop runs
        self.stop_seen = 0  # stop requests counted when the stop began
        self.stop_at = 0.0
        self.stop_duration = 0.0
        self.outcome: BaseException | None = None  # raised when the stop ends (a fault)
        self.fault_tail = None  # builds the fault's message once the stop has ended

    def phase(self) -> str:
        """The log's phase name of this tick."""
        if self.stopping:
            return "stop"
        phase = getattr(self.source, "phase", None)
        return phase(self.k) if phase else "trajectory"


class Engine:
    """The loop and everything it owns, after the setup (:class:`Preflight`).

    Parameters
    ----------
    pre : Preflight
    setup : trajgen.stream.session._Session
        The setup sequence's object: watchdog, torque and the servos' torque states.
    bus : drivers.dynamixel.DynamixelBus
    clock : Clock
    stop : StopRequest
    options : StreamOptions
    progress : text stream, optional
        Where to draw a progress line while a job runs.
    log : TickLog, optional
    reply : callable, optional
        ``reply(request, value, error)``: how a finished request is answered.
    """

    def __init__(
        self,
        pre: Preflight,
        setup,
        bus,
        clock,
        stop: StopRequest,
        options: StreamOptions,
        progress: TextIO | None = None,
        log: TickLog | None = None,
        reply=None,
        mailbox: Mailbox | None = None,
    ) -> None:
        self.pre, self.setup, self.bus, self.clock = pre, setup, bus, clock
        self.stop, self.options, self.progress, self.log = stop, options, progress, log
        self.reply = reply or (lambda request, value, error: None)
        self.mailbox = mailbox or Mailbox()
        self.rate, self.period = pre.rate, pre.period
        self.health = HealthSchedule(pre.ids, pre.rate, options.feedback)
        # Slots between holding writes; every slot where feedback reads are asked for (they
        # are counted in ticks), and never more than the health polls' own spacing.
        self.idle_every = 1 if options.feedback else max(1, int(IDLE_PERIOD * pre.rate + 1e-9))
        if self.health.needed:
            self.idle_every = min(self.idle_every, self.health.every)
        self.faults = FaultPolicy(
            bus,
            pre.ids,
            pre.names,
            pre.rad,
            clock,
            pre.period,
            self.health,
            pre.poll_cost,
            options.max_failures,
        )
        self.guard = CommandGuard(pre.bounds, pre.period)
        self.loop = DeadlineLoop(clock, pre.period)
        self.early = TickWork(0.5 * pre.period, 2.0, 0.75 * pre.period)  # building ahead
        self.hold = HoldSource(pre.start)
        self.state = (np.array(pre.start, dtype=np.float64), np.zeros(len(pre.ids)))
        self.job: _Job | None = None
        self._reads: list[int] = []  # requests waiting for positions
        self._read_misses = 0  # position reads in a row that got no valid reply
        self._later: list[Command] = []  # targets to add once this tick's goal is written
        self.jobs_run = 0
        self.tick = 0
        self.last_sent = 0.0
        self.stops_seen = 0
        self.failed: BaseException | None = None
        self.closed = False
        self.watchdog_ms = 0
        self.realtime = False
        self.simulated = getattr(clock, "simulated", False)
        self.status = {"state": "holding", "speed": 1.0, "time": 0.0, "total": 0.0}
        self.on_tick = None  # called with the status after each tick (shared memory)

    # -- before motion --------------------------------------------------------------------------

    def check_stop_before_moving(self) -> None:
        """Raise :class:`Stopped` if a stop was requested before anything moved."""
        if self.stop.count:
            raise Stopped(self.stop.signum, f"stopped by {self.stop.name} before moving")

    def start(self) -> None:
        """Goal = present through the guard, torque on, the watchdog armed: nothing moves.

        Raises
        ------
        SetupError
            The present position fails the guard, or the bus fails (nothing moved).
        Stopped
            A stop was requested before anything moved.
        """
        start = self.state[0]
        try:
            self.guard.start(start, -1)
        except GuardTrip as trip:
            raise SetupError(
                f"{describe_trip(trip, self.pre.names, self.pre.units, 0.0)}; nothing was sent"
            ) from None
        try:
            self.check_stop_before_moving()
            watchdog = [i for i in self.pre.ids if self.bus.has_item(i, "Bus Watchdog")]
            if watchdog:
                self.bus.clear_watchdog(watchdog)  # a watchdog tripped earlier ignores goals
            self.bus.write_positions(self.faults.goals(start))
        except BusError as exc:
            raise SetupError(f"{exc}; nothing moved") from None
        self.check_stop_before_moving()
        self.bus.torque(self.pre.ids, True)
        self.setup.arm_watchdog()
        self.watchdog_ms = self.setup.report.watchdog_ms
        self.check_stop_before_moving()

    # -- the commands ---------------------------------------------------------------------------

    def post(self, command: Command) -> None:
        """Hand a command to the loop (from any thread)."""
        self.mailbox.post(command)

    def _report(self) -> StreamReport:
        report = StreamReport(self.pre.port, self.rate)
        report.lateness = Lateness(self.period)
        report.tracking = Tracking(len(self.pre.ids))
        report.watchdog_ms = self.watchdog_ms
        report.hardware_polled = self.pre.hardware_polled
        report.realtime = self.realtime
        report.warnings = list(self.setup.report.warnings)
        return report

    def _begin_play(self, command: Command) -> None:
        motion: PlannedMotion
        motion, speed = command.payload
        if self.job is not None:
            self.reply(command.request, None, RuntimeError("a motion is running"))
            return
        if np.any(np.abs(motion.start - self.hold.position) > 1e-9 * (1 + np.abs(motion.start))):
            self.reply(
                command.request,
                None,
                RuntimeError("the motion was planned from elsewhere than the arm rests"),
            )
            return
        phases = [(motion.approach_end, "approach"), (float("inf"), "trajectory")]
        if motion.kind == "move":
            phases = [(float("inf"), "move")]
        source = ScaledSource(motion.curve, self.rate, self.pre.bounds.acceleration, speed, phases)
        source.prepare(0)
        report = self._report()
        report.approach_duration = motion.approach_end
        report.approach_distance = motion.approach_distance
        report.run_out_duration = motion.run_out_duration
        self._start_job(command.request, source, report, motion.duration - motion.run_out_duration)

    def _start_job(self, request: int, source, report: StreamReport, total: float) -> None:
        job = _Job(request, source, report, total)
        job.start_slot = self.loop.slot
        start = getattr(source, "start", None)
        if start is not None:
            start(self.loop.deadline())
        self.job = job
        self.jobs_run += 1

    def _handle(self, command: Command) -> None:
        kind, job = command.kind, self.job
        if kind == "play":
            self._begin_play(command)
        elif kind == "job":  # a source built by the caller (follow)
            source, total = command.payload
            if self.job is not None:
                self.reply(command.request, None, RuntimeError("a motion is running"))
            else:
                self._start_job(command.request, source, self._report(), total)
        elif kind in ("speed", "pause", "resume"):
            if job is not None and job.request == command.request and not job.stopping:
                control = getattr(job.source, "set_speed" if kind == "speed" else kind, None)
                if control is not None:
                    control(*(() if command.payload is None else (command.payload,)))
        elif kind == "stop":
            if job is not None and job.request == command.request and not job.stopping:
                self._begin_stop(job, "user", self.state)
        elif kind == "push":  # applied after this tick's write: it only shapes later ones
            self._later.append(command)
        elif kind == "finish":
            if job is not None and job.request == command.request and not job.stopping:
                job.source.close()
        elif kind == "positions":  # read after this tick's write, not before it
            self._reads.append(command.request)
        elif kind == "close":
            self.closed = True
            if job is not None and not job.stopping:
                self._begin_stop(job, "user", self.state)

    # -- stops ----------------------------------------------------------------------------------

    def _at(self, job: _Job | None = None) -> float:
        job = job or self.job
        return (self.loop.slot - (job.start_slot if job else 0)) * self.period

    def _begin_stop(self, job: _Job, why: str, state, outcome=None) -> None:
        position, velocity = state
        profile = StopProfile.plan(position, velocity, self.pre.limits_with_bounds(), self.pre.rad)
        job.stopping, job.stop_seen = why, self.stop.count
        job.stop_at, job.stop_duration = self._at(job), profile.duration
        job.outcome = outcome
        job.source, job.k = StopSource(profile, self.rate), 0
        self.faults.reset()

    @property
    def end_state(self) -> str:
        """How the servos are left: ``holding`` or ``torque released``."""
        return "torque released" if self.options.release else "holding"

    def _signal_stopped(self, job: _Job | None, at_once: bool) -> Stopped:
        name = self.stop.name
        if job is None:
            what = "before moving" if self.jobs_run == 0 else f"while {self.end_state}"
            return Stopped(self.stop.signum, f"stopped by {name} {what}")
        if at_once:
            return Stopped(
                self.stop.signum,
                f"stopped at once by a second {name} at t={job.stop_at:.3f} s; "
                + ("torque released" if self.options.release else "holding the last goal"),
            )
        return Stopped(
            self.stop.signum,
            f"stopped by {name} at t={job.stop_at:.3f} s: decelerated to rest in "
            f"{job.stop_duration:.3f} s; {self.end_state}",
        )

    def _check_stop_request(self) -> None:
        """A new stop request (a signal): stop under control, or at once if one runs."""
        if self.stop.count <= self.stops_seen:
            return
        self.stops_seen = self.stop.count
        job = self.job
        if job is None:
            raise self._signal_stopped(None, False)
        if job.stopping:
            if self.stop.count > job.stop_seen:  # during a stop: hold where it is, now
                if job.stopping == "fault" and job.outcome is not None:
                    raise self._fault_outcome(job)
                raise self._signal_stopped(job, True)
            return
        self._begin_stop(job, "signal", self.state)
        if self.stop.count >= 2:
            raise self._signal_stopped(job, True)

    def _fault_outcome(self, job: _Job) -> BaseException:
        if job.fault_tail is not None:
            return MotionFault(job.fault_tail())
        return job.outcome

    def _finish(self, job: _Job) -> None:
        """The job's source ended: answer, and hold where it ended (or end the loop)."""
        self.job = None
        self.hold = HoldSource(self.state[0])
        self._clear_progress()
        report = job.report
        job_origin = self.loop.origin + job.start_slot * self.period
        report.elapsed = max(self.last_sent - job_origin, 0.0) + self.period
        report.follow = getattr(job.played, "stats", None)
        if job.stopping == "signal":
            raise self._signal_stopped(job, False)
        if job.stopping == "fault":
            raise self._fault_outcome(job)
        if job.stopping == "user":
            report.stopped = (
                f"stopped at t={job.stop_at:.3f} s: decelerated to rest in "
                f"{job.stop_duration:.3f} s; holding"
            )
        self.reply(job.request, (report, self.state[0].copy()), None)

    # -- the loop -------------------------------------------------------------------------------

    def serve(self, until_idle: bool = False, pause_gc: bool = True) -> None:
        """Run the loop until ``close`` (or, with ``until_idle``, until no job is left).

        A fault or a stop request ends it too: the job (if any) is answered with the error,
        which is raised to the caller as well, and kept in ``failed``.

        With ``pause_gc`` the cyclic garbage collector is off meanwhile (see
        :func:`~trajgen.stream.clock.collector_paused`).
        """
        try:
            with collector_paused(pause_gc):
                if self.options.realtime and isinstance(self.clock, MonotonicClock):
                    with realtime_priority() as raised:
                        self.realtime = raised
                        self._serve(until_idle)
                else:
                    self._serve(until_idle)
        except BaseException as exc:
            self.failed = exc
            if self.job is not None:
                self.reply(self.job.request, None, exc)
                self.job = None
            raise
        finally:
            self._clear_progress()

    def _serve(self, until_idle: bool) -> None:
        self.loop.start()
        while True:
            if self.job is None:
                if self.closed or (until_idle and self.jobs_run):
                    return
                if self.simulated:  # simulated time passes only while there is motion
                    while not self.mailbox._items and not self.stop.count and not self._reads:
                        self.mailbox.wait(0.05)
                        if self.mailbox._poll is not None:
                            break
                    self.loop.origin = self.clock.now() + self.period - self.loop.slot * self.period
            self._tick()

    def _tick(self) -> None:
        loop = self.loop
        deadline = loop.wait()
        for command in self.mailbox.take():
            self._handle(command)
        self._check_stop_request()
        job = self.job
        if job is None and self.closed:
            return
        now = self.clock.now()
        behind = loop.behind(now)
        if job is not None:
            job.report.lateness.record(now - deadline)
            if behind:
                count = job.source.count
                skip = behind if count is None else min(behind, count - 1 - job.k)
                job.report.lateness.missed += skip
                job.k += skip
                loop.slot += skip
        elif behind:
            loop.slot += behind
        deadline = loop.deadline()
        goal, velocity = self._goal(job)
        if goal is None:
            return
        self.state = (goal, velocity)  # what the servos were told, whether or not it arrives
        try:
            self._send(job, goal, deadline, now)
        except GuardTrip:
            raise
        except (ReadFault, HardwareFault, LogFault) as exc:
            self._fault_stop(job, exc)
        while self._later:
            command = self._later.pop(0)
            if job is not None and job.request == command.request and not job.stopping:
                job.source.push(*command.payload)
        self._answer_reads()
        self.mailbox.fetch()
        self.tick += 1
        loop.slot += 1 if job is not None or self.job is not None else self.idle_every
        if job is None:
            self.status = {"state": "holding", "speed": 1.0, "time": 0.0, "total": 0.0}
        if job is not None:
            self._show_progress(job)
            job.k += 1
            count = job.source.count
            if count is not None and job.k >= count:
                self._finish(job)
            else:
                job.source.prepare(job.k)
                self._work_ahead(job)
        if self.on_tick is not None:
            self.on_tick(self.status)

    def _answer_reads(self) -> None:
        """Answer the position requests with one sync read after this tick's write. A read
        that gets no reply, or a corrupt one, is tried again on the next ticks, one a tick,
        until ``max_failures`` in a row have failed: one glitch does not fail a request, and a
        tick never waits for a second reply."""
        if not self._reads:
            return
        value = error = None
        try:
            value = self.faults.present()
        except PortLost as exc:
            error = exc
        except CommunicationError as exc:
            self._read_misses += 1
            if self._read_misses < self.options.max_failures:
                return
            error = exc
        except BusError as exc:  # a servo answered with an error: asking again will not help
            error = exc
        self._read_misses = 0
        requests, self._reads = self._reads, []
        for request in requests:
            self.reply(request, value, error)

    def _work_ahead(self, job: _Job) -> None:
        """Let the source build ahead (a follower's next segment) in a tick with room for it
        (``early``): at least half a period left before the next deadline, and twice what
        building ahead takes (its slow commits take about twice its mean). A tick that read
        the bus has less, so the work lands in a quiet tick instead of making a busy one late;
        where none has room, the segment is built when its tick needs it."""
        ahead = getattr(job.source, "ahead", None)
        if ahead is None:
            return
        start = self.clock.now()
        if self.early.fits(self.loop.deadline() - start) and ahead(job.k):
            self.early.record(self.clock.now() - start)

    def _goal(self, job: _Job | None):
        """The goal of this tick, through the guard; a goal that fails it starts a stop."""
        source = job.source if job is not None else self.hold
        goal, velocity = source.at(job.k if job is not None else 0)
        try:
            self.guard.check(goal, self.loop.slot)
            return goal, velocity
        except GuardTrip as trip:
            message = describe_trip(trip, self.pre.names, self.pre.units, self._at(job))
            if job is None or job.stopping:
                raise MotionFault(
                    f"{message} during the stop; stopped sending, the servos hold the last goal"
                    if job is not None
                    else f"{message}; stopped sending, the servos hold the last goal"
                ) from None
            self._begin_stop(
                job,
                "fault",
                (self.guard.last, self.guard.velocity),
                MotionFault(f"{message}; stopped and {self.end_state}"),
            )
        goal, velocity = job.source.at(job.k)
        try:
            self.guard.check(goal, self.loop.slot)
        except GuardTrip as trip:
            message = describe_trip(trip, self.pre.names, self.pre.units, self._at(job))
            raise MotionFault(
                f"{message} during the stop; stopped sending, the servos hold the last goal"
            ) from None
        return goal, velocity

    def _send(self, job: _Job | None, goal, deadline: float, now: float) -> None:
        faults = self.faults
        try:
            write_error = faults.write(goal, deadline)
        except PortLost as exc:
            raise MotionFault(
                f"{exc} at t={self._at(job):.3f} s; the servos keep their last goal"
                + (
                    f" and their bus watchdog stops them within {self.watchdog_ms} ms"
                    if self.watchdog_ms
                    else ""
                )
            ) from None
        if write_error is None:
            if job is not None:
                job.report.ticks += 1
            self.last_sent = now
        reads = job is None or not job.stopping
        every = self.options.feedback if reads else 0
        measured = read_error = None
        read = False
        try:
            if every and self.tick % every == 0:
                measured, read_error = faults.feedback()
                read = True
                if measured is not None and job is not None:
                    job.report.tracking.record(goal, measured)
            elif reads and self.health.due(self.loop.slot):  # on the grid's time, not ticks
                read, read_error = faults.poll_health(self.loop.slot, deadline + self.period)
        except PortLost as exc:
            raise MotionFault(
                f"{exc} at t={self._at(job):.3f} s; the servos keep their last goal"
                + (
                    f" and their bus watchdog stops them within {self.watchdog_ms} ms"
                    if self.watchdog_ms
                    else ""
                )
            ) from None
        faults.count(write_error, read_error, read, self._at(job))
        if self.log is not None and job is not None:
            try:
                self.log.write(
                    job.phase(),
                    self.loop.slot / self.rate,
                    now - self.loop.origin,
                    goal,
                    measured,
                )
            except OSError as exc:
                raise LogFault(exc) from None

    def _fault_stop(self, job: _Job | None, exc: Exception) -> None:
        """A fault found after this tick's write: stop under control from it, then raise."""
        at = self._at(job)
        if isinstance(exc, LogFault):
            log, self.log = self.log, None
            with contextlib.suppress(OSError):
                log.close()
            if job is not None and job.stopping:
                return  # the stop goes on without its log
            outcome = MotionFault(
                f"{log.path}: the log could not be written ({exc.error.strerror or exc.error}) "
                f"at t={at:.3f} s; stopped and {self.end_state}; the log holds the ticks before"
            )
            tail = None
        elif isinstance(exc, ReadFault):
            outcome, tail = MotionFault(f"{exc}; stopped and {self.end_state}"), None
        else:
            joint = self.faults.joint_of(exc.servo_id)
            head = f"servo {exc.servo_id} (joint '{joint}'): hardware error: {exc}; stopped at "
            head += f"t={at:.3f} s; "
            outcome = MotionFault(head)

            def tail(head=head):
                """The fault's message, with the servos' torque states read after the stop."""
                return head + self.setup.torque_states()

        if job is None:  # holding: already at rest
            raise MotionFault(tail()) if tail else outcome
        self._begin_stop(job, "fault", self.state, outcome)
        job.k = -1  # this tick's goal was sent: the stop's first sample is the next tick's
        job.fault_tail = tail

    # -- display --------------------------------------------------------------------------------

    def _show_progress(self, job: _Job) -> None:
        source = job.source
        speed = getattr(source, "speed", 1.0)
        if job.stopping:
            state = "stopping"
        elif getattr(source, "paused", False):
            state = "paused" if speed == 0 else "pausing"
        else:
            state = getattr(source, "state", "playing")
        elapsed = float(getattr(source, "tau", job.k * self.period))
        self.status = {"state": state, "speed": speed, "time": elapsed, "total": job.total}
        if self.progress is None or self.tick % max(1, round(0.25 * self.rate)):
            return
        seconds = (self.loop.slot - job.start_slot) * self.period
        achieved = job.report.ticks / (seconds + self.period)
        self.progress.write(
            f"\r  {elapsed:7.2f} / {job.total:.2f} s  {achieved:7.1f} Hz  "
            f"speed {speed * 100:3.0f}%  {state:<9}"
        )
        self.progress.flush()
        self._drawn = True

    def _clear_progress(self) -> None:
        if self.progress is not None and getattr(self, "_drawn", False):
            self.progress.write("\n")
            self.progress.flush()
            self._drawn = False

    # -- after motion ---------------------------------------------------------------------------

    def finish(self, release: bool) -> None:
        """Close the log, clear the watchdog, and release torque if asked."""
        if self.log is not None:
            with contextlib.suppress(OSError):
                self.log.close()
            self.log = None
        self.setup.clear_watchdog()
        if release:
            self.setup.release()
