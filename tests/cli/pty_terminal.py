"""A command run on a pseudo-terminal, as a user runs it: its stdin and stdout are the pty's
slave (its controlling terminal, so Ctrl-C there is SIGINT), stderr a pipe; the test reads
what appears and types answers."""

from __future__ import annotations

import fcntl
import os
import re
import subprocess
import sys
import termios
import threading
import time

from tests.conftest import ROOT


def _take_terminal() -> None:
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class PtyCommand:
    """``python -m trajgen ARGS`` on a new pty; ``expect`` what it shows, ``type`` to it."""

    def __init__(self, *args: object, env: dict[str, str] | None = None) -> None:
        master, slave = os.openpty()
        self.master = master
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "trajgen", *map(str, args)],
            cwd=ROOT,
            stdin=slave,
            stdout=slave,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200", **(env or {})},
            start_new_session=True,
            preexec_fn=_take_terminal,
        )
        os.close(slave)
        self._shown = ""
        self._seen = 0  # expect() searches from here
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:  # EIO: the command exited and closed the slave
                data = b""
            with self._changed:
                if not data:
                    self._closed = True
                    self._changed.notify_all()
                    return
                self._shown += data.decode(errors="replace")
                self._changed.notify_all()

    _closed = False

    @property
    def shown(self) -> str:
        """Everything the command has written to the terminal so far."""
        with self._changed:
            return self._shown

    def expect(self, pattern: str, timeout: float = 120) -> re.Match:
        """Wait until ``pattern`` (a regex) appears after the previous match; return it."""
        end = time.monotonic() + timeout
        regex = re.compile(pattern)
        with self._changed:
            while True:
                match = regex.search(self._shown, self._seen)
                if match:
                    self._seen = match.end()
                    return match
                left = end - time.monotonic()
                if left <= 0 or self._closed:
                    raise AssertionError(
                        f"{pattern!r} did not appear; the terminal shows:\n"
                        f"{self._shown[self._seen :][-3000:]}"
                    )
                self._changed.wait(min(left, 0.5))

    def type(self, text: str) -> None:
        """Type ``text`` (``"\\n"`` is Enter, ``"\\x03"`` Ctrl-C)."""
        os.write(self.master, text.encode())

    def finish(self, timeout: float = 120) -> tuple[int, str]:
        """Wait for the command to end; return its exit code and stderr."""
        try:
            _, err = self.proc.communicate(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.communicate()
            self._reader.join(timeout=10)
            os.close(self.master)
        return self.proc.returncode, err
