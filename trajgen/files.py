"""The files a user names: the waypoint file, read only if it is a regular file within a size
cap."""

from __future__ import annotations

import errno
import os
import stat

from trajgen.errors import ConfigError

__all__ = ["MAX_SOURCE_BYTES", "read_source"]

#: Largest waypoint file read, in bytes: 16 MiB, about 60 000 waypoints of 12 joints written at
#: full float precision (10 000 such waypoints take 2.6 MB). Composing YAML takes 45 to 200
#: bytes of memory per byte of file, so the cap also bounds memory.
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
