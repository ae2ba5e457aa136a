"""A new simulated servo reads its e-manual factory values; every listed model starts.

Expected values are copied from the ROBOTIS e-manual control tables (Initial Value column):
XL430-W250 (docs/en/dxl/x/xl430-w250), XM430-W350 (docs/en/dxl/x/xm430-w350), MX-28 Protocol
1.0 (docs/en/dxl/mx/mx-28), AX-12A (docs/en/dxl/ax/ax-12a), XL-320 (docs/en/dxl/x/xl320).
"""

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from drivers.control_table import known_models, load_model
from drivers.sim import build_bus, sim_options
from tests.drivers.packets import p1, p1_status, p2
from tests.drivers.sim_port import sdk_port_with_clock

XL430 = {
    "Baud Rate": 1,
    "Return Delay Time": 250,
    "Operating Mode": 3,
    "Secondary(Shadow) ID": 255,
    "Protocol Type": 2,
    "Moving Threshold": 10,
    "Temperature Limit": 72,
    "Max Voltage Limit": 140,
    "Min Voltage Limit": 60,
    "PWM Limit": 885,
    "Velocity Limit": 265,
    "Max Position Limit": 4095,
    "Min Position Limit": 0,
    "Shutdown": 52,
    "Status Return Level": 2,
    "Velocity I Gain": 1000,
    "Velocity P Gain": 100,
    "Position D Gain": 4000,
    "Position P Gain": 640,
}
XM430 = {"Temperature Limit": 80, "Max Voltage Limit": 160, "Min Voltage Limit": 95}
XM430 |= {"Current Limit": 1193, "Velocity I Gain": 1920, "Position P Gain": 800}
MX28 = {"Baud Rate": 34, "Temperature Limit": 80, "Max Voltage Limit": 160, "Max Torque": 1023}
MX28 |= {
    "Torque Limit": 1023,
    "Alarm LED": 36,
    "Shutdown": 36,
    "P Gain": 32,
    "CCW Angle Limit": 4095,
}
AX12 = {"Baud Rate": 1, "Temperature Limit": 70, "Max Voltage Limit": 140, "Punch": 32}
AX12 |= {"CW Compliance Slope": 32, "CW Compliance Margin": 1, "CCW Angle Limit": 1023}
XL320 = {"Baud Rate": 3, "Control Mode": 2, "Temperature Limit": 65, "Max Voltage Limit": 90}
XL320 |= {"Shutdown": 3, "Punch": 32}


@pytest.mark.parametrize(
    "model, expected", [(1060, XL430), (1020, XM430), (29, MX28), (12, AX12), (350, XL320)]
)
def test_factory_values(model: int, expected: dict) -> None:
    servo = build_bus(sim_options(model=str(model), baud="factory")).servo(1)
    assert {name: servo.get(name) for name in expected} == expected


def test_present_voltage_and_temperature_read_like_a_powered_servo() -> None:
    xl430 = build_bus(sim_options(model="1060")).servo(1)
    assert 60 <= xl430.get("Present Input Voltage") <= 140  # within its voltage limits
    assert 0 < xl430.get("Present Temperature") < 72
    ax12 = build_bus(sim_options(model="12")).servo(1)
    assert 60 <= ax12.get("Present Voltage") <= 140


def test_realtime_tick_counts_milliseconds_modulo_32768() -> None:
    port, clock = sdk_port_with_clock("sim://?ids=1")
    ph = PacketHandler(2.0)
    start, comm, _ = ph.read2ByteTxRx(port, 1, 120)
    assert comm == COMM_SUCCESS
    clock.advance(1.234)
    assert ph.read2ByteTxRx(port, 1, 120)[0] == (start + 1234) % 32768
    clock.advance(40.0)
    assert ph.read2ByteTxRx(port, 1, 120)[0] == (start + 41234) % 32768
    assert ph.reboot(port, 1)[0] == COMM_SUCCESS
    clock.advance(0.5)
    assert ph.read2ByteTxRx(port, 1, 120)[0] == 500  # counting again from the reboot


@pytest.mark.parametrize("number", sorted(known_models()))
def test_every_model_in_the_tables_starts_and_answers(number: int) -> None:
    for baud in ("auto", "factory"):
        bus = build_bus(sim_options(model=str(number), baud=baud))
        if load_model(number).protocol == 2:
            reply = bus.feed(p2(1, 0x01))
            assert reply[4] == 1 and reply[9:11] == number.to_bytes(2, "little")
        else:
            assert bus.feed(p1(1, 0x01)) == p1_status(1)
