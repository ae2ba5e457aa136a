"""Where the engine runs: set up on a bus, then driven in the caller's thread (one plan, as
``trajgen stream`` and :func:`~trajgen.stream.session.run_stream` do), in a background thread, or
in a process of its own (the ``Arm`` API; see :mod:`trajgen.arm`).
"""

from __future__ import annotations

import os
from typing import TextIO

from drivers.errors import BusError
from trajgen.config import Plan
from trajgen.stream.engine import Command, Engine
from trajgen.stream.errors import SetupError, StopRequest
from trajgen.stream.log import TickLog
from trajgen.stream.loop import Mailbox
from trajgen.stream.planning import plan_play
from trajgen.stream.session import StreamOptions, StreamReport, _Session

__all__ = ["prepare", "stream_plan"]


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
    report = result["value"]
    report.released = engine.setup.report.released
    return report
