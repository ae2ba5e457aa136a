"""The waypoint file: YAML in, a validated, frozen :class:`Plan` out.

Positions, velocities and limits stay in the file's units (``deg`` or ``rad``) inside the plan;
the streamer converts to radians at the bus.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from numpy.typing import NDArray

from drivers.units import Calibration
from trajgen import yamlsource as ys
from trajgen.errors import ConfigError
from trajgen.files import read_source
from trajgen.limits import JointLimits, RetimeError, Violation, check, retime
from trajgen.sampling import MAX_RATE_HZ, MIN_RATE_HZ, sample_count
from trajgen.spline import TANGENT_RULES, CatmullRom, NonFiniteError, waypoint_spline

__all__ = [
    "ConfigError",
    "Joint",
    "LimitError",
    "Plan",
    "load_plan",
    "parse_plan",
    "read_waypoint_file",
]

TOP_KEYS = (
    "rate_hz",
    "tension",
    "units",
    "endpoints",
    "tangents",
    "baudrate",
    "joints",
    "waypoints",
)
JOINT_KEYS = ("name", "id", "model", "limits", "offset", "inverted")
LIMIT_KEYS = ("min", "max", "velocity", "acceleration")
WAYPOINT_KEYS = ("t", "q", "v", "stop", "hold")
UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
MAX_SERVO_ID = 252
#: Longest joint name: it heads CSV columns and is quoted in messages.
MAX_NAME_LENGTH = 64
#: The bus speed a file without ``baudrate`` streams at (bit/s).
DEFAULT_BAUDRATE = 1_000_000


@dataclass(frozen=True)
class Joint:
    """One joint of the file: its name, servo id and model, limits and calibration (file units).

    ``model`` is the Dynamixel model number the file expects on that id (the file may name it:
    ``XL430-W250``), None when it names none.
    """

    name: str
    id: int | None = None
    limits: JointLimits = field(default_factory=JointLimits)
    offset: float = 0.0
    inverted: bool = False
    model: int | None = None


@dataclass(frozen=True, eq=False)
class Plan:
    """A validated waypoint file.

    Attributes
    ----------
    source : str
        The file as named by the user.
    joints : tuple of Joint
    times : ndarray, shape (N,)
        Knot times in seconds (after ``--retime``, the stretched ones). A knot is a waypoint,
        or the end of a waypoint's ``hold``, so ``N`` counts each hold twice.
    positions : ndarray, shape (N, J)
        File units.
    velocities : ndarray, shape (N, J)
        Pinned velocities in file units per second (0 at ``stop`` and at both ends of a
        ``hold``), NaN where the tangent rule applies.
    rate_hz, tension, units, endpoints, tangents
        As in the file (``rate_hz`` possibly overridden).
    lines : tuple of int
        The line of each knot's waypoint in the file.
    original_duration : float or None
        The duration before retiming, when the plan was retimed.
    joint_lines : tuple of int
        The line of each joint in the file (empty for a plan built by hand).
    waypoint_indices : tuple of int
        The file's waypoint of each knot (a hold's two knots share one); empty when every knot
        is a waypoint.
    baudrate : int
        The servos' bus speed, bit/s (``DEFAULT_BAUDRATE`` when the file gives none).
    """

    source: str
    joints: tuple[Joint, ...]
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    rate_hz: float
    tension: float
    units: Literal["deg", "rad"]
    endpoints: Literal["neighbor", "rest"]
    lines: tuple[int, ...]
    original_duration: float | None = None
    joint_lines: tuple[int, ...] = ()
    tangents: Literal["catmull-rom", "monotone"] = "catmull-rom"
    waypoint_indices: tuple[int, ...] = ()

    def waypoint_index(self, knot: int) -> int:
        """The file's waypoint (0-based) that knot ``knot`` belongs to."""
        return self.waypoint_indices[knot] if self.waypoint_indices else knot

    @property
    def waypoint_count(self) -> int:
        """Waypoints in the file (a hold counts once)."""
        return self.waypoint_index(len(self.times) - 1) + 1

    def knot_label(self, knot: int) -> str:
        """``waypoint 3 (t=1.5)`` for messages, or ``... (t=2, the end of its hold)``."""
        i = self.waypoint_index(knot)
        held = knot > 0 and self.waypoint_index(knot - 1) == i
        return f"waypoint {i} (t={self.times[knot]:g}{', the end of its hold' if held else ''})"

    def segment_label(self, segment: int) -> str:
        """``between waypoints 2 and 3`` for messages, or ``during the hold at waypoint 2``."""
        a, b = self.waypoint_index(segment), self.waypoint_index(segment + 1)
        return f"during the hold at waypoint {a}" if a == b else f"between waypoints {a} and {b}"

    baudrate: int = DEFAULT_BAUDRATE

    def joint_line(self, index: int) -> int | None:
        """The file line of joint ``index``, when known."""
        return self.joint_lines[index] if index < len(self.joint_lines) else None

    def require_ids(self) -> None:
        """Refuse a plan to stream with a joint that has no servo ``id``.

        Raises
        ------
        ConfigError
            Naming the file, the joint's line and the joint.
        """
        for index, joint in enumerate(self.joints):
            if joint.id is None:
                raise ConfigError(
                    self.source,
                    self.joint_line(index),
                    f"joint '{joint.name}' has no servo id; give it an 'id' to stream it",
                )

    def calibration(self) -> dict[int, Calibration]:
        """Each servo id's calibration, in radians: how its joint angle relates to the servo's
        (joints without an id are left out)."""
        return {
            j.id: Calibration(j.offset * self.radians_per_unit, j.inverted)
            for j in self.joints
            if j.id is not None
        }

    @property
    def radians_per_unit(self) -> float:
        """Factor from the file's angle unit to radians."""
        return UNITS[self.units]

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def spline(self, times: NDArray[np.float64] | None = None) -> CatmullRom:
        """The trajectory through the knots, in file units, with the file's tangent rule."""
        return waypoint_spline(
            self.times if times is None else times,
            self.positions,
            tension=self.tension,
            endpoints=self.endpoints,
            tangents=self.tangents,
            velocities=self.velocities,
        )

    @property
    def limits(self) -> list[JointLimits]:
        return [j.limits for j in self.joints]


