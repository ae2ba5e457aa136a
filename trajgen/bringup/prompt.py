"""Questions to the user on stdin: confirmations and "do this, then press Enter".

A command that asks refuses to start without a terminal on stdin unless ``--yes`` answers for
the user, so that a script never hangs on a question or has an answer guessed for it.
"""

from __future__ import annotations

import sys
from typing import TextIO

from trajgen.errors import UsageError

__all__ = ["EndOfInput", "Prompter"]


class EndOfInput(Exception):
    """stdin ended (Ctrl-D) where an answer was awaited."""


class Prompter:
    """Asks on ``stdout`` and reads answers from ``stdin``.

    Parameters
    ----------
    yes : bool
        ``--yes``: every confirmation is answered yes (and shown so); "press Enter" still reads
        a line when there is one, and goes on at the end of input.
    stdin, stdout : text streams, optional
        Default ``sys.stdin`` and ``sys.stdout``.
    """

    def __init__(self, yes: bool, stdin: TextIO | None = None, stdout: TextIO | None = None):
        self.yes = yes
        self.stdin = stdin if stdin is not None else sys.stdin
        self.stdout = stdout if stdout is not None else sys.stdout

    def require_answers(self, command: str) -> None:
        """Refuse, before anything is sent, to run ``command``'s questions with nobody to
        answer them (no terminal on stdin, no ``--yes``).

        Raises
        ------
        UsageError
            One line saying what to do.
        """
        interactive = self.stdin is not None and hasattr(self.stdin, "isatty")
        if not self.yes and not (interactive and self.stdin.isatty()):
            raise UsageError(
                f"{command} asks before it changes a servo, and stdin is no terminal; run it "
                "in a terminal, or give --yes to answer yes"
            )

    def _line(self) -> str | None:
        self.stdout.flush()
        line = self.stdin.readline() if self.stdin is not None else ""
        return line if line else None

    def confirm(self, question: str) -> bool:
        """Ask ``question [Y/n]``; Enter or y means yes, n no, asked again otherwise.

        Raises
        ------
        EndOfInput
            If stdin ends first.
        """
        while True:
            self.stdout.write(f"{question} [Y/n] ")
            if self.yes:
                self.stdout.write("yes (--yes)\n")
                return True
            line = self._line()
            if line is None:
                self.stdout.write("\n")
                raise EndOfInput(question)
            answer = line.strip().lower()
            if answer in ("", "y", "yes"):
                return True
            if answer in ("n", "no"):
                return False

    def wait(self, instruction: str) -> bool:
        """Show ``instruction`` ("connect only ... and press Enter") and wait for Enter;
        return whether a line was read (False: the end of input, with ``--yes``).

        Raises
        ------
        EndOfInput
            If stdin ends first, without ``--yes``.
        """
        self.stdout.write(f"{instruction} ")
        line = self._line()
        if line is None:
            self.stdout.write("\n")
            if not self.yes:
                raise EndOfInput(instruction)
        return line is not None
