"""Factory settings of a new servo, per model family: control-table values, baud rates, ranges.

Every value here is taken from the ROBOTIS e-manual (emanual.robotis.com), one representative
page per family, named in each entry: a family's other models differ in a few limits and gains
(e.g. XH540-V's 24 V voltage limits), which the simulator does not distinguish.

- X series on XL430 lines (XL430-W250, 2XL430, XC430, 2XC430): ``docs/en/dxl/x/xl430-w250``.
- X series with current sensing (XM/XH/XD/XW 430 and 540): ``docs/en/dxl/x/xm430-w350``.
- XL330 / XC330: ``docs/en/dxl/x/xl330-m288``; their Baud Rate stops at 6 (4 Mbps).
- MX on Protocol 2.0: ``docs/en/dxl/mx/mx-28-2``; MX on Protocol 1.0: ``docs/en/dxl/mx/mx-28``.
- AX series: ``docs/en/dxl/ax/ax-12a``; XL-320: ``docs/en/dxl/x/xl320``.
- P / PRO series and the RH-P12-RN gripper: only the baud rates (e-manual include
  ``control_table_8_baudrate_pro``, 0-8, 8 = 10.5 Mbps) and the common identity items.
- Y series: ``docs/en/dxl/y/ym070-210-m001-rh`` (limits, thresholds, gains). Its Baud Rate (Bus)
  has values 0-9; the simulator knows the rates of 0-8 (as P series) and refuses 9.

X-series Baud Rate values 0-7 are 9 600, 57 600, 115 200, 1 M, 2 M, 3 M, 4 M, 4.5 M bps
(include ``control_table_baudrate_2``); Protocol 1.0 AX/MX use 2 000 000 / (value + 1) bps, and
MX also 250 = 2.25 M, 251 = 2.5 M, 252 = 3 M (``docs/en/dxl/mx/mx-28``). "A margin of error of
less than 3% will not affect UART communication": a servo hears a port within 3% of its rate.

Present Input Voltage reads the input voltage the page recommends, and Present Temperature 25 C
(a servo at room temperature): the simulator's choices, as no page gives an "initial" value.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from drivers.control_table import ModelTable

#: Names the same item goes by in different control tables.
BAUD_ITEMS = ("Baud Rate", "Baud Rate (Bus)")
MODE_ITEMS = ("Operating Mode", "Control Mode")
VOLTAGE_ITEMS = ("Present Input Voltage", "Present Voltage")
_TEMPERATURES = ("Present Temperature", "Present Inverter Temperature", "Present Motor Temperature")

#: Relative baud-rate error a UART tolerates (ROBOTIS e-manual, Baud Rate notes).
BAUD_TOLERANCE = 0.03

_X_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000}
_X_RATES |= {6: 4_000_000, 7: 4_500_000}
_PRO_RATES = _X_RATES | {8: 10_500_000}
_X330_RATES = {value: bps for value, bps in _X_RATES.items() if value <= 6}
_XL320_RATES = {value: bps for value, bps in _X_RATES.items() if value <= 3}
_AX_RATES = {value: 2_000_000 / (value + 1) for value in range(255)}
_MX1_RATES = {value: 2_000_000 / (value + 1) for value in range(250)}
_MX1_RATES |= {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}

_GAINS = (
    "Velocity I Gain",
    "Velocity P Gain",
    "Position D Gain",
    "Position I Gain",
    "Position P Gain",
    "Feedforward 2nd Gain",
    "Feedforward 1st Gain",
)
_X_RANGES: dict[str, tuple[int, int]] = {
    "ID": (0, 252),
    "Return Delay Time": (0, 254),
    "Secondary(Shadow) ID": (0, 255),  # 253 and above switch it off
    "Secondary ID": (0, 255),
    "Moving Threshold": (0, 1023),
    "Temperature Limit": (0, 100),
    "PWM Limit": (0, 885),
    "Max Position Limit": (0, 4095),
    "Min Position Limit": (0, 4095),
    "Torque Enable": (0, 1),
    "LED": (0, 1),
    "Status Return Level": (0, 2),
    "Bus Watchdog": (0, 127),
    "Profile Acceleration": (0, 32767),
    "Profile Velocity": (0, 32767),
} | dict.fromkeys(_GAINS, (0, 16383))
_P1_RANGES: dict[str, tuple[int, int]] = {
    "ID": (0, 253),
    "Return Delay Time": (0, 254),
    "Max Torque": (0, 1023),
    "Status Return Level": (0, 2),
    "Torque Enable": (0, 1),
    "LED": (0, 1),
    "Moving Speed": (0, 2047),
    "Torque Limit": (0, 1023),
    "Punch": (0, 1023),
    "Lock": (0, 1),
    "Goal Acceleration": (0, 254),
}


class Family:
    """What the servos of one model family share when new.

    Parameters
    ----------
    name : str
        Short name, e.g. ``"x430"``.
    source : str
        The e-manual page the values come from.
    rates : Mapping[int, float]
        Baud Rate register value -> bits per second.
    values : Mapping[str, int]
        Factory value of each control-table item the family sets (items a model lacks are
        skipped).
    ranges : Mapping[str, tuple[int, int] | frozenset[int]]
        Accepted values per item: an inclusive range or a set. A write outside is refused with a
        Data Range Error.
    volts : float
        Input voltage Present Input Voltage reads.
    volt_unit : float
        Volts per unit of the voltage items.
    """

    def __init__(
        self,
        name: str,
        source: str,
        rates: Mapping[int, float],
        values: Mapping[str, int],
        ranges: Mapping[str, tuple[int, int] | frozenset[int]],
        volts: float,
        volt_unit: float = 0.1,
    ) -> None:
        self.name = name
        self.source = source
        self.rates = MappingProxyType(dict(rates))
        self.values = MappingProxyType(dict(values))
        self.ranges = MappingProxyType(dict(ranges) | {"Baud Rate": frozenset(rates)})
        self.volts = volts
        self.volt_unit = volt_unit

    def baud(self, value: int) -> float | None:
        """Bits per second of a Baud Rate register value (None: not a value the model has)."""
        return self.rates.get(value)

    def value_for(self, bps: float) -> int | None:
        """The Baud Rate register value closest to ``bps``, if it is within tolerance."""
        value = min(self.rates, key=lambda v: abs(self.rates[v] - bps))
        return value if matches(self.rates[value], bps) else None


def matches(servo_bps: float, port_bps: float) -> bool:
    """Whether a servo at ``servo_bps`` understands a port at ``port_bps``."""
    return abs(servo_bps - port_bps) <= BAUD_TOLERANCE * servo_bps


_X_COMMON = {
    "Baud Rate": 1,
    "Return Delay Time": 250,
    "Drive Mode": 0,
    "Operating Mode": 3,
    "Secondary(Shadow) ID": 255,
    "Secondary ID": 255,
    "Protocol Type": 2,
    "Moving Threshold": 10,
    "PWM Limit": 885,
    "Shutdown": 52,
    "Status Return Level": 2,
}

_FAMILIES = {
    "xl430": Family(
        "xl430",
        "docs/en/dxl/x/xl430-w250",
        _X_RATES,
        _X_COMMON
        | {"Temperature Limit": 72, "Max Voltage Limit": 140, "Min Voltage Limit": 60}
        | {"Velocity Limit": 265}
        | dict(zip(_GAINS, (1000, 100, 4000, 0, 640, 0, 0), strict=True)),
        _X_RANGES
        | {"Max Voltage Limit": (60, 140), "Min Voltage Limit": (60, 140)}
        | {"Velocity Limit": (0, 1023), "Protocol Type": frozenset({1, 2})},
        volts=11.1,
    ),
    "x430": Family(
        "x430",
        "docs/en/dxl/x/xm430-w350",
        _X_RATES,
        _X_COMMON
        | {"Temperature Limit": 80, "Max Voltage Limit": 160, "Min Voltage Limit": 95}
        | {"Current Limit": 1193, "Acceleration Limit": 32767, "Velocity Limit": 350}
        | dict(zip(_GAINS, (1920, 100, 0, 0, 800, 0, 0), strict=True)),
        _X_RANGES
        | {"Max Voltage Limit": (95, 160), "Min Voltage Limit": (95, 160)}
        | {"Velocity Limit": (0, 1023), "Protocol Type": frozenset({1, 2})},
        volts=12.0,
    ),
    "x330": Family(
        "x330",
        "docs/en/dxl/x/xl330-m288",
        _X330_RATES,
        _X_COMMON
        | {"Temperature Limit": 70, "Max Voltage Limit": 70, "Min Voltage Limit": 35}
        | {"Current Limit": 1750, "Velocity Limit": 445, "PWM Slope": 140, "Shutdown": 53}
        | dict(zip(_GAINS, (1600, 180, 0, 0, 400, 0, 0), strict=True)),
        _X_RANGES
        | {"Max Voltage Limit": (31, 70), "Min Voltage Limit": (31, 70)}
        | {"Velocity Limit": (0, 2047), "Current Limit": (0, 1750), "PWM Slope": (1, 255)}
        | {"Protocol Type": frozenset({2, 20, 21, 22})},
        volts=5.0,
    ),
    "mx2": Family(
        "mx2",
        "docs/en/dxl/mx/mx-28-2",
        _X_RATES,
        _X_COMMON
        | {"Temperature Limit": 80, "Max Voltage Limit": 160, "Min Voltage Limit": 95}
        | {"Acceleration Limit": 32767, "Velocity Limit": 380}
        | dict(zip(_GAINS, (1920, 100, 0, 0, 850, 0, 0), strict=True)),
        _X_RANGES
        | {"Max Voltage Limit": (95, 160), "Min Voltage Limit": (95, 160)}
        | {"Protocol Type": frozenset({1, 2})},
        volts=12.0,
    ),
    "mx1": Family(
        "mx1",
        "docs/en/dxl/mx/mx-28",
        _MX1_RATES,
        {"Baud Rate": 34, "Return Delay Time": 250, "Temperature Limit": 80}
        | {"Min Voltage Limit": 60, "Max Voltage Limit": 160, "Max Torque": 1023}
        | {"Status Return Level": 2, "Alarm LED": 36, "Shutdown": 36, "Resolution Divider": 1}
        | {"P Gain": 32, "Torque Limit": 1023},
        _P1_RANGES | {"CW Angle Limit": (0, 4095), "CCW Angle Limit": (0, 4095)},
        volts=12.0,
    ),
    "ax": Family(
        "ax",
        "docs/en/dxl/ax/ax-12a",
        _AX_RATES,
        {"Baud Rate": 1, "Return Delay Time": 250, "Temperature Limit": 70}
        | {"Min Voltage Limit": 60, "Max Voltage Limit": 140, "Max Torque": 1023}
        | {"Status Return Level": 2, "Alarm LED": 36, "Shutdown": 36, "Torque Limit": 1023}
        | {"CW Compliance Margin": 1, "CCW Compliance Margin": 1}
        | {"CW Compliance Slope": 32, "CCW Compliance Slope": 32, "Punch": 32},
        _P1_RANGES | {"CW Angle Limit": (0, 1023), "CCW Angle Limit": (0, 1023)},
        volts=11.1,
    ),
    "xl320": Family(
        "xl320",
        "docs/en/dxl/x/xl320",
        _XL320_RATES,
        {"Baud Rate": 3, "Return Delay Time": 250, "Control Mode": 2, "Temperature Limit": 65}
        | {"Min Voltage Limit": 60, "Max Voltage Limit": 90, "Max Torque": 1023}
        | {"Status Return Level": 2, "Shutdown": 3, "P Gain": 32, "Torque Limit": 1023}
        | {"Punch": 32},
        {"ID": (0, 252), "Return Delay Time": (0, 254), "Control Mode": frozenset({1, 2})}
        | {"Temperature Limit": (0, 150), "Min Voltage Limit": (50, 250)}
        | {"Max Voltage Limit": (50, 250), "Max Torque": (0, 1023), "Status Return Level": (0, 2)}
        | {"Shutdown": (0, 7), "Torque Enable": (0, 1), "LED": (0, 7), "D Gain": (0, 254)}
        | {"I Gain": (0, 254), "P Gain": (0, 254), "Moving Speed": (0, 2047)}
        | {"Torque Limit": (0, 1023), "Punch": (0, 1023)},
        volts=7.4,
    ),
    "pro": Family(
        "pro",
        "_includes/en/dxl/control_table_8_baudrate_pro",
        _PRO_RATES,
        {"Baud Rate": 1, "Return Delay Time": 250, "Operating Mode": 3, "Secondary ID": 255}
        | {"Protocol Type": 2, "Status Return Level": 2},
        {"ID": (0, 252), "Return Delay Time": (0, 254), "Torque Enable": (0, 1)}
        | {"Status Return Level": (0, 2), "Protocol Type": frozenset({1, 2})},
        volts=24.0,
    ),
    "y": Family(
        "y",
        "docs/en/dxl/y/ym070-210-m001-rh",
        _PRO_RATES,
        {"Baud Rate (Bus)": 1, "Return Delay Time": 250, "Secondary(Shadow) ID": 255}
        | {"Protocol Type": 2, "Status Return Level": 2, "Operating Mode": 3}
        | {"In-Position Threshold": 1000, "Moving Threshold": 1000}
        | {"Inverter Temperature Limit": 80, "Motor Temperature Limit": 80}
        | {"Max Voltage Limit": 320, "Min Voltage Limit": 160, "PWM Limit": 1000}
        | {"Current Limit": 2080, "Acceleration Limit": 44000, "Velocity Limit": 550000}
        | {"Electronic GearRatio Numerator": 1, "Electronic GearRatio Denominator": 1}
        | {"Safe Stop Time": 200, "Overexcitation Voltage": 100}
        | {"Velocity I Gain": 2446559, "Velocity P Gain": 24778, "Position D Gain": 9090}
        | {"Position P Gain": 6283185},
        {"ID": (0, 252), "Return Delay Time": (0, 254), "Status Return Level": (0, 2)}
        | {"Operating Mode": (0, 3), "Protocol Type": frozenset({2}), "Torque Enable": (0, 1)}
        | {"LED": (0, 1), "Bus Watchdog": (0, 127)},
        volts=24.0,
        volt_unit=0.01,
    ),
}
_BY_PREFIX = (
    ("XL430", "xl430"),
    ("2XL430", "xl430"),
    ("XC430", "xl430"),
    ("2XC430", "xl430"),
    ("XL330", "x330"),
    ("XC330", "x330"),
    ("XL320", "xl320"),
    ("AX-", "ax"),
    ("YM", "y"),
    ("X", "x430"),
)


def family(model: ModelTable) -> Family:
    """The family whose factory settings a model has."""
    name = model.name
    if name.startswith("MX-"):
        return _FAMILIES["mx2" if model.protocol == 2 else "mx1"]
    for prefix, key in _BY_PREFIX:
        if name.startswith(prefix):
            return _FAMILIES[key]
    return _FAMILIES["pro"]  # P / PRO series and the RH-P12-RN share the P-series rates


def _operating_modes(model: ModelTable) -> frozenset[int]:
    # X / MX(2.0) / P pages: models that sense current (those with a Goal Current item) add
    # Current Control (0) and Current-based Position (5) to Velocity, Position, Extended
    # Position and PWM (1, 3, 4, 16).
    return frozenset({0, 1, 3, 4, 5, 16} if "Goal Current" in model.items else {1, 3, 4, 16})


def ranges(model: ModelTable) -> dict[str, tuple[int, int] | frozenset[int]]:
    """Accepted values of the model's items that have a known range, by exact item name."""
    fam = family(model)
    accepted = dict(fam.ranges)
    if "Operating Mode" in model.items and "Operating Mode" not in accepted:
        accepted["Operating Mode"] = _operating_modes(model)
    baud = next((name for name in BAUD_ITEMS if name in model.items), None)
    if baud is not None:
        accepted[baud] = accepted.pop("Baud Rate")
    return {name: allowed for name, allowed in accepted.items() if name in model.items}


