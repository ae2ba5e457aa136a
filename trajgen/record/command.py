"""``trajgen record``: check the options, open the bus, teach, write the file, say the torque.

Called by :func:`trajgen.cli.cmd_record`; a user mistake raises :class:`UsageProblem`, which
the command line prints as one line with exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import signal
import sys
import time

from drivers.errors import BusError, PortOpenError
from drivers.ids import parse_ids
from drivers.units import Calibration
from trajgen.config import Plan
from trajgen.files import atomic_output, check_output
from trajgen.fitfile import parse_tolerance
from trajgen.record.capture import RawLog
from trajgen.record.joints import file_joints, servo_joints
from trajgen.record.output import (
    Provenance,
    RecordedFile,
    demonstration_header,
    fitted_file,
    keyframe_file,
    keyframe_header,
    per_joint,
)
from trajgen.record.session import (
    RecordOptions,
    SetupRefused,
    Taught,
    check_servos,
    free_ids,
    teach,
)
from trajgen.record.terminal import StopFlag, Terminal, stop_on_signals
from trajgen.record.torque import TorqueKeeper

__all__ = ["UsageProblem", "run_record"]

EXIT_BAD_INPUT = 2
EXIT_FAULT = 1
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1000.0


class UsageProblem(ValueError):
    """A mistake in the options or the terminal, found before anything on the bus changed."""


def _positive(value: float | None, option: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageProblem(f"{option} takes a positive number of seconds, not {value:g}")


def _check_options(args: argparse.Namespace) -> None:
    if (args.file is None) == (args.ids is None):
        raise UsageProblem("give a waypoint FILE whose joints to record, or --ids 1,2,3 (not both)")
    if not args.port:
        raise UsageProblem("--port is empty; give a serial device (/dev/ttyUSB0) or a sim:// URL")
    if not args.output:
        raise UsageProblem("-o is empty; give the waypoint file to write")
    if args.continuous and args.dt is not None:
        raise UsageProblem("--dt spaces keyframes; a --continuous recording keeps its own times")
    if not args.continuous:
        for option, value in (("--rate", args.rate), ("--duration", args.duration),
                              ("--tolerance", args.tolerance), ("--raw", args.raw)):  # fmt: skip
            if value is not None:
                raise UsageProblem(f"{option} is for a demonstration: add --continuous")
    _positive(args.dt, "--dt")
    _positive(args.duration, "--duration")
    if args.rate is not None and not MIN_RATE_HZ <= args.rate <= MAX_RATE_HZ:
        raise UsageProblem(f"--rate takes {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz, not {args.rate:g}")
    if args.max_failures < 1:
        raise UsageProblem("--max-failures takes N >= 1")
    inputs = [args.file] if args.file else []
    for path in (args.output, args.raw):
        if path is not None:
            check_output(path, inputs)
            _check_directory(path)
    if args.raw is not None and os.path.abspath(args.raw) == os.path.abspath(args.output):
        raise UsageProblem("--raw and -o name the same file; give them two")


def _check_directory(path: str) -> None:
    """Refuse now an output whose directory cannot take it, rather than after the recording."""
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise UsageProblem(f"{path}: no such directory {directory}")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise UsageProblem(f"{path}: cannot write in {directory} (permission denied)")


def _needs_keys(args: argparse.Namespace) -> bool:
    return not (args.continuous and args.duration is not None and args.yes)


def _stdin_fd() -> int | None:
    try:
        fd = sys.stdin.fileno()
    except (AttributeError, OSError, ValueError):
        return None
    return fd if os.isatty(fd) else None


def _plan(args: argparse.Namespace) -> Plan:
    if args.file is not None:
        return file_joints(args.file)
    try:
        return servo_joints(parse_ids(args.ids))
    except ValueError as exc:
        raise UsageProblem(f"--ids: {exc}") from None


def _options(args: argparse.Namespace, plan: Plan) -> RecordOptions:
    free = None
    if args.free is not None:
        free = tuple(name.strip() for name in args.free.split(","))
        if not all(free):
            raise UsageProblem(f"--free: an empty name in {args.free!r}; write elbow,wrist")
        try:
            free_ids(plan, free)
        except ValueError as exc:
            raise UsageProblem(f"--free: {exc}") from None
    tolerance = None
    if args.continuous:
        try:
            tolerance = parse_tolerance(args.tolerance, [j.name for j in plan.joints], plan.units)
        except ValueError as exc:
            raise UsageProblem(f"--tolerance: {exc}") from None
    return RecordOptions(
        free=free, release=args.release, confirm=not args.yes, continuous=args.continuous,
        dt=args.dt, rate_hz=args.rate or 50.0, duration=args.duration, tolerance=tolerance,
        max_failures=args.max_failures,
    )  # fmt: skip


def _open_bus(args: argparse.Namespace, plan: Plan):
    from drivers.dynamixel import DynamixelBus

    calibration = {
        j.id: Calibration(j.offset * plan.radians_per_unit, j.inverted) for j in plan.joints
    }
    try:
        return DynamixelBus(args.port, args.baudrate, args.protocol, calibration)
    except (PortOpenError, ValueError) as exc:
        raise UsageProblem(str(exc)) from None


def run_record(args: argparse.Namespace) -> int:
    """Run ``trajgen record`` with parsed ``args``; return the exit code.

    Raises
    ------
    UsageProblem
        For options that do not fit together, a port that cannot be opened, or no terminal
        to read keys from; nothing on the bus has changed.
    trajgen.errors.ConfigError, trajgen.files.OutputPathError
        For a bad waypoint file or output path; nothing on the bus has changed.
    """
    _check_options(args)
    plan = _plan(args)
    # The bus speaks at the file's baudrate unless --baudrate says otherwise.
    args.baudrate = args.baudrate or plan.baudrate
    args.protocol = args.protocol or 2
    options = _options(args, plan)
    fd = _stdin_fd()
    if fd is None and _needs_keys(args):
        raise UsageProblem(
            "stdin is not a terminal: record reads Enter, u and q there; run it in a terminal "
            "(a demonstration with --duration S --yes needs none)"
        )
    names = {j.id: j.name for j in plan.joints}
    keys = Terminal(fd, sys.stdout, sys.stdout.isatty())
    stop = StopFlag()
    with stop_on_signals(stop), _open_bus(args, plan) as bus:
        try:
            check_servos(bus, plan)
        except SetupRefused as exc:
            print(f"trajgen: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except BusError as exc:
            print(f"trajgen: error: {exc}; nothing was changed", file=sys.stderr)
            return EXIT_BAD_INPUT
        keeper = TorqueKeeper(bus, names)
        try:
            return _record_and_write(args, plan, options, bus, keeper, keys, stop)
        finally:
            print(keeper.state(options.release))


def _record_and_write(args, plan, options, bus, keeper, keys, stop) -> int:
    try:
        raw = RawLog(args.raw, [j.name for j in plan.joints]) if args.raw else None
    except OSError as exc:
        raise UsageProblem(f"{args.raw}: cannot write: {exc.strerror or exc}") from None
    try:
        taught = teach(bus, plan, options, keeper, keys, time.monotonic, stop, raw)
    except BusError as exc:
        print(f"trajgen: error: {exc}; the recording stopped", file=sys.stderr)
        return EXIT_FAULT
    finally:
        if raw is not None:
            raw.close()
    if taught.captured is None:
        why = f"stopped by {stop.name}" if stop else "cancelled"
        print(f"trajgen: {why} before recording; nothing was recorded", file=sys.stderr)
        return 128 + stop.signum if stop else EXIT_BAD_INPUT
    return _write(args, plan, options, taught, stop)


def _provenance(args: argparse.Namespace, plan: Plan, options: RecordOptions) -> Provenance:
    taught = free_ids(plan, options.free)
    return Provenance(
        when=datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M:%S %z"),
        port=args.port,
        baudrate=args.baudrate,
        protocol=args.protocol,
        joints_from=plan.source,
        taught=tuple(j.name for j in plan.joints if j.id in taught),
        held=tuple(j.name for j in plan.joints if j.id not in taught),
    )


def _notes(taught: Taught) -> list[str]:
    captured = taught.captured
    notes = []
    if taught.failures:
        notes.append(f"Read failures: {taught.failures}, each read again at the next sample.")
    if captured.missed:
        notes.append(f"Missed samples: {captured.missed} (the process was late for them).")
    if captured.ended is not None:
        notes.append(f"Ended early: {captured.ended}.")
    return notes


def _recorded(args, plan: Plan, options: RecordOptions, taught: Taught) -> RecordedFile:
    times, positions = taught.captured.arrays()
    provenance = _provenance(args, plan, options)
    notes = _notes(taught)
    if not options.continuous:
        header = keyframe_header(provenance, len(times), options.dt) + notes
        return keyframe_file(plan, times, positions, args.output, header)
    return fitted_file(
        plan, times, positions, options.tolerance, args.output,
        lambda fit: demonstration_header(provenance, fit, options.rate_hz, options.tolerance,
                                         plan) + notes,
    )  # fmt: skip


def _write(args, plan: Plan, options: RecordOptions, taught: Taught, stop: StopFlag) -> int:
    captured = taught.captured
    what = "samples" if options.continuous else "waypoints"
    ended = captured.ended
    if len(captured) < 2:
        reason = f"{ended}; the recording ended with" if ended is not None else "recorded"
        print(
            f"trajgen: error: {reason} {len(captured)} {what[:-1] if len(captured) == 1 else what}"
            f"; a waypoint file needs 2 or more, so nothing was written",
            file=sys.stderr,
        )
        return EXIT_FAULT if ended is not None else EXIT_BAD_INPUT
    recorded = _recorded(args, plan, options, taught)
    try:
        with atomic_output(args.output) as out:
            out.write(recorded.text)
    except OSError as exc:
        raise UsageProblem(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    print(_summary(args.output, plan, options, taught, recorded))
    if ended is not None:
        print(
            f"trajgen: error: {ended}; the recording ended there, with the {len(captured)} "
            f"{what} captured written to {args.output}",
            file=sys.stderr,
        )
        return EXIT_FAULT
    if recorded.problem is not None:
        hint = (
            f"`trajgen validate {args.output} --retime -o RETIMED.yaml` writes it retimed"
            if "--retime" in recorded.problem.message
            else "edit it, or record that pose again inside the limits"
        )
        print(
            f"trajgen: error: {recorded.problem} ({args.output} is written: {hint})",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if stop and stop.signum != signal.SIGINT:  # Ctrl-C is a way to finish; others stop it
        print(f"trajgen: stopped by {stop.name}; {args.output} is written", file=sys.stderr)
        return 128 + stop.signum
    return 0


def _summary(output: str, plan: Plan, options: RecordOptions, taught: Taught,
             recorded: RecordedFile) -> str:  # fmt: skip
    fit = recorded.waypoints
    duration = float(fit.times[-1] - fit.times[0])
    if options.continuous:
        names = [j.name for j in plan.joints]
        line = (
            f"{output}: {len(fit.indices)} waypoints from {fit.samples} samples "
            f"({fit.compression:.1f} samples per waypoint) over {duration:.3g} s; largest "
            f"error {per_joint(fit.max_error, names, plan.units)}"
        )
    else:
        line = f"{output}: {len(fit.indices)} waypoints, duration {duration:.3g} s"
    if taught.failures:
        line += f"; {taught.failures} failed reads, each read again"
    return line
