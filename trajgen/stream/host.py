"""Where the engine runs: set up on a bus, then driven in the caller's thread (one plan, as
``trajgen stream`` and :func:`~trajgen.stream.session.run_stream` do), in a background thread, or
in a process of its own (the ``Arm`` API; see :mod:`trajgen.arm`).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import Future
from dataclasses import dataclass
from typing import TextIO

from drivers.errors import BusError
from trajgen.config import Plan
from trajgen.stream.engine import Command, Engine
from trajgen.stream.errors import SetupError, StopRequest
from trajgen.stream.log import TickLog
from trajgen.stream.loop import Mailbox
from trajgen.stream.planning import plan_play
from trajgen.stream.session import StreamOptions, StreamReport, _Session

__all__ = ["ArmSpec", "ThreadHost", "open_bus", "prepare", "start_engine", "stream_plan"]


def prepare(
    plan: Plan,
    bus,
    options: StreamOptions,
    clock,
    stop: StopRequest,
    progress: TextIO | None = None,
    mailbox: Mailbox | None = None,
) -> Engine:
    """Run every check of the setup and open the log; nothing is written to the servos.

    Raises
    ------
    SetupError
        A missing servo, a wrong mode or range, the bus budget, an unwritable log, a bus
        error: nothing moved.
    """
    plan.require_ids()
    setup = _Session(plan, bus, options, clock, stop, progress)
    try:
        pre = setup.set_up()
    except BusError as exc:
        raise SetupError(f"{exc}; nothing moved") from None
    log = None
    if options.log_path:
        try:
            log = TickLog(options.log_path, [j.name for j in plan.joints])
        except OSError as exc:
            raise SetupError(
                f"{options.log_path}: cannot write the log: {exc.strerror}; nothing was sent"
            ) from None
    return Engine(pre, setup, bus, clock, stop, options, progress, log, mailbox=mailbox)


def discard_log(engine: Engine) -> None:
    """Nothing was streamed: leave no log behind."""
    if engine.log is not None:
        engine.log.close()
        os.unlink(engine.log.path)
        engine.log = None


def stream_plan(
    plan: Plan,
    bus,
    options: StreamOptions,
    clock,
    stop: StopRequest,
    progress: TextIO | None = None,
) -> StreamReport:
    """Set up, play ``plan`` from where the arm is, and end holding (or released)."""
    engine = prepare(plan, bus, options, clock, stop, progress)
    try:
        motion = plan_play(engine.pre, plan, engine.pre.start, options.approach)
        engine.start()
    except BaseException:
        discard_log(engine)
        raise
    result = {}
    engine.reply = lambda request, value, error: result.update(value=value, error=error)
    engine.post(Command("play", 1, (motion, 1.0)))
    try:
        engine.serve(until_idle=True)
    finally:
        engine.finish(options.release)
    if result.get("error") is not None:
        raise result["error"]
    report = result["value"][0]
    report.released = engine.setup.report.released
    return report


# -- hosts for a long-lived engine (the Arm API) ------------------------------------------------


@dataclass(frozen=True, eq=False)
class ArmSpec:
    """What it takes to open an arm, as plain values (it crosses to the engine's process).

    Attributes
    ----------
    plan : Plan
    port : str
        Device or pyserial URL.
    baudrate, protocol : int
    options : StreamOptions
    """

    plan: Plan
    port: str
    baudrate: int
    protocol: int
    options: StreamOptions


def open_bus(spec: ArmSpec, clock=None):
    """The Dynamixel bus of ``spec``, with the joints' calibration; simulated servos follow a
    simulated ``clock``.

    Raises
    ------
    drivers.errors.PortOpenError
    ValueError
        An unsupported baud rate or protocol.
    """
    from drivers.dynamixel import DynamixelBus
    from trajgen.joints import Joints

    bus = DynamixelBus(spec.port, spec.baudrate, spec.protocol,
                       Joints.from_plan(spec.plan).calibration)  # fmt: skip
    sim_bus = getattr(bus.serial, "sim_bus", None)
    if sim_bus is not None and getattr(clock, "simulated", False):
        sim_bus.clock = clock.now
    return bus


def start_engine(spec: ArmSpec, bus, clock, stop: StopRequest, progress=None,
                 mailbox: Mailbox | None = None) -> Engine:  # fmt: skip
    """Set up (ping, modes, ranges, budget, log), write goal = present, torque on, watchdog.

    Raises
    ------
    SetupError, Stopped
        Nothing moved.
    """
    engine = prepare(spec.plan, bus, spec.options, clock, stop, progress, mailbox)
    try:
        # The file's own trajectory must be playable from here, as stream requires before
        # torque comes on: its ends reachable inside the envelope, and with --no-approach the
        # arm at waypoint 0.
        plan_play(engine.pre, spec.plan, engine.pre.start, spec.options.approach)
        engine.start()
    except BaseException:
        discard_log(engine)
        raise
    return engine


class Requests:
    """Answers the engine owes, by request number."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._next = 1
        self._pending: dict[int, Future] = {}

    def new(self) -> tuple[int, Future]:
        """A new request number and the future of its answer."""
        with self._lock:
            number, self._next = self._next, self._next + 1
            future: Future = Future()
            self._pending[number] = future
            return number, future

    def answer(self, request: int, value, error: BaseException | None) -> None:
        """Resolve request ``request`` with ``value``, or fail it with ``error``."""
        with self._lock:
            future = self._pending.pop(request, None)
        if future is None:
            return
        if error is not None:
            future.set_exception(error)
        else:
            future.set_result(value)

    def fail_all(self, error: BaseException) -> None:
        """Fail every request still waiting (the loop ended)."""
        with self._lock:
            pending, self._pending = self._pending, {}
        for future in pending.values():
            future.set_exception(error)


class ThreadHost:
    """The engine in a background thread of this process (simulated time, the CLI).

    Parameters
    ----------
    spec : ArmSpec
    clock : Clock
    stop : StopRequest
    progress : text stream, optional
    bus : optional
        An opened bus to use instead of opening ``spec.port`` (the caller closes it).
    """

    def __init__(self, spec: ArmSpec, clock, stop: StopRequest, progress=None, bus=None) -> None:
        self.own_bus = bus is None
        self.bus = bus if bus is not None else open_bus(spec, clock)
        try:
            self.engine = start_engine(spec, self.bus, clock, stop, progress)
        except BaseException:
            if self.own_bus:
                self.bus.close()
            raise
        self.pre = self.engine.pre
        self.requests = Requests()
        self.engine.reply = self.requests.answer
        self.failed: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, name="trajgen-engine", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            self.engine.serve(pause_gc=False)  # the caller's process: its collector stays on
        except BaseException as exc:
            self.failed = exc
        finally:
            self.requests.fail_all(self.failed or RuntimeError("the arm is closed"))

    @property
    def status(self) -> dict:
        """The loop's last published state (see :attr:`trajgen.arm.Arm.status`)."""
        return self.engine.status

    def now(self) -> float:
        """The loop's clock."""
        return self.engine.clock.now()

    def request(self, kind: str, payload=None) -> tuple[int, Future]:
        """Send a command that is answered; its number and future."""
        number, future = self.requests.new()
        if self.failed is not None or not self._thread.is_alive():
            self.requests.answer(number, None, self.failed or RuntimeError("the arm is closed"))
        else:
            self.engine.post(Command(kind, number, payload))
        return number, future

    def post(self, kind: str, request: int, payload=None) -> None:
        """Send a command for request ``request`` that needs no answer."""
        self.engine.post(Command(kind, request, payload))

    def close(self, release: bool) -> None:
        """Stop any motion, end the loop, clear the watchdog, release if asked, close."""
        self.engine.post(Command("close"))
        self._thread.join()
        try:
            self.engine.finish(release)
        finally:
            if self.own_bus:
                self.bus.close()

    @property
    def released(self) -> bool:
        """Whether torque was turned off at the close."""
        return self.engine.setup.report.released
