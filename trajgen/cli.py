"""The ``trajgen`` command line: argument parsing and error printing, nothing more."""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
import textwrap
import threading
import traceback
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, nullcontext

from trajgen import __version__
from trajgen.config import Plan, load_plan
from trajgen.errors import ConfigError, UsageError
from trajgen.files import OutputPathError, check_output
from trajgen.record.arguments import add_record_arguments

EXIT_BAD_INPUT = 2
EXIT_FAULT = 1
#: Most values (samples x columns) `sample` writes: about 1 GB of CSV at full precision.
MAX_SAMPLE_VALUES = 50_000_000
#: Most values (samples x columns, with velocity and acceleration) `plot` draws: its arrays
#: stay near 40 MB and matplotlib draws them in seconds.
MAX_PLOT_VALUES = 5_000_000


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


def _load(args: argparse.Namespace, announce: bool = True) -> Plan:
    """The plan of ``args.file``; with ``announce``, what ``--retime`` did is said on stderr
    (a command that may still refuse the plan says it after its own checks)."""
    plan = load_plan(args.file, rate_hz=args.rate, retime=getattr(args, "retime", False))
    if announce:
        _announce_retime(plan)
    return plan


def _announce_retime(plan: Plan) -> None:
    from trajgen.config import apart

    if plan.original_duration == plan.duration:
        print(
            f"trajgen: --retime: {plan.source} already meets its limits; no change "
            f"(duration {plan.duration:g} s)",
            file=sys.stderr,
        )
    elif plan.original_duration is not None:
        before, after = apart(plan.original_duration, plan.duration)
        print(f"trajgen: retimed {plan.source}: duration {before} s -> {after} s", file=sys.stderr)


def _refuse_large_output(plan: Plan, columns: int, cap: int, command: str) -> None:
    """Refuse, before anything is allocated or written, an output above ``cap`` values."""
    from trajgen.sampling import sample_count

    samples = sample_count(plan.times[0], plan.times[-1], plan.rate_hz)
    if samples * columns > cap:
        retimed = (
            f" (retimed to {plan.duration:g} s)"
            if plan.original_duration not in (None, plan.duration)
            else ""
        )
        raise UsageError(
            f"{plan.source}: {command} would make {samples:,} samples x {columns} columns"
            f"{retimed}, above its limit of {cap:,} values; lower --rate or split the file"
        )


def _limit_failure(exc, note: str = "") -> int:
    """Print a file's limit violations: the summary line, then one indented line each."""
    from trajgen.report import limit_failure

    summary, details = limit_failure(exc.plan, exc.violations)
    print(f"trajgen: error: {summary}{note}", file=sys.stderr)
    for line in details:
        print(line, file=sys.stderr)
    return EXIT_BAD_INPUT


@_writing_stdout()
def cmd_validate(args: argparse.Namespace) -> int:
    from trajgen.config import LimitError, read_waypoint_file
    from trajgen.files import atomic_output
    from trajgen.report import moving_ends, summary_lines, unit_warnings
    from trajgen.retimed import retime_lines, retimed_file

    if args.output is not None:
        if not args.retime:
            raise UsageError("-o writes the retimed file: give --retime too")
        check_output(args.output, [args.file])
    try:
        if args.retime:
            result = retimed_file(args.file, read_waypoint_file(args.file), args.rate)
            plan = result.plan
        else:
            plan = load_plan(args.file, rate_hz=args.rate)
    except LimitError as exc:
        note = "; --retime cannot fix a position" if args.retime else ""
        return _limit_failure(exc, note + ("; nothing written" if args.output else ""))
    lines = summary_lines(plan)
    if args.retime:
        lines += retime_lines(result)
    if args.output is not None:
        try:
            with atomic_output(args.output) as out:
                out.write(result.text)
        except OSError as exc:
            raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
        if not result.changed.any():
            lines.append(f"  wrote {args.output}: a copy of {args.file}")
        elif result.comments_kept:
            lines.append(f"  wrote {args.output}: {args.file} with the new times")
        else:
            lines.append(
                f"  wrote {args.output} from the data of {args.file}: a waypoint's t is an "
                f"alias, so its comments could not be kept (the file's header says so)"
            )
    print("\n".join(lines + moving_ends(plan) + unit_warnings(plan)))
    return 0


