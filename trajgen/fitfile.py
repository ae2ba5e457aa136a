"""The waypoint file a fit writes: a recorded motion's fewest waypoints, another file's joints.

Used by ``trajgen fit`` (from a CSV recording) and meant for ``trajgen record``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.config import LIMIT_KEYS, Plan, parse_plan
from trajgen.errors import ConfigError
from trajgen.fit import Fit, fit_waypoints
from trajgen.recording import Recording
from trajgen.spline import Tangents

__all__ = ["DEFAULT_TOLERANCE_DEG", "FittedFile", "fit_recording", "parse_tolerance", "render"]

#: The tolerance when none is given: 0.5 deg, in the file's units.
DEFAULT_TOLERANCE_DEG = 0.5


def parse_tolerance(text: str | None, joint_names: Sequence[str], units: str) -> NDArray:
    """Per-joint tolerances from ``0.5``, ``0.5,gripper=2`` or ``base=0.2,gripper=2``.

    A bare number applies to every joint not named; joints neither named nor covered by a
    bare number get :data:`DEFAULT_TOLERANCE_DEG` in the file's ``units``.

    Raises
    ------
    ValueError
        For a value that is not a positive finite number, an unknown or repeated joint, or two
        bare numbers.
    """
    default = DEFAULT_TOLERANCE_DEG if units == "deg" else math.radians(DEFAULT_TOLERANCE_DEG)
    named: dict[str, float] = {}
    bare: float | None = None
    for item in (text or "").split(","):
        if not item.strip() and text is not None:
            raise ValueError(f"an empty entry in {text!r}; write 0.5 or 0.5,gripper=2")
        if not item.strip():
            continue
        joint, _, value = item.rpartition("=")
        joint = joint.strip()
        number = _positive(value.strip())
        if not joint and "=" not in item:
            if bare is not None:
                raise ValueError(f"two values for every joint in {text!r}")
            bare = number
        elif joint not in joint_names:
            raise ValueError(f"no joint {joint!r} in the waypoint file")
        elif joint in named:
            raise ValueError(f"joint {joint!r} is given twice")
        else:
            named[joint] = number
    fallback = default if bare is None else bare
    return np.array([named.get(n, fallback) for n in joint_names])


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text[:40]!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"a tolerance must be a positive number, got {text[:40]}")
    return value


@dataclass(frozen=True, eq=False)
class FittedFile:
    """A fitted waypoint file, its text and whether it loads.

    Attributes
    ----------
    text : str
        The complete waypoint file.
    fit : Fit
        The waypoints, chosen among the recording's samples (times from 0).
    tolerance : ndarray, shape (J,)
    problem : ConfigError or None
        Why the file does not load (a limit the fitted curve breaks), None when it does.
    """

    text: str
    fit: Fit
    tolerance: NDArray[np.float64]
    problem: ConfigError | None

    def summary(self, path: str, units: str, names: Sequence[str]) -> str:
        """One line for the user: samples, waypoints, the largest error per joint."""
        fit = self.fit
        errors = ", ".join(f"{n} {e:.3g}" for n, e in zip(names, fit.max_error, strict=True))
        return (
            f"{path}: {len(fit.indices)} waypoints from {fit.samples} samples "
            f"({fit.compression:.1f} samples per waypoint); largest error {errors} {units}"
        )


def fit_recording(
    recording: Recording,
    joints: Plan,
    output: str,
    tolerance: NDArray[np.float64],
    tangents: Tangents,
) -> FittedFile:
    """Fit the fewest waypoints to ``recording`` and write them as a waypoint file.

    The file takes ``joints``'s joints (names, ids, limits, calibration), units, rate and
    tension, with ``endpoints: rest`` and the given tangent rule, and starts at t = 0. The fit's
    bound is checked again on the curve of the file as loaded.

    Raises
    ------
    ConfigError
        When the motion cannot be fitted (samples too close for the change between them).
    """
    times = recording.times - recording.times[0]
    try:
        fit = fit_waypoints(
            times,
            recording.positions,
            tolerance,
            tension=joints.tension,
            endpoints="rest",
            tangents=tangents,
        )
    except ValueError as exc:
        raise ConfigError(recording.source, None, f"cannot fit the motion: {exc}") from None
    text = render(joints, fit, tangents, _header(recording, joints, fit, tolerance))
    try:
        plan = parse_plan(output, text)
    except ConfigError as exc:
        return FittedFile(text, fit, tolerance, exc)
    error = np.abs(plan.spline()(times) - recording.positions)
    if np.any(error > tolerance):
        raise AssertionError(f"{output}: the loaded curve strays from the fit (a bug)")
    return FittedFile(text, fit, tolerance, None)


def _printable(path: str) -> str:
    return path if path.isprintable() else repr(path)


def _header(recording: Recording, joints: Plan, fit: Fit, tolerance: NDArray) -> list[str]:
    names = [j.name for j in joints.joints]
    u = joints.units

    def per_joint(values: NDArray) -> str:
        if np.all(values == values[0]):
            return f"{values[0]:.3g} {u}"
        return ", ".join(f"{n} {v:.3g}" for n, v in zip(names, values, strict=True)) + f" {u}"

    return [
        f"Fitted by `trajgen fit` from {_printable(recording.source)}: its {recording.kind} "
        f"positions, {recording.time_column} from 0.",
        f"{fit.samples} samples -> {len(fit.indices)} waypoints: the curve passes within "
        f"{per_joint(tolerance)} of every sample.",
        f"Largest error per joint: {per_joint(fit.max_error)}.",
        f"Joints, limits and calibration from {_printable(joints.source)}.",
    ]


def render(joints: Plan, fit: Fit, tangents: str, header: Sequence[str]) -> str:
    """The waypoint file's text: ``header`` as comments, then the joints and the waypoints.

    Numbers are written with ``repr``, so the file loads to the same floats.
    """
    lines = [f"# {line}" for line in header]
    lines += [
        f"rate_hz: {float(joints.rate_hz)!r}",
        f"tension: {float(joints.tension)!r}",
        f"units: {joints.units}",
        "endpoints: rest",
        f"tangents: {tangents}",
        "joints:",
    ]
    for joint in joints.joints:
        lines.append(f"  - name: {json.dumps(joint.name)}")
        if joint.id is not None:
            lines.append(f"    id: {joint.id}")
        limits = [
            f"{key}: {float(getattr(joint.limits, key))!r}"
            for key in LIMIT_KEYS
            if getattr(joint.limits, key) is not None
        ]
        if limits:
            lines.append(f"    limits: {{{', '.join(limits)}}}")
        if joint.offset:
            lines.append(f"    offset: {float(joint.offset)!r}")
        if joint.inverted:
            lines.append("    inverted: true")
    lines.append("waypoints:")
    for t, q in zip(fit.times.tolist(), fit.positions.tolist(), strict=True):
        lines.append(f"  - {{t: {t!r}, q: [{', '.join(map(repr, q))}]}}")
    return "\n".join(lines) + "\n"
