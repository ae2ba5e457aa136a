"""Plots of a streamed run: the ``--log`` CSV of ``trajgen stream`` drawn joint by joint.

For each joint, the commanded and the measured position over time with the tracking error
below it, the phases (approach, trajectory, stop, hold) shaded and, given the waypoint file,
the joint's limits; peak and RMS tracking error, late and missed ticks in the titles.
"""

from __future__ import annotations

import io
import itertools
import os
import re
import stat
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from trajgen.config import Joint, LimitError, load_plan
from trajgen.files import check_output
from trajgen.plot import (
    JOINTS_PER_FIGURE,
    drawable,
    figure_paths,
    grid_with_legend,
    image_format,
    joint_label,
    write_pages,
)

__all__ = [
    "MAX_LOG_BYTES",
    "LogError",
    "JointSeries",
    "RunLog",
    "RunSummary",
    "phase_spans",
    "plot_run",
    "read_log",
    "run_figure",
    "run_series",
    "summarise",
]

#: Largest log read: 256 MiB, about a quarter of an hour of 6 joints at 1 kHz with a feedback
#: read on every tick, and about 120 MB of arrays once read.
MAX_LOG_BYTES = 256 * 1024 * 1024
#: Points drawn per curve; a longer run is drawn as the envelope (each bucket's lowest and
#: highest value), so that no peak is lost. The summary figures use every tick.
MAX_DRAWN = 20_000
#: Rows parsed at once (numpy parses each chunk; memory stays near the arrays' own size).
_CHUNK = 65_536
PHASE_COLOURS = {
    "approach": "tab:blue",
    "trajectory": "tab:green",
    "stop": "tab:red",
    "hold": "tab:gray",
}


class LogError(ValueError):
    """A file that is not a log ``trajgen stream --log`` writes, with the place and the rule."""


@dataclass(frozen=True, eq=False)
class RunLog:
    """A streamed run as logged, in the waypoint file's units.

    Attributes
    ----------
    path : str
    joints : tuple of str
    phase : ndarray of str, shape (T,)
    t_plan, t_sent : ndarray, shape (T,)
        Each tick's deadline and the time its goal was sent, in seconds since streaming began.
    commanded : ndarray, shape (T, J)
    measured : ndarray, shape (T, J), or None
        NaN on ticks without a feedback read; None when the log has no measured columns.
    cut_short : bool
        Whether the last line was cut (it had no line end) and was left out.
    """

    path: str
    joints: tuple[str, ...]
    phase: NDArray[np.str_]
    t_plan: NDArray[np.float64]
    t_sent: NDArray[np.float64]
    commanded: NDArray[np.float64]
    measured: NDArray[np.float64] | None
    cut_short: bool = False

    @property
    def has_feedback(self) -> bool:
        """Whether any tick holds a measured position."""
        return self.measured is not None and bool(np.isfinite(self.measured).any())


def _columns(path: str, header: str) -> tuple[tuple[str, ...], bool]:
    """The joints of a log's header, and whether it has measured columns."""
    cells = header.split(",")
    expected = "phase,t_plan,t_sent,<joint>...,<joint>.measured..."
    if cells[:3] != ["phase", "t_plan", "t_sent"] or len(cells) < 4:
        raise LogError(f"{path}:1: not a trajgen stream log: the header must be {expected}")
    names = cells[3:]
    if not any(n.endswith(".measured") for n in names):
        return tuple(names), False
    half = len(names) // 2
    joints = names[:half]
    if len(names) % 2 or names[half:] != [f"{n}.measured" for n in joints]:
        raise LogError(
            f"{path}:1: the header's measured columns must follow the joints' in the same "
            f"order ({expected})"
        )
    return tuple(joints), True


_EMPTY_CELL = re.compile(r"(?<![^,\n])(?=[,\n]|\Z)")


def _parse_rows(path: str, first_line: int, lines: list[str], width: int):
    """Phases and the numbers of ``lines`` (NaN for an empty cell), or the first bad line."""
    phases, rest = [], []
    for line in lines:
        phase, _, numbers = line.partition(",")
        phases.append(phase)
        rest.append(numbers)
    text = _EMPTY_CELL.sub("nan", "\n".join(rest))
    try:
        values = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2, dtype=np.float64)
        if values.shape != (len(lines), width):
            raise ValueError
    except ValueError:
        for k, numbers in enumerate(rest):
            cells = numbers.split(",")
            try:
                [float(c) if c else 0.0 for c in cells]
            except ValueError:
                cells = None
            if cells is None or len(cells) != width:
                raise LogError(
                    f"{path}:{first_line + k}: a tick must have a phase and {width} numbers "
                    f"(empty for a measured position not read)"
                ) from None
        raise LogError(f"{path}:{first_line}: unreadable numbers") from None
    return phases, values


