"""The waypoint file a recording writes: its header, its waypoints (kept or fitted), and
whether it loads."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Plan, parse_plan
from trajgen.errors import ConfigError
from trajgen.fit import Fit, fit_waypoints
from trajgen.fitfile import render

__all__ = [
    "Provenance",
    "RecordedFile",
    "demonstration_header",
    "fitted_file",
    "keyframe_file",
    "keyframe_header",
    "per_joint",
    "printable",
]


@dataclass(frozen=True, eq=False)
class RecordedFile:
    """A recorded waypoint file.

    Attributes
    ----------
    text : str
        The complete file.
    waypoints : Fit
        Its waypoints (for keyframes, every pose kept).
    problem : ConfigError or None
        Why the file does not load (a limit it breaks), None when it does.
    """

    text: str
    waypoints: Fit
    problem: ConfigError | None


def printable(text: str) -> str:
    """``text`` itself if printable on one line, else its ``repr``."""
    return text if text.isprintable() else repr(text)


def _loaded(output: str, text: str) -> tuple[Plan | None, ConfigError | None]:
    try:
        return parse_plan(output, text), None
    except ConfigError as exc:
        return None, exc


def keyframe_file(
    plan: Plan, times: NDArray, positions: NDArray, output: str, header: Sequence[str]
) -> RecordedFile:
    """The file of the keyframes as they were kept: ``plan``'s joints, ``endpoints: rest``."""
    n = len(times)
    kept = Fit(np.arange(n), np.asarray(times, float), np.asarray(positions, float),
               np.zeros(positions.shape[1]), n)  # fmt: skip
    text = render(plan, kept, plan.tangents, header)
    return RecordedFile(text, kept, _loaded(output, text)[1])


def fitted_file(
    plan: Plan,
    times: NDArray,
    positions: NDArray,
    tolerance: NDArray,
    output: str,
    header: Callable[[Fit], Sequence[str]],
) -> RecordedFile:
    """The fewest waypoints within ``tolerance`` of every sample, as ``plan``'s file would
    play them (its tension and tangents, ``endpoints: rest``).

    ``header`` makes the header from the fit. The bound is checked again on the curve of the
    file as loaded.

    Raises
    ------
    ConfigError
        When the motion cannot be fitted (samples too close for the change between them).
    """
    try:
        fit = fit_waypoints(times, positions, tolerance, tension=plan.tension,
                            endpoints="rest", tangents=plan.tangents)  # fmt: skip
    except ValueError as exc:
        raise ConfigError(output, None, f"cannot fit the recorded motion: {exc}") from None
    text = render(plan, fit, plan.tangents, header(fit))
    loaded, problem = _loaded(output, text)
    if loaded is not None and np.any(np.abs(loaded.spline()(times) - positions) > tolerance):
        raise AssertionError(f"{output}: the loaded curve strays from the fit (a bug)")
    return RecordedFile(text, fit, problem)


@dataclass(frozen=True)
class Provenance:
    """How a recording was made, for its header.

    Attributes
    ----------
    when : str
        Local date and time with its UTC offset.
    port : str
    baudrate, protocol : int
    joints_from : str
        The waypoint file the joints came from, or ``--ids 1,2,3``.
    taught, held : tuple of str
        Joints taught with torque off, and joints held.
    """

    when: str
    port: str
    baudrate: int
    protocol: int
    joints_from: str
    taught: tuple[str, ...]
    held: tuple[str, ...]

    def lines(self) -> list[str]:
        held = f"; held: {', '.join(self.held)}" if self.held else ""
        source = (
            f"Joints: servo ids {self.joints_from.removeprefix('--ids ')}, raw servo angles "
            "(no calibration, no limits)."
            if self.joints_from.startswith("--ids ")
            else f"Joints, limits and calibration from {printable(self.joints_from)}."
        )
        return [
            f"Recorded by `trajgen record` on {self.when} from {printable(self.port)} "
            f"({self.baudrate} baud, protocol {self.protocol}).",
            f"Taught with torque off: {', '.join(self.taught)}{held}.",
            source,
        ]


def per_joint(values: NDArray, names: Sequence[str], units: str) -> str:
    """``0.5 deg`` when every joint has the same value, else ``base 0.5, gripper 2 deg``."""
    if np.all(values == values[0]):
        return f"{values[0]:.3g} {units}"
    return ", ".join(f"{n} {v:.3g}" for n, v in zip(names, values, strict=True)) + f" {units}"


def keyframe_header(provenance: Provenance, count: int, dt: float | None) -> list[str]:
    """The header of a keyframe recording."""
    spacing = f"every {dt:g} s (--dt)" if dt is not None else "at the times between Enter presses"
    return [
        *provenance.lines()[:1],
        f"Keyframe mode: {count} poses kept as waypoints, {spacing}.",
        *provenance.lines()[1:],
    ]


def demonstration_header(
    provenance: Provenance,
    fit: Fit,
    rate_hz: float,
    tolerance: NDArray,
    plan: Plan,
) -> list[str]:
    """The header of a demonstration, fitted."""
    names = [j.name for j in plan.joints]
    duration = float(fit.times[-1] - fit.times[0])
    return [
        *provenance.lines()[:1],
        f"Demonstration mode: {fit.samples} samples at {rate_hz:g} Hz over {duration:.3g} s "
        f"-> {len(fit.indices)} waypoints: the curve passes within "
        f"{per_joint(tolerance, names, plan.units)} of every sample.",
        f"Largest error per joint: {per_joint(fit.max_error, names, plan.units)}.",
        *provenance.lines()[1:],
    ]
