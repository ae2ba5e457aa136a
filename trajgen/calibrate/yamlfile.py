"""Calibration into a waypoint file: the ``joints`` block edited, every other byte kept.

The block is edited with ruamel.yaml's round-trip loader, which keeps comments, key order,
quoting and flow or block style; only ``offset``, ``inverted`` and ``limits.min``/``max`` of each
joint change, and missing ones are added where the file format lists them (``name``, ``id``,
``limits``, ``offset``, ``inverted``; ``min``, ``max`` before ``velocity`` and
``acceleration``), a new ``limits`` in flow style. ruamel.yaml re-emits the whole document, so
only the lines of the ``joints`` block are taken from its output and spliced between the
original lines before and after it; the result must then read (with PyYAML, as trajgen reads
it) as the original data with exactly those values changed, or nothing is written.
"""

from __future__ import annotations

import io
import os
import signal
import threading
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import yaml
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap
from ruamel.yaml.error import CommentMark, YAMLError
from ruamel.yaml.tokens import CommentToken
from ruamel.yaml.util import load_yaml_guess_indent

from trajgen.calibrate.maths import JointCalibration
from trajgen.config import JOINT_KEYS, LIMIT_KEYS
from trajgen.files import OutputPathError, atomic_output, check_output

__all__ = ["EditError", "backup_path", "calibrated_text", "check_writable", "write_calibrated"]


class EditError(ValueError):
    """The file cannot be edited safely; the message says why."""


def backup_path(path: str) -> str:
    """Where the original of an edited file is kept: ``FILE.bak``."""
    return path + ".bak"


def calibrated_text(path: str, source: str, results: Sequence[JointCalibration]) -> str:
    """The text of the waypoint file ``source`` with each joint's calibration written in.

    Parameters
    ----------
    path : str
        The file's name, for messages.
    source : str
        Its text (``\\n`` line ends).
    results : sequence of JointCalibration
        One per joint, in the file's order.

    Raises
    ------
    EditError
        If ruamel.yaml cannot read the file, the joints do not match, or the edit would change
        anything else.
    """
    edited = _edit_with_ruamel(path, source, results)
    text = _splice_joints(path, source, edited)
    expected = yaml.safe_load(source)
    for joint, result in zip(expected["joints"], results, strict=True):
        joint["limits"] = {**(joint.get("limits") or {}), "min": result.min, "max": result.max}
        joint["offset"], joint["inverted"] = result.offset, result.inverted
    if yaml.safe_load(text) != expected:
        raise EditError(f"{path}: the edit would change more than the calibration")
    return text


def _yaml_for(source: str) -> YAML:
    _, indent, offset = load_yaml_guess_indent(source)
    rt = YAML()
    rt.preserve_quotes = True
    rt.width = 4096  # never fold a long flow line
    indent = indent or 2
    offset = offset or 0
    rt.indent(mapping=max(2, indent - offset), sequence=indent, offset=offset)
    return rt


def _edit_with_ruamel(path: str, source: str, results: Sequence[JointCalibration]) -> str:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ruamel's advice on YAML 1.1 floats such as 1e2
            rt = _yaml_for(source)
            data = rt.load(source)
    except YAMLError as exc:
        problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EditError(f"{path}: ruamel.yaml cannot edit it: {problem}") from None
    except (IndexError, ValueError) as exc:  # its int resolver takes e.g. 0b_ and then fails
        raise EditError(
            f"{path}: ruamel.yaml cannot edit it: it fails reading a plain value as a number "
            f"({exc}); put names that look like numbers in quotes"
        ) from None
    joints = data["joints"]
    if len(joints) != len(results):
        raise EditError(f"{path}: has {len(joints)} joints, calibrated {len(results)}")
    shared = {}
    for joint in joints:
        limits = joint.get("limits")
        if limits is not None:
            shared[id(limits)] = shared.get(id(limits), 0) + 1
    for index, (joint, result) in enumerate(zip(joints, results, strict=True)):
        name = joint.get("name")
        if name != result.name:
            if str(name) == result.name or isinstance(name, (int, float, bool)) or name is None:
                raise EditError(
                    f"{path}: joint {index}: its name {result.name!r} reads as {name!r} to "
                    "ruamel.yaml; put it in quotes"
                )
            raise EditError(f"{path}: joint {index} is {name!r}, not {result.name!r}")
        limits = joint.get("limits")
        if limits is None or shared[id(limits)] > 1:
            # An alias shared by several joints (or no limits): this joint gets its own.
            fresh = CommentedMap(limits or {})
            fresh.fa.set_flow_style()
            _put(joint, "limits", fresh, JOINT_KEYS)
            limits = fresh
        _put(limits, "min", result.min, LIMIT_KEYS)
        _put(limits, "max", result.max, LIMIT_KEYS)
        _put(joint, "offset", result.offset, JOINT_KEYS)
        _put(joint, "inverted", result.inverted, JOINT_KEYS)
    out = io.StringIO()
    rt.dump(data, out)
    return out.getvalue()