def load_plan(path: str | Path, *, rate_hz: float | None = None, retime: bool = False) -> Plan:
    """Read, validate and plan a waypoint file.

    Parameters
    ----------
    path : str or Path
    rate_hz : float, optional
        Overrides the file's ``rate_hz``.
    retime : bool
        Stretch segments until velocity and acceleration limits hold.

    Raises
    ------
    ConfigError
        For every problem, with the file, line and what is wrong.
    """
    name = str(path)
    return parse_plan(name, read_waypoint_file(name), rate_hz=rate_hz, retime=retime)


def read_waypoint_file(name: str) -> str:
    """The text of the waypoint file ``name`` (see :func:`trajgen.files.read_source`).

    Raises
    ------
    ConfigError
        When it cannot be read, in words.
    """
    if not name:
        raise ConfigError(name, None, "empty file name; give the waypoint file's path")
    try:
        return read_source(name)
    except FileNotFoundError:
        raise ConfigError(name, None, "no such file") from None
    except IsADirectoryError:
        raise ConfigError(name, None, "is a directory, not a waypoint file") from None
    except PermissionError:
        raise ConfigError(name, None, "permission denied") from None
    except UnicodeDecodeError:
        raise ConfigError(name, None, "is not UTF-8 text") from None


def parse_plan(
    name: str, source: str, *, rate_hz: float | None = None, retime: bool = False
) -> Plan:
    """Validate and plan the text of a waypoint file (see :func:`load_plan`)."""
    root = ys.compose(name, source)
    top = ys.mapping(name, root, "the file")
    ys.reject_unknown(name, top, TOP_KEYS, "the file")
    for required in ("joints", "waypoints"):
        if required not in top:
            raise ConfigError(name, ys.line_of(root), f"missing '{required}'")

    def option(key, convert, default):
        return convert(name, top[key][1], key) if key in top else default

    file_rate = option("rate_hz", ys.number, 100.0)
    rate_node = top.get("rate_hz", (None, root))[1]
    if not MIN_RATE_HZ <= file_rate <= MAX_RATE_HZ:
        raise ConfigError(name, ys.line_of(rate_node), _rate_problem("rate_hz", file_rate))
    if rate_hz is not None and not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:  # NaN fails too
        raise ConfigError(name, None, _rate_problem("--rate", rate_hz))
    tension = option("tension", ys.number, 0.5)
    if tension < 0:
        line = ys.line_of(top["tension"][1])
        raise ConfigError(name, line, f"tension must be 0 or more, got {tension:g}")
    units = _choice(name, top, "units", tuple(UNITS), "rad")
    endpoints = _choice(name, top, "endpoints", ("neighbor", "rest"), "neighbor")
    tangents = _choice(name, top, "tangents", TANGENT_RULES, TANGENT_RULES[0])
    baudrate = _baudrate(name, top["baudrate"][1]) if "baudrate" in top else DEFAULT_BAUDRATE
    joints, joint_lines = _joints(name, top["joints"][1], units)
    knots = _waypoints(name, top["waypoints"][1], joints)
    plan = Plan(
        name, joints, knots.times, knots.positions, knots.velocities,
        float(rate_hz if rate_hz is not None else file_rate),
        tension, units, endpoints, knots.lines, joint_lines=joint_lines, tangents=tangents,
        waypoint_indices=knots.waypoints, baudrate=baudrate,
    )  # fmt: skip
    try:
        _check_waypoints_in_range(plan)
    except ConfigError as exc:
        try:
            violations = check(plan.spline(), plan.limits)
        except ValueError:  # the curve overflows too: the waypoint's error alone
            raise exc from None
        if not violations:  # past its limit by less than the curve check's rounding slack
            raise
        raise _limit_error(plan, violations, exc.line, exc.message) from None
    with _overflow_refused(plan):
        if retime:
            plan = _retimed(plan)
        violations = check(plan.spline(), plan.limits)
    if violations:
        raise _limit_error(plan, violations, *describe(plan, violations))
    _check_grid(plan)
    return plan