def _open_log(path: str):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):  # a FIFO would block the open until a writer comes
        raise LogError(f"{path}: not a regular file; give the CSV that stream --log wrote")
    if st.st_size > MAX_LOG_BYTES:
        raise LogError(
            f"{path}: is {st.st_size:,} bytes; logs are plotted up to "
            f"{MAX_LOG_BYTES // 2**20} MiB: plot a shorter run"
        )
    try:
        return open(path, encoding="utf-8", newline="")  # noqa: SIM115
    except OSError as exc:
        raise LogError(f"{path}: cannot read it: {exc.strerror or exc}") from None


def read_log(path: str) -> RunLog:
    """Read the CSV that ``trajgen stream --log`` writes.

    Raises
    ------
    LogError
        For a file that is missing, not regular, above :data:`MAX_LOG_BYTES`, or not such a
        log (its header, or a row, with its line).
    """
    with _open_log(path) as handle:
        try:
            header = handle.readline()
            if not header:
                raise LogError(f"{path}: is empty; give the CSV that stream --log wrote")
            joints, measured_columns = _columns(path, header.rstrip("\r\n"))
            width = 2 + len(joints) * (2 if measured_columns else 1)
            phases: list[str] = []
            blocks: list[NDArray[np.float64]] = []
            cut_short, line_number = False, 2
            while True:
                chunk = list(itertools.islice(handle, _CHUNK))
                if not chunk:
                    break
                if not chunk[-1].endswith("\n"):  # the run ended while writing it
                    chunk.pop()
                    cut_short = True
                lines = [line.rstrip("\r\n") for line in chunk]
                if lines:
                    names, values = _parse_rows(path, line_number, lines, width)
                    phases += names
                    blocks.append(values)
                line_number += len(chunk)
        except UnicodeDecodeError:
            raise LogError(f"{path}: is not UTF-8 text") from None
    if not blocks:
        raise LogError(f"{path}: holds no ticks")
    data = np.concatenate(blocks)
    j = len(joints)
    return RunLog(
        path, joints, np.array(phases), data[:, 0], data[:, 1], data[:, 2 : 2 + j],
        data[:, 2 + j :] if measured_columns else None, cut_short,
    )  # fmt: skip


@dataclass(frozen=True)
class RunSummary:
    """Figures of a run, from every tick of its log.

    Attributes
    ----------
    ticks : int
    duration : float
        Seconds from the first tick's deadline to the last one's.
    period : float
        The control period: the commonest spacing of the deadlines, in seconds (NaN for a
        single tick).
    late : int
        Ticks sent more than half a period after their deadline.
    missed : int
        Ticks that were never sent: the deadlines missing from gaps longer than a period.
    reads : ndarray of int, shape (J,)
        Ticks with a measured position, per joint.
    peak, rms : ndarray, shape (J,)
        Peak and RMS of ``|measured - commanded|`` over those ticks (NaN without reads).
    """

    ticks: int
    duration: float
    period: float
    late: int
    missed: int
    reads: NDArray[np.int64]
    peak: NDArray[np.float64]
    rms: NDArray[np.float64]


def summarise(log: RunLog) -> RunSummary:
    """Late and missed ticks, and the tracking error per joint."""
    gaps = np.diff(log.t_plan)
    period = float(np.median(gaps)) if gaps.size else float("nan")
    if gaps.size and period > 0:
        late = int(np.count_nonzero(log.t_sent - log.t_plan > 0.5 * period))
        missed = int(np.clip(np.rint(gaps / period) - 1, 0, None).sum())
    else:
        late = missed = 0
    j = len(log.joints)
    if log.measured is None:
        reads, peak, rms = np.zeros(j, dtype=np.int64), np.full(j, np.nan), np.full(j, np.nan)
    else:
        error = log.measured - log.commanded
        seen = np.isfinite(error)
        reads = seen.sum(axis=0)
        squared = np.where(seen, error, 0.0) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            peak = np.where(reads > 0, np.sqrt(np.max(squared, axis=0)), np.nan)
            rms = np.where(reads > 0, np.sqrt(squared.sum(axis=0) / reads), np.nan)
    return RunSummary(
        len(log.t_plan), float(log.t_plan[-1] - log.t_plan[0]), period, late, missed,
        reads, peak, rms,
    )  # fmt: skip


def phase_spans(log: RunLog) -> list[tuple[str, float, float]]:
    """Each run of consecutive ticks in one phase: ``(phase, start, end)`` in seconds, each
    span ending where the next begins (the last at the last tick)."""
    if not len(log.phase):
        return []
    starts = np.concatenate([[0], np.nonzero(log.phase[1:] != log.phase[:-1])[0] + 1])
    ends = [*log.t_plan[starts[1:]], log.t_plan[-1]]
    return [
        (str(log.phase[s]), float(log.t_plan[s]), float(e))
        for s, e in zip(starts, ends, strict=True)
    ]


