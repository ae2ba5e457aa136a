"""Find every servo on a port, whatever its baud rate and protocol: the data behind ``scan``.

A servo answers only at its own rate and in its own protocol, and new ones ship at 57 600 baud
on Protocol 2.0 (X series) or 1 Mbps on Protocol 1.0 (AX). The search tries each standard rate
(``drivers.dynamixel.baud.SEARCH_ORDER``, the factory rates first) in both protocols, and at
each one sends a single broadcast PING (``DynamixelBus.broadcast_ping``): where nothing answers
it moves on after one reply timeout. Where servos answer, their replies name them; where the
replies are garbled (servos talking over each other, two sharing an id), each id is pinged
alone to find who is there. With no servo present the whole search takes 0.9 s behind a 1 ms
latency timer (90 packets), 3.6 s at the default 16 ms; pinging every id at every rate instead
(the naive search) costs 253 reply timeouts per rate and protocol, 44 s at 1 ms with one try
per id (7590 packets; ``tests/benchmarks/bench_scan.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

from drivers.bus import HardwareErrors
from drivers.dynamixel.backend import ALL_IDS, DynamixelBus
from drivers.dynamixel.baud import SEARCH_ORDER
from drivers.dynamixel.port import REPLY_SLACK_MS
from drivers.errors import BusError, CommunicationError, PortLost

__all__ = ["PROTOCOLS", "Found", "SearchReport", "search", "search_seconds"]

#: Protocols in the order the search speaks them.
PROTOCOLS = (2, 1)
_PING = {2: (10, 14), 1: (6, 6)}  # instruction and status bytes of a PING, per protocol


@dataclass(frozen=True)
class Found:
    """One servo that answered.

    Attributes
    ----------
    baudrate, protocol : int
        Where it answered.
    id, model_number, model_name, firmware
        As the servo reports them (see :class:`drivers.bus.ServoInfo`); 0 and ``"?"`` when it
        answered but its reply could not be used.
    position : float or None
        Present position in servo radians (no calibration); None if it could not be read.
    hardware : HardwareErrors or None
        Its hardware-error status, None if it could not be read.
    error : str or None
        What went wrong with this servo (a corrupt reply, a refused read), or None.
    """

    baudrate: int
    protocol: int
    id: int
    model_number: int
    model_name: str
    firmware: int
    position: float | None = None
    hardware: HardwareErrors | None = None
    error: str | None = None


@dataclass
class SearchReport:
    """The outcome of a search.

    Attributes
    ----------
    servos : list of Found
        Every servo found, in the order searched (rate, then protocol, then id).
    garbled : list of (int, int)
        (baud rate, protocol) where replies were garbled and the ids were not pinged one by
        one (``locate=False``): more than one servo may be answering there.
    places : int
        (rate, protocol) pairs searched.
    packets : int
        Instruction packets sent.
    seconds : float
        Wall time of the search.
    """

    servos: list[Found] = field(default_factory=list)
    garbled: list[tuple[int, int]] = field(default_factory=list)
    places: int = 0
    packets: int = 0
    seconds: float = 0.0

    @property
    def lines(self) -> list[tuple[int, int]]:
        """The (baud rate, protocol) pairs at which servos answered, in search order."""
        return list(dict.fromkeys((s.baudrate, s.protocol) for s in self.servos))


def search(
    bus: DynamixelBus,
    baudrates: Sequence[int] | None = None,
    protocols: Sequence[int] | None = None,
    ids: Iterable[int] | None = None,
    *,
    locate: bool = True,
    details: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> SearchReport:
    """Search ``bus`` at each rate and protocol for servos; the bus is left at the last one.

    Parameters
    ----------
    bus : DynamixelBus
        An open bus; its rate and protocol are changed as the search goes.
    baudrates : sequence of int, optional
        Rates to try, in order (default ``SEARCH_ORDER``: every standard Dynamixel rate).
    protocols : sequence of int, optional
        Protocols to try at each rate (default 2.0 then 1.0).
    ids : iterable of int, optional
        Only these ids: where anything answers, each of them is pinged alone (which also finds
        a servo whose broadcast reply went astray); others are not reported.
    locate : bool
        Where replies are garbled, ping every id alone to find who answers; otherwise record
        the place in ``garbled`` and move on (``setup`` refuses such a bus anyway).
    details : bool
        Read each servo's position and hardware-error status.
    progress : callable, optional
        Called with (baud rate, protocol) before each place is searched.

    Raises
    ------
    drivers.errors.PortLost
        If the port goes away.
    ValueError
        A rate that is no Dynamixel rate, a protocol other than 1 or 2.
    """
    wanted = None if ids is None else tuple(ids)
    report = SearchReport()
    started, packets = time.monotonic(), bus.packets_sent
    for baudrate in SEARCH_ORDER if baudrates is None else baudrates:
        for protocol in PROTOCOLS if protocols is None else protocols:
            if progress is not None:
                progress(baudrate, protocol)
            bus.use_line(baudrate, protocol)
            report.places += 1
            _search_here(bus, wanted, locate, details, report)
    report.packets = bus.packets_sent - packets
    report.seconds = time.monotonic() - started
    return report


def _search_here(
    bus: DynamixelBus,
    wanted: tuple[int, ...] | None,
    locate: bool,
    details: bool,
    report: SearchReport,
) -> None:
    reply = bus.broadcast_ping()
    if not reply.found and not reply.garbled:
        return
    here = bus.baudrate, bus.protocol
    if wanted is None and not (reply.garbled and locate):
        if reply.garbled:
            report.garbled.append(here)
        for _, info in sorted(reply.found.items()):
            report.servos.append(_describe(bus, info, details))
        return
    for servo_id in ALL_IDS if wanted is None else wanted:
        try:
            info = bus.ping([servo_id]).get(servo_id)
        except PortLost:
            raise  # every later id would fail the same way
        except BusError as exc:
            report.servos.append(Found(*here, servo_id, 0, "?", 0, error=_why(exc)))
            continue
        if info is not None:
            report.servos.append(_describe(bus, info, details))


def _why(exc: BusError) -> str:
    if isinstance(exc, CommunicationError) and "corrupt" in str(exc):
        return f"{exc} (more than one servo may answer at this id)"
    return str(exc)


def _describe(bus: DynamixelBus, info, details: bool) -> Found:
    found = Found(
        bus.baudrate, bus.protocol, info.id, info.model_number, info.model_name, info.firmware
    )
    if not details or info.model_name.startswith("unknown"):
        return found
    hardware, error = _read(bus, lambda: bus.read_errors([info.id])[info.id])
    position, position_error = _read(bus, lambda: bus.read_positions([info.id])[info.id])
    if hardware and position is None:
        position_error = None  # the hardware alert refused the read: the status says it all
    return replace(found, position=position, hardware=hardware, error=error or position_error)


def _read(bus: DynamixelBus, read):
    """``read()``, or None and why; tried again as a setup request is (a search is no loop)."""
    error = None
    for _ in range(bus.retries + 1):
        try:
            return read(), None
        except PortLost:
            raise
        except CommunicationError as exc:
            error = str(exc)  # no reply or a corrupt one: ask again
        except BusError as exc:
            return None, str(exc)
    return None, error


def search_seconds(
    latency_ms: float,
    baudrates: Sequence[int] | None = None,
    protocols: Sequence[int] | None = None,
    retries: int = 2,
) -> float:
    """How long a search takes where no servo answers (its least), behind ``latency_ms``.

    Each place costs its broadcast PING's reply timeouts: ``retries + 1`` attempts, each the
    transfer time of the ping and one status + 2 x latency + a scheduling slack that doubles
    per retry (see ``DynamixelBus``).
    """
    total_ms = 0.0
    for baudrate in SEARCH_ORDER if baudrates is None else baudrates:
        for protocol in PROTOCOLS if protocols is None else protocols:
            transfer = sum(_PING[protocol]) * 10_000.0 / baudrate
            for attempt in range(retries + 1):
                total_ms += transfer + 2 * latency_ms + REPLY_SLACK_MS * 2**attempt
    return total_ms / 1000.0
