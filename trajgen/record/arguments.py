"""The options of ``trajgen record`` (argparse only, so the command line starts fast)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["add_record_arguments"]


def add_record_arguments(
    p: argparse.ArgumentParser, add_bus_arguments: Callable[[argparse.ArgumentParser], None]
) -> None:
    """Add ``record``'s arguments to ``p``; ``add_bus_arguments`` adds the shared ``--port``,
    ``--baudrate`` and ``--protocol``."""
    p.add_argument(
        "file", nargs="?", metavar="FILE",
        help="waypoint file whose joints (ids, calibration, limits, units) to record",
    )  # fmt: skip
    p.add_argument(
        "--ids", metavar="IDS",
        help="without FILE: record servos 1,2,3 (joints id1, id2, ...) in rad, no limits",
    )  # fmt: skip
    add_bus_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.yaml", help="file to write")
    p.add_argument(
        "--free", metavar="JOINTS",
        help="teach only these joints (elbow,wrist) with torque off; the others hold",
    )  # fmt: skip
    p.add_argument(
        "--release", action="store_true", help="leave torque off on the taught joints at the end"
    )  # fmt: skip
    p.add_argument("--yes", action="store_true", help="turn torque off without asking first")
    p.add_argument(
        "--dt", type=float, metavar="S",
        help="keyframes S seconds apart (default: the time between Enter presses)",
    )  # fmt: skip
    p.add_argument(
        "--continuous", action="store_true",
        help="record a demonstration at a fixed rate and fit the fewest waypoints to it",
    )  # fmt: skip
    p.add_argument(
        "--rate", type=float, metavar="HZ", help="with --continuous: samples per second (50)"
    )  # fmt: skip
    p.add_argument("--duration", type=float, metavar="S", help="with --continuous: stop after S s")
    p.add_argument(
        "--tolerance", metavar="TOL",
        help="with --continuous: largest distance from any sample, in FILE's units, per joint: "
        "0.5, or 0.5,gripper=2 (default 0.5 deg)",
    )  # fmt: skip
    p.add_argument(
        "--raw", metavar="OUT.csv",
        help="with --continuous: write the samples too, as a stream --log, for trajgen fit",
    )  # fmt: skip
    p.add_argument(
        "--max-failures", type=int, default=5, metavar="N",
        help="failed reads in a row that end the recording (default 5)",
    )  # fmt: skip
