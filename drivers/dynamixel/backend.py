"""Dynamixel servo bus on dynamixel-sdk: Protocol 2.0 and 1.0, in radians.

Two kinds of request, named by their guarantee:

- setup requests (ping, configuration reads and writes: torque, operating mode, return delay,
  position limits, watchdog, ``read_item``/``write_item``) are acknowledged, and tried again on
  a timeout or a corrupt reply, up to ``retries`` more times; a status packet, whatever its
  error byte, is never tried again;
- the control loop's requests are sent once, so their cost is bounded and the caller counts
  failures: goal positions go out as one sync write that no servo answers, present positions
  come back in one sync read (Protocol 2.0), a health check is one read per servo
  (``read_errors``).

A port that goes away raises :class:`drivers.errors.PortLost` from any of them, at once.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import TracebackType

from dynamixel_sdk import (
    BROADCAST_ID,
    COMM_NOT_AVAILABLE,
    COMM_RX_CORRUPT,
    COMM_RX_FAIL,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    INST_PING,
    GroupSyncRead,
    PacketHandler,
)

from drivers.bus import Broadcast, HardwareErrors, ServoInfo
from drivers.control_table import ModelTable, UnknownModelError, load_model
from drivers.dynamixel.baud import baud_item, check_baudrate, register_value
from drivers.dynamixel.goals import GoalWriter
from drivers.dynamixel.port import REPLY_SLACK_MS, UrlPortHandler, latency_timer_ms
from drivers.errors import (
    PROTOCOL2_ALERT,
    BusError,
    CommunicationError,
    PortLost,
    communication_error,
    servo_error,
)
from drivers.units import IDENTITY, Calibration, ticks_to_rad

__all__ = ["DynamixelBus"]

ALL_IDS = range(253)  # 0-252; 253-255 are reserved or broadcast (e-manual, Protocol 2.0, ID)
_RETRYABLE = (COMM_RX_TIMEOUT, COMM_RX_CORRUPT, COMM_RX_FAIL)
_LIMIT_ITEMS = (("Min Position Limit", "Max Position Limit"), ("CW Angle Limit", "CCW Angle Limit"))
# Status packet to PING: header, id, length, error, model and firmware (Protocol 2.0, 14 bytes);
# header, id, length, error, checksum (Protocol 1.0, 6 bytes). Neither can need byte stuffing:
# a stuffed ping status would read model number 0xFFFF or error 0xFF, which no servo sends.
_PING_STATUS = {2: 14, 1: 6}


class DynamixelBus:
    """A chain of Dynamixel servos on one serial port, in joint radians.

    Parameters
    ----------
    port : str
        Device (``/dev/ttyUSB0``, ``COM3``) or pyserial URL (``sim://?ids=1,2``).
    baudrate : int
        Bus speed; one that dynamixel-sdk's PortHandler supports (ValueError otherwise).
    protocol : int
        Dynamixel protocol, 2 (X, MX(2.0), XL-320) or 1 (AX, MX on 1.0 firmware).
    calibration : Mapping[int, Calibration] or None
        Per servo id, how its joint angle relates to the servo angle; identity if absent.
    retries : int
        Extra attempts for a setup request (ping, configuration read or write) that gets no
        reply or a corrupt one. The first attempt waits one reply timeout, the transfer time
        + 2 x ``latency_ms`` + 2 ms; each retry doubles the 2 ms (4, 8, ...), for a host or a
        pty's process that was late to be scheduled. With the default 2 retries an absent
        servo is reported missing after about 14 ms on a pty or ``sim://`` at 1 Mbaud, 110 ms
        behind an FTDI adapter at its default 16 ms latency (20 ms at 1 ms).
    latency_ms : float or None
        USB adapter receive latency; None reads it from the system where it can.

    Raises
    ------
    drivers.errors.PortOpenError
        If the port cannot be opened.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        protocol: int = 2,
        calibration: Mapping[int, Calibration] | None = None,
        *,
        retries: int = 2,
        latency_ms: float | None = None,
    ):
        check_baudrate(baudrate)
        if protocol not in (1, 2):
            raise ValueError(f"protocol must be 1 or 2, not {protocol!r}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, not {retries}")
        self.protocol = protocol
        self.retries = retries
        self._calibration = dict(calibration or {})
        self._ph = PacketHandler(float(protocol))
        self._port = UrlPortHandler(
            port, latency_timer_ms(port) if latency_ms is None else latency_ms
        )
        self._port.setBaudRate(baudrate)
        self._models: dict[int, ModelTable] = {}
        self._limits: dict[int, tuple[int, int]] = {}
        self._goals = GoalWriter(self._port, self._ph, self._servo_plan)
        self._sync_reads: dict[tuple[int, ...], list[tuple[GroupSyncRead, tuple[int, ...]]]] = {}

    # -- port ---------------------------------------------------------------------------------

    @property
    def serial(self):
        """The opened pyserial port object (read-only)."""
        return self._port.ser

    @property
    def latency_ms(self) -> float:
        """The USB adapter's receive latency in ms that every reply may wait (0 if none)."""
        return float(self._port.latency_ms)

    def has_item(self, servo_id: int, name: str) -> bool:
        """Whether the servo's control table has the item ``name`` (e.g. "Bus Watchdog")."""
        return self._model(servo_id, f"look up {name}").has(name)

    @property
    def port(self) -> str:
        """The port name or URL this bus was opened on."""
        return self._port.port_name

    @property
    def baudrate(self) -> int:
        """The port's line speed, bit/s."""
        return int(self._port.getBaudRate())

    @property
    def packets_sent(self) -> int:
        """Instruction packets written to the port since it was opened."""
        return self._port.packets_sent

    def use_line(self, baudrate: int | None = None, protocol: int | None = None) -> None:
        """Set the port to ``baudrate`` and speak ``protocol`` from now on (None: keep it).

        The servos known so far are forgotten: other ones answer at another rate or protocol.

        Raises
        ------
        ValueError
            A rate that is no Dynamixel rate, a protocol other than 1 or 2.
        drivers.errors.PortLost
            If the port has gone away.
        """
        if protocol not in (None, 1, 2):
            raise ValueError(f"protocol must be 1 or 2, not {protocol!r}")
        if baudrate is not None and baudrate != self.baudrate:
            self._port.setBaudRate(check_baudrate(baudrate))
        if protocol is not None and protocol != self.protocol:
            self.protocol = protocol
            self._ph = PacketHandler(float(protocol))
        self._forget_servos()

    def _forget_servos(self) -> None:
        self._models.clear()
        self._limits.clear()
        self._sync_reads.clear()
        self._goals = GoalWriter(self._port, self._ph, self._servo_plan)

    def close(self) -> None:
        """Close the port; servos keep their last goal and torque state."""
        if self._port.is_open:
            self._port.closePort()

    def __enter__(self) -> DynamixelBus:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- discovery ----------------------------------------------------------------------------

    def ping(self, ids: Iterable[int]) -> dict[int, ServoInfo]:
        """Ping each id; those that answer are returned with model and firmware.

        A ping that times out or gets a corrupt reply is tried again (``retries`` times, each
        more patient), so an id that does not answer costs ``retries + 1`` reply timeouts
        before it is left out: about 14 ms on a pty at 1 Mbaud with the default 2 retries,
        110 ms behind an FTDI adapter at its default 16 ms latency (see the class docstring).

        Raises
        ------
        CommunicationError
            If no attempt got a valid status and at least one reply was corrupt: something
            answers at that id, so it is not reported missing.
        ServoError
            If a servo answers with an error (other than a Protocol 2.0 hardware alert).
        drivers.errors.PortLost
            If the port has gone away.
        """
        found = {}
        for servo_id in ids:
            info = self._ping_one(servo_id)
            if info is not None:
                found[servo_id] = info
        return found

    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        """Find the servos present among ``ids`` (default 0-252), sorted by id.

        Each absent id costs ``retries + 1`` reply timeouts (see :meth:`ping`).
        """
        return [info for _, info in sorted(self.ping(ALL_IDS if ids is None else ids).items())]

    def broadcast_ping(self) -> Broadcast:
        """Ping every servo with one packet (the broadcast ID) and collect who answers.

        Every servo answers a broadcast PING, in both protocols (ROBOTIS e-manual, Protocol
        2.0, Ping: "all devices send their Status Packet according to their arranged order";
        RX-28 User's Manual, 4-4 PING: a status packet is returned "regardless of whether the
        Broadcasting ID is used"). Replies are awaited one at a time: the first within one
        reply timeout (as for a unicast ping), each next one within one more, so a bus where
        nobody answers costs a single reply timeout, about 4 ms behind a 1 ms latency timer.
        Protocol 1.0 statuses carry no model number: each id that answered is then asked for it
        (one read per servo).

        dynamixel-sdk's ``broadcastPing`` is not used: it always waits the worst case for 252
        servos (their transfer time + 3 ms per id + 16 ms: 0.8 s at 1 Mbps, 4.4 s at 9600
        baud), even when nothing answers, and it drops bytes that are no status packet without
        a word (and a later good packet resets its result to success), so two servos sharing
        an id next to a third go unseen. Its packet handling is used: ``txPacket`` to send,
        ``rxPacket`` to receive each status, which reads no further than the packet it finds,
        so that bytes it skipped show as more bytes read than the packet holds.

        When nothing answers, the ping is sent again (``retries`` times, as a setup request).

        Raises
        ------
        CommunicationError
            If the packet could not be sent.
        drivers.errors.PortLost
            If the port has gone away.
        """
        status_length = _PING_STATUS[self.protocol]
        for attempt in range(self.retries + 1):
            self._port.slack_ms = REPLY_SLACK_MS * 2**attempt
            try:
                found, garbled = self._broadcast_once(status_length)
            finally:
                self._port.slack_ms = REPLY_SLACK_MS
            if found or garbled:
                break
        if self.protocol == 1:
            found = {i: self._identify_by_reading(i) for i in found}
        return Broadcast(found, garbled)

    def _identify_by_reading(self, servo_id: int) -> ServoInfo:
        """Model and firmware in one read of addresses 0-6, where both lie on every Protocol
        1.0 table (AX/MX: firmware at 2; X series on Protocol 1.0, X table: at 6)."""
        data = self._request(
            servo_id,
            "read Model Number",
            lambda: self._ph.readTxRx(self._port, servo_id, 0, 7),
            tolerate=True,
        )
        model_number = data[0] | data[1] << 8
        try:
            firmware = data[load_model(model_number).item("Firmware Version")[0]]
        except (UnknownModelError, KeyError, IndexError):
            firmware = -1
        return self._identify(servo_id, model_number, firmware)

    def _broadcast_once(self, status_length: int) -> tuple[dict[int, ServoInfo | None], bool]:
        port, ph = self._port, self._ph
        if self.protocol == 2:
            tx = [0] * 10
            tx[4], tx[5], tx[6], tx[7] = BROADCAST_ID, 3, 0, INST_PING
        else:
            tx = [0] * 6
            tx[2], tx[3], tx[4] = BROADCAST_ID, 2, INST_PING
        result = ph.txPacket(port, tx)
        if result != COMM_SUCCESS:
            port.is_using = False
            raise communication_error(result, None, "broadcast ping")
        found: dict[int, ServoInfo | None] = {}
        garbled = False
        port.setPacketTimeout(len(tx) + status_length)
        for _ in range(len(ALL_IDS) + 1):
            before = port.bytes_read
            rx, result = ph.rxPacket(port, False) if self.protocol == 2 else ph.rxPacket(port)
            if result == COMM_RX_TIMEOUT:
                break
            whole = result == COMM_SUCCESS and len(rx) == status_length
            servo_id = rx[2 * self.protocol] if whole else None  # 2.0: byte 4; 1.0: byte 2
            if not whole or port.bytes_read - before > len(rx) or servo_id in found:
                garbled = True
            else:
                found[servo_id] = (
                    self._identify(servo_id, rx[9] | rx[10] << 8, rx[11])
                    if self.protocol == 2
                    else None
                )
            port.setPacketTimeout(status_length)
        port.is_using = False
        return found, garbled

    def _ping_one(self, servo_id: int) -> ServoInfo | None:
        if not 0 <= servo_id <= 252:
            raise ValueError(f"servo id must be 0-252, not {servo_id}")
        operation = "ping"

        def send():
            if self.protocol == 1:
                model_number, result, error = self._ph.ping(self._port, servo_id)
                return (model_number, None), result, error
            # The Protocol 2.0 status to PING carries model number and firmware version.
            tx = [0] * 10
            tx[4], tx[5], tx[6], tx[7] = servo_id, 3, 0, INST_PING
            rx, result, error = self._ph.txRxPacket(self._port, tx)
            info = (rx[9] | rx[10] << 8, rx[11]) if result == COMM_SUCCESS else None
            return info, result, error

        try:
            (model_number, firmware), error = self._transact(servo_id, operation, send)
        except CommunicationError as exc:
            if exc.result == COMM_RX_TIMEOUT:
                return None  # no reply on any attempt: nobody there
            raise
        if self.protocol == 2 and error & ~PROTOCOL2_ALERT:
            # An alert alone still identifies the servo; a refused PING does not.
            raise servo_error(error, self.protocol, servo_id, operation)
        return self._identify(servo_id, model_number, firmware)

    def _identify(self, servo_id: int, model_number: int, firmware: int | None) -> ServoInfo:
        """Remember the control table of the servo that answered at ``servo_id``; Protocol 1.0
        statuses carry no firmware version (None), which is then read."""
        try:
            model = load_model(model_number)
        except UnknownModelError:
            return ServoInfo(servo_id, model_number, f"unknown model {model_number}", -1)
        self._models[servo_id] = model
        self._limits.pop(servo_id, None)
        if firmware is None:
            firmware = self._read(servo_id, model, "Firmware Version", tolerate=True)
        return ServoInfo(servo_id, model_number, model.name, firmware)

    # -- acknowledged requests ----------------------------------------------------------------

    def _model(self, servo_id: int, operation: str) -> ModelTable:
        model = self._models.get(servo_id)
        if model is None:
            info = self._ping_one(servo_id)
            if info is None:
                raise communication_error(COMM_RX_TIMEOUT, servo_id, f"{operation} (ping)")
            model = self._models.get(servo_id)
            if model is None:
                raise BusError(
                    f"servo {servo_id}: {operation}: model number {info.model_number} "
                    "has no known control table"
                )
        return model

    def _transact(self, servo_id: int, operation: str, send, tries: int | None = None):
        """Run ``send() -> (value, result, error)`` until it gets a status packet.

        A timeout or a corrupt reply is tried again, up to ``tries`` attempts in all (default
        ``retries + 1``), each retry allowing twice the scheduling slack of the one before; a
        status packet is returned as ``(value, error byte)`` whatever its error byte, since
        sending the same request again would get the same answer.

        Raises
        ------
        CommunicationError
            For the most telling failure when no attempt got a status: a corrupt reply (a
            servo is there) over a timeout (nobody is).
        drivers.errors.PortLost
            If the port has gone away (never tried again).
        """
        failure = None
        for attempt in range(self.retries + 1 if tries is None else tries):
            self._port.slack_ms = REPLY_SLACK_MS * 2**attempt
            try:
                value, result, error = send()
            finally:
                self._port.slack_ms = REPLY_SLACK_MS
            if result == COMM_SUCCESS:
                return value, error
            if failure is None or failure == COMM_RX_TIMEOUT:
                failure = result
            if result not in _RETRYABLE:
                break
        raise communication_error(failure, servo_id, operation)

    def _request(self, servo_id: int, operation: str, send, tolerate: bool = False):
        """A setup request: ``_transact``, then a status error raised as ServoError (a Protocol
        2.0 hardware alert, or any Protocol 1.0 error bit, passes when ``tolerate``)."""
        value, error = self._transact(servo_id, operation, send)
        if error and not (tolerate and (self.protocol == 1 or error == PROTOCOL2_ALERT)):
            raise self._status_error(servo_id, operation, error)
        return value

    def _status_error(self, servo_id: int, operation: str, error: int):
        hardware = None
        if self.protocol == 2 and error & PROTOCOL2_ALERT:
            try:
                hardware = self.read_errors([servo_id])[servo_id]
            except PortLost:
                raise
            except BusError:
                hardware = None
        return servo_error(error, self.protocol, servo_id, operation, hardware)

    def _read(self, servo_id: int, model: ModelTable, name: str, tolerate: bool = False) -> int:
        address, size = model.item(name)

        def send():
            data, result, error = self._ph.readTxRx(self._port, servo_id, address, size)
            if result == COMM_SUCCESS and len(data) != size:
                # The late status of an earlier request (a retried write's first reply, on a
                # loaded host), which the SDK takes for this read's: ask again.
                result = COMM_RX_CORRUPT
            return data, result, error

        data = self._request(servo_id, f"read {name}", send, tolerate)
        return int.from_bytes(bytes(data), "little")

    def _write(self, servo_id: int, model: ModelTable, name: str, value: int) -> None:
        address, size = model.item(name)
        if not -(1 << (8 * size - 1)) <= value < (1 << (8 * size)):
            raise ValueError(f"servo {servo_id}: write {name}: {value} does not fit {size} byte(s)")
        data = list((value % (1 << (8 * size))).to_bytes(size, "little"))
        self._request(
            servo_id,
            f"write {name}",
            lambda: (None, *self._ph.writeTxRx(self._port, servo_id, address, size, data)),
        )

    def read_item(self, ids: Iterable[int], name: str) -> dict[int, int]:
        """Read a control-table item (raw unsigned value) from each servo, acknowledged.

        Raises
        ------
        drivers.control_table.UnknownItemError
            If a servo's model has no item ``name``.
        CommunicationError, ServoError
            If a servo does not answer validly after the retries, or reports an error.
        """
        return {i: self._read(i, self._model(i, f"read {name}"), name) for i in ids}

    def write_item(self, ids: Iterable[int], name: str, value: int) -> None:
        """Write a control-table item to each servo and wait for each acknowledgement.

        Values that do not fit the item's size raise ValueError before anything is sent.
        EEPROM items (below Torque Enable) are refused by the servo while torque is on.
        """
        for servo_id in list(ids):
            self._write(servo_id, self._model(servo_id, f"write {name}"), name, value)
            if "Limit" in name:
                self._limits.pop(servo_id, None)
                self._goals.forget()  # cached goal plans hold the old limits

    def torque(self, ids: Iterable[int], on: bool) -> None:
        """Enable (hold) or disable (release) torque on each servo, acknowledged."""
        self.write_item(ids, "Torque Enable", 1 if on else 0)

    def reboot(self, ids: Iterable[int]) -> None:
        """Reboot each servo (Protocol 2.0 Reboot instruction), acknowledged.

        A reboot clears a hardware error (overload, overheating, ...) and turns torque off, as
        a power cycle does (ROBOTIS e-manual, Protocol 2.0, Reboot; XL430-W250 Shutdown). The
        servo answers before it restarts and needs a moment before it answers again.

        Raises
        ------
        BusError
            On Protocol 1.0, which has no Reboot instruction (power-cycle the servo instead).
        CommunicationError, ServoError
            If a servo does not answer validly after the retries, or refuses.
        """
        if self.protocol == 1:
            raise communication_error(COMM_NOT_AVAILABLE, None, "reboot (Protocol 1.0)")
        for servo_id in list(ids):
            self._request(
                servo_id,
                "reboot",
                lambda: (None, *self._ph.reboot(self._port, servo_id)),  # noqa: B023
                tolerate=True,  # a servo in hardware error answers with the alert bit
            )

    def set_id(self, servo_id: int, new_id: int) -> None:
        """Give the servo at ``servo_id`` the id ``new_id`` (an EEPROM write: torque must be off).

        The servo answers from its old id, then listens at the new one (ROBOTIS e-manual,
        XL430-W250 ID); nothing checks that no other servo has ``new_id`` already.

        Raises
        ------
        ValueError
            An id outside 0-252 (nothing is sent).
        CommunicationError, ServoError
            If the servo does not answer validly, or refuses (torque on: access error).
        """
        if not 0 <= new_id <= 252:
            raise ValueError(f"servo id must be 0-252, not {new_id}")
        if new_id == servo_id:
            return
        self.write_item([servo_id], "ID", new_id)
        model = self._models.pop(servo_id)
        self._models[new_id] = model
        self._limits.pop(servo_id, None)
        self._sync_reads.clear()
        self._goals.forget()

    def set_baudrate(self, ids: Iterable[int], baudrate: int) -> None:
        """Write each servo's Baud Rate register for ``baudrate`` (an EEPROM write: torque off).

        Each servo answers at the old rate and listens at the new one after that; the port
        stays at its rate until :meth:`use_line` changes it.

        Raises
        ------
        ValueError
            If a servo's model has no register value for that rate (see
            ``drivers.dynamixel.baud``); nothing is sent to any servo.
        CommunicationError, ServoError
            If a servo does not answer validly, or refuses.
        """
        check_baudrate(baudrate)
        plan = []
        for servo_id in list(ids):
            model = self._model(servo_id, "write Baud Rate")
            plan.append((servo_id, baud_item(model), register_value(model, baudrate)))
        for servo_id, item, value in plan:
            self.write_item([servo_id], item, value)

    def set_return_delay(self, ids: Iterable[int], us: int) -> None:
        """Set each servo's Return Delay Time to ``us`` microseconds (rounded down to its 2 us
        unit; an EEPROM write: torque off)."""
        if not 0 <= us <= 508:
            raise ValueError(f"return delay must be 0-508 us, not {us}")
        self.write_item(ids, "Return Delay Time", us // 2)

    def set_position_mode(self, ids: Iterable[int]) -> None:
        """Put each servo in (single-turn) position mode, the mode trajgen streams in.

        X series: Operating Mode 3; XL-320: Control Mode 2 (joint); Protocol 1.0 servos have
        no mode item, and are in joint mode when their angle limits differ (ROBOTIS e-manual,
        AX-12A CW/CCW Angle Limit): the limits are set to the model's full range. An EEPROM
        write: torque must be off.
        """
        for servo_id in list(ids):
            model = self._model(servo_id, "write Operating Mode")
            if model.has("Operating Mode"):
                self._write(servo_id, model, "Operating Mode", 3)
            elif model.has("Control Mode"):
                self._write(servo_id, model, "Control Mode", 2)
            else:
                self._write(servo_id, model, "CW Angle Limit", model.min_value)
                self._write(servo_id, model, "CCW Angle Limit", model.max_value)
            self._limits.pop(servo_id, None)
            self._goals.forget()

    def operating_modes(self, ids: Iterable[int]) -> dict[int, int]:
        """Operating Mode per servo, X-series numbering (3 position, 4 extended position, ...).

        Protocol 1.0 servos have no such item; their mode follows the angle limits (ROBOTIS
        e-manual, MX-28 CW/CCW Angle Limit): both 0 is wheel (1, velocity), both 4095 is
        multi-turn (4), otherwise joint (3). The XL-320's Control Mode 2 (joint) reads 3, its
        1 (wheel) 1.
        """
        modes = {}
        for servo_id in ids:
            model = self._model(servo_id, "read Operating Mode")
            if model.has("Operating Mode"):
                modes[servo_id] = self._read(servo_id, model, "Operating Mode")
                continue
            if model.has("Control Mode"):  # XL-320: 1 wheel, 2 joint
                joint = self._read(servo_id, model, "Control Mode") == 2
                modes[servo_id] = 3 if joint else 1
                continue
            cw = self._read(servo_id, model, "CW Angle Limit")
            ccw = self._read(servo_id, model, "CCW Angle Limit")
            modes[servo_id] = 1 if cw == ccw == 0 else 4 if cw == ccw == 4095 else 3
        return modes

    def return_delay_us(self, ids: Iterable[int]) -> dict[int, int]:
        """Return Delay Time per servo in microseconds (the item counts 2 us units)."""
        return {i: 2 * v for i, v in self.read_item(ids, "Return Delay Time").items()}

    def set_watchdog(self, ids: Iterable[int], ms: int) -> None:
        """Arm the Bus Watchdog: a servo stops if no instruction reaches it for ``ms``.

        The item counts 20 ms units, 1-127 (ROBOTIS e-manual, XL430-W250 Bus Watchdog), so
        ``ms`` must be a multiple of 20 from 20 to 2540.
        """
        if ms % 20 or not 20 <= ms <= 2540:
            raise ValueError(f"watchdog time must be a multiple of 20 ms from 20 to 2540, not {ms}")
        self.write_item(ids, "Bus Watchdog", ms // 20)

    def clear_watchdog(self, ids: Iterable[int]) -> None:
        """Disarm the Bus Watchdog (write 0), which also clears a tripped watchdog."""
        self.write_item(ids, "Bus Watchdog", 0)

    def torque_enabled(self, ids: Iterable[int]) -> dict[int, bool]:
        """Whether each servo's torque is on; read even from a servo in hardware error, which
        has turned it off if the error is in its Shutdown mask."""
        return {
            i: bool(self._read(i, self._model(i, "read Torque Enable"), "Torque Enable", True))
            for i in ids
        }

    def top_speed(self, ids: Iterable[int]) -> dict[int, float | None]:
        """Each servo's top speed in rad/s: its Velocity Limit times the model's velocity unit
        (X series: 0.229 rev/min). None where the model has neither, or the limit reads 0."""
        speeds: dict[int, float | None] = {}
        for servo_id in ids:
            model = self._model(servo_id, "read Velocity Limit")
            if model.velocity_unit is None or not model.has("Velocity Limit"):
                speeds[servo_id] = None
                continue
            raw = self._read(servo_id, model, "Velocity Limit")
            speeds[servo_id] = raw * model.velocity_unit if raw else None
        return speeds

    def read_errors(self, ids: Iterable[int]) -> dict[int, HardwareErrors]:
        """Decode each servo's hardware faults: one request per servo, never tried again.

        Protocol 2.0 reads Hardware Error Status (an instruction of 14 bytes, a status of 12);
        Protocol 1.0 has no such item, so it decodes the error byte of the status to a
        one-byte read of ID (8 and 7 bytes). Either way a servo costs one instruction packet
        and one status packet, or one reply timeout when it does not answer: a health check
        at a fixed rate can budget it, and counts failures itself. The first request to a
        servo whose model is not yet known pings it first (as setup does; see :meth:`ping`).

        Raises
        ------
        CommunicationError
            If a servo does not answer, or its reply is corrupt.
        ServoError
            If a Protocol 2.0 status reports an error other than the hardware alert.
        drivers.errors.PortLost
            If the port has gone away.
        """
        result = {}
        for servo_id in ids:
            operation = "read Hardware Error Status"
            model = self._model(servo_id, operation)
            if self.protocol == 2:
                address, size = model.item("Hardware Error Status")
            else:
                operation = "read status error byte"
                address, size = model.item("ID")[0], 1
            data, error = self._transact(
                servo_id,
                operation,
                lambda: self._ph.readTxRx(self._port, servo_id, address, size),  # noqa: B023
                tries=1,
            )
            if self.protocol == 1:
                raw = error
            elif error & ~PROTOCOL2_ALERT:
                raise servo_error(error, self.protocol, servo_id, operation)
            else:
                raw = int.from_bytes(bytes(data), "little")
            result[servo_id] = HardwareErrors.decode(raw, self.protocol)
        return result

    # -- positions ----------------------------------------------------------------------------

    def limits(self, servo_id: int) -> tuple[int, int]:
        """Lowest and highest goal (ticks) the servo accepts: model range within its limits."""
        cached = self._limits.get(servo_id)
        if cached is not None:
            return cached
        model = self._model(servo_id, "read position limits")
        low, high = model.min_value, model.max_value
        for low_name, high_name in _LIMIT_ITEMS:
            if model.has(low_name) and model.has(high_name):
                lo = self._read(servo_id, model, low_name, tolerate=True)
                hi = self._read(servo_id, model, high_name, tolerate=True)
                if hi > lo:  # both 0 is wheel mode on Protocol 1.0: no position limits
                    low, high = max(low, lo), min(high, hi)
                break
        self._limits[servo_id] = (low, high)
        return low, high

    def goal_range(self, servo_id: int) -> tuple[float, float]:
        """The joint angles (rad, after calibration) the servo accepts as goals, low to high."""
        model = self._model(servo_id, "read position limits")
        calibration = self._calibration.get(servo_id, IDENTITY)
        ends = sorted(ticks_to_rad(t, model, calibration) for t in self.limits(servo_id))
        return ends[0], ends[1]

    def _servo_plan(self, servo_id: int) -> tuple[ModelTable, Calibration, int, int]:
        model = self._model(servo_id, "write Goal Position")
        low, high = self.limits(servo_id)
        return model, self._calibration.get(servo_id, IDENTITY), low, high

    def write_positions(self, goals: Mapping[int, float]) -> None:
        """Command goal positions (joint rad) in one sync write; nothing is awaited.

        Every goal is converted and range-checked before anything is sent.

        Raises
        ------
        drivers.errors.GoalOutOfRange
            If a goal lies outside its servo's range or position limits (nothing is sent).
        CommunicationError
            If the packet could not be written to the port.
        """
        self._goals.write(goals)

    def read_positions(self, ids: Iterable[int]) -> dict[int, float]:
        """Read present positions (joint rad): one sync read on 2.0, one read per servo on 1.0.

        Raises
        ------
        CommunicationError
            If a servo does not reply validly (named in the message).
        ServoError
            If a servo's status reports an error or a hardware alert.
        """
        ids = tuple(ids)
        ticks = self._read_ticks(ids) if self.protocol == 2 else self._read_ticks_each(ids)
        return {
            i: ticks_to_rad(t, self._models[i], self._calibration.get(i, IDENTITY))
            for i, t in ticks.items()
        }

    def _read_ticks_each(self, ids: tuple[int, ...]) -> dict[int, int]:
        out = {}
        for servo_id in ids:
            model = self._model(servo_id, "read Present Position")
            out[servo_id] = self._read(servo_id, model, "Present Position")
        return out

    def _read_ticks(self, ids: tuple[int, ...]) -> dict[int, int]:
        groups = self._sync_reads.get(ids)
        if groups is None:
            groups = self._sync_reads[ids] = self._make_sync_reads(ids)
        out: dict[int, int] = {}
        failure: BusError | None = None
        for group, members in groups:
            size = group.data_length
            result = group.txPacket()
            if result != COMM_SUCCESS:
                raise communication_error(result, None, "sync read Present Position")
            for servo_id in members:
                data, result, error = self._ph.readRx(self._port, servo_id, size)
                if result != COMM_SUCCESS:
                    failure = failure or communication_error(
                        result, servo_id, "sync read Present Position"
                    )
                    break  # the rest of the replies are not trustworthy after a loss
                if error and failure is None:
                    failure = (servo_id, error)
                out[servo_id] = int.from_bytes(bytes(data), "little", signed=size == 4)
        if isinstance(failure, tuple):
            failure = self._status_error(failure[0], "sync read Present Position", failure[1])
        if failure is not None:
            raise failure
        return out

    def _make_sync_reads(self, ids: tuple[int, ...]) -> list[tuple[GroupSyncRead, tuple[int, ...]]]:
        by_item: dict[tuple[int, int], list[int]] = {}
        for servo_id in ids:
            item = self._model(servo_id, "sync read Present Position").item("Present Position")
            by_item.setdefault(item, []).append(servo_id)
        groups = []
        for (address, size), members in by_item.items():
            group = GroupSyncRead(self._port, self._ph, address, size)
            for servo_id in members:
                group.addParam(servo_id)
            groups.append((group, tuple(members)))
        return groups
