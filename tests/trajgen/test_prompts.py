"""The terminal prompts on a real pty: answers after the prompt count, typed-ahead ones do not."""

import os
import re
import threading

import pytest

from trajgen.prompts import InputClosed, Terminal, is_terminal


class Pty:
    """A pty whose slave is the Terminal's stdin and stdout; ``answer`` types once a text has
    appeared on the screen (a thread reads everything the terminal shows)."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        self.stdin = open(self.slave, closefd=False)
        self.stdout = open(self.slave, "w", closefd=False)
        self.screen = b""
        self.closed = False
        self.changed = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            with self.changed:
                self.screen += data
                self.changed.notify_all()
            if not data:
                return

    def answer(self, after: bytes, keys: bytes) -> None:
        def run():
            with self.changed:
                self.changed.wait_for(lambda: self.closed or after in self.screen, timeout=60)
                if not self.closed:
                    os.write(self.master, keys)

        threading.Thread(target=run, daemon=True).start()

    def close(self):
        """Stop the threads before the fds go: a thread still reading (or typing) on a closed
        fd number would read from (or type into) the next test's pty, which reuses it."""
        with self.changed:
            self.closed = True
            self.changed.notify_all()
        self.stdin.close()
        self.stdout.close()
        os.close(self.slave)  # the reader's next read of the master fails: no slave is open
        self.reader.join(10)
        os.close(self.master)


@pytest.fixture
def pty():
    p = Pty()
    yield p
    p.close()


def test_an_answer_typed_before_the_prompt_is_discarded(pty):
    os.write(pty.master, b"y\n")  # typed ahead: not an answer to what follows
    terminal = Terminal(pty.stdin, pty.stdout)
    pty.answer(b"Write it? [y/N] ", b"no\n")
    assert terminal.confirm("Write it?") is False
    pty.answer(b"Again? [y/N] ", b"YES\n")
    assert terminal.confirm("Again?") is True


def test_waiting_for_enter_polls_and_draws_a_live_line(pty):
    terminal = Terminal(pty.stdin, pty.stdout)
    calls = []

    def poll():
        calls.append(len(calls))
        return f"poll {len(calls)}"

    pty.answer(b"poll 3", b"\n")
    terminal.wait_for_enter("Press Enter", poll, rate_hz=200)
    assert len(calls) >= 3
    screen = pty.screen
    assert b"Press Enter\r\n\rpoll " in screen
    # Each draw rewrites the line in place; a loaded machine may skip some, never reorder them.
    drawn = [int(n) for n in re.findall(rb"\rpoll (\d+)\x1b\[K", screen)]
    assert drawn and drawn == sorted(set(drawn)) and drawn[-1] >= 3


def test_end_of_input_raises(pty):
    terminal = Terminal(pty.stdin, pty.stdout)
    pty.answer(b"Enter ", b"\x04")  # Ctrl-D on an empty line
    with pytest.raises(InputClosed):
        terminal.ask("Enter")


def test_is_terminal(pty, tmp_path):
    assert is_terminal(pty.stdin)
    with open(tmp_path / "file", "w") as file:
        assert not is_terminal(file)
    assert not is_terminal(None)
