"""Serve a simulated bus on a pty until SIGINT or SIGTERM, and the command line for it.

``python -m drivers.sim --ids 1-12 --model 1060 [--protocol 2] [--baud ...] [--pos ...]
[--hand ...] [--plugged FILE] [--fault ...]`` prints the device path on one line and serves
until interrupted. The options take the same text as the ``sim://`` URL query
(``drivers.sim.options``); bad ones end it with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import TextIO

from drivers.sim.bus import SimBus
from drivers.sim.options import build_bus, sim_options
from drivers.sim.pty_bridge import PtyBridge


def serve(bus: SimBus, stdout: TextIO = sys.stdout, stop: threading.Event | None = None) -> int:
    """Put ``bus`` on a new pty, print its path, and serve until SIGINT/SIGTERM or ``stop``.

    Parameters
    ----------
    bus : SimBus
        The simulated servos.
    stdout : text stream
        Where the device path is printed (one line, flushed).
    stop : threading.Event, optional
        Set it to end serving from another thread. Signal handlers are installed only when
        called from the main thread, and restored afterwards.

    Returns
    -------
    int
        Exit status, 0.
    """
    stop = stop or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    try:
        with PtyBridge(bus) as bridge:
            print(bridge.path, file=stdout, flush=True)
            while not stop.wait(0.2):
                pass
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def build_parser(prog: str = "python -m drivers.sim") -> argparse.ArgumentParser:
    """Argument parser of ``python -m drivers.sim`` (or of a command that wraps it)."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Serve simulated Dynamixel servos on a pseudo-terminal.",
        epilog=(
            "New servos, as shipped: --ids 1*2 --baud factory (two servos sharing ID 1, at "
            "57600 baud for X series). A mixed bus: --ids 1,2 --model 1060,12."
        ),
    )
    parser.add_argument(
        "--ids", default="1", help="servo IDs: 1-12, 1,2,5, or 1*3 for 3 servos sharing ID 1"
    )
    parser.add_argument(
        "--model", help="model number, per ID (1:1060,2:12) or per servo (1060,12); default 1060"
    )
    parser.add_argument("--protocol", help="1 or 2, or per ID as --model (default: the model's)")
    parser.add_argument(
        "--baud",
        help="rate the servos listen at: auto (follow the port, default), factory, or bit/s "
        "(57600), or per ID as --model",
    )
    parser.add_argument("--pos", help="start positions in rad: 0.5 or 1:0.5,2:-0.3")
    parser.add_argument(
        "--delay",
        help="Return Delay Time in us (0-508, even), or per ID as --model; 0 is how trajgen "
        "setup leaves servos (default: the model's factory value)",
    )
    parser.add_argument(
        "--hand",
        action="append",
        default=[],
        help="turn a servo while its torque is off: 2:sine(0.5,1.0) (rad, Hz), 2:0.3, or a "
        "t,id,rad keyframe file poses.csv (re-read when it changes)",
    )
    parser.add_argument(
        "--plugged",
        metavar="FILE",
        help="a file naming the servos on the cable now by their place in --ids (1 = the "
        "first): 2, 1,3 or 1-6, empty for none; re-read when it changes (default: all)",
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="FAULT",
        help=(
            "fault to inject, KIND[:ID][=VALUE][/N][@M] (repeatable): silence, crc, "
            "drop[=BYTES], hwerror:ID=CAUSE, disconnect; /N strikes one packet in N (silence, "
            "crc, drop), @M after M packets; e.g. silence:2@40, crc:1/10"
        ),
    )
    return parser


def main(
    argv: Sequence[str] | None = None,
    stdout: TextIO = sys.stdout,
    prog: str = "python -m drivers.sim",
) -> int:
    """Run the command line; return the exit status (2 for bad options)."""
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    try:
        options = sim_options(
            args.ids, args.model, args.protocol, args.pos, args.fault, args.baud, args.hand,
            args.plugged, args.delay,
        )  # fmt: skip
        bus = build_bus(options)
    except ValueError as exc:
        parser.error(str(exc))
    return serve(bus, stdout)
