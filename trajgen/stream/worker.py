"""The engine in a process of its own, behind the same requests as a thread.

The caller's process plans motions and sends them, with speed, pause and stop commands and live
targets, over a socket pair; the engine's process owns the bus and polls the socket at the top
of each tick (one non-blocking ``poll``). Answers come back over the socket. The loop's state
(speed, motion time, phase) is published on every tick in a shared-memory block, which the
caller reads without a round trip.

Why a process: CPython's GIL. A thread that sleeps to its deadline must take the GIL back on
waking, and a caller thread running pure Python holds it for the switch interval (5 ms by
default) at a time; measured at 1 kHz, a loop thread beside a busy caller thread was seconds
late at the default interval and still ~2 ms at p99 with ``sys.setswitchinterval(2e-5)``. A
process has its own GIL.

Run as ``python -m trajgen.stream.worker FD`` by :class:`ProcessHost`, never by hand.
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from multiprocessing import resource_tracker, shared_memory
from multiprocessing.connection import Connection
from pathlib import Path

from trajgen.stream.engine import Command
from trajgen.stream.errors import MotionFault
from trajgen.stream.host import ArmSpec, Requests

__all__ = ["ProcessHost", "main", "pack_error", "unpack_error"]

STATES = ("holding", "playing", "pausing", "paused", "stopping", "following", "starved", "closed")
#: Shared status: sequence number, state, speed, time, total (little-endian).
STATUS = struct.Struct("<qqddd")


def pack_error(exc: BaseException | None):
    """An exception as plain values that cross a pipe (its class, arguments and attributes)."""
    if exc is None:
        return None
    data = (type(exc), exc.args, dict(getattr(exc, "__dict__", {})))
    try:
        pickle.dumps(data)
    except Exception:
        return (RuntimeError, (f"{type(exc).__name__}: {exc}",), {})
    return data


def unpack_error(data) -> BaseException | None:
    """The exception :func:`pack_error` described, rebuilt without calling its constructor."""
    if data is None:
        return None
    cls, args, state = data
    exc = cls.__new__(cls)
    BaseException.__init__(exc, *args)
    exc.__dict__.update(state)
    return exc


class _Status:
    """The loop's state in shared memory, written by the engine, read by the caller."""

    def __init__(self, name: str | None = None) -> None:
        if name is None:
            self.shm = shared_memory.SharedMemory(create=True, size=STATUS.size)
            STATUS.pack_into(self.shm.buf, 0, 0, 0, 1.0, 0.0, 0.0)
        else:
            self.shm = shared_memory.SharedMemory(name=name)
            # Python < 3.13 registers an attached block too, and would unlink it at exit.
            resource_tracker.unregister(self.shm._name, "shared_memory")
        self.name = self.shm.name

    def write(self, status: dict) -> None:
        """Publish the engine's status dict (from the loop, every tick)."""
        seq = STATUS.unpack_from(self.shm.buf, 0)[0]
        state = STATES.index(status["state"]) if status["state"] in STATES else 0
        STATUS.pack_into(self.shm.buf, 0, seq + 1, state, status["speed"], status["time"],
                         status["total"])  # fmt: skip

    def read(self) -> dict:
        """The last published status."""
        _, state, speed, time, total = STATUS.unpack_from(self.shm.buf, 0)
        return {"state": STATES[state], "speed": speed, "time": time, "total": total}

    def close(self, unlink: bool) -> None:
        """Detach (the engine's side) or detach and remove (the caller's side)."""
        self.shm.close()
        if unlink:
            self.shm.unlink()


