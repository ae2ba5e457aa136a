"""The simulated bus: instruction bytes in, status bytes out, for a set of simulated servos.

Routing follows the ROBOTIS e-manual (Protocol 1.0 / 2.0 Instruction Details): broadcast
instructions get no status packet, except broadcast ping (one status per servo, in ID order)
and the sync/bulk reads, whose status packets come back in the order of the IDs in the
instruction. Status Return Level 0 answers ping only, 1 also reads, 2 everything.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from drivers.sim import packets as pk
from drivers.sim.faults import Fault, Intermittent, parse_fault
from drivers.sim.servo import Refusal, SimServo

_READS = (pk.READ, pk.SYNC_READ, pk.FAST_SYNC_READ, pk.BULK_READ)


class SimBus:
    """Simulated servos sharing one serial line.

    Parameters
    ----------
    servos : iterable of SimServo
        The servos; all must speak the same protocol.
    clock : callable, optional
        Time source in seconds, ``time.monotonic`` by default. Settable later through the
        ``clock`` attribute (e.g. to a simulated clock): the servos then continue from the new
        clock's present time.

    Attributes
    ----------
    protocol : int
        1 or 2.
    disconnected : bool
        True once a ``disconnect`` fault has struck; the port layer then raises.
    packets_received : int
        Instruction packets seen so far (what ``@N`` fault triggers count).
    """

    def __init__(self, servos: Iterable[SimServo], clock: Callable[[], float] = time.monotonic):
        self._servos = list(servos)
        protocols = {servo.protocol for servo in self._servos}
        if len(protocols) > 1:
            raise ValueError("simulated bus: servos speak different protocols on one bus")
        self.protocol = protocols.pop() if protocols else 2
        self._parser = pk.Protocol2Parser() if self.protocol == 2 else pk.Protocol1Parser()
        self.disconnected = False
        self.packets_received = 0
        self._pending: list[Fault] = []
        self._silent: set[int | None] = set()
        self._corrupt: set[int | None] = set()
        self._drop: dict[int | None, int] = {}
        self._intermittent = Intermittent()
        # Answering servos in ID order, and by ID; rebuilt after an ID change or a silence.
        self._roster: tuple[list[SimServo], dict[int, list[SimServo]]] | None = None
        for servo in self._servos:
            servo.watch_id(self._forget_roster)
        self._clock = clock
        self.clock = clock

    @property
    def clock(self) -> Callable[[], float]:
        """Time source (callable returning seconds)."""
        return self._clock

    @clock.setter
    def clock(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        now = clock()
        for servo in self._servos:
            servo.last_update = servo.last_packet = now

    @property
    def servos(self) -> list[SimServo]:
        """The servos, in the order given."""
        return list(self._servos)

    def servo(self, servo_id: int) -> SimServo:
        """The servo that presently has ``servo_id``.

        Raises
        ------
        KeyError
            If no servo has that ID.
        """
        for servo in self._servos:
            if servo.servo_id == servo_id:
                return servo
        raise KeyError(f"simulated bus has no servo with id {servo_id}")

    # ---- faults ------------------------------------------------------------------------------

    def inject(self, fault: Fault | str) -> None:
        """Add a fault (a ``Fault`` or its text form, see ``drivers.sim.faults``)."""
        if isinstance(fault, str):
            fault = parse_fault(fault)
        if fault.servo_id is not None:
            self.servo(fault.servo_id)  # KeyError now rather than a silent no-op later
        self._pending.append(fault)
        self._strike_due()

    def clear_faults(self) -> None:
        """Remove every fault that has not changed servo state (hardware errors stay until a
        reboot; a disconnected port stays disconnected)."""
        self._pending.clear()
        self._silent.clear()
        self._roster = None
        self._corrupt.clear()
        self._drop.clear()
        self._intermittent.clear()

    def _strike_due(self) -> None:
        if not self._pending:
            return
        due = [fault for fault in self._pending if fault.after <= self.packets_received]
        for fault in due:
            self._pending.remove(fault)
            if fault.kind == "disconnect":
                self.disconnected = True
            elif fault.kind == "hwerror":
                self.servo(fault.servo_id).raise_hardware_error(str(fault.value))
            elif fault.every:
                self._intermittent.add(fault)
            else:
                self._apply(fault)

    def _apply(self, fault: Fault) -> None:
        if fault.kind == "silence":
            self._silent.add(fault.servo_id)
            self._roster = None
        elif fault.kind == "crc":
            self._corrupt.add(fault.servo_id)
        elif fault.kind == "drop":
            self._drop[fault.servo_id] = int(fault.value or 1)

    def _handle_struck(self, ins: pk.Instruction, struck: list[Fault], now: float) -> bytes:
        """Handle one packet with the intermittent faults that strike it, for it alone."""
        saved = self._silent, self._corrupt, self._drop
        self._silent, self._corrupt, self._drop = set(saved[0]), set(saved[1]), dict(saved[2])
        for fault in struck:
            self._apply(fault)
        self._roster = None
        try:
            return self._handle(ins, now)
        finally:
            self._silent, self._corrupt, self._drop = saved
            self._roster = None

    def _forget_roster(self, _new_id: int) -> None:
        self._roster = None

    def _answering(self) -> tuple[list[SimServo], dict[int, list[SimServo]]]:
        """Servos that are not silenced, in ID order (the order of a broadcast ping), and the
        same grouped by ID: two servos can share an ID (both answer a ping; for anything else
        the first one given to the bus acts)."""
        if self._roster is None:
            silent = self._silent
            ordered = [
                s
                for s in sorted(self._servos, key=lambda s: s.servo_id)
                if None not in silent and s.servo_id not in silent
            ]
            by_id: dict[int, list[SimServo]] = {}
            for servo in ordered:
                by_id.setdefault(servo.servo_id, []).append(servo)
            self._roster = ordered, by_id
        return self._roster

    def _damage(self, servo_ids: list[int], reply: bytes) -> bytes:
        if not self._corrupt and not self._drop:
            return reply
        if any(key is None or key in servo_ids for key in self._corrupt):
            reply = reply[:-1] + bytes([reply[-1] ^ 0xA5])
        drops = [n for key, n in self._drop.items() if key is None or key in servo_ids]
        if drops:
            middle = len(reply) // 2
            reply = reply[:middle] + reply[middle + max(drops) :]
        return reply

    # ---- bytes in, bytes out -----------------------------------------------------------------

    def feed(self, data: bytes) -> bytes:
        """Take bytes written by the controller; return the status bytes the servos send."""
        if self.disconnected:
            return b""
        replies = bytearray()
        for instruction in self._parser.feed(data):
            self._strike_due()  # a fault "@N" strikes the packet after the N-th
            if self.disconnected:
                break
            self.packets_received += 1
            broadcast = instruction.servo_id == pk.BROADCAST_ID
            struck = self._intermittent.strike(instruction.servo_id, broadcast)
            if struck:
                replies += self._handle_struck(instruction, struck, self.clock())
            else:
                replies += self._handle(instruction, self.clock())
        return bytes(replies)

    def _handle(self, ins: pk.Instruction, now: float) -> bytes:
        broadcast = ins.servo_id == pk.BROADCAST_ID
        answering, by_id = self._answering()
        targets = answering if broadcast else by_id.get(ins.servo_id, [])
        for servo in targets:
            servo.note_packet(now)
        if not targets:
            return b""
        if not ins.intact:
            return b"" if broadcast else self._status(targets[0], ins.instruction, Refusal.CRC)
        if ins.instruction == pk.PING:
            return b"".join(self._status(s, pk.PING, None, self._ping(s)) for s in targets)
        if broadcast:
            return self._broadcast(ins, now)
        return self._unicast(targets[0], ins, now)

    def _ping(self, servo: SimServo) -> bytes:
        return servo.ping_params() if self.protocol == 2 else b""

    def _status(
        self,
        servo: SimServo,
        instruction: int,
        refusal: Refusal | None,
        params: bytes = b"",
        before: tuple[int, int] | None = None,
    ) -> bytes:
        """Frame a status packet unless Status Return Level withholds it.

        ``before`` is (ID, Status Return Level) when the instruction arrived: a write that
        changes either is answered under the settings it was sent to.
        """
        reply_id, level = before or (servo.servo_id, servo.status_return_level)
        if instruction != pk.PING and (level == 0 or (level == 1 and instruction not in _READS)):
            return b""
        error = servo.error_byte(refusal)
        if self.protocol == 2:
            reply = pk.status_packet2(reply_id, error, params)
        else:
            reply = pk.status_packet1(reply_id, error, params)
        return self._damage([reply_id], reply)

    def _field(self, params: bytes, offset: int) -> int:
        """Address/length field: two bytes in Protocol 2.0, one in 1.0."""
        if self.protocol == 2:
            return params[offset] | params[offset + 1] << 8
        return params[offset]

    def _unicast(self, servo: SimServo, ins: pk.Instruction, now: float) -> bytes:
        width = self.protocol  # bytes per address / length field
        params = ins.params
        code = ins.instruction
        if code == pk.READ and len(params) == 2 * width:
            refusal, data = servo.read(self._field(params, 0), self._field(params, width), now)
            return self._status(servo, code, refusal, data)
        if code in (pk.WRITE, pk.REG_WRITE) and len(params) > width:
            address, data = self._field(params, 0), params[width:]
            if code == pk.REG_WRITE:
                servo.register(address, data)
                return self._status(servo, code, None)
            before = (servo.servo_id, servo.status_return_level)
            refusal = servo.write(address, data, now)
            return self._status(servo, code, refusal, before=before)
        if code == pk.ACTION and not params:
            return self._status(servo, code, servo.act(now))
        if code == pk.REBOOT and self.protocol == 2 and not params:
            reply = self._status(servo, code, None)
            servo.reboot(now)
            return reply
        known = code in (pk.READ, pk.WRITE, pk.REG_WRITE, pk.ACTION)
        return self._status(servo, code, Refusal.LENGTH if known else Refusal.INSTRUCTION)

    def _broadcast(self, ins: pk.Instruction, now: float) -> bytes:
        code, params = ins.instruction, ins.params
        try:
            if code == pk.SYNC_WRITE:
                self._sync_write(params, now)
            elif code == pk.BULK_WRITE and self.protocol == 2:
                self._bulk_write(params, now)
            elif code == pk.WRITE:
                address = self._field(params, 0)
                for servo in self._answering()[0]:
                    servo.write(address, params[self.protocol :], now)
            elif code in (pk.SYNC_READ, pk.FAST_SYNC_READ) and self.protocol == 2:
                return self._sync_read(params, now, fast=code == pk.FAST_SYNC_READ)
            elif code == pk.BULK_READ:
                return self._bulk_read(params, now)
            elif code == pk.ACTION:
                for servo in self._answering()[0]:
                    if servo.registered is not None:
                        servo.act(now)
            elif code == pk.REBOOT and self.protocol == 2:
                for servo in self._answering()[0]:
                    servo.reboot(now)
        except IndexError:
            pass  # a truncated broadcast is dropped, as a servo would
        return b""

    def _lookup(self, servo_id: int) -> SimServo | None:
        found = self._answering()[1].get(servo_id)
        return found[0] if found else None

    def _sync_write(self, params: bytes, now: float) -> None:
        width = self.protocol
        address, length = self._field(params, 0), self._field(params, width)
        if length < 1:
            return
        body = params[2 * width :]
        by_id = self._answering()[1]
        for start in range(0, len(body) - length, length + 1):
            if self._roster is None:  # the last write changed an ID
                by_id = self._answering()[1]
            found = by_id.get(body[start])
            if found:
                found[0].write(address, body[start + 1 : start + 1 + length], now)

    def _bulk_write(self, params: bytes, now: float) -> None:
        index = 0
        while index + 5 <= len(params):
            address, length = self._field(params, index + 1), self._field(params, index + 3)
            servo = self._lookup(params[index])
            if servo is not None:
                servo.write(address, params[index + 5 : index + 5 + length], now)
            index += 5 + length

    def _sync_read(self, params: bytes, now: float, fast: bool) -> bytes:
        address, length = self._field(params, 0), self._field(params, 2)
        replies = []
        fast_entries = []
        for servo_id in params[4:]:
            servo = self._lookup(servo_id)
            if servo is None:
                continue
            refusal, data = servo.read(address, length, now)
            if fast:
                if servo.status_return_level >= 1:
                    data = data or bytes(length)
                    fast_entries.append((servo_id, servo.error_byte(refusal), data))
            else:
                replies.append(self._status(servo, pk.SYNC_READ, refusal, data))
        if fast:
            if not fast_entries:
                return b""
            ids = [servo_id for servo_id, _, _ in fast_entries]
            return self._damage(ids, pk.fast_status_packet2(fast_entries))
        return b"".join(replies)

    def _bulk_read(self, params: bytes, now: float) -> bytes:
        # Protocol 2.0 entries: id, address(2), length(2). Protocol 1.0 (MX): a leading 0x00,
        # then length, id, address per servo (ROBOTIS e-manual, MX-28 Bulk Read).
        if self.protocol == 2:
            entries = [
                (params[i], self._field(params, i + 1), self._field(params, i + 3))
                for i in range(0, len(params) - 4, 5)
            ]
        else:
            entries = [
                (params[i + 1], params[i + 2], params[i]) for i in range(1, len(params) - 2, 3)
            ]
        replies = []
        for servo_id, address, length in entries:
            servo = self._lookup(servo_id)
            if servo is not None:
                refusal, data = servo.read(address, length, now)
                replies.append(self._status(servo, pk.BULK_READ, refusal, data))
        return b"".join(replies)
