"""The control loop's path: goal positions to ticks, range-checked, in one sync write.

dynamixel-sdk builds the sync-write packet once per set of ids (GroupSyncWrite, with its
header, length and checksum); each tick then only patches the goal bytes in place, recomputes
the checksum (CRC-16 from a table taken from ``Protocol2PacketHandler.updateCRC``) and writes.
That skips what the SDK redoes per call for nothing here: rebuilding the parameter list,
allocating a 1 KiB stuffing buffer, rebuilding the CRC table, and flushing the input buffer
before a packet that gets no reply. A goal whose bytes look like a header
is byte-stuffed with the SDK's ``addStuffing``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping
from typing import NamedTuple

from dynamixel_sdk import COMM_SUCCESS, COMM_TX_FAIL, GroupSyncWrite

from drivers.control_table import ModelTable
from drivers.errors import GoalOutOfRange, communication_error
from drivers.units import Calibration, ticks_to_rad

__all__ = ["GoalWriter"]

ServoPlan = tuple[ModelTable, Calibration, int, int]  # model, calibration, lowest, highest tick
_HEADER = b"\xff\xff\xfd"  # a Protocol 2.0 header inside the payload must be stuffed


class _Servo(NamedTuple):
    """One servo's part of a sync write: how a joint angle becomes its goal tick."""

    servo_id: int
    offset: float  # calibration offset, rad
    scale: float  # ticks per joint rad, negative when inverted
    zero: float  # the tick of servo angle 0, plus 0.5 so that floor() rounds to nearest
    low: int  # lowest goal tick accepted
    high: int  # highest goal tick accepted
    model: ModelTable
    calibration: Calibration


class _Capture:
    """Stands in for the PortHandler while the SDK builds a packet, keeping the bytes."""

    is_using = False

    def __init__(self):
        self.packet = b""

    def clearPort(self):  # noqa: N802 - SDK method name
        pass

    def writePort(self, packet):  # noqa: N802 - SDK method name
        self.packet = bytes(packet)
        return len(packet)


class _Packet:
    """One sync write kept across ticks: a packet template and where each goal goes in it."""

    def __init__(self, packet_handler, address: int, size: int, protocol: int):
        self.address, self.size, self.protocol = address, size, protocol
        self.format = struct.Struct("<i" if size == 4 else "<H" if size == 2 else "<B")
        self.ph = packet_handler
        self.servos: list[_Servo] = []
        self.buffer = bytearray()

    def finish(self, ids: list[int]) -> None:
        capture = _Capture()
        writer = GroupSyncWrite(capture, self.ph, self.address, self.size)
        for servo_id in ids:
            writer.addParam(servo_id, [0] * self.size)
        result = writer.txPacket()
        if result != COMM_SUCCESS:
            raise communication_error(result, None, "sync write Goal Position")
        self.buffer = bytearray(capture.packet)
        # Parameters start after the header and start address/data length (protocol 2: 12
        # bytes, protocol 1: 7); each servo's block is its id, then `size` data bytes.
        first = 12 if self.protocol == 2 else 7
        self.offsets = [first + k * (1 + self.size) + 1 for k in range(len(ids))]


class GoalWriter:
    """Sends goal positions; the per-id plan (model, calibration, limits) is built once per id set.

    Parameters
    ----------
    port, packet_handler
        dynamixel-sdk PortHandler (ours: its ``writePort`` raises PortLost) and PacketHandler.
    plan_for : Callable[[int], ServoPlan]
        Looks up (and if need be asks the bus for) one servo's model, calibration and limits.
    """

    def __init__(self, port, packet_handler, plan_for: Callable[[int], ServoPlan]):
        self._port = port
        self._ph = packet_handler
        self._protocol = int(packet_handler.getProtocolVersion())
        self._plan_for = plan_for
        self._plans: dict[tuple[int, ...], list[_Packet]] = {}
        self._crc_table = (
            [packet_handler.updateCRC(0, [i], 1) for i in range(256)] if self._protocol == 2 else []
        )

    def forget(self) -> None:
        """Drop cached plans (after limits or calibration change)."""
        self._plans.clear()

    def _plan(self, ids: tuple[int, ...]) -> list[_Packet]:
        packets: dict[tuple[int, int], tuple[_Packet, list[int]]] = {}
        for servo_id in ids:
            model, calibration, low, high = self._plan_for(servo_id)
            address, size = model.item("Goal Position")
            if (address, size) not in packets:
                packets[address, size] = (_Packet(self._ph, address, size, self._protocol), [])
            packet, members = packets[address, size]
            members.append(servo_id)
            scale = model.ticks_per_rad * (-1.0 if calibration.inverted else 1.0)
            packet.servos.append(
                _Servo(
                    servo_id=servo_id,
                    offset=calibration.offset,
                    scale=scale,
                    zero=model.zero + 0.5,
                    low=low,
                    high=high,
                    model=model,
                    calibration=calibration,
                )
            )
        for packet, members in packets.values():
            packet.finish(members)
        return [packet for packet, _ in packets.values()]

    def write(self, goals: Mapping[int, float]) -> None:
        """Convert, check every goal, then send one sync write per Goal Position layout."""
        ids = tuple(goals)
        plan = self._plans.get(ids)
        if plan is None:
            plan = self._plans[ids] = self._plan(ids)
        floor = math.floor
        for packet in plan:
            buffer, pack_into, offsets = packet.buffer, packet.format.pack_into, packet.offsets
            for servo, offset in zip(packet.servos, offsets, strict=True):
                goal = goals[servo.servo_id]
                try:
                    tick = floor(servo.zero + (goal - servo.offset) * servo.scale)  # ties up
                except (ValueError, OverflowError):  # NaN or infinity
                    tick = None
                if tick is None or not servo.low <= tick <= servo.high:
                    raise _out_of_range(servo, goal)
                pack_into(buffer, offset, tick)
        for packet in plan:
            self._send(packet)

    def _send(self, packet: _Packet) -> None:
        buffer = packet.buffer
        if self._protocol == 2:
            if buffer.find(_HEADER, 7, -2) != -1:
                # dynamixel-sdk's txPacket drops addStuffing's result when the packet grows,
                # so stuff here with its addStuffing and send the stuffed copy.
                buffer = bytearray(self._ph.addStuffing(list(buffer)))
            crc, table = 0, self._crc_table
            for byte in memoryview(buffer)[:-2]:
                crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
            buffer[-2], buffer[-1] = crc & 0xFF, crc >> 8
        else:
            buffer[-1] = ~sum(memoryview(buffer)[2:-1]) & 0xFF
        written = self._port.writePort(buffer)  # PortLost if the port went away
        if written != len(buffer):
            raise communication_error(COMM_TX_FAIL, None, "sync write Goal Position")


def _out_of_range(servo: _Servo, goal: float) -> GoalOutOfRange:
    servo_id, low, high = servo.servo_id, servo.low, servo.high
    model, calibration = servo.model, servo.calibration
    ends = sorted((ticks_to_rad(low, model, calibration), ticks_to_rad(high, model, calibration)))
    return GoalOutOfRange(
        f"servo {servo_id}: write Goal Position: goal {goal:.4f} rad is outside the servo's "
        f"range {ends[0]:.4f} to {ends[1]:.4f} rad (position values {low} to {high}); nothing sent"
    )