class LimitError(ConfigError):
    """A file that plans, but whose curve breaks joint limits.

    Its message names the earliest violation, as any :class:`ConfigError`; ``plan`` and
    ``violations`` let ``validate`` list them all and ``plot`` draw them.

    Attributes
    ----------
    plan : Plan
        The plan as written (retimed if asked), limits broken.
    violations : list of Violation
        Every violation, earliest first (see :func:`trajgen.limits.check`).
    """

    def __init__(
        self, path: str, line: int | None, message: str, plan: Plan, violations: list[Violation]
    ) -> None:
        super().__init__(path, line, message)
        self.plan, self.violations = plan, violations


def _limit_error(
    plan: Plan, violations: list[Violation], line: int | None, message: str
) -> ConfigError:
    """A :class:`LimitError`, or a plain ConfigError when the plan could not even be sampled
    (its grid is refused), so that nothing tries to draw it."""
    try:
        _check_grid(plan)
    except ConfigError:
        return ConfigError(plan.source, line, message)
    return LimitError(plan.source, line, message, plan, violations)


def _baudrate(name: str, node: yaml.Node) -> int:
    from drivers.dynamixel.baud import BAUDRATES  # the Dynamixel tables, only when asked

    bps = ys.integer(name, node, "baudrate")
    if bps not in BAUDRATES:
        rates = ", ".join(f"{r:_}".replace("_", " ") for r in BAUDRATES)
        raise ConfigError(
            name, ys.line_of(node), f"baudrate {bps} is not a Dynamixel baud rate ({rates})"
        )
    return bps


