"""The ``trajgen`` command line: argument parsing and error printing, nothing more."""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
import threading
import traceback
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, nullcontext

import numpy as np

from trajgen import __version__
from trajgen.config import Plan, load_plan
from trajgen.errors import ConfigError
from trajgen.files import OutputPathError, check_output

EXIT_BAD_INPUT = 2
EXIT_FAULT = 1
#: Most values (samples x columns) `sample` writes: about 1 GB of CSV at full precision.
MAX_SAMPLE_VALUES = 50_000_000
#: Most values (samples x columns, with velocity and acceleration) `plot` draws: its arrays
#: stay near 40 MB and matplotlib draws them in seconds.
MAX_PLOT_VALUES = 5_000_000


class UsageError(Exception):
    """A user mistake outside the waypoint file (a path that cannot be written, ...)."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; exits ``128 + signum`` once outputs have cleaned up."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _signals_raise() -> Iterator[None]:
    """Raise :class:`Interrupted` on the first SIGINT or SIGTERM, and ignore later ones.

    An exception unwinds through :func:`trajgen.files.atomic_output`, which removes its
    temporary file; a second signal must not interrupt that cleanup. ``stream`` installs its
    own handlers (a controlled stop) while it streams.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = False

    def handler(signum: int, _frame: object) -> None:
        nonlocal raised
        if not raised:
            raised = True
            raise Interrupted(signum)

    previous = {
        s: signal.signal(s, handler)
        for s in (signal.SIGINT, signal.SIGTERM)
        if signal.getsignal(s) is not signal.SIG_IGN  # as a background job's SIGINT is
    }
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def _discard_stdout() -> None:
    # Python's advice after a failed write to stdout: point it at devnull, so that the flush at
    # exit neither fails again nor prints "Exception ignored".
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


@contextmanager
def _writing_stdout() -> Iterator[None]:
    """Turn a failed write to stdout (a full disk, ``> /dev/full``) into one line and exit 2.

    The block (or the decorated command) ends with a flush, so that no error waits for the
    exit. A closed pipe (``| head``) propagates as ``BrokenPipeError``, which :func:`main` ends
    quietly.
    """
    try:
        yield
        if sys.stdout is not None:
            sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        _discard_stdout()
        raise UsageError(f"cannot write to stdout: {exc.strerror or exc}") from None


class _CheckedStdout:
    """stdout for large writes, raising on a short write instead of losing the rest.

    ``TextIOWrapper.write`` ignores the count its buffer returns, and CPython's stdout returns a
    short one when the file below it reaches a size limit (``ulimit -f``): without this, a CSV
    cut at the limit would end with exit 0.
    """

    def __init__(self) -> None:
        sys.stdout.flush()
        self._buffer = getattr(sys.stdout, "buffer", None)  # none when replaced in-process

    def write(self, text: str) -> int:
        if self._buffer is None:
            return sys.stdout.write(text)
        data = memoryview(text.encode(sys.stdout.encoding, sys.stdout.errors))
        while data:
            written = self._buffer.write(data)
            if not written:
                raise OSError(errno.EIO, "short write")
            data = data[written:]
        return len(text)


def _add_plan_arguments(p: argparse.ArgumentParser, retime: bool = True) -> None:
    p.add_argument("file", help="waypoint file (YAML)")
    p.add_argument("--rate", type=float, metavar="HZ", help="control rate, overrides rate_hz")
    if retime:
        p.add_argument(
            "--retime", action="store_true",
            help="stretch segments until the velocity and acceleration limits hold",
        )  # fmt: skip


def _load(args: argparse.Namespace) -> Plan:
    from trajgen.config import apart

    plan = load_plan(args.file, rate_hz=args.rate, retime=getattr(args, "retime", False))
    if plan.original_duration == plan.duration:
        print(
            f"trajgen: --retime: {plan.source} already meets its limits; no change "
            f"(duration {plan.duration:g} s)",
            file=sys.stderr,
        )
    elif plan.original_duration is not None:
        before, after = apart(plan.original_duration, plan.duration)
        print(f"trajgen: retimed {plan.source}: duration {before} s -> {after} s", file=sys.stderr)
    return plan


