"""Run ``trajgen`` with a pseudo-terminal as its stdin and stdout, and type at its prompts.

The command sees a real terminal (``isatty()`` is true, input is line-buffered by the tty), so
its questions are asked and answered as a user would: the test waits for a prompt's text to
appear, then acts (rewrites a file, types a line).
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from tests.conftest import ROOT


class Terminal:
    """A running command on a pty; ``expect`` its output, ``type`` its input."""

    def __init__(self, process: subprocess.Popen, master: int) -> None:
        self.process = process
        self.master = master
        self.output = ""
        self._seen = 0

    def _read(self, timeout: float) -> bool:
        readable, _, _ = select.select([self.master], [], [], timeout)
        if not readable:
            return True
        try:
            data = os.read(self.master, 4096)
        except OSError:  # EIO: the command closed the terminal (it ended)
            return False
        if not data:
            return False
        self.output += data.decode(errors="replace")
        return True

    def expect(self, text: str, timeout: float = 120.0) -> str:
        """Wait until ``text`` appears in the output after the last match; return the output
        up to it."""
        deadline = time.monotonic() + timeout
        while True:
            found = self.output.find(text, self._seen)
            if found >= 0:
                self._seen = found + len(text)
                return self.output[:found]
            if time.monotonic() > deadline or not self._read(0.1):
                raise AssertionError(f"no {text!r} in the output:\n{self.output}")

    def type(self, line: str = "") -> None:
        """Type ``line`` and Enter."""
        os.write(self.master, (line + "\n").encode())

    def finish(self, timeout: float = 120.0) -> int:
        """Read to the end; return the exit status."""
        deadline = time.monotonic() + timeout
        while self._read(0.1) and self.process.poll() is None:
            if time.monotonic() > deadline:
                self.process.kill()
                raise AssertionError(f"still running:\n{self.output}")
        while self._read(0.05):
            if self.process.poll() is not None and not select.select([self.master], [], [], 0)[0]:
                break
        return self.process.wait(timeout)


@contextmanager
def terminal(*args: str, env: dict | None = None) -> Iterator[Terminal]:
    """Start ``python -m trajgen ARGS`` on a new pty (stderr to a pipe, read at the end as
    ``process.stderr``)."""
    master, slave = os.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", "trajgen", *map(str, args)],
        cwd=ROOT,
        stdin=slave,
        stdout=slave,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
        start_new_session=True,
    )
    os.close(slave)
    try:
        yield Terminal(process, master)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(30)
        os.close(master)


@contextmanager
def sim_bus(*args: str) -> Iterator[str]:
    """A ``trajgen sim-bus`` pty bridge in another process; yields its device path."""
    server = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sim-bus", *map(str, args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/"), server.stderr.read()
        yield path
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.communicate()
