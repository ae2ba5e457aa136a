"""A recorded motion read from CSV: the ``--log`` of ``trajgen stream`` or a raw recording.

The columns are ``phase,t_plan,t_sent,<joint>...,<joint>.measured...`` (see
:class:`trajgen.stream.log.TickLog`), in the waypoint file's units; ``t,<joint>...`` (the output
of ``trajgen sample``) is read too.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from trajgen.errors import ConfigError

__all__ = ["Recording", "read_recording"]

#: Most rows read: an hour at 250 Hz. Longer recordings are split before fitting.
MAX_ROWS = 900_000
#: Columns that are not joints, and the time columns, in the order they are looked for.
OTHER_COLUMNS = ("phase", "t_plan", "t_sent", "t")
TIME_COLUMNS = ("t_plan", "t")


@dataclass(frozen=True, eq=False)
class Recording:
    """Samples of a motion, one row per sample.

    Attributes
    ----------
    source : str
        The file as the user named it.
    times : ndarray, shape (K,)
        Seconds, strictly increasing, as recorded (the ``t_plan`` column, else ``t``).
    positions : ndarray, shape (K, J)
        In the order of the joint names asked for, in the file's units.
    kind : {"measured", "commanded"}
        Which columns the positions are: the measured ones when every row has them all.
    time_column : str
    """

    source: str
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    kind: Literal["measured", "commanded"]
    time_column: str


def read_recording(path: str | Path, joint_names: Sequence[str]) -> Recording:
    """Read a recorded motion for the joints ``joint_names``.

    The measured columns (``<joint>.measured``) are used when every row has a value for every
    joint, else the commanded ones (``<joint>``), which then must be complete.

    Raises
    ------
    ConfigError
        One line with the file and the line: a missing file, a missing or unknown column, a
        value that is not a finite number, times that do not increase, fewer than 2 rows.
    """
    name = str(path)
    try:
        rows, lines = _rows(name, path)
    except FileNotFoundError:
        raise ConfigError(name, None, "no such file") from None
    except IsADirectoryError:
        raise ConfigError(name, None, "is a directory, not a recording") from None
    except PermissionError:
        raise ConfigError(name, None, "permission denied") from None
    except UnicodeDecodeError:
        raise ConfigError(name, None, "is not UTF-8 text") from None
    except csv.Error as exc:
        raise ConfigError(name, None, f"is not CSV: {exc}") from None
    if not rows:
        raise ConfigError(name, None, "the file is empty")
    header = rows[0]
    columns = _columns(name, header, joint_names)
    body, lines = rows[1:], lines[1:]
    if len(body) < 2:
        raise ConfigError(name, 1, f"a recording needs at least 2 rows, got {len(body)}")
    for row, line in zip(body, lines, strict=True):
        if len(row) != len(header):
            raise ConfigError(
                name, line, f"the row has {len(row)} values for {len(header)} columns"
            )
    time_column = next(c for c in TIME_COLUMNS if c in columns)
    times = _column(name, body, lines, columns[time_column], time_column)
    if np.any(np.diff(times) <= 0):
        i = int(np.argmax(np.diff(times) <= 0)) + 1
        raise ConfigError(
            name,
            lines[i],
            f"{time_column} {float(times[i])!r} does not increase (the row before has "
            f"{float(times[i - 1])!r})",
        )
    measured = [columns.get(f"{n}.measured") for n in joint_names]
    if all(c is not None and all(_filled(r, c) for r in body) for c in measured):
        kind: Literal["measured", "commanded"] = "measured"
        chosen = [f"{n}.measured" for n in joint_names]
    else:
        kind = "commanded"
        chosen = list(joint_names)
        for n in joint_names:
            if n not in columns:
                raise ConfigError(
                    name, 1, f"no column '{n}', and '{n}.measured' is not on every row"
                )
    positions = np.column_stack([_column(name, body, lines, columns[c], c) for c in chosen])
    return Recording(name, times, positions, kind, time_column)


def _rows(name: str, path: str | Path) -> tuple[list[list[str]], list[int]]:
    """The CSV rows and the line each ends on, at most ``MAX_ROWS + 1`` of them; blank lines
    are skipped."""
    rows, lines = [], []
    with open(path, encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        for row in reader:
            if not row:
                continue
            if len(rows) > MAX_ROWS:
                raise ConfigError(
                    name, reader.line_num, f"more than {MAX_ROWS:,} rows; split the recording"
                )
            rows.append(row)
            lines.append(reader.line_num)
    return rows, lines


def _columns(name: str, header: list[str], joint_names: Sequence[str]) -> dict[str, int]:
    columns: dict[str, int] = {}
    known = set(joint_names)
    for i, column in enumerate(header):
        joint = column.removesuffix(".measured")
        if column not in OTHER_COLUMNS and joint not in known:
            raise ConfigError(
                name,
                1,
                f"column {column!r} is not a joint of the waypoint file "
                f"(joints: {', '.join(joint_names)})",
            )
        if column in columns:
            raise ConfigError(name, 1, f"column {column!r} is given twice")
        columns[column] = i
    if not any(c in columns for c in TIME_COLUMNS):
        raise ConfigError(name, 1, "no time column: the header needs t_plan (or t)")
    for n in joint_names:
        if n not in columns and f"{n}.measured" not in columns:
            raise ConfigError(name, 1, f"no column for joint '{n}' ('{n}' or '{n}.measured')")
    return columns


def _filled(row: list[str], index: int) -> bool:
    return index < len(row) and row[index].strip() != ""


def _column(
    name: str, body: list[list[str]], lines: list[int], index: int, column: str
) -> NDArray[np.float64]:
    values = np.empty(len(body))
    for k, row in enumerate(body):
        cell = row[index].strip()
        try:
            value = float(cell)
        except ValueError:
            shown = repr(cell[:40]) if cell else "nothing"
            raise ConfigError(name, lines[k], f"{column} must be a number, got {shown}") from None
        if not math.isfinite(value):
            raise ConfigError(name, lines[k], f"{column} must be finite, got {cell[:40]}")
        values[k] = value
    return values