def _refuse_large_output(plan: Plan, columns: int, cap: int, command: str) -> None:
    """Refuse, before anything is allocated or written, an output above ``cap`` values."""
    from trajgen.sampling import sample_count

    samples = sample_count(plan.times[0], plan.times[-1], plan.rate_hz)
    if samples * columns > cap:
        raise UsageError(
            f"{plan.source}: {command} would make {samples:,} samples x {columns} columns, above "
            f"its limit of {cap:,} values; lower --rate or split the file"
        )


@_writing_stdout()
def cmd_validate(args: argparse.Namespace) -> int:
    from trajgen.limits import extrema
    from trajgen.sampling import sample_count

    plan = _load(args)
    ex = extrema(plan.spline())
    u = plan.units
    samples = sample_count(plan.times[0], plan.times[-1], plan.rate_hz)
    print(
        f"{plan.source}: ok: {len(plan.joints)} joints, {len(plan.times)} waypoints, "
        f"duration {plan.duration:g} s, {samples} samples at {plan.rate_hz:g} Hz"
    )
    width = max(5, *(len(j.name) for j in plan.joints))
    print(f"  {'joint':<{width}}  {'id':>3}  {'range':>21}  {'peak |v|':>22}  {'peak |a|':>24}")

    def beside(value: float, limit: float | None, unit: str) -> str:
        return f"{value:.4g} / {limit:g} {unit}" if limit is not None else f"{value:.4g} {unit}"

    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        low, high = _snapped(ex.low[:, j].min(), ex.high[:, j].max(), plan.positions[:, j])
        q_range = f"{low:.4g}..{high:.4g} {u}"
        print(
            f"  {joint.name:<{width}}  {'-' if joint.id is None else joint.id:>3}  {q_range:>21}  "
            f"{beside(ex.peak_velocity[j], lim.velocity, u + '/s'):>22}  "
            f"{beside(ex.peak_acceleration[j], lim.acceleration, u + '/s^2'):>24}"
        )
    for line in _moving_ends(plan):
        print(line)
    return 0


def _snapped(low: float, high: float, waypoints) -> tuple[float, float]:
    """The range's ends, each replaced by a waypoint value it equals up to rounding (so a range
    that starts at a waypoint's 0 prints 0, not -7.105e-15)."""
    scale = 1e-9 * max(abs(low), abs(high), 1e-300)

    def snap(value: float) -> float:
        nearest = waypoints[abs(waypoints - value).argmin()]
        return float(nearest) if abs(nearest - value) <= scale else float(value)

    return snap(low), snap(high)


def _moving_ends(plan: Plan) -> list[str]:
    """A note for each end of the trajectory that is not at rest (fastest joint named)."""
    velocities = plan.spline().velocities
    notes = []
    for index, verb, plans in ((0, "starts", "a run-in to that velocity"),
                               (-1, "ends", "a run-out to rest")):  # fmt: skip
        v = velocities[index]
        if np.any(v != 0):
            j = int(np.argmax(np.abs(v)))
            notes.append(
                f"  note: the trajectory {verb} moving (joint '{plan.joints[j].name}' at "
                f"{v[j]:.4g} {plan.units}/s); trajgen stream plans {plans}, or set endpoints: "
                f"rest / a pinned v at waypoint {index % len(plan.times)}"
            )
    return notes


def cmd_sample(args: argparse.Namespace) -> int:
    from trajgen.csvout import write_samples
    from trajgen.files import atomic_output

    to_stdout = args.output in (None, "-")
    if not to_stdout:
        check_output(args.output, [args.file])
    plan = _load(args)
    columns = 1 + len(plan.joints) * (3 if args.derivatives else 1)
    _refuse_large_output(plan, columns, MAX_SAMPLE_VALUES, "sample")
    spline = plan.spline()
    if to_stdout:
        if sys.stdout is None:
            raise UsageError("stdout is closed; give -o FILE")
        with _writing_stdout():
            write_samples(_CheckedStdout(), plan, spline, plan.rate_hz, args.derivatives)
        return 0
    try:
        with atomic_output(args.output) as out:
            write_samples(out, plan, spline, plan.rate_hz, args.derivatives)
    except OSError as exc:
        raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from trajgen.plot import (
        JOINTS_PER_FIGURE,
        PlotUnavailable,
        figure_paths,
        image_format,
        plot_plan,
    )

    try:
        image_format(args.output)
        plan = _load(args)
        _refuse_large_output(plan, 1 + 3 * len(plan.joints), MAX_PLOT_VALUES, "plot")
        for path in figure_paths(args.output, len(plan.joints)):
            check_output(path, [args.file])
        written = plot_plan(plan, args.output, plan.rate_hz)
    except PlotUnavailable as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    if len(written) > 1:
        print(
            f"{len(plan.joints)} joints, {JOINTS_PER_FIGURE} per page: "
            f"wrote {written[0]} .. {written[-1]}"
        )
    return 0