def _envelope(t: NDArray, y: NDArray, points: int = MAX_DRAWN) -> tuple[NDArray, NDArray]:
    """At most about ``points`` samples of ``(t, y)`` that keep each bucket's extremes."""
    keep = np.isfinite(y)
    t, y = t[keep], y[keep]
    if len(t) <= points:
        return t, y
    buckets = points // 2
    size = -(-len(t) // buckets)
    padded = np.full(buckets * size, np.nan)
    padded[: len(y)] = y
    groups = padded.reshape(buckets, size)
    filled = ~np.isnan(groups).all(axis=1)
    low = np.nanargmin(np.where(np.isnan(groups), np.inf, groups), axis=1)
    high = np.nanargmax(np.where(np.isnan(groups), -np.inf, groups), axis=1)
    base = np.arange(buckets) * size
    index = np.sort(np.concatenate([(base + low)[filled], (base + high)[filled]]))
    index = np.unique(index[index < len(t)])
    return t[index], y[index]


@dataclass(frozen=True, eq=False)
class JointSeries:
    """What one joint's two axes show (drawn as an envelope past :data:`MAX_DRAWN` points).

    Attributes
    ----------
    name, label : str
        The joint, and its name with the servo id when the waypoint file gives it.
    commanded, measured, error : tuple of ndarray
        ``(t, values)``; ``measured`` and ``error`` only at the ticks with a read.
    limits : tuple of float
        Its ``min`` and ``max`` from the waypoint file.
    """

    name: str
    label: str
    commanded: tuple[NDArray[np.float64], NDArray[np.float64]]
    measured: tuple[NDArray[np.float64], NDArray[np.float64]]
    error: tuple[NDArray[np.float64], NDArray[np.float64]]
    limits: tuple[float, ...]


def run_series(log: RunLog, joints: dict[str, Joint] | None = None) -> list[JointSeries]:
    """Per joint of the log, the curves of its plot.

    Parameters
    ----------
    log : RunLog
    joints : dict of str to Joint, optional
        The waypoint file's joints by name: their limits are drawn and their ids named.
    """
    out = []
    for j, name in enumerate(log.joints):
        joint = (joints or {}).get(name)
        limits = () if joint is None else (joint.limits.min, joint.limits.max)
        commanded = log.commanded[:, j]
        if log.measured is None:
            measured = error = np.full_like(commanded, np.nan)
        else:
            measured = log.measured[:, j]
            error = measured - commanded
        out.append(
            JointSeries(
                name,
                joint_label(name, joint.id if joint else None),
                _envelope(log.t_plan, commanded),
                _envelope(log.t_plan, measured),
                _envelope(log.t_plan, error),
                tuple(b for b in limits if b is not None),
            )
        )
    return out


def summary_lines(log: RunLog, summary: RunSummary, units: str) -> list[str]:
    """What ``plot --log`` prints: the ticks, late and missed, and the tracking per joint."""
    rate = f" at {1 / summary.period:.4g} Hz" if summary.period > 0 else ""
    lines = [
        f"{log.path}: {summary.ticks} ticks over {summary.duration:.3f} s{rate}; "
        f"late ticks {summary.late}, missed ticks {summary.missed}"
    ]
    if log.cut_short:
        lines.append("  note: the last line was cut short (the run ended writing it); left out")
    if not log.has_feedback:
        lines.append("  note: no measured positions (streamed without --feedback): commanded only")
        return lines
    u = f" {units}" if units else ""
    for name, reads, peak, rms in zip(
        log.joints, summary.reads, summary.peak, summary.rms, strict=True
    ):
        shown = f"peak {peak:.3g}{u}, RMS {rms:.3g}{u}" if reads else "no reads"
        lines.append(f"  tracking error {name}: {shown} over {reads} reads")
    return lines


def _joints_of(path: str, log: RunLog) -> tuple[dict[str, Joint], str, list[str]]:
    """The waypoint file's joints by name, its units, and notes for log joints it lacks."""
    try:
        plan = load_plan(path)
    except LimitError as exc:  # its joints are what is needed, not its curve
        plan = exc.plan
    joints = {j.name: j for j in plan.joints}
    missing = [n for n in log.joints if n not in joints]
    if len(missing) == len(log.joints):
        raise LogError(
            f"{path}: has none of the log's joints ({', '.join(log.joints)}); give the "
            f"waypoint file that was streamed"
        )
    notes = [f"  note: joint '{n}' is not in {path}: no limits drawn for it" for n in missing]
    return joints, plan.units, notes


def plot_run(log_path: str, output: str, joints_path: str | None = None) -> list[str]:
    """Draw the run ``log_path`` to ``output`` (pages of :data:`JOINTS_PER_FIGURE` joints).

    Parameters
    ----------
    log_path : str
        The CSV of ``trajgen stream --log``.
    output : str
        The image; its extension names the format. Written atomically, all pages together.
    joints_path : str, optional
        The waypoint file that was streamed: its limits are drawn, its ids and units named.

    Returns
    -------
    list of str
        The lines to print: the summary, notes, and the pages written.

    Raises
    ------
    LogError
        For a log that cannot be read.
    ConfigError
        For a waypoint file that cannot be read.
    OutputPathError
        For an output that cannot be written.
    """
    fmt = image_format(output)
    log = read_log(log_path)
    joints, units, notes = (None, "", [])
    if joints_path is not None:
        joints, units, notes = _joints_of(joints_path, log)
    paths = figure_paths(output, len(log.joints))
    inputs = [log_path] + ([joints_path] if joints_path else [])
    for path in paths:
        check_output(path, inputs)
    summary = summarise(log)
    series = run_series(log, joints)
    per_page = JOINTS_PER_FIGURE

    def page(plt: ModuleType, k: int):
        shown = series[k * per_page : (k + 1) * per_page]
        title = _title(log, summary)
        if len(paths) > 1:
            first = k * per_page + 1
            title += f" (page {k + 1} of {len(paths)}: joints {first}-{first + len(shown) - 1})"
        return run_figure(plt, log, summary, shown, units, title)

    write_pages(paths, fmt, page)
    lines = summary_lines(log, summary, units) + notes
    if len(paths) > 1:
        lines.append(f"  wrote {paths[0]} .. {paths[-1]}")
    return lines


def _title(log: RunLog, summary: RunSummary) -> str:
    rate = f" at {1 / summary.period:.4g} Hz" if summary.period > 0 else ""
    title = (
        f"{log.path}: {summary.ticks} ticks, {summary.duration:.3f} s{rate}; "
        f"late ticks {summary.late}, missed ticks {summary.missed}"
    )
    if not log.has_feedback:
        title += "\nno measured positions (streamed without --feedback): commanded only"
    return title


def run_figure(
    plt: ModuleType,
    log: RunLog,
    summary: RunSummary,
    shown: list[JointSeries],
    units: str,
    title: str,
):
    """The figure of :func:`plot_run` for the joints ``shown``, not saved.

    Per joint, its position (commanded, measured, limits) over its tracking error, phases
    shaded; without feedback, the position alone.
    """
    spans = phase_spans(log)
    unit = f" {units}" if units else ""
    u = f" ({units})" if units else ""
    feedback = log.has_feedback
    per_joint = [2, 1] if feedback else [2]
    fig, strip, axes = grid_with_legend(
        plt, len(per_joint) * len(shown), 1, 1.1, per_joint * len(shown)
    )
    handles: dict = {}
    index = {name: j for j, name in enumerate(log.joints)}
    for row, s in enumerate(shown):
        j = index[s.name]
        joint_axes = [axes[len(per_joint) * row + k][0] for k in range(len(per_joint))]
        top = joint_axes[0]
        for ax in joint_axes:
            for phase, start, end in spans:
                handles[phase] = ax.axvspan(
                    start, end, color=PHASE_COLOURS.get(phase, "tab:purple"), alpha=0.09, lw=0
                )
        if feedback:
            (handles["commanded"],) = top.plot(*s.commanded, lw=3, color="tab:blue", alpha=0.45)
            (handles["measured"],) = top.plot(*s.measured, lw=1.0, color="black")
            bottom = joint_axes[1]
            (handles["tracking error"],) = bottom.plot(*s.error, lw=1.0, color="tab:purple")
            bottom.axhline(0.0, color="black", lw=0.6)
            bottom.set_ylabel(f"error{u}")
            shown_error = (
                f"tracking error peak {summary.peak[j]:.3g}{unit}, RMS {summary.rms[j]:.3g}"
                f"{unit} over {summary.reads[j]} reads"
                if summary.reads[j]
                else "no reads"
            )
        else:
            (handles["commanded"],) = top.plot(*s.commanded, lw=1.2, color="tab:blue")
            shown_error = "commanded only"
        for bound in drawable(s.limits, s.commanded[1]):
            handles["limits"] = top.axhline(bound, color="tab:red", ls="--", lw=0.9)
        top.set_title(f"{s.label}: {shown_error}", loc="left", fontsize=10)
        top.set_ylabel(f"position{u}")
    axes[-1][0].set_xlabel("t since streaming began (s)")
    order = ["commanded", "measured", "tracking error", "limits"]
    ordered = {k: handles[k] for k in order if k in handles}
    ordered.update({k: v for k, v in handles.items() if k not in ordered})
    strip.legend(list(ordered.values()), list(ordered), loc="center", ncol=len(ordered),
                 frameon=False)  # fmt: skip
    fig.suptitle(title)
    return fig