def factory_values(model: ModelTable) -> dict[str, int]:
    """Factory value of each item of ``model`` that the family's page gives (ID, model number,
    positions and limits derived from the position range are the servo's to set)."""
    fam = family(model)
    values = {name: value for name, value in fam.values.items() if name in model.items}
    voltage = next((name for name in VOLTAGE_ITEMS if name in model.items), None)
    if voltage is not None:
        values[voltage] = round(fam.volts / fam.volt_unit)
    for name in _TEMPERATURES:
        if name in model.items:
            values[name] = 25
    return values


def baud_item(model: ModelTable) -> str | None:
    """Name of the model's Baud Rate item, None if its table has none."""
    return next((name for name in BAUD_ITEMS if name in model.items), None)


def mode_item(model: ModelTable) -> str | None:
    """Name of the model's Operating Mode item (XL-320: Control Mode), None if none."""
    return next((name for name in MODE_ITEMS if name in model.items), None)


def power_up_values(
    model: ModelTable, servo_id: int, firmware_version: int, goal: int
) -> dict[str, int]:
    """Every item a new servo sets: identity, factory values, position limits spanning the
    model's range (ROBOTIS e-manual, Min/Max Position Limit, CW/CCW Angle Limit) and the goal."""
    values = {"Model Number": model.number, "Firmware Version": firmware_version}
    values |= factory_values(model)
    values |= {"ID": servo_id, "Goal Position": goal}
    values |= {"Max Position Limit": model.max_value, "Min Position Limit": model.min_value}
    values |= {"CW Angle Limit": model.min_value, "CCW Angle Limit": model.max_value}
    return {name: value for name, value in values.items() if name in model.items}