def _put(mapping: CommentedMap, key: str, value: object, order: Sequence[str]) -> None:
    """Set ``key``, or insert it after the keys that ``order`` puts before it."""
    if key in mapping:
        mapping[key] = value
        return
    before = order[: order.index(key)]
    position = max((i + 1 for i, k in enumerate(mapping) if k in before), default=0)
    moved = _take_trailing_lines(mapping) if position == len(mapping) else None
    mapping.insert(position, key, value)
    if moved:
        mapping.ca.items[key] = [None, None, CommentToken("\n" + moved, CommentMark(0)), None]


def _take_trailing_lines(mapping: CommentedMap) -> str | None:
    """Detach the comment and blank lines after a block mapping's last value, so that a key
    appended to it goes above them (they usually belong to what follows: the next joint's
    comment, a blank line); its end-of-line comment stays."""
    owner = mapping
    while owner and not owner.fa.flow_style():
        last = next(reversed(owner))
        value = owner[last]
        if isinstance(value, CommentedMap) and value and not value.fa.flow_style():
            owner = value
            continue
        item = owner.ca.items.get(last)
        token = item[2] if item and len(item) > 2 else None
        if token is None:
            return None
        text = token.value
        head, newline, rest = text.partition("\n")
        if not newline or not rest:
            return None
        if head.strip():
            token.value = head + newline
        else:
            item[2] = None
        return rest
    return None


def _joints_lines(text: str) -> tuple[int, int]:
    """The lines ``[first, end)`` of the ``joints`` key and its value."""
    root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    for key, value in root.value:
        if key.value == "joints":
            end = value.end_mark
            return key.start_mark.line, end.line + (1 if end.column else 0)
    raise EditError("no joints")  # the plan was read, so it has them


def _splice_joints(path: str, source: str, edited: str) -> str:
    old, new = source.splitlines(keepends=True), edited.splitlines(keepends=True)
    a, b = _joints_lines(source)
    c, d = _joints_lines(edited)
    tail = old[b:]
    block = new[c:d]
    if block and not block[-1].endswith("\n") and tail:
        block[-1] += "\n"
    return "".join(old[:a] + block + tail)


def check_writable(path: str, output: str | None) -> None:
    """Refuse now, before the user calibrates, what the final write would refuse.

    In place (``output`` None) the file and ``FILE.bak`` must be regular files (or new) in a
    writable directory; ``-o`` must be a new path or a regular file other than the input.

    Raises
    ------
    trajgen.files.OutputPathError
        With the path and the reason.
    """
    targets = [output] if output is not None else [path, backup_path(path)]
    for target in targets:
        check_output(target, [] if output is None else [path])
        directory = os.path.dirname(os.path.abspath(target))
        if not os.access(directory, os.W_OK | os.X_OK):
            raise OutputPathError(f"{target}: cannot write: its directory is not writable")


def write_calibrated(path: str, original: bytes, text: str, output: str | None) -> list[str]:
    """Write the calibrated ``text``: into ``path`` (its original kept as ``FILE.bak``), or
    into ``output``; each file appears whole or not at all.

    ``original`` is the file as read at the start: if the file has changed since, nothing is
    written. Line ends follow the original's (``\\r\\n`` if it used them); in place, the file
    keeps its permissions.

    Returns
    -------
    list of str
        The files written, the edited one first.

    Raises
    ------
    EditError
        If the file changed meanwhile.
    OSError
        If a file cannot be written.
    """
    if b"\r\n" in original:
        text = text.replace("\n", "\r\n")
    data = text.encode("utf-8")
    if output is not None:
        with atomic_output(output, "wb") as out:
            out.write(data)
        return [output]
    with open(path, "rb") as now:
        if now.read(len(original) + 1) != original:
            raise EditError(f"{path}: changed while it was being calibrated; nothing written")
    mode = os.stat(path).st_mode & 0o7777
    backup = backup_path(path)
    with _signals_held():
        with atomic_output(backup, "wb") as out:
            out.write(original)
        with atomic_output(path, "wb") as out:
            os.fchmod(out.fileno(), mode)
            out.write(data)
    return [path, backup]


@contextmanager
def _signals_held() -> Iterator[None]:
    """Ignore SIGINT and SIGTERM for the milliseconds both files take to write, so that an
    interrupt never leaves a backup without its edit, nor a message that says otherwise."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            if handler is not None:  # None: installed outside Python, cannot be restored
                signal.signal(signum, handler)