class ProcessHost:
    """Starts the engine's process, sets the arm up there, and relays requests to it.

    Raises
    ------
    trajgen.stream.SetupError, drivers.errors.PortOpenError, ValueError
        What the setup raised in the engine's process.
    """

    def __init__(self, spec: ArmSpec) -> None:
        ours, theirs = socket.socketpair()
        self.status_block = _Status()
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "trajgen.stream.worker", str(theirs.fileno())],
            pass_fds=[theirs.fileno()],
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=False,
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self._send_lock = threading.Lock()
        self.requests = Requests()
        self.failed: BaseException | None = None
        self.released = False
        try:
            self._conn.send(("open", spec, self.status_block.name))
            kind, *rest = self._conn.recv()
        except (EOFError, OSError):
            self._reap()
            raise MotionFault("the engine's process ended during the setup") from None
        if kind == "error":
            self._reap()
            raise unpack_error(rest[0])
        self.pre = rest[0]
        self._ended = threading.Event()
        self._reader = threading.Thread(target=self._read, name="trajgen-replies", daemon=True)
        self._reader.start()

    def _reap(self) -> None:
        self._conn.close()
        self._proc.wait()
        self.status_block.close(unlink=True)

    def _read(self) -> None:
        try:
            while True:
                kind, *rest = self._conn.recv()
                if kind == "reply":
                    request, value, error = rest
                    self.requests.answer(request, value, unpack_error(error))
                elif kind == "ended":
                    self.failed = unpack_error(rest[0])
                    self.released = rest[1]
                    break
        except (EOFError, OSError):
            self.failed = self.failed or MotionFault("the engine's process ended unexpectedly")
        finally:
            self.requests.fail_all(self.failed or RuntimeError("the arm is closed"))
            self._ended.set()

    @property
    def status(self) -> dict:
        """The loop's last published state, read from shared memory."""
        return self.status_block.read()

    def now(self) -> float:
        """The loop's clock: ``time.perf_counter``, the same monotonic clock in both processes."""
        return time.perf_counter()

    def _send(self, message) -> None:
        with self._send_lock:
            self._conn.send(message)

    def request(self, kind: str, payload=None):
        """Send a command that is answered; its number and future."""
        number, future = self.requests.new()
        if self._ended.is_set():
            self.requests.answer(number, None, self.failed or RuntimeError("the arm is closed"))
            return number, future
        try:
            self._send(Command(kind, number, payload))
        except OSError:
            self.requests.answer(number, None, self.failed or RuntimeError("the arm is closed"))
        return number, future

    def post(self, kind: str, request: int, payload=None) -> None:
        """Send a command for request ``request`` that needs no answer."""
        try:
            self._send(Command(kind, request, payload))
        except OSError:
            pass  # the process ended: the motion's answer says why

    def close(self, release: bool) -> None:
        """Close the socket and wait for the engine's process to end."""
        try:
            self._send(Command("close", 0, release))
        except OSError:
            pass
        self._ended.wait()
        self._conn.close()
        self._proc.wait()
        self.status_block.close(unlink=True)


def main(argv: list[str] | None = None) -> int:
    """The engine's process: set up, serve the socket's commands, end on ``close`` or EOF."""
    from trajgen.stream.clock import MonotonicClock
    from trajgen.stream.errors import StopRequest
    from trajgen.stream.host import open_bus, start_engine
    from trajgen.stream.loop import Mailbox

    argv = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the caller's to handle
    conn = Connection(int(argv[0]))
    _, spec, status_name = conn.recv()
    status = _Status(status_name)
    release = spec.options.release
    closing = {"release": release}

    def poll() -> list:
        """Commands waiting on the socket (a close if the caller went away)."""
        commands = []
        try:
            while conn.poll(0):
                command = conn.recv()
                if command.kind == "close":
                    closing["release"] = bool(command.payload)
                commands.append(command)
        except (EOFError, OSError):
            commands.append(Command("close"))  # the caller went away: stop, hold, end
        return commands

    try:
        bus = open_bus(spec)
    except BaseException as exc:
        conn.send(("error", pack_error(exc)))
        return 1
    failed = None
    try:
        try:
            engine = start_engine(spec, bus, MonotonicClock(), StopRequest(), None, Mailbox(poll))
        except BaseException as exc:
            conn.send(("error", pack_error(exc)))
            return 1

        def reply(request, value, error) -> None:
            """Answer a request over the socket."""
            try:
                conn.send(("reply", request, value, pack_error(error)))
            except OSError:
                pass

        engine.reply = reply
        engine.on_tick = status.write
        conn.send(("opened", engine.pre))
        try:
            engine.serve()
        except BaseException as exc:
            failed = exc
        finally:
            engine.finish(closing["release"])
        try:
            conn.send(("ended", pack_error(failed), engine.setup.report.released))
        except OSError:
            pass
    finally:
        bus.close()
        status.close(unlink=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