def cmd_sample(args: argparse.Namespace) -> int:
    from trajgen.csvout import write_samples
    from trajgen.files import atomic_output

    to_stdout = args.output in (None, "-")
    if not to_stdout:
        check_output(args.output, [args.file])
    plan = _load(args, announce=False)
    columns = 1 + len(plan.joints) * (3 if args.derivatives else 1)
    _refuse_large_output(plan, columns, MAX_SAMPLE_VALUES, "sample")
    _announce_retime(plan)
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
    from trajgen.config import LimitError
    from trajgen.plot import (
        JOINTS_PER_FIGURE,
        PlotUnavailable,
        figure_paths,
        image_format,
        plot_plan,
    )

    if args.log is not None:
        return _plot_run(args)
    if args.file is None:
        raise UsageError("give a waypoint FILE to plot, or --log RUN.csv for a streamed run")
    if args.joints is not None:
        raise UsageError("--joints goes with --log RUN.csv (a plan's limits are in its FILE)")
    failure = None
    try:
        image_format(args.output)
        try:
            plan = _load(args, announce=False)
        except LimitError as exc:  # drawn all the same, each violation marked
            plan, failure = exc.plan, exc
        _refuse_large_output(plan, 1 + 3 * len(plan.joints), MAX_PLOT_VALUES, "plot")
        if failure is None:
            _announce_retime(plan)
        for path in figure_paths(args.output, len(plan.joints)):
            check_output(path, [args.file])
        written = plot_plan(plan, args.output, plan.rate_hz, failure.violations if failure else ())
    except PlotUnavailable as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    if len(written) > 1:
        print(
            f"{len(plan.joints)} joints, {JOINTS_PER_FIGURE} per page: "
            f"wrote {written[0]} .. {written[-1]}"
        )
    if failure is not None:
        drawn = written[0] if len(written) == 1 else f"{written[0]} .. {written[-1]}"
        return _limit_failure(failure, f"; drawn all the same in {drawn}")
    return 0


