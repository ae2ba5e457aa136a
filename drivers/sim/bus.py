"""The simulated bus: instruction bytes in, status bytes out, for a set of simulated servos.

Routing follows the ROBOTIS e-manual (Protocol 1.0 / 2.0 Instruction Details): broadcast
instructions get no status packet, except broadcast ping (one status per servo, in ID order)
and the sync/bulk reads, whose status packets come back in the order of the IDs in the
instruction. Status Return Level 0 answers ping only, 1 also reads, 2 everything.

Like servos on one cable, each servo hears only what it can decode: packets of the protocol it
speaks (a bus may mix Protocol 1.0 and 2.0 servos), at the rate it listens at (within 3% of the
port's ``baudrate``; a bus whose port rate is unknown, None, reaches every servo). Servos that
share an ID all carry out what is sent to it, and their replies collide (``drivers.sim.wire``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from drivers.sim import packets as pk
from drivers.sim.faults import Fault, Intermittent, parse_fault
from drivers.sim.hand import Hand
from drivers.sim.instructions import RESET_ALL, clear, factory_reset, has_clear
from drivers.sim.plugged import PluggedFile
from drivers.sim.servo import Refusal, SimServo
from drivers.sim.wire import collide

_READS = (pk.READ, pk.SYNC_READ, pk.FAST_SYNC_READ, pk.BULK_READ)
_RESET_OPTIONS = (0xFF, 0x01, 0x02)
_Roster = tuple[list[SimServo], dict[int, list[SimServo]]]


class SimBus:
    """Simulated servos sharing one serial line.

    Parameters
    ----------
    servos : iterable of SimServo
        The servos, in any mix of protocols, rates and IDs.
    clock : callable, optional
        Time source in seconds, ``time.monotonic`` by default. Settable later through the
        ``clock`` attribute (e.g. to a simulated clock): the servos then continue from the new
        clock's present time.

    Attributes
    ----------
    disconnected : bool
        True once a ``disconnect`` fault has struck; the port layer then raises.
    packets_received : int
        Instruction packets seen so far (what ``@N`` fault triggers count).
    plugged_file : PluggedFile or None
        A file naming the servos on the cable (``drivers.sim.plugged``), read before each
        packet; None: every servo stays as ``plug`` left it.
    """

    def __init__(self, servos: Iterable[SimServo], clock: Callable[[], float] = time.monotonic):
        self._servos = list(servos)
        self._parsers = {1: pk.Protocol1Parser(), 2: pk.Protocol2Parser()}
        self._listening: tuple[int, ...] = ()
        self._baudrate: float | None = None
        self.disconnected = False
        self.packets_received = 0
        self._pending: list[Fault] = []
        self._silent: set[int | None] = set()
        self._corrupt: set[int | None] = set()
        self._drop: dict[int | None, int] = {}
        self._intermittent = Intermittent()
        # Per protocol, the servos that hear the line in ID order, and by ID; rebuilt after an
        # ID, rate, protocol or silence changes.
        self._roster: dict[int, _Roster] | None = None
        self._unsettled = False
        self._unplugged: frozenset[int] = frozenset()  # 0-based places in the servo list
        self.plugged_file: PluggedFile | None = None
        for servo in self._servos:
            servo.watch(self._line_changed)
        self._listen()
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
            servo.continue_at(now)

    @property
    def baudrate(self) -> float | None:
        """The port's rate, bit/s (None: unknown, every servo hears); the port sets it."""
        return self._baudrate

    @baudrate.setter
    def baudrate(self, bps: float | None) -> None:
        if bps == self._baudrate:
            return
        self._baudrate = bps
        for servo in self._servos:
            servo.line.follow_port(bps)
        self._roster = None

    @property
    def protocols(self) -> frozenset[int]:
        """The protocols the servos speak now."""
        return frozenset(servo.protocol for servo in self._servos)

    @property
    def servos(self) -> list[SimServo]:
        """The servos, in the order given."""
        return list(self._servos)

    def servo(self, servo_id: int) -> SimServo:
        """The (first given) servo that presently has ``servo_id``.

        Raises
        ------
        KeyError
            If no servo has that ID.
        """
        for servo in self._servos:
            if servo.servo_id == servo_id:
                return servo
        raise KeyError(f"simulated bus has no servo with id {servo_id}")

    def set_hand(self, servo_id: int, hand: Hand | None) -> None:
        """Let ``hand(t) -> rad`` turn every servo with ``servo_id`` while its torque is off;
        ``t`` counts seconds from now on the bus clock (None: let go).

        Raises
        ------
        KeyError
            If no servo has that ID.
        """
        self.servo(servo_id)
        now = self.clock()
        for servo in self._servos:
            if servo.servo_id == servo_id:
                servo.update(now)
                servo.set_hand(hand, now)

    def plug(self, numbers: Iterable[int] | None) -> None:
        """Leave only the servos ``numbers`` on the cable (1 = the first given; None: all).

        An unplugged servo hears and answers nothing; plugging it in again powers it up, as a
        reboot does (torque off, RAM items reset, EEPROM kept).

        Raises
        ------
        ValueError
            A number that is not a servo's place.
        """
        count = len(self._servos)
        wanted = set(range(1, count + 1) if numbers is None else numbers)
        if not wanted <= set(range(1, count + 1)):
            raise ValueError(f"plugged: servo {max(wanted)} is not one of the {count} in ids")
        unplugged = frozenset(i for i in range(count) if i + 1 not in wanted)
        if unplugged == self._unplugged:
            return
        now = self.clock()
        for index in self._unplugged - unplugged:
            self._servos[index].reboot(now)
        self._unplugged = unplugged
        self._roster = None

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

    def _handle_struck(
        self, ins: pk.Instruction, struck: list[Fault], protocol: int, now: float
    ) -> bytes:
        """Handle one packet with the intermittent faults that strike it, for it alone."""
        saved = self._silent, self._corrupt, self._drop
        self._silent, self._corrupt, self._drop = set(saved[0]), set(saved[1]), dict(saved[2])
        for fault in struck:
            self._apply(fault)
        self._roster = None
        try:
            return self._handle(ins, protocol, now)
        finally:
            self._silent, self._corrupt, self._drop = saved
            self._roster = None

    # ---- who hears what ----------------------------------------------------------------------

    def _line_changed(self) -> None:
        self._roster = None
        self._unsettled = True

    def _listen(self) -> None:
        """Feed only the parsers some servo needs; a parser taken up again starts afresh."""
        listening = tuple(sorted(self.protocols))
        for protocol in set(listening) - set(self._listening):
            fresh = pk.Protocol1Parser() if protocol == 1 else pk.Protocol2Parser()
            self._parsers[protocol] = fresh
        self._listening = listening

    def _settle(self) -> None:
        """After a packet's replies: servos take up the rate and protocol they were given."""
        for servo in self._servos:
            servo.settle()
        self._unsettled = False
        self._roster = None
        self._listen()

    def _answering(self, protocol: int) -> _Roster:
        """Servos that hear the line in ``protocol`` and are not silenced, in ID order (the
        order of a broadcast ping), and the same grouped by ID."""
        rosters = self._roster
        if rosters is None:
            rosters = self._roster = {}
        roster = rosters.get(protocol)
        if roster is None:
            silent, bps = self._silent, self._baudrate
            plugged = [s for i, s in enumerate(self._servos) if i not in self._unplugged]
            ordered = [
                s
                for s in sorted(plugged, key=lambda s: s.servo_id)
                if None not in silent
                and s.servo_id not in silent
                and s.protocol == protocol
                and s.line.hears(bps)
            ]
            by_id: dict[int, list[SimServo]] = {}
            for servo in ordered:
                by_id.setdefault(servo.servo_id, []).append(servo)
            roster = rosters[protocol] = ordered, by_id
        return roster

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
        if self.plugged_file is not None:
            self.plug(self.plugged_file.numbers())
        replies = bytearray()
        for protocol in self._listening:
            for instruction in self._parsers[protocol].feed(data):
                self._strike_due()  # a fault "@N" strikes the packet after the N-th
                if self.disconnected:
                    return bytes(replies)
                self.packets_received += 1
                broadcast = instruction.servo_id == pk.BROADCAST_ID
                struck = self._intermittent.strike(instruction.servo_id, broadcast)
                now = self.clock()
                if struck:
                    replies += self._handle_struck(instruction, struck, protocol, now)
                else:
                    replies += self._handle(instruction, protocol, now)
                if self._unsettled:
                    self._settle()
        return bytes(replies)

    def _handle(self, ins: pk.Instruction, protocol: int, now: float) -> bytes:
        broadcast = ins.servo_id == pk.BROADCAST_ID
        answering, by_id = self._answering(protocol)
        targets = answering if broadcast else by_id.get(ins.servo_id, [])
        for servo in targets:
            servo.note_packet(now)
        if not targets:
            return b""
        code = ins.instruction
        if not ins.intact:
            if broadcast:
                return b""
            return collide([self._status(s, protocol, code, Refusal.CRC) for s in targets])
        if code == pk.PING:
            if not broadcast:
                return collide([self._ping(s, protocol) for s in targets])
            return b"".join(
                collide([self._ping(s, protocol) for s in group]) for group in by_id.values()
            )
        if broadcast:
            return self._broadcast(ins, protocol, now)
        return collide([self._unicast(s, ins, protocol, now) for s in targets])

    def _ping(self, servo: SimServo, protocol: int) -> bytes:
        params = servo.ping_params() if protocol == 2 else b""
        return self._status(servo, protocol, pk.PING, None, params)

    def _status(
        self,
        servo: SimServo,
        protocol: int,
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
        if protocol == 2:
            reply = pk.status_packet2(reply_id, error, params)
        else:
            reply = pk.status_packet1(reply_id, error, params)
        return self._damage([reply_id], reply)

    @staticmethod
    def _field(params: bytes, offset: int, width: int) -> int:
        """Address/length field: two bytes in Protocol 2.0, one in 1.0."""
        if width == 2:
            return params[offset] | params[offset + 1] << 8
        return params[offset]

    def _unicast(self, servo: SimServo, ins: pk.Instruction, protocol: int, now: float) -> bytes:
        width = protocol  # bytes per address / length field
        params = ins.params
        code = ins.instruction
        field = self._field
        if code == pk.READ and len(params) == 2 * width:
            address, length = field(params, 0, width), field(params, width, width)
            refusal, data = servo.read(address, length, now)
            return self._status(servo, protocol, code, refusal, data)
        if code in (pk.WRITE, pk.REG_WRITE) and len(params) > width:
            address, data = field(params, 0, width), params[width:]
            if code == pk.REG_WRITE:
                servo.register(address, data)
                return self._status(servo, protocol, code, None)
            before = (servo.servo_id, servo.status_return_level)
            refusal = servo.write(address, data, now)
            return self._status(servo, protocol, code, refusal, before=before)
        if code == pk.ACTION and not params:
            return self._status(servo, protocol, code, servo.act(now))
        if code == pk.REBOOT and protocol == 2 and not params:
            reply = self._status(servo, protocol, code, None)
            servo.reboot(now)
            return reply
        if code == pk.FACTORY_RESET and len(params) == (1 if protocol == 2 else 0):
            option = params[0] if params else None
            if option is not None and option not in _RESET_OPTIONS:
                return self._status(servo, protocol, code, Refusal.RANGE)
            reply = self._status(servo, protocol, code, None)  # sent before the reset
            factory_reset(servo, option, now)
            return reply
        if code == pk.CLEAR and protocol == 2 and has_clear(servo):
            return self._status(servo, protocol, code, clear(servo, params, now))
        known = code in (pk.READ, pk.WRITE, pk.REG_WRITE, pk.ACTION, pk.FACTORY_RESET)
        return self._status(servo, protocol, code, Refusal.LENGTH if known else Refusal.INSTRUCTION)

    def _broadcast(self, ins: pk.Instruction, protocol: int, now: float) -> bytes:
        code, params = ins.instruction, ins.params
        everyone = self._answering(protocol)[0]
        try:
            if code == pk.SYNC_WRITE:
                self._sync_write(params, protocol, now)
            elif code == pk.BULK_WRITE and protocol == 2:
                self._bulk_write(params, now)
            elif code == pk.WRITE:
                address = self._field(params, 0, protocol)
                for servo in everyone:
                    servo.write(address, params[protocol:], now)
            elif code in (pk.SYNC_READ, pk.FAST_SYNC_READ) and protocol == 2:
                return self._sync_read(params, now, fast=code == pk.FAST_SYNC_READ)
            elif code == pk.BULK_READ:
                return self._bulk_read(params, protocol, now)
            elif code == pk.ACTION:
                for servo in everyone:
                    if servo.registered is not None:
                        servo.act(now)
            elif code == pk.REBOOT and protocol == 2:
                for servo in everyone:
                    servo.reboot(now)
            elif code == pk.FACTORY_RESET:
                option = params[0] if protocol == 2 else None
                if option != RESET_ALL and option in (None, *_RESET_OPTIONS):
                    for servo in everyone:  # a broadcast "reset all" is ignored (fw 42+)
                        factory_reset(servo, option, now)
            elif code == pk.CLEAR and protocol == 2:
                for servo in everyone:
                    if has_clear(servo):
                        clear(servo, params, now)
        except IndexError:
            pass  # a truncated broadcast is dropped, as a servo would
        return b""

    def _group(self, servo_id: int) -> list[SimServo]:
        return self._answering(2)[1].get(servo_id, [])

    def _sync_write(self, params: bytes, protocol: int, now: float) -> None:
        width = protocol
        address, length = self._field(params, 0, width), self._field(params, width, width)
        if length < 1:
            return
        body = params[2 * width :]
        by_id = self._answering(protocol)[1]
        for start in range(0, len(body) - length, length + 1):
            if self._roster is None:  # the last write changed an ID
                by_id = self._answering(protocol)[1]
            found = by_id.get(body[start])
            if found:
                data = body[start + 1 : start + 1 + length]
                for servo in found:
                    servo.write(address, data, now)

    def _bulk_write(self, params: bytes, now: float) -> None:
        index = 0
        while index + 5 <= len(params):
            address, length = self._field(params, index + 1, 2), self._field(params, index + 3, 2)
            for servo in self._group(params[index]):
                servo.write(address, params[index + 5 : index + 5 + length], now)
            index += 5 + length

    def _sync_read(self, params: bytes, now: float, fast: bool) -> bytes:
        address, length = self._field(params, 0, 2), self._field(params, 2, 2)
        by_id = self._answering(2)[1]
        replies = []
        fast_entries: list[list[tuple[int, int, bytes]]] = []
        for servo_id in params[4:]:
            group = by_id.get(servo_id)
            if not group:
                continue
            if fast:
                entries = []
                for servo in group:
                    refusal, data = servo.read(address, length, now)
                    if servo.status_return_level >= 1:
                        entries.append((servo_id, servo.error_byte(refusal), data or bytes(length)))
                if entries:
                    fast_entries.append(entries)
            elif len(group) == 1:
                servo = group[0]
                refusal, data = servo.read(address, length, now)
                replies.append(self._status(servo, 2, pk.SYNC_READ, refusal, data))
            else:
                statuses = []
                for servo in group:
                    refusal, data = servo.read(address, length, now)
                    statuses.append(self._status(servo, 2, pk.SYNC_READ, refusal, data))
                replies.append(collide(statuses))
        if fast:
            return self._fast_status(fast_entries)
        return b"".join(replies)

    def _fast_status(self, per_id: list[list[tuple[int, int, bytes]]]) -> bytes:
        """One Fast Sync Read packet; where servos share an ID, each version of the packet (the
        k-th servo of each shared ID) goes out at once, and they collide."""
        if not per_id:
            return b""
        ids = [entries[0][0] for entries in per_id]
        versions = max(len(entries) for entries in per_id)
        packets = [
            self._damage(ids, pk.fast_status_packet2([e[min(k, len(e) - 1)] for e in per_id]))
            for k in range(versions)
        ]
        return collide(packets)

    def _bulk_read(self, params: bytes, protocol: int, now: float) -> bytes:
        # Protocol 2.0 entries: id, address(2), length(2). Protocol 1.0 (MX): a leading 0x00,
        # then length, id, address per servo (ROBOTIS e-manual, MX-28 Bulk Read).
        if protocol == 2:
            entries = [
                (params[i], self._field(params, i + 1, 2), self._field(params, i + 3, 2))
                for i in range(0, len(params) - 4, 5)
            ]
        else:
            entries = [
                (params[i + 1], params[i + 2], params[i]) for i in range(1, len(params) - 2, 3)
            ]
        by_id = self._answering(protocol)[1]
        replies = []
        for servo_id, address, length in entries:
            statuses = []
            for servo in by_id.get(servo_id, []):
                refusal, data = servo.read(address, length, now)
                statuses.append(self._status(servo, protocol, pk.BULK_READ, refusal, data))
            replies.append(collide(statuses))
        return b"".join(replies)
