"""Servo ID lists as people write them (``1,2,5-8``), for the command line and the simulator."""

from __future__ import annotations

__all__ = ["MAX_ID", "parse_ids"]

MAX_ID = 252  # 253-255 are reserved or broadcast (ROBOTIS e-manual, Protocol 2.0, ID)


def parse_ids(text: str) -> tuple[int, ...]:
    """Parse ``1,2,5-8`` into servo IDs, in the order written.

    Parameters
    ----------
    text : str
        Comma-separated IDs and inclusive ranges ``LOW-HIGH``; spaces around parts are ignored.

    Returns
    -------
    tuple of int
        The IDs, each 0-252, none repeated.

    Raises
    ------
    ValueError
        One line naming the bad part: not an ID or range, outside 0-252, given twice, or none.
    """
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        try:
            span = range(int(low), int(high) + 1) if dash else [int(low)]
        except ValueError:
            raise ValueError(f"ids: {part!r} is not an ID or a range like 1-12") from None
        for servo_id in span:
            if not 0 <= servo_id <= MAX_ID:
                raise ValueError(f"ids: servo id {servo_id} is outside 0-{MAX_ID}")
            if servo_id in ids:
                raise ValueError(f"ids: servo id {servo_id} is given twice")
            ids.append(servo_id)
    if not ids:
        raise ValueError("ids: no servo IDs given")
    return tuple(ids)