def _plot_run(args: argparse.Namespace) -> int:
    from trajgen.plot import PlotUnavailable
    from trajgen.runplot import LogError, plot_run

    if args.file is not None:
        raise UsageError("give a waypoint FILE or --log RUN.csv, not both (--joints FILE draws "
                         "a file's limits on the run)")  # fmt: skip
    if args.rate is not None or args.retime:
        raise UsageError("--rate and --retime plan a FILE; a --log run is drawn as it ran")
    if args.log == "":
        raise UsageError("--log is empty; give the log file's path")
    try:
        lines = plot_run(args.log, args.output, args.joints)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    except PlotUnavailable as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    print("\n".join(lines))
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    import os

    from trajgen.files import atomic_output
    from trajgen.fitfile import fit_recording, parse_tolerance
    from trajgen.recording import read_recording

    if not args.output:
        raise UsageError("-o is empty; give the waypoint file to write")
    for given, what in ((args.raw, "the recording"), (args.joints, "the --joints file")):
        if os.path.exists(args.output) and os.path.realpath(args.output) == os.path.realpath(given):
            raise UsageError(f"-o {args.output} is {what}; write the fit to another file")
    joints = load_plan(args.joints)
    names = [j.name for j in joints.joints]
    try:
        tolerance = parse_tolerance(args.tolerance, names, joints.units)
    except ValueError as exc:
        raise UsageError(f"--tolerance: {exc}") from None
    recording = read_recording(args.raw, names)
    fitted = fit_recording(
        recording, joints, args.output, tolerance, args.tangents or joints.tangents
    )
    try:
        with atomic_output(args.output) as out:
            out.write(fitted.text)
    except OSError as exc:
        raise UsageError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    print(fitted.summary(args.output, joints.units, names))
    if fitted.problem is not None:
        print(
            f"trajgen: error: {fitted.problem} ({args.output} is written anyway, to edit or "
            f"to use with --retime)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    return 0


def _add_bus_arguments(
    p: argparse.ArgumentParser,
    port_required: bool = True,
    baudrate: str = "bus speed (default: the file's baudrate, else 1000000)",
    protocol: str = "Dynamixel protocol (default 2)",
) -> None:
    p.add_argument(
        "--port", required=port_required,
        help="serial device (/dev/ttyUSB0, COM3) or pyserial URL (sim://?ids=1,2)",
    )  # fmt: skip
    p.add_argument("--baudrate", type=int, metavar="BPS", help=baudrate)
    p.add_argument("--protocol", type=int, choices=(1, 2), help=protocol)


def cmd_record(args: argparse.Namespace) -> int:
    from trajgen.record.command import UsageProblem, run_record

    try:
        return run_record(args)
    except UsageProblem as exc:
        raise UsageError(str(exc)) from None


#: How a searching command's --baudrate and --protocol read.
_SEARCH_ARGS = {
    "baudrate": "only this baud rate (default: every standard rate)",
    "protocol": "only this protocol (default: 2.0, then 1.0)",
}


def _ids(text: str | None) -> tuple[int, ...] | None:
    from drivers.ids import parse_ids

    if text is None:
        return None
    try:
        return parse_ids(text)
    except ValueError as exc:
        raise UsageError(f"--ids: {str(exc).removeprefix('ids: ')}") from None


def _baudrate(value: int | None) -> int | None:
    from drivers.dynamixel.baud import check_baudrate

    if value is None:
        return None
    try:
        return check_baudrate(value)
    except ValueError as exc:
        raise UsageError(f"--baudrate: {exc}") from None


@_writing_stdout()
def cmd_ports(args: argparse.Namespace) -> int:
    from trajgen.bringup.ports import run_ports

    return run_ports(args.wait)


@_writing_stdout()
def cmd_scan(args: argparse.Namespace) -> int:
    from trajgen.bringup.scan import run_scan

    ids, baudrate = _ids(args.ids), _baudrate(args.baudrate)
    plan = load_plan(args.file) if args.file else None
    return run_scan(args.port, baudrate, args.protocol, ids, plan)


@_writing_stdout()
def cmd_setup(args: argparse.Namespace) -> int:
    from trajgen.bringup.prompt import Prompter
    from trajgen.bringup.setup import Target, run_setup_file, run_setup_one

    baudrate = _baudrate(args.baudrate)
    prompter = Prompter(args.yes)
    if args.file is not None:
        if args.id is not None:
            raise UsageError("give a waypoint file or --id, not both (the file gives the ids)")
        return run_setup_file(load_plan(args.file), args.port, baudrate, args.protocol, prompter)
    if args.id is None:
        raise UsageError("give --id N for the one servo connected, or a waypoint file")
    if not 0 <= args.id <= 252:
        raise UsageError(f"--id: servo id {args.id} is outside 0-252")
    from trajgen.config import DEFAULT_BAUDRATE

    target = Target(args.id, baudrate or DEFAULT_BAUDRATE, args.protocol)
    return run_setup_one(args.port, target, prompter)


@_writing_stdout()
def cmd_reboot(args: argparse.Namespace) -> int:
    from trajgen.bringup.reboot import run_reboot

    ids, baudrate = _ids(args.ids), _baudrate(args.baudrate)
    return run_reboot(args.port, ids, baudrate, args.protocol)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from drivers.errors import BusError
    from trajgen.calibrate import CalibrationRefused, Request, calibrate_file
    from trajgen.prompts import InputClosed

    request = Request(
        args.file, args.port, _baudrate(args.baudrate), args.protocol or 2, args.zero,
        args.margin, args.output, args.yes,
    )  # fmt: skip
    try:
        return calibrate_file(request)
    except CalibrationRefused as exc:
        raise UsageError(str(exc)) from None
    except InputClosed:
        raise UsageError("the terminal's input ended (Ctrl-D); nothing written") from None
    except BusError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"trajgen: error: {exc}; nothing written", file=sys.stderr)
        return EXIT_FAULT
    except Interrupted as exc:
        print(f"trajgen: stopped by {signal.Signals(exc.signum).name}; nothing written",
              file=sys.stderr)  # fmt: skip
        return 128 + exc.signum


