"""Drive an arm from Python: ``with Arm.open("arm.yaml", port=...) as arm: arm.play(...)``.

Every motion goes through the same engine as ``trajgen stream`` (:mod:`trajgen.stream.engine`):
one deadline loop, one command guard, one fault policy and the servos' Bus Watchdog. The loop
runs in a process of its own by default, so the caller's Python code (a policy, a GUI) cannot
hold it up through the GIL; on a simulated clock it runs in a thread.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from pathlib import Path
from types import TracebackType
from typing import TextIO

import numpy as np

from trajgen.config import Plan, load_plan
from trajgen.joints import Joints, sim_url
from trajgen.stream.errors import StopRequest
from trajgen.stream.planning import plan_move, plan_play
from trajgen.stream.session import StreamOptions, StreamReport
from trajgen.stream.timescale import MIN_SPEED

__all__ = ["Arm", "Motion"]


def _speed(speed: float) -> float:
    speed = float(speed)
    if not (math.isfinite(speed) and MIN_SPEED - 1e-12 <= speed <= 1.0):
        raise ValueError(f"speed must be between {MIN_SPEED:g} and 1, not {speed}")
    return speed


class Motion:
    """A motion the arm is playing (``Arm.play(..., wait=False)``, ``Arm.move_to``).

    Commands reach the loop at its next tick; none of them waits for the motion.
    """

    def __init__(self, arm: Arm, request: int, future: Future, speed: float) -> None:
        self._arm, self._request, self._future = arm, request, future
        self._speed = speed
        self._paused = False

    def set_speed(self, speed: float) -> None:
        """Play at ``speed`` times the planned speed, reached smoothly.

        The path stays the same; the time scale changes at a rate bounded so that every
        joint's velocity and acceleration limits hold (see :mod:`trajgen.stream.timescale`).
        While paused, the new speed applies on ``resume``.

        Parameters
        ----------
        speed : float
            Between 0.1 and 1.

        Raises
        ------
        ValueError
            A speed outside 0.1..1.
        """
        self._speed = _speed(speed)
        self._arm._host.post("speed", self._request, self._speed)

    def pause(self) -> None:
        """Decelerate along the path to rest, within the limits, and hold there."""
        self._paused = True
        self._arm._host.post("pause", self._request)

    def resume(self) -> None:
        """Accelerate from the pause back to the speed before it, along the path."""
        self._paused = False
        self._arm._host.post("resume", self._request)

    def stop(self) -> None:
        """Stop under control, as on SIGINT: every joint decelerates to rest within its
        acceleration bound, then the arm holds. ``wait`` then returns the report, whose
        ``stopped`` says where the stop began."""
        self._arm._host.post("stop", self._request)

    @property
    def done(self) -> bool:
        """Whether the motion has ended (reached its end, stopped, or failed)."""
        return self._future.done()

    @property
    def speed(self) -> float:
        """The speed asked for last (the loop may still be on its way to it)."""
        return self._speed

    def wait(self, timeout: float | None = None) -> StreamReport:
        """Wait for the motion to end; return its report.

        Parameters
        ----------
        timeout : float, optional
            Seconds; None waits as long as the motion lasts.

        Returns
        -------
        StreamReport
            The same report ``trajgen stream`` summarises.

        Raises
        ------
        TimeoutError
            Still moving after ``timeout``.
        trajgen.stream.MotionFault
            A communication or hardware fault, a refused goal or an unwritable log: the arm
            stopped and holds (the message says how); the arm takes no more motions.
        trajgen.stream.Stopped
            A stop request (a signal) ended it.
        """
        report, rest = self._future.result(timeout)
        self._arm._rest = rest
        return report


class Arm:
    """An arm set up once and kept under control: torque on, Bus Watchdog armed, holding.

    Open it with :meth:`open`. Every motion starts at rest from where the arm is, through
    a planned approach where it is needed, and ends at rest, holding.
    """

    def __init__(self, host, joints: Joints, release: bool, approach: bool) -> None:
        self._host, self.joints = host, joints
        self._release, self._approach = release, approach
        self._rest = np.array(host.pre.start, dtype=np.float64)
        self._motion: Motion | None = None
        self._lock = threading.Lock()
        self._closed = False

    @classmethod
    def open(
        cls,
        plan: str | Path | Plan,
        port: str | None = None,
        *,
        dry_run: bool = False,
        baudrate: int | None = None,
        protocol: int = 2,
        release: bool = False,
        feedback: int = 0,
        max_failures: int = 5,
        log: str | None = None,
        approach: bool = True,
        realtime: bool = True,
        isolate: str | None = None,
        clock=None,
        stop: StopRequest | None = None,
        progress: TextIO | None = None,
        bus=None,
    ) -> Arm:
        """Set up the arm of a waypoint file: the whole setup sequence of ``trajgen stream``.

        Pings every joint's servo, checks modes, ranges and the bus budget, reads the present
        positions, writes goal = present, turns torque on and arms the Bus Watchdog; from then
        on the loop holds the pose until a motion arrives.

        Parameters
        ----------
        plan : str, Path or Plan
            The arm's waypoint file (joints, ids, calibration, limits, rate). Its waypoints
            are checked against the servos' ranges as ``stream`` does.
        port : str, optional
            Serial device (``/dev/ttyUSB0``) or pyserial URL (``sim://?ids=1,2``).
        dry_run : bool
            Simulated servos (XL430-W250 at 0 rad) instead of ``port``.
        baudrate : int, optional
            The bus speed; by default the file's ``baudrate`` (1 000 000 if it sets none).
        protocol : int
            Dynamixel protocol, 2 by default.
        release : bool
            Turn torque off when the arm is closed, instead of holding.
        feedback : int
            Read present positions every ``feedback`` ticks (0: never).
        max_failures : int
            Consecutive failed ticks before a motion gives up.
        log : str, optional
            CSV of every tick of every motion (``trajgen stream --log``).
        approach : bool
            Move to a plan's waypoint 0 first when away from it (else refuse).
        realtime : bool
            Run the loop under ``SCHED_FIFO`` where permitted.
        isolate : {"process", "thread"}, optional
            Where the loop runs: its own process (the default in real time: the caller's
            Python code cannot delay it), or a thread (the default on a simulated ``clock``).
        clock : Clock, optional
            ``SimulatedClock()`` to run without real-time pacing (simulated servos only).
        stop : StopRequest, optional
            Shared with signal handlers (as ``trajgen stream`` does); thread only.
        progress : text stream, optional
            Where to draw a progress line during motions; thread only.
        bus : optional
            An opened bus to use instead of ``port`` (thread only; the caller closes it).

        Returns
        -------
        Arm
            A context manager: leaving it stops any motion under control, then holds (or
            releases with ``release=True``), and closes the port.

        Raises
        ------
        trajgen.errors.ConfigError
            A bad waypoint file (a ``ValueError``), or a joint without an ``id``.
        ValueError
            Options that do not fit together (``dry_run`` with a real port).
        drivers.errors.PortOpenError
            The port cannot be opened.
        trajgen.stream.SetupError
            A missing servo, a wrong mode or range, the bus budget, a bus error during setup:
            nothing moved.
        """
        from trajgen.stream.clock import MonotonicClock
        from trajgen.stream.host import ArmSpec, ThreadHost

        plan = plan if isinstance(plan, Plan) else load_plan(plan)
        joints = Joints.from_plan(plan)
        if bus is None:
            if dry_run and port is not None and not port.startswith("sim://"):
                raise ValueError(f"dry_run streams to simulated servos, not to {port}")
            if port is None and not dry_run:
                raise ValueError("give the servos' port, or dry_run=True for simulated servos")
            port = port or sim_url(plan, protocol)
        simulated = getattr(clock, "simulated", False)
        if isolate is None:
            isolate = "thread" if simulated or bus is not None else "process"
        if isolate not in ("thread", "process"):
            raise ValueError(f"isolate is 'process' or 'thread', not {isolate!r}")
        if isolate == "process" and (simulated or bus is not None or stop or progress):
            raise ValueError("a simulated clock, a bus, stop or progress need isolate='thread'")
        latency = None
        if port is not None:
            from drivers.dynamixel.port import latency_timer_path

            latency = latency_timer_path(port)
        options = StreamOptions(
            feedback=feedback,
            approach=approach,
            release=release,
            max_failures=max_failures,
            log_path=log,
            latency_path=latency,
            realtime=realtime,
        )
        baudrate = baudrate or plan.baudrate
        spec = ArmSpec(plan, port or getattr(bus, "port", ""), baudrate, protocol, options)
        if isolate == "thread":
            host = ThreadHost(spec, clock or MonotonicClock(), stop or StopRequest(), progress, bus)
        else:
            from trajgen.stream.worker import ProcessHost

            host = ProcessHost(spec)
        return cls(host, joints, release, approach)

    # -- context --------------------------------------------------------------------------------

    def __enter__(self) -> Arm:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Stop any motion under control, then hold (or release torque), and close the port.

        A fault the loop met while holding is not raised here: ``close`` always ends the arm.
        """
        if self._closed:
            return
        self._closed = True
        self._host.close(self._release)

    @property
    def released(self) -> bool:
        """Whether torque was turned off at the close."""
        return self._host.released

    @property
    def plan(self) -> Plan:
        """The arm's waypoint file."""
        return self._host.pre.plan

    @property
    def status(self) -> dict:
        """The loop's state: ``state`` (holding, playing, pausing, paused, stopping,
        following, starved), ``speed``, ``time`` and ``total`` (s along the current motion)."""
        return self._host.status

    # -- queries --------------------------------------------------------------------------------

    def positions(self) -> dict[str, float]:
        """The servos' present positions, by joint name, in the file's units and calibration.

        Read on the loop's next tick, after its write; a read that gets no reply, or a
        corrupt one, is tried again on the ticks after, one read a tick.

        Returns
        -------
        dict
            ``{joint name: position}`` (deg or rad, as the file).

        Raises
        ------
        drivers.errors.CommunicationError
            No reply, or a corrupt one, ``max_failures`` times in a row (``PortLost`` at once
            if the port went away).
        drivers.errors.ServoError
            A servo answered with an error.
        trajgen.stream.MotionFault, trajgen.stream.Stopped
            The loop had ended on a fault or a stop request.
        """
        self._check_open()
        _, future = self._host.request("positions")
        return self.joints.by_name(future.result())

    # -- motions --------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the arm is closed")

    def _claim(self) -> None:
        self._check_open()
        if self._motion is not None:
            if not self._motion.done:
                raise RuntimeError("a motion is running: wait() for it or stop() it first")
            try:
                self._motion.wait()
            except Exception:
                pass  # it was raised to whoever waited; the loop has ended
            self._motion = None

    def _start(self, motion, speed: float, wait: bool) -> StreamReport | Motion:
        request, future = self._host.request("play", (motion, speed))
        handle = Motion(self, request, future, speed)
        self._motion = handle
        if wait:
            try:
                return handle.wait()
            except KeyboardInterrupt:
                handle.stop()  # Ctrl-C while waiting: a controlled stop, then the error
                handle.wait()
                raise
        return handle

    def play(
        self, plan: str | Path | Plan, *, wait: bool = True, speed: float = 1.0
    ) -> StreamReport | Motion:
        """Play a waypoint file from where the arm rests, as ``trajgen stream`` does.

        A planned approach runs first where the arm is away from waypoint 0 (or the plan
        starts moving); a plan that ends moving runs out to rest on its last waypoint.

        Parameters
        ----------
        plan : str, Path or Plan
            For the same joints (names and ids), rate and units as the arm's file.
        wait : bool
            Block until the motion ends and return its report; else return a :class:`Motion`
            at once, to change its speed, pause, resume, stop or wait for it.
        speed : float
            Initial speed, 0.1..1 (``trajgen stream --speed``).

        Returns
        -------
        StreamReport or Motion

        Raises
        ------
        trajgen.errors.ConfigError
            A bad waypoint file.
        ValueError
            Other joints, rate or units than the arm's; a speed outside 0.1..1.
        trajgen.stream.SetupError
            An end no ramp reaches inside the envelope, a trajectory outside a servo's range or
            above a bound, or (with ``approach=False``) a start away from waypoint 0: nothing
            moved.
        RuntimeError
            Another motion is still running, or the arm is closed.
        trajgen.stream.MotionFault, trajgen.stream.Stopped
            With ``wait=True``, as :meth:`Motion.wait`.
        """
        plan = plan if isinstance(plan, Plan) else load_plan(plan, rate_hz=self.plan.rate_hz)
        speed = _speed(speed)
        with self._lock:
            self._claim()
            motion = plan_play(self._host.pre, plan, self._rest, self._approach)
            return self._start(motion, speed, wait)

    def move_to(
        self,
        target: Mapping[str, float] | Sequence[float],
        duration: float | None = None,
        *,
        wait: bool = True,
    ) -> StreamReport | Motion:
        """Move at rest to ``target`` and stop there, within every joint's limits.

        A rest-to-rest cubic, all joints arriving together: the fastest within the velocity and
        acceleration limits (0.5 rad/s and 1 rad/s^2 where a joint has none), or over
        ``duration`` seconds.

        Parameters
        ----------
        target : mapping or sequence
            ``{"elbow": 30}`` (joints left out stay where they are) or every joint in order,
            in the file's units.
        duration : float, optional
            Seconds; no shorter than the limits allow.
        wait : bool
            As in :meth:`play`.

        Returns
        -------
        StreamReport or Motion

        Raises
        ------
        ValueError
            An unknown joint, a position outside the joint's limits or its servo's range, a
            duration too short for the limits (the message gives the shortest).
        RuntimeError
            Another motion is still running, or the arm is closed.
        trajgen.stream.MotionFault, trajgen.stream.Stopped
            With ``wait=True``, as :meth:`Motion.wait`.
        """
        with self._lock:
            self._claim()
            motion = plan_move(self._host.pre, self._rest, target, duration)
            return self._start(motion, 1.0, wait)

    def follow(self, lag: float = 0.1, *, interval: float | None = None):
        """Follow targets as they arrive, on a Catmull-Rom curve ``lag`` seconds behind.

        See :class:`trajgen.follow.Follower`.

        Parameters
        ----------
        lag : float
            How far behind the newest target the arm runs (s); at least one target interval.
        interval : float, optional
            The expected time between targets (s), for the starvation timeout; by default
            measured from the targets.

        Returns
        -------
        trajgen.follow.Follower
            A context manager; ``push(q, t=None)`` adds a target.

        Raises
        ------
        ValueError
            A lag that is not a positive number.
        RuntimeError
            Another motion is still running, or the arm is closed.
        """
        from trajgen.follow import Follower

        with self._lock:
            self._claim()
            follower = Follower(self, lag, interval)
            follower._begin()
            return follower
