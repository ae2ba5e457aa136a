"""The errors a user's input raises: one line naming the file, the place and the rule."""

from __future__ import annotations


class ConfigError(ValueError):
    """A problem in a waypoint file.

    Parameters
    ----------
    path : str
        The file as the user named it.
    line : int or None
        1-based line of the offending node, when known.
    message : str
        What is wrong, e.g. ``"waypoint 3 (t=1.5): joint 'elbow' q=95 deg is above its max 90"``.
    """

    def __init__(self, path: str, line: int | None, message: str) -> None:
        self.path, self.line, self.message = path, line, message
        where = f"{path}:{line}" if line is not None else path
        super().__init__(f"{where}: {message}" if where else message)


class UsageError(Exception):
    """A user mistake outside the waypoint file (a bad option, a path that cannot be written,
    a bus that does not fit the command): one line, exit 2, nothing sent to a servo."""
