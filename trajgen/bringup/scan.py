"""``trajgen scan``: every servo on a port, at any baud rate and protocol, in a table."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from drivers.dynamixel.baud import SEARCH_ORDER
from drivers.dynamixel.port import latency_timer_path
from drivers.dynamixel.search import PROTOCOLS, SearchReport, search, search_seconds
from trajgen.bringup.table import line_name, servo_table
from trajgen.buses import open_bus
from trajgen.config import Plan

__all__ = ["mixed_lines_warning", "nothing_found", "run_scan", "search_progress", "where_searched"]


def where_searched(baudrates: Sequence[int] | None, protocols: Sequence[int] | None) -> str:
    """``57600 baud, Protocol 2.0`` or ``any of 15 baud rates, Protocol 2.0 or 1.0``."""
    rates = list(SEARCH_ORDER if baudrates is None else baudrates)
    speak = list(PROTOCOLS if protocols is None else protocols)
    said = " or ".join(f"{p}.0" for p in speak)
    if len(rates) == 1:
        return f"{rates[0]} baud, Protocol {said}"
    return f"any of {len(rates)} baud rates, Protocol {said}"


def nothing_found(port: str, searched: str) -> str:
    """What to check when no servo answers."""
    return (
        f"no servo answered on {port} at {searched}; check the servos' power (their LEDs "
        "blink once when it comes on), the cable and its connectors, the adapter's TTL / RS-485 "
        "switch (3-pin servos are TTL), and the port (trajgen ports lists them)"
    )


def mixed_lines_warning(report: SearchReport) -> str | None:
    """The warning for servos found at different rates or protocols, or None."""
    lines = report.lines
    if len(lines) < 2:
        return None
    listed = "; ".join(line_name(*line) for line in lines)
    return (
        f"the servos answer at {len(lines)} settings ({listed}): a bus runs at one baud rate "
        "and one protocol; give every servo the same with trajgen setup"
    )


def search_progress(stream=sys.stderr) -> Callable[[int, int], None] | None:
    """A progress line on ``stream`` while searching, when it is a terminal."""
    if not stream.isatty():
        return None

    def show(baudrate: int, protocol: int) -> None:
        stream.write(f"\r\x1b[Ksearching {line_name(baudrate, protocol)} ...")
        stream.flush()

    return show


def _end_progress(progress, stream=sys.stderr) -> None:
    if progress is not None:
        stream.write("\r\x1b[K")
        stream.flush()


def run_scan(
    port: str,
    baudrate: int | None,
    protocol: int | None,
    ids: Sequence[int] | None,
    plan: Plan | None,
) -> int:
    """Search, print the table; 0 if all is well, 1 if nothing answers or a servo reports a
    fault, or (with a file) a joint's servo is missing or of another model."""
    baudrates = [baudrate] if baudrate else [plan.baudrate] if plan is not None else None
    protocols = [protocol] if protocol else None
    first_rate = (baudrates or SEARCH_ORDER)[0]
    with open_bus(port, first_rate, (protocols or PROTOCOLS)[0]) as bus:
        places = len(baudrates or SEARCH_ORDER) * len(protocols or PROTOCOLS)
        if bus.latency_ms > 1 and places > 1:
            print(_latency_note(port, bus.latency_ms, baudrates, protocols), file=sys.stderr)
        progress = search_progress()
        try:
            report = search(bus, baudrates, protocols, ids, progress=progress)
        finally:
            _end_progress(progress)
    searched = where_searched(baudrates, protocols)
    if not report.servos:
        print(f"trajgen: {nothing_found(port, searched)}", file=sys.stderr)
        return 1
    count = len(report.servos)
    print(
        f"{port}: {count} servo{'s' if count > 1 else ''} found at {searched} "
        f"({report.places} rate and protocol pair{'s' if report.places > 1 else ''} in "
        f"{report.seconds:.1f} s, {report.packets} packets)"
    )
    print("\n".join(servo_table(report.servos, plan)))
    warning = mixed_lines_warning(report)
    if warning:
        print(f"trajgen: warning: {warning}", file=sys.stderr)
    problems = [s for s in report.servos if s.error or s.hardware]
    if plan is not None:
        problems += _joint_problems(plan, report)
    return 1 if problems else 0


def _latency_note(port: str, latency_ms: float, baudrates, protocols) -> str:
    slow = search_seconds(latency_ms, baudrates, protocols)
    fast = search_seconds(1.0, baudrates, protocols)
    path = latency_timer_path(port)
    fix = f": echo 1 | sudo tee {path}" if path else ""
    return (
        f"trajgen: the latency timer of {port} is {latency_ms:g} ms: this search takes about "
        f"{slow:.1f} s ({fast:.1f} s at 1 ms{fix})"
    )


def _joint_problems(plan: Plan, report: SearchReport) -> list[str]:
    """Say which joints have no servo, or a servo of another model, at the searched rate."""
    by_id = {s.id: s for s in report.servos}
    problems = []
    for joint in plan.joints:
        servo = by_id.get(joint.id)
        if servo is None:
            problems.append(f"joint '{joint.name}' (id {joint.id}): no servo answered")
        elif joint.model is not None and servo.model_number != joint.model:
            problems.append(
                f"joint '{joint.name}' (id {joint.id}): the file names model {joint.model}, "
                f"the servo is a {servo.model_name} ({servo.model_number})"
            )
    for problem in problems:
        print(f"trajgen: {problem}", file=sys.stderr)
    return problems
