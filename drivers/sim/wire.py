"""What a controller receives when several servos talk at once on the half-duplex line.

Servos sharing an ID (new servos all ship as ID 1) answer the same instruction together. The
ROBOTIS e-manual only says that "packets will collide" (Protocol 1.0, Communication Overview);
the simulator models it deterministically, so that tests can rely on it: each reply is sent as
UART frames (start bit 0, eight data bits LSB first, stop bit 1; the idle line is 1), the k-th
servo (in the order the bus holds them) starts k bit times after the first, a 0 from any driver
wins (wired AND), and the controller's UART decodes the result, framing errors included. Even
identical replies come out garbled, as a bit's skew is enough.
"""

from __future__ import annotations

from collections.abc import Sequence

_FRAME = 10  # bits per byte on the wire: start, 8 data, stop


def _bits(data: bytes, delay: int, length: int) -> list[int]:
    line = [1] * length
    position = delay
    for byte in data:
        line[position] = 0
        for bit in range(8):
            line[position + 1 + bit] = (byte >> bit) & 1
        position += _FRAME
    return line


def _decode(line: list[int]) -> bytes:
    out = bytearray()
    index = 0
    while index + _FRAME <= len(line):
        if line[index]:
            index += 1
            continue
        byte = 0
        for bit in range(8):
            byte |= line[index + 1 + bit] << bit
        out.append(byte)  # a framing error still delivers the byte, as Linux UARTs do
        index += _FRAME
    return bytes(out)


def collide(replies: Sequence[bytes]) -> bytes:
    """The bytes a controller reads when ``replies`` are sent at once (one reply: itself)."""
    replies = [reply for reply in replies if reply]
    if len(replies) <= 1:
        return replies[0] if replies else b""
    length = max(len(reply) * _FRAME + k for k, reply in enumerate(replies)) + _FRAME
    lines = [_bits(reply, k, length) for k, reply in enumerate(replies)]
    wire = [min(bits) for bits in zip(*lines, strict=True)]
    return _decode(wire)
