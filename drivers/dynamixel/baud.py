"""Dynamixel baud rates: the standard rates, the order a search tries them in, and the Baud Rate
register value of a rate for each model family.

From the ROBOTIS e-manual:

- X series, MX on Protocol 2.0 (include ``control_table_baudrate_2``): values 0-7 are 9 600,
  57 600 (default), 115 200, 1 M, 2 M, 3 M, 4 M, 4.5 M bps; XL330/XC330 stop at 6 (4 M),
  XL-320 at 3 (1 M).
- P / PRO series and the Y series' Baud Rate (Bus) (``control_table_8_baudrate_pro``): the same
  values 0-7, and 8 = 10.5 M.
- AX and MX on Protocol 1.0 (include ``control_table_baudrate``, ``docs/en/dxl/mx/mx-28``):
  2 000 000 / (value + 1) bps; the tabled values are 1 (1 M), 3 (500 000), 4 (400 000),
  7 (250 000), 9 (200 000), 16 (115 200), 34 (57 600), 103 (19 200), 207 (9 600); MX adds
  250 = 2.25 M, 251 = 2.5 M, 252 = 3 M.

"Less than 3% of the baud rate error margin will not affect UART communication": a rate matches
a register value within 3%.
"""

from __future__ import annotations

from drivers.control_table import ModelTable

__all__ = [
    "BAUDRATES",
    "SEARCH_ORDER",
    "baud_item",
    "check_baudrate",
    "register_value",
]

TOLERANCE = 0.03
_X_TABLE = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)
_PRO_TABLE = (*_X_TABLE, 10_500_000)
# The nominal rates of the Protocol 1.0 table's values 1, 3, 4, 7, 9, 16, 34, 103, 207.
_P1_NOMINAL = (1_000_000, 500_000, 400_000, 250_000, 200_000, 115200, 57600, 19200, 9600)
_MX1_HIGH = {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}

#: Every rate a Dynamixel's Baud Rate table lists (10.5 M: P series only), ascending.
BAUDRATES: tuple[int, ...] = tuple(sorted({*_PRO_TABLE, *_P1_NOMINAL, *_MX1_HIGH.values()}))
#: The order a search tries the rates in: the factory rates first (57 600: X series and MX;
#: 1 M: AX, XL-320), then the X-series rates users pick, then the rest of the Protocol 1.0 table.
SEARCH_ORDER: tuple[int, ...] = (
    57600, 1_000_000, 115200, 2_000_000, 3_000_000, 4_000_000, 4_500_000, 9600,
    500_000, 400_000, 250_000, 200_000, 19200, 2_250_000, 2_500_000,
)  # fmt: skip
# Rates dynamixel-sdk's PortHandler names, which a --baudrate may give as well (pyserial sets any
# of them; the SDK refuses the others, 4.5 M included, which UrlPortHandler accepts).
_SDK_RATES = (38400, 230400, 460800, 576000, 921600, 1_152_000, 3_500_000)


def check_baudrate(baudrate: int) -> int:
    """Return ``baudrate`` if it is a Dynamixel rate (or one dynamixel-sdk names).

    Raises
    ------
    ValueError
        One line listing the Dynamixel rates.
    """
    if baudrate not in BAUDRATES and baudrate not in _SDK_RATES:
        listed = ", ".join(str(r) for r in BAUDRATES)
        raise ValueError(f"baud rate {baudrate} is not supported; use one of {listed}")
    return baudrate


def baud_item(model: ModelTable) -> str:
    """The name of the model's Baud Rate item (the Y series calls it Baud Rate (Bus)).

    Raises
    ------
    ValueError
        If its control table has none.
    """
    for name in ("Baud Rate", "Baud Rate (Bus)"):
        if model.has(name):
            return name
    raise ValueError(f"{model.name} has no Baud Rate item")


def _table(model: ModelTable) -> dict[int, float]:
    name = model.name
    if model.protocol == 1:
        rates = {v: 2_000_000 / (v + 1) for v in range(250 if name.startswith("MX") else 255)}
        return rates | (_MX1_HIGH if name.startswith("MX") else {})
    if name.startswith("XL320"):
        return dict(enumerate(_X_TABLE[:4]))
    if name.startswith(("XL330", "XC330")):
        return dict(enumerate(_X_TABLE[:7]))
    if name.startswith(("X", "2X", "MX")):
        return dict(enumerate(_X_TABLE))
    return dict(enumerate(_PRO_TABLE))


def register_value(model: ModelTable, baudrate: float) -> int:
    """The Baud Rate register value that sets ``model`` to ``baudrate``.

    Raises
    ------
    ValueError
        If the model has no value within 3% of ``baudrate`` (one line listing its rates).
    """
    table = _table(model)
    value = min(table, key=lambda v: abs(table[v] - baudrate))
    if abs(table[value] - baudrate) <= TOLERANCE * table[value]:
        return value
    shown = sorted({round(r) for r in table.values()} & set(BAUDRATES))
    raise ValueError(
        f"{model.name} cannot run at {baudrate:g} baud; its rates: "
        + ", ".join(str(r) for r in shown)
    )