def _model(name: str, node: yaml.Node, where: str) -> int:
    """A model number, given as one (``1060``) or by name (``XL430-W250``, any case)."""
    from drivers.control_table import known_models

    models = known_models()
    if isinstance(node, yaml.ScalarNode) and re.fullmatch(r"[0-9]{1,9}", node.value):
        number = int(node.value)
        if number in models:
            return number
        problem = f"{where}: model number {number} is not a Dynamixel model trajgen knows"
    else:
        wanted = _model_key(ys.text(name, node, f"{where} model"))
        for number, model_name in models.items():
            if _model_key(model_name) == wanted:
                return number
        close = difflib.get_close_matches(node.value.upper(), models.values(), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        problem = f"{where}: model {ys.shown(node.value)} is not a Dynamixel model{hint}"
    raise ConfigError(name, ys.line_of(node), f"{problem} (a name like XL430-W250, or 1060)")


def _model_key(text: str) -> str:
    return text.upper().replace("-", "").replace(" ", "")


def _rate_problem(what: str, rate: float) -> str:
    return f"{what} must be {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz, got {rate:g}"


@contextmanager
def _overflow_refused(plan: Plan) -> Iterator[None]:
    """Turn a curve that overflows into a ConfigError at the segment's first waypoint."""
    try:
        yield
    except NonFiniteError as exc:
        i, t = exc.segment, plan.times
        raise ConfigError(
            plan.source,
            plan.lines[i],
            f"{plan.segment_label(i)} (t={t[i]:g}..{t[i + 1]:g}): joint "
            f"'{plan.joints[exc.joint].name}': the curve overflows (not finite): the waypoints "
            f"are too close for the change between them, or a velocity or the tension is too "
            f"large",
        ) from None


def _check_grid(plan: Plan) -> None:
    """Refuse times the sampling grid cannot count or resolve at the plan's rate."""
    try:
        sample_count(plan.times[0], plan.times[-1], plan.rate_hz)
    except ValueError as exc:
        i = int(np.argmax(np.abs(plan.times)))
        raise ConfigError(plan.source, plan.lines[i], f"{plan.knot_label(i)}: {exc}") from None


def _choice(name: str, top: dict, key: str, allowed: tuple[str, ...], default: str) -> str:
    if key not in top:
        return default
    value = ys.text(name, top[key][1], key)
    if value not in allowed:
        raise ConfigError(
            name,
            ys.line_of(top[key][1]),
            f"{key} must be one of {', '.join(allowed)}; got {ys.shown(value)}",
        )
    return value


def _joints(name: str, node: yaml.Node, units: str) -> tuple[tuple[Joint, ...], tuple[int, ...]]:
    items = ys.sequence(name, node, "joints")
    if not items:
        raise ConfigError(name, ys.line_of(node), "joints must list at least one joint")
    joints: list[Joint] = []
    seen_names: dict[str, int] = {}
    seen_ids: dict[int, str] = {}
    for index, item in enumerate(items):
        where = f"joint {index}"
        entries = ys.mapping(name, item, where)
        ys.reject_unknown(name, entries, JOINT_KEYS, where)
        if "name" not in entries:
            raise ConfigError(name, ys.line_of(item), f"{where}: missing 'name'")
        joint_name = ys.text(name, entries["name"][1], f"{where} name")
        line = ys.line_of(item)
        problem = _name_problem(joint_name)
        if problem:
            raise ConfigError(name, line, f"{where}: name {ys.shown(joint_name)} {problem}")
        where = f"joint '{joint_name}'"
        if joint_name in seen_names:
            raise ConfigError(
                name, line, f"{where}: the name is used by joint {seen_names[joint_name]} too"
            )
        seen_names[joint_name] = index
        servo_id = None
        if "id" in entries:
            servo_id = ys.integer(name, entries["id"][1], f"{where} id")
            if not 0 <= servo_id <= MAX_SERVO_ID:
                raise ConfigError(
                    name, line, f"{where}: id {servo_id} is outside 0..{MAX_SERVO_ID}"
                )
            if servo_id in seen_ids:
                raise ConfigError(
                    name,
                    line,
                    f"{where}: id {servo_id} is used by joint '{seen_ids[servo_id]}' too",
                )
            seen_ids[servo_id] = joint_name
        limits = (
            _limits(name, entries["limits"][1], where, units)
            if "limits" in entries
            else JointLimits()
        )
        offset = (
            ys.number(name, entries["offset"][1], f"{where} offset") if "offset" in entries else 0.0
        )
        inverted = (
            ys.boolean(name, entries["inverted"][1], f"{where} inverted")
            if "inverted" in entries
            else False
        )
        model = _model(name, entries["model"][1], where) if "model" in entries else None
        joints.append(Joint(joint_name, servo_id, limits, offset, inverted, model))
    return tuple(joints), tuple(ys.line_of(item) for item in items)


#: Column names of the CSV outputs that a joint may not take.
RESERVED_NAMES = ("t", "phase", "t_plan", "t_sent")
RESERVED_SUFFIXES = (".vel", ".acc", ".measured")


def _name_problem(joint_name: str) -> str | None:
    """Why a joint name would break the CSV columns it heads, or None."""
    if any(c in joint_name for c in ',"\r\n'):
        return "has a comma, quote or line break (it heads CSV columns)"
    if not joint_name.isprintable():
        return "has a control or non-printable character"
    if not joint_name.strip():
        return "is empty"
    if len(joint_name) > MAX_NAME_LENGTH:
        return f"is longer than {MAX_NAME_LENGTH} characters"
    if joint_name in RESERVED_NAMES or joint_name.endswith(RESERVED_SUFFIXES):
        return "is taken by a CSV column (t, phase, t_plan, t_sent, *.vel, *.acc, *.measured)"
    return None


def _limits(name: str, node: yaml.Node, where: str, units: str) -> JointLimits:
    entries = ys.mapping(name, node, f"{where} limits")
    ys.reject_unknown(name, entries, LIMIT_KEYS, f"{where} limits")
    values = {
        key: ys.number(name, entries[key][1], f"{where} limit '{key}'") if key in entries else None
        for key in LIMIT_KEYS
    }
    for key in ("velocity", "acceleration"):
        if values[key] is not None and values[key] <= 0:
            raise ConfigError(
                name, ys.line_of(entries[key][1]), f"{where}: limit '{key}' must be positive"
            )
    if values["min"] is not None and values["max"] is not None and values["min"] >= values["max"]:
        raise ConfigError(
            name,
            ys.line_of(node),
            f"{where}: limit min {values['min']:g} {units} is not below "
            f"max {values['max']:g} {units}",
        )
    return JointLimits(**values)


@dataclass(frozen=True)
class _Knots:
    """The waypoints of a file as knots of the curve: a hold adds one at its end."""

    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    lines: tuple[int, ...]
    waypoints: tuple[int, ...]


def _waypoints(name: str, node: yaml.Node, joints: tuple[Joint, ...]) -> _Knots:
    items = ys.sequence(name, node, "waypoints")
    if len(items) < 2:
        raise ConfigError(
            name, ys.line_of(node), f"waypoints must list at least 2 waypoints, got {len(items)}"
        )
    n_joints = len(joints)
    names = [j.name for j in joints]
    times = np.empty(len(items))
    positions = np.empty((len(items), n_joints))
    velocities = np.full((len(items), n_joints), np.nan)
    holds = np.zeros(len(items))
    lines = []
    for index, item in enumerate(items):
        line = ys.line_of(item)
        lines.append(line)
        where = f"waypoint {index}"
        entries = ys.mapping(name, item, where)
        if len(entries) > len(WAYPOINT_KEYS) or not entries.keys() <= set(WAYPOINT_KEYS):
            ys.reject_unknown(name, entries, WAYPOINT_KEYS, where)
        if "t" not in entries or "q" not in entries:
            missing = "t" if "t" not in entries else "q"
            raise ConfigError(name, line, f"{where}: missing '{missing}'")
        t = ys.number(name, entries["t"][1], f"{where}: t")
        times[index] = t
        where = f"waypoint {index} (t={t:g})"
        if index and t <= times[index - 1] + holds[index - 1]:
            before = times[index - 1]
            what = (
                f"holds until t={before + holds[index - 1]:g}"
                if holds[index - 1]
                else f"has t={before:g}"
            )
            raise ConfigError(
                name, line, f"{where}: times must increase, but waypoint {index - 1} {what}"
            )
        positions[index] = _joint_values(
            name, entries["q"][1], names, f"{where}: q", allow_null=False
        )
        if "v" in entries:
            velocities[index] = _joint_values(
                name, entries["v"][1], names, f"{where}: v", allow_null=True
            )
        if "stop" in entries or "hold" in entries:
            holds[index], stops = _stop_and_hold(name, entries, t, where)
            if stops:
                velocities[index] = 0.0
    return _expand_holds(times, positions, velocities, holds, tuple(lines))


def _stop_and_hold(name: str, entries: dict, t: float, where: str) -> tuple[float, bool]:
    """Check a waypoint's ``stop`` and ``hold``: the hold in seconds (0 for none), and whether
    the waypoint stops.

    Both set every joint's velocity to 0, so an explicit ``v`` beside them is refused.
    """
    stop = ys.boolean(name, entries["stop"][1], f"{where}: stop") if "stop" in entries else None
    hold = 0.0
    if "hold" in entries:
        node = entries["hold"][1]
        hold = ys.number(name, node, f"{where}: hold")
        if hold <= 0:
            raise ConfigError(
                name,
                ys.line_of(node),
                f"{where}: hold must be a positive number of seconds, got {hold:g} "
                f"(stop: true stops without waiting)",
            )
        if not (math.isfinite(t + hold) and t + hold > t):
            raise ConfigError(
                name,
                ys.line_of(node),
                f"{where}: hold {hold:g} s cannot be told apart from t={t:g} or runs past the "
                f"largest time",
            )
        if stop is False:
            raise ConfigError(
                name,
                ys.line_of(entries["stop"][1]),
                f"{where}: stop: false contradicts hold, which stops every joint",
            )
    elif stop is False:
        return 0.0, False
    if "v" in entries:
        rule = "hold" if hold else "stop: true"
        raise ConfigError(
            name,
            ys.line_of(entries["v"][1]),
            f"{where}: v conflicts with {rule}, which sets every joint's v to 0; keep one of them",
        )
    return hold, True


def _expand_holds(
    times: NDArray[np.float64],
    positions: NDArray[np.float64],
    velocities: NDArray[np.float64],
    holds: NDArray[np.float64],
    lines: tuple[int, ...],
) -> _Knots:
    """Insert a knot at ``t + hold`` after each held waypoint: same pose, zero velocity."""
    held = np.nonzero(holds)[0]
    if not held.size:
        return _Knots(times, positions, velocities, lines, ())
    order = np.sort(np.concatenate([np.arange(len(times)), held]))
    ends = np.zeros(len(order), dtype=bool)
    ends[1:] = order[1:] == order[:-1]  # the second knot of a waypoint is its hold's end
    knot_times = times[order] + np.where(ends, holds[order], 0.0)
    indices = tuple(int(i) for i in order)
    return _Knots(
        knot_times,
        positions[order],
        velocities[order],
        tuple(lines[i] for i in indices),
        indices,
    )


def _joint_values(
    name: str, node: yaml.Node, names: list[str], where: str, allow_null: bool
) -> list[float]:
    def value(item: yaml.Node, what: str) -> float:
        if allow_null and ys.is_null(item):
            return math.nan
        return ys.number(name, item, what)

    if isinstance(node, yaml.SequenceNode):
        if len(node.value) != len(names):
            raise ConfigError(
                name,
                ys.line_of(node),
                f"{where} has {len(node.value)} values for {len(names)} joints",
            )
        return [
            value(item, f"{where} for joint '{n}'")
            for item, n in zip(node.value, names, strict=True)
        ]
    if isinstance(node, yaml.MappingNode):
        entries = ys.mapping(name, node, where)
        ys.reject_unknown(name, entries, names, where)
        missing = [n for n in names if n not in entries]
        if missing and not allow_null:
            raise ConfigError(
                name, ys.line_of(node), f"{where} has no value for joint '{missing[0]}'"
            )
        return [
            value(entries[n][1], f"{where} for joint '{n}'") if n in entries else math.nan
            for n in names
        ]
    raise ConfigError(
        name,
        ys.line_of(node),
        f"{where} must be a list of {len(names)} numbers or a mapping of joint names",
    )


def _check_waypoints_in_range(plan: Plan) -> None:
    for j, joint in enumerate(plan.joints):
        q = plan.positions[:, j]
        for kind, bound, bad in (
            (
                "below its min",
                joint.limits.min,
                None if joint.limits.min is None else q < joint.limits.min,
            ),
            (
                "above its max",
                joint.limits.max,
                None if joint.limits.max is None else q > joint.limits.max,
            ),
        ):
            if bad is not None and bad.any():
                i = int(np.argmax(bad))
                value, limit = apart(q[i], bound)
                raise ConfigError(
                    plan.source, plan.lines[i],
                    f"{plan.knot_label(i)}: joint '{joint.name}' "
                    f"q={value} {plan.units} is {kind} {limit} {plan.units}",
                )  # fmt: skip


def _retimed(plan: Plan) -> Plan:
    pinned = np.abs(np.nan_to_num(plan.velocities, nan=0.0))
    for j, joint in enumerate(plan.joints):
        vmax = joint.limits.velocity
        if vmax is not None and np.any(pinned[:, j] > vmax):
            i = int(np.argmax(pinned[:, j] > vmax))
            value, limit = apart(plan.velocities[i, j], vmax)
            raise ConfigError(
                plan.source, plan.lines[i],
                f"waypoint {plan.waypoint_index(i)}: joint '{joint.name}' pinned v={value} "
                f"{plan.units}/s is above its velocity limit {limit}; time cannot fix it",
            )  # fmt: skip
    try:
        times = retime(plan.times, plan.spline, plan.limits)
    except RetimeError as exc:
        raise ConfigError(plan.source, None, str(exc)) from None
    return Plan(
        plan.source, plan.joints, times, plan.positions, plan.velocities, plan.rate_hz,
        plan.tension, plan.units, plan.endpoints, plan.lines, original_duration=plan.duration,
        joint_lines=plan.joint_lines, tangents=plan.tangents,
        waypoint_indices=plan.waypoint_indices, baudrate=plan.baudrate,
    )  # fmt: skip


def apart(value: float, bound: float, digits: int = 6) -> tuple[str, str]:
    """``value`` and ``bound`` with the fewest significant digits, at least ``digits``, that
    tell their magnitudes apart (``1.0000001`` against ``1``, not ``1`` against ``1``)."""
    for d in range(digits, 18):
        shown = f"{value:.{d}g}", f"{bound:.{d}g}"
        if f"{abs(value):.{d}g}" != f"{abs(bound):.{d}g}":
            return shown
    return f"{value!r}", f"{bound!r}"


def describe(plan: Plan, violations: list[Violation]) -> tuple[int, str]:
    """The line and the one-line message for the earliest violation, counting the others."""
    line, where, what, hint = describe_violation(plan, violations[0])
    more = (
        f" (and {len(violations) - 1} more; trajgen validate lists them all)"
        if len(violations) > 1
        else ""
    )
    return line, f"{where}: {what}{'; ' + hint if hint else ''}{more}"


def describe_violation(plan: Plan, v: Violation) -> tuple[int, str, str, str]:
    """One violation in words: ``(line, where, what, hint)``.

    ``where`` is ``"waypoint 3 (t=1.5)"`` when the worst value is at a waypoint, else
    ``"between waypoints 2 and 3 (t=1.43)"``; ``line`` is that of the waypoint it names, else of
    the segment's first one; ``hint`` is ``"--retime stretches time to fit"`` for velocity and
    acceleration, else empty.
    """
    joint = plan.joints[v.joint]
    unit = {"min": "", "max": "", "velocity": "/s", "acceleration": "/s^2"}[v.kind]
    u = f"{plan.units}{unit}"
    at_waypoint = np.isclose(plan.times, v.time, rtol=0, atol=1e-9)
    if at_waypoint.any():
        i = int(np.argmax(at_waypoint))
        where, line = plan.knot_label(i), plan.lines[i]
    else:
        where = f"{plan.segment_label(v.segment)} (t={v.time:.4g})"
        line = plan.lines[v.segment]
    value, limit = apart(v.value, v.limit)
    if v.kind in ("min", "max"):
        side = "below its min" if v.kind == "min" else "above its max"
        what = f"joint '{joint.name}' reaches q={value} {u}, {side} {limit} {u}"
    else:
        symbol = "velocity" if v.kind == "velocity" else "acceleration"
        what = f"joint '{joint.name}' {symbol} {value} {u} exceeds its limit {limit} {u}"
    hint = "--retime stretches time to fit" if v.kind in ("velocity", "acceleration") else ""
    return line, where, what, hint
