"""The files a user names: the waypoint file, read within a size cap, and the outputs, which
replace only a regular file (never a device, a FIFO, a symbolic link or the input) and appear
whole or not at all.
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from typing import IO

from trajgen.errors import ConfigError

__all__ = ["MAX_SOURCE_BYTES", "OutputPathError", "atomic_output", "check_output", "read_source"]

#: Largest waypoint file read, in bytes: 16 MiB, about 60 000 waypoints of 12 joints written at
#: full float precision (10 000 such waypoints take 2.6 MB). Composing YAML takes 45 (such a
#: file) to 200 (a file of one-digit numbers) bytes of memory per byte, so the cap also bounds
#: memory, to about 3 GB at worst.
MAX_SOURCE_BYTES = 16 * 1024 * 1024

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((name for is_kind, name in _KINDS if is_kind(mode)), "not a regular file")


def _check_source(path: str, st: os.stat_result) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(path, None, f"is {_kind(st.st_mode)}, not a waypoint file")
    if st.st_size > MAX_SOURCE_BYTES:
        raise _too_large(path, st.st_size)


def _too_large(path: str, size: int) -> ConfigError:
    return ConfigError(
        path,
        None,
        f"is {size:,} bytes; waypoint files are limited to "
        f"{MAX_SOURCE_BYTES // 2**20} MiB ({MAX_SOURCE_BYTES:,} bytes)",
    )


def read_source(path: str) -> str:
    """The text of a waypoint file, if it is a regular file of at most :data:`MAX_SOURCE_BYTES`.

    The path is checked before it is opened, because opening a FIFO blocks until a writer comes
    and opening a serial device can reset what hangs on it; it is opened non-blocking and checked
    again in case it was swapped in between, and never more than the cap is read.

    Parameters
    ----------
    path : str
        The file as the user named it.

    Returns
    -------
    str
        The text, with ``\\r\\n`` and ``\\r`` line ends read as ``\\n``.

    Raises
    ------
    ConfigError
        If ``path`` is not a regular file, is larger than the cap or cannot be read for another
        reason than the three below.
    FileNotFoundError, IsADirectoryError, PermissionError
        As :func:`open` raises them.
    UnicodeDecodeError
        If the file is not UTF-8.
    """
    try:
        _check_source(path, os.stat(path))
        flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
        with open(os.open(path, flags), "rb") as handle:
            _check_source(path, os.fstat(handle.fileno()))
            data = handle.read(MAX_SOURCE_BYTES + 1)
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except OSError as exc:
        raise ConfigError(path, None, f"cannot read it: {exc.strerror or exc}") from None
    if len(data) > MAX_SOURCE_BYTES:  # it grew after the check
        raise _too_large(path, len(data))
    return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")


class OutputPathError(ValueError):
    """An output path that trajgen refuses to write, with the reason."""


def check_output(path: str, inputs: Iterable[str] = ()) -> None:
    """Refuse ``path`` as an output unless it is new or a regular file other than an input.

    An output replaces whatever is at its path (:func:`atomic_output` renames a finished file
    over it), so writing to a device, a FIFO or a symbolic link would replace that node by a
    file, and writing to the input would lose the waypoints.

    Parameters
    ----------
    path : str
        The output as the user named it.
    inputs : iterable of str
        Files the command reads; the output may not be one of them (through any hard or
        symbolic link). An input that does not exist is ignored.

    Raises
    ------
    OutputPathError
        With the path and the reason.
    """
    if not path:
        raise OutputPathError("an output path cannot be empty")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputPathError(f"{path}: cannot write: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputPathError(
            f"{path}: is {_kind(st.st_mode)}; outputs go to a new path or a regular file"
        )
    for source in inputs:
        try:
            same = os.path.samestat(st, os.stat(source))
        except OSError:
            continue
        if same:
            raise OutputPathError(f"{path}: is the input file; refusing to overwrite it")


@contextmanager
def atomic_output(path: str, mode: str = "w") -> Iterator[IO]:
    """Write to a temporary file beside ``path`` and move it over ``path`` only on success.

    ``path`` is checked with :func:`check_output` first. The temporary file is removed on any
    exception, ``KeyboardInterrupt`` and exceptions raised by signal handlers included.

    Parameters
    ----------
    path : str
        The output file.
    mode : {"w", "wb"}
        Text (UTF-8, ``\\n`` line ends) or binary.

    Yields
    ------
    file object
        The open temporary file.
    """
    check_output(path)
    directory = os.path.dirname(os.path.abspath(path))
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    tmp = None
    try:
        while True:
            # Named before it is created, so that an interrupt at any moment finds it in
            # ``tmp``; the mode leaves permissions to the umask, as open() would.
            tmp = os.path.join(directory, f".trajgen-{secrets.token_hex(8)}")
            try:
                fd = os.open(tmp, flags, 0o666)
                break
            except FileExistsError:
                tmp = None
        text = "b" not in mode
        with open(fd, mode, encoding="utf-8" if text else None, newline="" if text else None) as f:
            yield f
        os.replace(tmp, path)
        tmp = None
    finally:
        if tmp is not None:
            with suppress(OSError):  # never created, or cleanup fails: keep the first error
                os.unlink(tmp)