def _add_bus_arguments(p: argparse.ArgumentParser, port_required: bool = True) -> None:
    p.add_argument(
        "--port", required=port_required,
        help="serial device (/dev/ttyUSB0, COM3) or pyserial URL (sim://?ids=1,2)",
    )  # fmt: skip
    p.add_argument("--baudrate", type=int, default=1_000_000, help="bus speed (default 1000000)")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=2, help="Dynamixel protocol")


def cmd_scan(args: argparse.Namespace) -> int:
    import math

    from drivers.dynamixel import scan
    from drivers.errors import BusError, PortOpenError
    from drivers.sim.options import parse_ids

    try:
        ids = parse_ids(args.ids)
    except ValueError as exc:
        raise UsageError(f"--ids: {exc}") from None
    try:
        found = scan(args.port, args.baudrate, args.protocol, ids)
    except (PortOpenError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    except BusError as exc:
        print(f"trajgen: error: {exc}", file=sys.stderr)
        return EXIT_FAULT
    print(f"{args.port} at {args.baudrate} baud, protocol {args.protocol}: {len(found)} found")
    if found:
        print(f"  {'id':>3}  {'model':>6}  {'name':<16}  {'firmware':>8}  {'position':>20}")
    for servo in found:
        where = (
            f"{servo.position:+.4f} rad {math.degrees(servo.position):+8.2f} deg"
            if servo.position is not None
            else "-"
        )
        print(
            f"  {servo.id:>3}  {servo.model_number:>6}  {servo.model_name:<16}  "
            f"{servo.firmware:>8}  {where:>20}" + (f"  error: {servo.error}" if servo.error else "")
        )
    return EXIT_FAULT if any(servo.error for servo in found) else 0


def cmd_sim_bus(args: argparse.Namespace) -> int:
    from drivers.sim.serve import main as serve_main

    return serve_main(args.rest, prog="trajgen sim-bus")


def _sim_url(plan: Plan, protocol: int, model: int | None) -> str:
    ids = ",".join(str(j.id) for j in plan.joints if j.id is not None)
    return f"sim://?ids={ids}&protocol={protocol}&model={model or (1060 if protocol == 2 else 12)}"


def _check_bus_options(args: argparse.Namespace) -> bool:
    """The checks ``stream`` and ``follow`` share; whether the servos are simulated."""
    if args.port == "":
        raise UsageError("--port is empty; give a serial device (/dev/ttyUSB0) or a sim:// URL")
    if args.log == "":
        raise UsageError("--log is empty; give the log file's path, or leave --log out")
    if getattr(args, "sim_model", None) is not None and args.sim_model < 1:
        raise UsageError(f"--sim-model takes a model number such as 1060, not {args.sim_model}")
    simulated = args.port is not None and args.port.startswith("sim://")
    if args.port is None and not args.dry_run:
        raise UsageError("give the servos' --port, or --dry-run for the simulated bus")
    if args.dry_run and args.port is not None and not simulated:
        raise UsageError(f"--dry-run streams to simulated servos, not to {args.port}")
    if getattr(args, "fast", False) and not (args.dry_run or simulated):
        raise UsageError("--fast runs without real-time pacing, only on simulated servos")
    if args.max_failures < 1:
        raise UsageError("--max-failures takes N >= 1")
    if args.feedback < 0:
        raise UsageError("--feedback takes N >= 0 (read every N-th tick; 0 never)")
    if args.log is not None:
        check_output(args.log, [args.file])
    return simulated


@contextmanager
def _stop_on_signals() -> Iterator:
    """A :class:`~trajgen.stream.StopRequest` set by SIGINT and SIGTERM while the block runs:
    the first asks for a controlled stop, a second for an immediate one."""
    from trajgen.stream import StopRequest

    stop = StopRequest()
    previous = {s: signal.signal(s, lambda signum, _: stop.request(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}  # fmt: skip
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _open_arm(args: argparse.Namespace, plan: Plan, clock, stop, progress):
    """``Arm.open`` for ``stream`` and ``follow``; the loop in a thread (this one only waits)."""
    from drivers.errors import PortOpenError
    from trajgen.arm import Arm
    from trajgen.joints import sim_url

    port = args.port or sim_url(plan, args.protocol, getattr(args, "sim_model", None))
    try:
        return Arm.open(
            plan,
            port=port,
            baudrate=args.baudrate,
            protocol=args.protocol,
            release=args.release,
            feedback=args.feedback,
            max_failures=args.max_failures,
            log=args.log,
            approach=not getattr(args, "no_approach", False),
            isolate="thread",
            clock=clock,
            stop=stop,
            progress=progress,
        )
    except (PortOpenError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _motion_error(exc: Exception, debug: bool) -> int:
    """One line for a stream that did not end normally; its exit code."""
    from trajgen.stream import Stopped

    if isinstance(exc, Stopped):
        print(f"trajgen: {exc}", file=sys.stderr)
        return exc.exit_code
    if debug:
        traceback.print_exc()
    print(f"trajgen: error: {exc}", file=sys.stderr)
    return getattr(exc, "exit_code", EXIT_FAULT)


def cmd_stream(args: argparse.Namespace) -> int:
    from drivers.errors import BusError
    from trajgen.stream import MonotonicClock, SimulatedClock, StreamError
    from trajgen.stream.summary import summary_lines
    from trajgen.terminal import KeyControl, keys

    _check_bus_options(args)
    if not (0.1 <= args.speed <= 1.0):
        raise UsageError(f"--speed takes 0.1 to 1 (a share of the planned speed), not {args.speed}")
    plan = _load(args)
    clock = SimulatedClock() if args.fast else MonotonicClock()
    progress = sys.stderr if sys.stderr.isatty() and not args.fast else None
    try:
        with _stop_on_signals() as stop:
            try:
                arm = _open_arm(args, plan, clock, stop, progress)
            except StreamError as exc:
                return _motion_error(exc, args.debug)
            with arm, keys() if not args.fast else nullcontext() as reader:
                try:
                    motion = arm.play(plan, wait=False, speed=args.speed)
                    control = KeyControl(motion, args.speed)
                    while not motion.done:
                        key = reader.read(0.05) if reader is not None else None
                        if key:
                            control.press(key)
                        elif reader is None:
                            with contextlib.suppress(TimeoutError):
                                motion.wait(0.1)
                    report = motion.wait()
                except StreamError as exc:
                    return _motion_error(exc, args.debug)
            report.released = arm.released
    except BusError as exc:
        return _motion_error(exc, args.debug)
    print("\n".join(summary_lines(report, plan)))
    print("  end: torque released" if report.released else "  end: holding the final position")
    return 0


def cmd_follow(args: argparse.Namespace) -> int:
    from drivers.errors import BusError
    from trajgen.follow_io import follow_lines, summary
    from trajgen.stream import MonotonicClock, StreamError

    _check_bus_options(args)
    if not (args.lag > 0 and args.lag < 60):
        raise UsageError(f"--lag takes seconds, more than 0, not {args.lag}")
    plan = _load(args)
    try:
        with _stop_on_signals() as stop:
            try:
                arm = _open_arm(args, plan, MonotonicClock(), stop, None)
            except StreamError as exc:
                return _motion_error(exc, args.debug)
            with arm:
                try:
                    report = follow_lines(arm, sys.stdin, args.lag, sys.stderr)
                except StreamError as exc:
                    return _motion_error(exc, args.debug)
            report.released = arm.released
    except BusError as exc:
        return _motion_error(exc, args.debug)
    print("\n".join(summary(report, plan.units)))
    print("  end: torque released" if report.released else "  end: holding the last target")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trajgen",
        description="Plan Catmull-Rom joint trajectories from waypoints and stream them to servos.",
    )
    parser.add_argument("--version", action="version", version=f"trajgen {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("validate", help="check a waypoint file and summarise it")
    _add_plan_arguments(p)
    p.set_defaults(run=cmd_validate)

    p = sub.add_parser("sample", help="sample the trajectory at the control rate as CSV")
    _add_plan_arguments(p)
    p.add_argument("-o", "--output", metavar="OUT.csv", help="output file (default: stdout)")
    p.add_argument("--derivatives", action="store_true", help="add velocity and acceleration")
    p.set_defaults(run=cmd_sample)

    p = sub.add_parser("plot", help="plot position, velocity and acceleration per joint")
    _add_plan_arguments(p)
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT.png",
        help="image file; its extension names the format (png, pdf, svg, jpg, ...). Up to 12 "
        "joints per figure: more go to pages OUT-1.png, OUT-2.png, ...",
    )  # fmt: skip
    p.set_defaults(run=cmd_plot)

    p = sub.add_parser("stream", help="stream the trajectory to the servos at the control rate")
    _add_plan_arguments(p)
    _add_bus_arguments(p, port_required=False)
    p.add_argument("--dry-run", action="store_true", help="stream to simulated servos instead")
    p.add_argument("--fast", action="store_true", help="with --dry-run: no real-time pacing")
    p.add_argument(
        "--sim-model", type=int, metavar="N",
        help="with --dry-run: the simulated servos' model number (default 1060, XL430-W250)",
    )  # fmt: skip
    p.add_argument(
        "--feedback", type=int, default=0, metavar="N",
        help="read present positions every N-th tick and report tracking error (0: never)",
    )  # fmt: skip
    p.add_argument("--log", metavar="OUT.csv", help="log every tick to a CSV file")
    p.add_argument(
        "--no-approach", action="store_true",
        help="refuse to start unless the servos are already at waypoint 0",
    )  # fmt: skip
    p.add_argument("--release", action="store_true", help="turn torque off at the end")
    p.add_argument(
        "--max-failures", type=int, default=5, metavar="N",
        help="consecutive failed ticks before stopping (default 5)",
    )  # fmt: skip
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="S",
        help="start at S times the planned speed, 0.1 to 1 (on a terminal: space pauses and "
        "resumes, - and + change the speed by 10%%)",
    )  # fmt: skip
    p.set_defaults(run=cmd_stream)

    p = sub.add_parser("follow", help="follow live targets read as JSON lines from stdin")
    _add_plan_arguments(p, retime=False)
    _add_bus_arguments(p, port_required=False)
    p.add_argument("--dry-run", action="store_true", help="follow on simulated servos instead")
    p.add_argument(
        "--lag", type=float, default=0.1, metavar="S",
        help="how far behind the newest target the arm runs (s, default 0.1; at least one "
        "target interval, two for the centred Catmull-Rom tangents)",
    )  # fmt: skip
    p.add_argument("--log", metavar="OUT.csv", help="log every tick to a CSV file")
    p.add_argument(
        "--feedback", type=int, default=0, metavar="N",
        help="read present positions every N-th tick (0: never)",
    )  # fmt: skip
    p.add_argument("--release", action="store_true", help="turn torque off at the end")
    p.add_argument(
        "--max-failures", type=int, default=5, metavar="N",
        help="consecutive failed ticks before stopping (default 5)",
    )  # fmt: skip
    p.set_defaults(run=cmd_follow)

    p = sub.add_parser("scan", help="list the servos that answer on a port")
    _add_bus_arguments(p)
    p.add_argument("--ids", default="0-252", help="ids to ping, e.g. 1-20 or 1,2,5 (default all)")
    p.set_defaults(run=cmd_scan)

    p = sub.add_parser(
        "sim-bus",
        help="serve simulated servos on a pseudo-terminal (prints its /dev/pts path)",
        add_help=False,
    )
    p.set_defaults(run=cmd_sim_bus)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if rest and args.command != "sim-bus":
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.rest = rest
    # sim-bus serves until its own handlers stop it.
    with nullcontext() if args.command == "sim-bus" else _signals_raise():
        try:
            code = int(args.run(args) or 0)
            with _writing_stdout():  # flush now: a failure gets one line, not Python's at exit
                pass
            return code
        except (ConfigError, UsageError, OutputPathError) as exc:
            if args.debug:
                traceback.print_exc()
            print(f"trajgen: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BrokenPipeError:  # stdout's reader went away (| head): end quietly
            _discard_stdout()
            return 0
        except (Interrupted, KeyboardInterrupt) as exc:
            if args.debug:
                traceback.print_exc()
            signum = getattr(exc, "signum", signal.SIGINT)
            print(f"trajgen: stopped by {signal.Signals(signum).name}", file=sys.stderr)
            return 128 + signum
