"""Servo-side framing of Dynamixel Protocol 1.0 and 2.0 packets.

The controller side of the wire is dynamixel-sdk; this module is the other end: it finds
instruction packets in a byte stream that arrives in arbitrary chunks and builds the status
packets a servo sends back. Packet layouts follow the ROBOTIS e-manual, "Protocol 1.0" and
"Protocol 2.0" (Instruction Packet, Status Packet, Packet Process). The CRC-16 and the byte
stuffing are dynamixel-sdk's own (``Protocol2PacketHandler.updateCRC``, ``addStuffing``,
``removeStuffing``) so both ends agree by construction: the CRC runs from lookup tables made
once from ``updateCRC`` (which rebuilds its table and steps one byte per call), and the
stuffing helpers are called only when a packet holds the sequence they act on.
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable
from dataclasses import dataclass

from dynamixel_sdk import Protocol2PacketHandler

BROADCAST_ID = 0xFE

PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
REBOOT = 0x08
CLEAR = 0x10
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
FAST_SYNC_READ = 0x8A
BULK_READ = 0x92
BULK_WRITE = 0x93

_HEADER2 = b"\xff\xff\xfd\x00"
_HEADER1 = b"\xff\xff"
_HEADER_START = b"\xff\xff\xfd"
_STUFFED = b"\xff\xff\xfd\xfd"
_P2 = Protocol2PacketHandler()
# Longest packet either parser accepts; a longer length field means we locked onto noise.
_MAX_PARAMS = 1024


def _crc_tables() -> tuple[list[int], list[int]]:
    """dynamixel-sdk's CRC-16 table per byte, and the same applied to two bytes at a time.

    The pair table is indexed by the next two bytes read as one native-endian 16-bit word,
    XORed with the CRC kept in that same byte order; its entries are in that order too.
    """
    per_byte = [_P2.updateCRC(0, [byte], 1) for byte in range(256)]
    # The CRC of bytes (first, second) from 0 is one table step for each.
    shifted = [(crc << 8) & 0xFFFF for crc in per_byte]
    index = [crc >> 8 for crc in per_byte]
    if sys.byteorder == "little":  # word = first | second << 8; result byte-swapped likewise
        per_pair = [
            (crc & 0xFF) << 8 | crc >> 8
            for second in range(256)
            for first in range(256)
            for crc in (shifted[first] ^ per_byte[index[first] ^ second],)
        ]
    else:
        per_pair = [
            shifted[first] ^ per_byte[index[first] ^ second]
            for first in range(256)
            for second in range(256)
        ]
    return per_byte, per_pair


# Built at import (a few ms), not on the first packet, which a client is waiting on.
_CRC_PER_BYTE, _CRC_PER_PAIR = _crc_tables()
_Bytes = bytes | bytearray | memoryview
# Readers of N native-endian 16-bit words, kept for every N a packet can need.
_WORD_READERS: dict[int, Callable[[_Bytes], tuple[int, ...]]] = {}


def _words(count: int) -> Callable[[_Bytes], tuple[int, ...]]:
    reader = _WORD_READERS.get(count)
    if reader is None:
        reader = struct.Struct(f"={count}H").unpack_from
        if count <= _MAX_PARAMS:
            _WORD_READERS[count] = reader
    return reader


def crc16(data: _Bytes) -> int:
    """Dynamixel CRC-16 (polynomial 0x8005, initial value 0) of ``data``.

    Equal to ``Protocol2PacketHandler.updateCRC(0, data, len(data))``, two bytes per step.
    """
    # The words are read as the machine stores them; the pair table is built to match.
    per_pair = _CRC_PER_PAIR
    size = len(data)
    crc = 0
    for word in _words(size >> 1)(data):
        crc = per_pair[crc ^ word]
    if sys.byteorder == "little":
        crc = (crc & 0xFF) << 8 | crc >> 8
    if size & 1:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_PER_BYTE[(crc >> 8) ^ data[-1]]
    return crc


def checksum1(body: bytes | bytearray) -> int:
    """Protocol 1.0 checksum: inverted low byte of the sum of ID, length, instruction, params."""
    return ~sum(body) & 0xFF


@dataclass(frozen=True)
class Instruction:
    """One instruction packet as a servo receives it.

    Parameters
    ----------
    servo_id : int
        Packet ID, ``BROADCAST_ID`` (254) for broadcast.
    instruction : int
        Instruction code, e.g. ``READ``.
    params : bytes
        Parameters with byte stuffing removed.
    intact : bool
        False when the CRC (2.0) or checksum (1.0) did not match; the servo answers such a
        packet with a CRC/checksum error instead of executing it.
    """

    servo_id: int
    instruction: int
    params: bytes
    intact: bool = True


def status_packet2(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """Build a Protocol 2.0 status packet (instruction 0x55) with byte stuffing and CRC."""
    length = len(params) + 4  # instruction, error, CRC_L, CRC_H
    body = _HEADER2 + bytes((servo_id, length & 0xFF, length >> 8, STATUS, error)) + params
    if body.find(_HEADER_START, 5) < 0:  # nothing for addStuffing to stuff
        crc = crc16(body)
        return body + bytes((crc & 0xFF, crc >> 8))
    packet = [*body, 0, 0]
    packet = _P2.addStuffing(packet)
    crc = crc16(bytes(packet[:-2]))
    packet[-2:] = [crc & 0xFF, crc >> 8]
    return bytes(packet)


def fast_status_packet2(entries: list[tuple[int, int, bytes]]) -> bytes:
    """Build the single Fast Sync Read status packet for ``(servo_id, error, data)`` entries.

    Each servo appends ``error, id, data, CRC`` where its CRC covers every byte of the packet
    sent so far, so the last servo's CRC is the packet's CRC (ROBOTIS e-manual, Protocol 2.0,
    Fast Sync Read; no byte stuffing is applied to this status packet).
    """
    length = 1 + sum(len(data) + 4 for _, _, data in entries)
    packet = bytearray([*_HEADER2, BROADCAST_ID, length & 0xFF, length >> 8, STATUS])
    for servo_id, error, data in entries:
        packet += bytes([error, servo_id]) + data
        crc = crc16(packet)
        packet += bytes([crc & 0xFF, crc >> 8])
    return bytes(packet)


def status_packet1(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """Build a Protocol 1.0 status packet: FF FF, id, length, error, params, checksum."""
    body = bytes([servo_id, len(params) + 2, error]) + params
    return _HEADER1 + body + bytes([checksum1(body)])


class _StreamParser:
    """Finds packets in a byte stream fed in any chunking; subclasses know the framing."""

    header = b""
    # Bytes from the header start needed before the frame length is known.
    prefix = 0

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[Instruction]:
        """Append ``data`` and return every instruction packet completed by it, in order.

        Bytes before a header are skipped, as are headers whose length field cannot be a packet.
        """
        self._buffer += data
        packets = []
        while True:
            start = self._buffer.find(self.header)
            if start < 0:
                # Keep a possible partial header at the end for the next chunk.
                del self._buffer[: max(0, len(self._buffer) - len(self.header) + 1)]
                return packets
            del self._buffer[:start]
            if len(self._buffer) < self.prefix:
                return packets
            total = self._frame_length(self._buffer)
            if total is None:
                del self._buffer[:1]
                continue
            if len(self._buffer) < total:
                return packets
            raw = bytes(self._buffer[:total])
            del self._buffer[:total]
            packets.append(self._decode(raw))

    def _frame_length(self, buffer: bytearray) -> int | None:
        raise NotImplementedError

    def _decode(self, raw: bytes) -> Instruction:
        raise NotImplementedError


class Protocol2Parser(_StreamParser):
    """Streaming finder of Protocol 2.0 instruction packets (FF FF FD 00, id, length, ...).

    The stuffed sequence FF FF FD FD inside a packet never matches the header.
    """

    header = _HEADER2
    prefix = 7

    def _frame_length(self, buffer: bytearray) -> int | None:
        length = buffer[5] | buffer[6] << 8
        return 7 + length if 3 <= length <= _MAX_PARAMS else None

    def _decode(self, raw: bytes) -> Instruction:
        crc = raw[-2] | raw[-1] << 8
        intact = crc16(memoryview(raw)[:-2]) == crc
        # removeStuffing looks for FF FF FD FD from the length field up to CRC_L.
        if not intact or raw.find(_STUFFED, 5, len(raw) - 1) < 0:
            return Instruction(raw[4], raw[7], raw[8:-2], intact)
        packet = _P2.removeStuffing(list(raw))
        length = packet[5] | packet[6] << 8
        return Instruction(raw[4], raw[7], bytes(packet[8 : 8 + length - 3]), intact)


class Protocol1Parser(_StreamParser):
    """Streaming finder of Protocol 1.0 instruction packets (FF FF, id, length, inst, ...)."""

    header = _HEADER1
    prefix = 4

    def _frame_length(self, buffer: bytearray) -> int | None:
        # A third FF means the header starts one byte later (ID 0xFF is not valid).
        servo_id, length = buffer[2], buffer[3]
        return 4 + length if servo_id != 0xFF and length >= 2 else None

    def _decode(self, raw: bytes) -> Instruction:
        intact = checksum1(raw[2:-1]) == raw[-1]
        return Instruction(raw[2], raw[4], raw[5:-1], intact)