def cmd_sim_bus(args: argparse.Namespace) -> int:
    from drivers.sim.serve import main as serve_main

    return serve_main(args.rest, prog="trajgen sim-bus")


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

    protocol = args.protocol or 2
    port = args.port or sim_url(plan, protocol, getattr(args, "sim_model", None))
    try:
        return Arm.open(
            plan,
            port=port,
            baudrate=_baudrate(args.baudrate) or plan.baudrate,
            protocol=protocol,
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
    from trajgen.stream.clock import collector_paused
    from trajgen.stream.summary import summary_lines
    from trajgen.terminal import KeyControl, keys

    _check_bus_options(args)
    if not (0.1 <= args.speed <= 1.0):
        raise UsageError(f"--speed takes 0.1 to 1 (a share of the planned speed), not {args.speed}")
    plan = _load(args)
    clock = SimulatedClock() if args.fast else MonotonicClock()
    progress = sys.stderr if sys.stderr.isatty() and not args.fast else None
    try:
        with collector_paused(), _stop_on_signals() as stop:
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
    from trajgen.stream.clock import collector_paused

    _check_bus_options(args)
    if not (args.lag > 0 and args.lag < 60):
        raise UsageError(f"--lag takes seconds, more than 0, not {args.lag}")
    plan = _load(args)
    try:
        with collector_paused(), _stop_on_signals() as stop:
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


def _add_motion_arguments(p: argparse.ArgumentParser, verb: str) -> None:
    """The bus and the options of a command that moves the arm (``stream``, ``follow``)."""
    _add_bus_arguments(p, port_required=False)
    p.add_argument("--dry-run", action="store_true", help=f"{verb} on simulated servos instead")
    p.add_argument(
        "--feedback", type=int, default=0, metavar="N",
        help="read present positions every N-th tick and report tracking error (0: never)",
    )  # fmt: skip
    p.add_argument("--log", metavar="OUT.csv", help="log every tick to a CSV file")
    p.add_argument("--release", action="store_true", help="turn torque off at the end")
    p.add_argument(
        "--max-failures", type=int, default=5, metavar="N",
        help="consecutive failed ticks before stopping (default 5)",
    )  # fmt: skip


def _command(sub, name: str, summary: str, description: str, examples: str):
    """A subcommand whose --help has a description and examples (kept as written)."""
    return sub.add_parser(
        name,
        help=summary,
        description=description,
        epilog="examples:\n" + textwrap.indent(textwrap.dedent(examples).strip("\n"), "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trajgen",
        description="Plan Catmull-Rom joint trajectories from waypoints and stream them to servos.",
        epilog="Bring-up of new servos: trajgen ports, then scan, setup, and scan --file FILE.\n"
        "Each command's --help has examples.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"trajgen {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = _command(
        sub, "validate", "check a waypoint file, list every limit it breaks",
        "Check every rule of a waypoint file (limits exactly, on the continuous curve) and print\n"
        "its joints, duration, and each joint's range and peak speeds beside its limits;\n"
        "a file that breaks its limits gets every violation listed, with what removes it.",
        """
        trajgen validate configs/examples/arm_6dof.yaml
        trajgen validate my_arm.yaml --rate 200 --retime -o my_arm.retimed.yaml
        """,
    )  # fmt: skip
    _add_plan_arguments(p)
    p.add_argument(
        "-o", "--output", metavar="OUT.yaml",
        help="with --retime: write the retimed waypoint file (comments kept)",
    )  # fmt: skip
    p.set_defaults(run=cmd_validate)

    p = _command(
        sub, "sample", "sample the trajectory at the control rate as CSV",
        "Write the trajectory sampled at the control rate as CSV: t, then each joint (and with\n"
        "--derivatives its velocity and acceleration), in the file's units.",
        """
        trajgen sample configs/examples/pan_tilt.yaml -o pan_tilt.csv
        trajgen sample my_arm.yaml --rate 1000 --derivatives | head
        """,
    )  # fmt: skip
    _add_plan_arguments(p)
    p.add_argument("-o", "--output", metavar="OUT.csv", help="output file (default: stdout)")
    p.add_argument("--derivatives", action="store_true", help="add velocity and acceleration")
    p.set_defaults(run=cmd_sample)

    p = _command(
        sub, "plot", "plot a plan (position, velocity, acceleration) or a run (--log)",
        "Plot each joint's position, velocity and acceleration, with its waypoints and limits;\n"
        "a file that breaks its limits is drawn with each violation marked (exit 2). With\n"
        "--log, plot a streamed run: commanded and measured positions, tracking error, phases.",
        """
        trajgen plot configs/examples/arm_6dof.yaml -o arm.png
        trajgen plot my_arm.yaml -o my_arm.pdf --retime
        trajgen plot --log run.csv -o run.png --joints my_arm.yaml
        """,
    )  # fmt: skip
    p.add_argument("file", nargs="?", help="waypoint file (YAML)")
    p.add_argument("--rate", type=float, metavar="HZ", help="control rate, overrides rate_hz")
    p.add_argument(
        "--retime", action="store_true",
        help="stretch segments until the velocity and acceleration limits hold",
    )  # fmt: skip
    p.add_argument(
        "--log", metavar="RUN.csv",
        help="plot a run logged by stream --log: commanded, measured, tracking error, phases",
    )  # fmt: skip
    p.add_argument(
        "--joints", metavar="FILE",
        help="with --log: the waypoint file whose joint limits and servo ids to draw",
    )  # fmt: skip
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT.png",
        help="image file; its extension names the format (png, pdf, svg, jpg, ...). Up to 12 "
        "joints per figure: more go to pages OUT-1.png, OUT-2.png, ...",
    )  # fmt: skip
    p.set_defaults(run=cmd_plot)

    p = _command(
        sub, "fit", "the fewest waypoints that reproduce a recorded motion",
        "Turn a recording (a stream --log, or record --raw) into the fewest waypoints whose\n"
        "curve passes within the tolerance of every recorded sample, as a waypoint file.",
        """
        trajgen fit run.csv --joints my_arm.yaml -o taught.yaml
        trajgen fit run.csv --joints my_arm.yaml -o taught.yaml --tolerance 0.5,gripper=2
        """,
    )  # fmt: skip
    p.add_argument("raw", metavar="RAW.csv", help="recording: a stream --log or record --raw")
    p.add_argument(
        "--joints", required=True, metavar="FILE",
        help="waypoint file whose joints, limits, calibration, units and tension are copied",
    )  # fmt: skip
    p.add_argument("-o", "--output", required=True, metavar="OUT.yaml", help="file to write")
    p.add_argument(
        "--tolerance", metavar="TOL",
        help="largest distance from any sample, in FILE's units, per joint: 0.5, or "
        "0.5,gripper=2 (default 0.5 deg)",
    )  # fmt: skip
    p.add_argument(
        "--tangents", choices=("catmull-rom", "monotone"),
        help="tangent rule of the fitted file (default: FILE's)",
    )  # fmt: skip
    p.set_defaults(run=cmd_fit)

    p = _command(
        sub, "stream", "stream the trajectory to the servos at the control rate",
        "Stream the trajectory to the servos: check them and the bus budget, move to waypoint\n"
        "0 within the limits, play the trajectory at the control rate, and hold at the end.\n"
        "Ctrl-C decelerates to rest. --dry-run streams to simulated servos instead.",
        """
        trajgen stream configs/examples/pan_tilt.yaml --dry-run
        trajgen stream my_arm.yaml --port /dev/ttyUSB0 --feedback 10 --log run.csv
        """,
    )  # fmt: skip
    _add_plan_arguments(p)
    _add_motion_arguments(p, "stream")
    p.add_argument("--fast", action="store_true", help="with --dry-run: no real-time pacing")
    p.add_argument(
        "--sim-model", type=int, metavar="N",
        help="with --dry-run: the simulated servos' model number (default 1060, XL430-W250)",
    )  # fmt: skip
    p.add_argument(
        "--no-approach", action="store_true",
        help="refuse to start unless the servos are already at waypoint 0",
    )  # fmt: skip
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="S",
        help="start at S times the planned speed, 0.1 to 1 (on a terminal: space pauses and "
        "resumes, - and + change the speed by 10%%)",
    )  # fmt: skip
    p.set_defaults(run=cmd_stream)

    p = _command(
        sub, "follow", "follow live targets read as JSON lines from stdin",
        "Drive the arm from another program: each stdin line is a target, {\"q\": [...]} in\n"
        "joint order or {\"q\": {\"elbow\": 30}} by name, optionally with \"t\"; the targets\n"
        "become a Catmull-Rom curve played --lag behind the newest, within the joints' limits.\n"
        "A bad line is reported and skipped; the end of input rests on the last target.",
        """
        my_policy | trajgen follow my_arm.yaml --port /dev/ttyUSB0 --lag 0.1
        ssh planner ./targets | trajgen follow my_arm.yaml --dry-run
        """,
    )  # fmt: skip
    _add_plan_arguments(p, retime=False)
    _add_motion_arguments(p, "follow")
    p.add_argument(
        "--lag", type=float, default=0.1, metavar="S",
        help="how far behind the newest target the arm runs (s, default 0.1; at least one "
        "target interval, two for the centred Catmull-Rom tangents)",
    )  # fmt: skip
    p.set_defaults(run=cmd_follow)

    p = _command(
        sub, "record", "teach waypoints by moving the arm by hand, torque off",
        "Teach a waypoint file by hand: torque off on the joints being taught, Enter keeps a\n"
        "pose (keyframes), or --continuous records the motion and fits the fewest waypoints\n"
        "within --tolerance of every sample. Torque comes back on, holding, however it ends.",
        """
        trajgen record my_arm.yaml --port /dev/ttyUSB0 -o taught.yaml
        trajgen record my_arm.yaml --port /dev/ttyUSB0 -o wave.yaml --continuous --raw wave.csv
        """,
    )  # fmt: skip
    add_record_arguments(p, _add_bus_arguments)
    p.set_defaults(run=cmd_record)

    p = _command(
        sub, "ports", "list serial ports and the servo adapters among them",
        "List the serial ports: device, USB VID:PID, serial number and description, marking\n"
        "the adapters for Dynamixel buses (U2D2, OpenRB-150, OpenCM, CH340, CP210x), with an\n"
        "FTDI adapter's latency timer and the fix when it is above 1 ms.",
        """
        trajgen ports
        trajgen ports --wait      # then plug in (or unplug) the adapter: prints its port
        """,
    )  # fmt: skip
    p.add_argument(
        "--wait", action="store_true",
        help="wait for a port to appear or disappear and print it",
    )  # fmt: skip
    p.set_defaults(run=cmd_ports)

    p = _command(
        sub, "scan", "find every servo on a port, at any baud rate and protocol",
        "Find the servos on a port: every standard Dynamixel baud rate (57600 and 1000000\n"
        "first) in Protocol 2.0 and 1.0, one broadcast ping each, and list baud rate, protocol,\n"
        "id, model, firmware, position and hardware-error status of each. --baudrate,\n"
        "--protocol and --ids narrow the search; --file FILE searches at the file's baudrate\n"
        "and shows joint names and angles in the file's units and calibration.\n"
        "Exit 1 if no servo answers, or one reports an error.",
        """
        trajgen scan --port /dev/ttyUSB0
        trajgen scan --port /dev/ttyUSB0 --baudrate 1000000 --protocol 2 --ids 1-6
        trajgen scan --port /dev/ttyUSB0 --file my_arm.yaml
        """,
    )  # fmt: skip
    _add_bus_arguments(p, **_SEARCH_ARGS)
    p.add_argument(
        "--ids", metavar="IDS",
        help="only these ids, each pinged alone where anything answers: 1-20 or 1,2,5",
    )  # fmt: skip
    p.add_argument("--file", metavar="FILE", help="waypoint file: its baudrate, joints, units")
    p.set_defaults(run=cmd_scan)

    p = _command(
        sub, "setup", "give servos their ids and baud rate, one servo at a time",
        "Set up one servo (exactly one connected, found at any rate and protocol): with torque\n"
        "off, write its id and baud rate (and protocol) to EEPROM, offer Return Delay Time 0\n"
        "and position mode where they differ, and ping it at the new settings. More than one\n"
        "servo answering (two at one id included) is refused, and nothing is written.\n"
        "With a waypoint file: each joint in turn (connect only its servo), its id and the\n"
        "file's baudrate, its model checked when the file names one; then the chain is scanned.\n"
        "Questions read stdin: --yes answers yes; without a terminal or --yes it refuses.",
        """
        trajgen setup --port /dev/ttyUSB0 --id 3 --baudrate 1000000
        trajgen setup my_arm.yaml --port /dev/ttyUSB0
        """,
    )  # fmt: skip
    p.add_argument("file", nargs="?", help="waypoint file: set up each joint's servo in turn")
    _add_bus_arguments(
        p,
        baudrate="the baud rate to give the servos (default: the file's baudrate, else 1000000)",
        protocol="the protocol to give them, where the model can switch (X series, MX 2.0); "
        "default: keep the one each speaks",
    )
    p.add_argument("--id", type=int, metavar="N", help="the id to give the one servo connected")
    p.add_argument("--yes", action="store_true", help="answer yes to every question")
    p.set_defaults(run=cmd_setup)

    p = _command(
        sub, "reboot", "restart servos after a hardware error (overload, overheating)",
        "Send the Reboot instruction (Protocol 2.0) to the servos, which clears a hardware error\n"
        "such as an overload and turns torque off; shows each one's hardware-error status\n"
        "before and after. The servos are found at any rate and protocol unless narrowed.\n"
        "Protocol 1.0 has no reboot: power-cycle the servo.",
        """
        trajgen reboot --port /dev/ttyUSB0 --ids 3
        trajgen reboot --port /dev/ttyUSB0 --ids 1-6 --baudrate 1000000
        """,
    )  # fmt: skip
    _add_bus_arguments(p, **_SEARCH_ARGS)
    p.add_argument("--ids", required=True, metavar="IDS", help="the servos: 3, 1-6 or 1,4")
    p.set_defaults(run=cmd_reboot)

    p = sub.add_parser(
        "calibrate",
        help="measure each joint's offset, direction and limits by hand, into the file",
        description=(
            "Measure each joint's offset, inverted and limits.min/max by hand, with torque\n"
            "off, and write them into the waypoint file's joints block. Three steps, each\n"
            "ended with Enter:\n"
            "  1. put the arm in its zero pose (--zero);\n"
            "  2. move each joint in its positive direction;\n"
            "  3. move every joint through its whole range (polled, with a live line).\n"
            "The result is shown as a table; the file is edited after you confirm (or with\n"
            "--yes), keeping its comments, key order and formatting, the original kept as\n"
            "FILE.bak. Torque stays off at the end. Needs a terminal; Ctrl-C writes nothing."
        ),
        epilog="example:\n  trajgen calibrate arm.yaml --port /dev/ttyUSB0 --margin 5deg\n"
        "  trajgen calibrate arm.yaml --port /dev/ttyUSB0 --zero 0 -o arm-calibrated.yaml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", help="waypoint file (YAML) whose joints to calibrate")
    _add_bus_arguments(p)
    p.add_argument(
        "--zero", default="zero", metavar="POSE",
        help="the zero pose of step 1: zero (every joint at 0, the default), first, last, or "
        "a waypoint index (negative counts from the end) whose joint values are the pose",
    )  # fmt: skip
    p.add_argument(
        "--margin", default="5deg", metavar="ANGLE",
        help="kept inside each end of the measured range, with its unit (default 5deg; "
        "0.1rad)",
    )  # fmt: skip
    p.add_argument(
        "-o", "--output", metavar="NEW.yaml",
        help="write a new file instead of editing FILE in place",
    )  # fmt: skip
    p.add_argument("--yes", action="store_true", help="write without asking at the end")
    p.set_defaults(run=cmd_calibrate)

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
        except OSError as exc:
            from drivers.errors import BusError  # imported only when a bus was used

            if not isinstance(exc, BusError):
                raise
            if args.debug:  # a fault on the bus (a servo, the port) once it was open
                traceback.print_exc()
            print(f"trajgen: error: {exc}", file=sys.stderr)
            return EXIT_FAULT
        except (Interrupted, KeyboardInterrupt) as exc:
            if args.debug:
                traceback.print_exc()
            signum = getattr(exc, "signum", signal.SIGINT)
            print(f"trajgen: stopped by {signal.Signals(signum).name}", file=sys.stderr)
            return 128 + signum
