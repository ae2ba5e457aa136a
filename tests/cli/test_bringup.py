"""Bring-up as a user runs it: ``ports``, ``scan``, ``setup`` and ``reboot`` end to end, on
``trajgen sim-bus`` pty bridges through real pyserial, with a pty as the user's terminal."""

import os
import time

import pytest
import serial.tools.list_ports
from serial.tools.list_ports_common import ListPortInfo

import trajgen.bringup.ports
import trajgen.cli
from drivers.dynamixel.search import search_seconds
from tests.cli.terminal import sim_bus, terminal
from tests.conftest import run_cli

ARM = """\
units: deg
baudrate: 1000000
endpoints: rest
joints:
  - {name: pan, id: 1, model: XL430-W250}
  - {name: tilt, id: 2, offset: 10, inverted: true}
  - {name: elbow, id: 3, model: 1060}
waypoints:
  - {t: 0, q: [0, 0, 0]}
  - {t: 1, q: [10, 10, 10]}
"""


def rows(stdout):
    """The table's rows, split (after the heading and the header line)."""
    return [line.split() for line in stdout.splitlines()[2:]]


def restamp(path, text):
    path.write_text(text)
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))  # a new stamp, however fast


# -- ports ------------------------------------------------------------------------------------


def port_info(device, vid=None, pid=None, serial_number=None, description="n/a"):
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid, info.serial_number, info.description = vid, pid, serial_number, description
    return info


def test_ports_marks_known_adapters_and_a_slow_latency_timer(monkeypatch, tmp_path, capsys):
    (tmp_path / "ttyUSB0").mkdir()
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("16\n")
    (tmp_path / "ttyUSB1").mkdir()
    (tmp_path / "ttyUSB1" / "latency_timer").write_text("1\n")
    listed = [
        port_info("/dev/ttyUSB0", 0x0403, 0x6014, "FT6RW7XA", "USB <-> Serial Converter"),
        port_info("/dev/ttyUSB1", 0x0403, 0x6001, "A50285BI", "FT232R USB UART"),
        port_info("/dev/ttyACM0", 0x2F5D, 0x2202, "E4AB", "OpenRB"),
        port_info("/dev/ttyUSB2", 0x1A86, 0x7523, None, "USB Serial"),
        port_info("/dev/ttyS0"),
    ]
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda *a, **k: listed)
    monkeypatch.setattr("drivers.dynamixel.adapters.USB_SERIAL_SYSFS", str(tmp_path))
    assert trajgen.cli.main(["ports"]) == 0
    openrb, ttys0, u2d2, u2d2_latency, ft232r, ft232r_latency, ch340 = (
        capsys.readouterr().out.splitlines()
    )
    assert openrb.split()[:3] == ["/dev/ttyACM0", "2F5D:2202", "E4AB"]
    assert openrb.endswith("OpenRB  [ROBOTIS OpenRB-150]") and ttys0.split()[:3] == [
        "/dev/ttyS0", "-", "-"]  # fmt: skip
    assert u2d2.split()[:3] == ["/dev/ttyUSB0", "0403:6014", "FT6RW7XA"]
    assert u2d2.endswith("USB <-> Serial Converter  [ROBOTIS U2D2 (FTDI FT232H)]")
    assert u2d2_latency.split()[:4] == ["latency", "timer", "16", "ms:"]
    assert u2d2_latency.endswith(f"for 1 ms: echo 1 | sudo tee {tmp_path}/ttyUSB0/latency_timer")
    assert ft232r.endswith("[FTDI FT232R (USB2Dynamixel and others)]")
    assert ft232r_latency.split()[:4] == ["latency", "timer", "1", "ms:"]
    assert ft232r_latency.endswith("good") and ch340.endswith("[CH340 USB-serial]")


def test_ports_with_none_says_what_to_check(monkeypatch, capsys):
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda *a, **k: [])
    assert trajgen.cli.main(["ports"]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith("trajgen: no serial ports found: plug in the USB adapter")


def test_ports_wait_prints_the_port_that_appears(monkeypatch, capsys):
    u2d2 = port_info("/dev/ttyUSB0", 0x0403, 0x6014, "FT6RW7XA", "USB <-> Serial Converter")
    calls = iter([[], [], [u2d2]])
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda *a, **k: next(calls))
    monkeypatch.setattr(trajgen.bringup.ports, "POLL_S", 0.01)
    assert trajgen.cli.main(["ports", "--wait"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "no serial ports now" and out[1] == "appeared:"
    assert out[2].split()[:2] == ["/dev/ttyUSB0", "0403:6014"] and "U2D2" in out[2]


# -- scan -------------------------------------------------------------------------------------


def test_scan_finds_a_new_servo_at_its_factory_rate_over_a_pty():
    with sim_bus("--ids", "1", "--baud", "factory", "--pos", "0.5") as path:
        proc = run_cli("scan", "--port", path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"{path}: 1 servo found at any of 15 baud rates")
    ((baud, proto, servo_id, name, number, firmware, rad, _, deg, *_, status),) = rows(proc.stdout)
    assert (baud, proto, servo_id, name, number) == ("57600", "2.0", "1", "XL430-W250", "(1060)")
    assert abs(float(rad) - 0.5) < 2e-3 and proc.stdout.rstrip().endswith("no error")


def test_scan_reports_servos_at_several_rates_and_protocols_with_a_warning():
    port = "sim://?ids=1*2,2&model=1060,12,1060&baud=factory"  # XL430s at 57 600, an AX at 1 M
    proc = run_cli("scan", "--port", port)
    assert proc.returncode == 0, proc.stderr
    assert [r[:4] for r in rows(proc.stdout)] == [
        ["57600", "2.0", "1", "XL430-W250"],
        ["57600", "2.0", "2", "XL430-W250"],
        ["1000000", "1.0", "1", "AX-12A"],
    ]
    assert proc.stderr == (
        "trajgen: warning: the servos answer at 2 settings (57600 baud, Protocol 2.0; 1000000 "
        "baud, Protocol 1.0): a bus runs at one baud rate and one protocol; give every servo "
        "the same with trajgen setup\n"
    )


def test_scan_with_nothing_there_exits_1_with_what_to_check():
    proc = run_cli("scan", "--port", "sim://?ids=1&fault=silence:1")
    assert proc.returncode == 1 and proc.stdout == "" and proc.stderr.count("\n") == 1
    for hint in ("power", "cable", "TTL / RS-485", "trajgen ports"):
        assert hint in proc.stderr


def test_scan_names_who_collides_at_one_id():
    proc = run_cli("scan", "--port", "sim://?ids=1*2,3&baud=factory", "--protocol", "2")
    assert proc.returncode == 1
    first, second = rows(proc.stdout)
    assert first[2] == "1" and "more than one servo may answer at this id" in " ".join(first)
    assert second[2:4] == ["3", "XL430-W250"]


def test_scan_file_shows_joints_in_the_file_units_and_calibration(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    port = "sim://?ids=1,2,3&pos=2:0.5&baud=1000000"
    proc = run_cli("scan", "--port", port, "--file", arm)
    assert proc.returncode == 0, proc.stderr
    table = rows(proc.stdout)
    assert [r[:4] for r in table] == [["1000000", proto, str(i), joint] for proto, i, joint in (
        ("2.0", 1, "pan"), ("2.0", 2, "tilt"), ("2.0", 3, "elbow"))]  # fmt: skip
    tilt = table[1]  # joint = 10 deg - servo angle (0.5 rad)
    assert float(tilt[7]) == pytest.approx(10 - 28.6479, abs=0.1) and tilt[8] == "deg"
    proc = run_cli("scan", "--port", "sim://?ids=1,3&model=1060,3:1020", "--file", arm)
    assert proc.returncode == 1
    assert "trajgen: joint 'tilt' (id 2): no servo answered" in proc.stderr
    assert "joint 'elbow' (id 3): the file names model 1060, the servo is a XM430-W350" in (
        proc.stderr
    )


def test_scan_says_how_long_a_slow_latency_timer_makes_it(monkeypatch, capsys):
    monkeypatch.setattr("drivers.dynamixel.backend.latency_timer_ms", lambda port: 16.0)
    assert trajgen.cli.main(["scan", "--port", "sim://?ids=1&baud=factory", "--protocol", "2"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("trajgen: the latency timer of sim://?ids=1&baud=factory is 16 ms:")
    estimate = search_seconds(16.0, protocols=[2])
    assert f"this search takes about {estimate:.1f} s (" in err and 1 < estimate < 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--ids", "1-300"), "--ids: servo id 253 is outside 0-252"),
        (("--baudrate", "12345"), "--baudrate: baud rate 12345 is not supported"),
        (("--file", "missing.yaml"), "missing.yaml: no such file"),
    ],
)
def test_scan_bad_input_is_one_line_and_exit_2(args, message):
    proc = run_cli("scan", "--port", "sim://?ids=1", *args)
    assert proc.returncode == 2 and proc.stderr.startswith(f"trajgen: error: {message}")
    assert proc.stderr.count("\n") == 1


# -- setup ------------------------------------------------------------------------------------


def test_setup_gives_a_new_servo_its_id_and_rate_and_scan_finds_it_again():
    with sim_bus("--ids", "1", "--baud", "factory") as path:
        with terminal("setup", "--port", path, "--id", "3", "--baudrate", "1000000") as user:
            user.expect("servo 1: Return Delay Time is 500 us; set it to 0")
            user.type()  # yes
            assert user.finish() == 0, user.process.stderr.read()
        assert "XL430-W250 set (id 1 -> 3, 57600 -> 1000000 baud): it answers as id 3 at " \
            "1000000 baud, Protocol 2.0" in user.output  # fmt: skip
        proc = run_cli("scan", "--port", path)
    assert proc.returncode == 0, proc.stderr
    ((baud, proto, servo_id, name, *_),) = rows(proc.stdout)
    assert (baud, proto, servo_id, name) == ("1000000", "2.0", "3", "XL430-W250")


def test_setup_refuses_two_servos_at_one_id_and_writes_nothing():
    with sim_bus("--ids", "1*2", "--baud", "factory") as path:
        proc = run_cli("setup", "--port", path, "--id", "3", "--yes")
        assert proc.returncode == 2 and proc.stdout == ""
        assert proc.stderr == (
            "trajgen: error: setup needs exactly one servo connected, and more than one "
            "answers: garbled replies at 57600 baud, Protocol 2.0 (servos sharing an id answer "
            "over each other); connect only the servo to set up; nothing was written\n"
        )
        after = run_cli("scan", "--port", path, "--baudrate", "57600", "--protocol", "2")
    assert [r[2] for r in rows(after.stdout)] == ["1"] and "corrupt reply" in after.stdout


def test_setup_refuses_several_servos_naming_them():
    proc = run_cli("setup", "--port", "sim://?ids=1,4&baud=factory", "--id", "3", "--yes")
    assert proc.returncode == 2
    assert "more than one answers: id 1 XL430-W250 at 57600 baud, Protocol 2.0; id 4 " in (
        proc.stderr
    )


def test_setup_without_a_terminal_or_yes_refuses_before_sending():
    proc = run_cli("setup", "--port", "sim://?ids=1", "--id", "3", stdin=open(os.devnull))
    assert proc.returncode == 2 and proc.stderr == (
        "trajgen: error: setup asks before it changes a servo, and stdin is no terminal; run "
        "it in a terminal, or give --yes to answer yes\n"
    )


def test_setup_sets_streaming_settings_only_where_confirmed():
    with sim_bus("--ids", "1", "--baud", "factory") as path:
        with terminal("setup", "--port", path, "--id", "1") as user:
            user.expect("Return Delay Time is 500 us")
            user.type("n")
            assert user.finish() == 0, user.process.stderr.read()
        assert "its id, rate and protocol were already so" not in user.output  # 57600 -> 1 M
        proc = run_cli("scan", "--port", path, "--baudrate", "1000000", "--protocol", "2")
        assert [r[2] for r in rows(proc.stdout)] == ["1"]


def test_setup_file_plugs_one_servo_at_a_time_then_scans_the_chain(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    plugged = tmp_path / "plugged"
    plugged.write_text("")
    # Three new servos as shipped, all id 1 at 57 600; the third's Operating Mode is velocity.
    with sim_bus("--ids", "1*3", "--baud", "factory", "--plugged", plugged) as path:
        with terminal("setup", arm, "--port", path) as user:
            user.expect("connect only 'pan' (id 1) and press Enter")
            restamp(plugged, "1")
            user.type()
            user.expect("Return Delay Time is 500 us; set it to 0")
            user.type("y")
            user.expect("connect only 'tilt' (id 2) and press Enter")
            restamp(plugged, "1,2")  # pan still connected: refused, nothing written
            user.type()
            user.expect(
                "more than one answers: id 1 XL430-W250 at 57600 baud, Protocol 2.0; id 1 "
                "XL430-W250 at 1000000 baud, Protocol 2.0; connect only the servo"
            )
            user.expect("connect only 'tilt' and press Enter to try again")
            restamp(plugged, "2")
            user.type()
            user.expect("Return Delay Time is 500 us")
            user.type()
            user.expect("connect only 'elbow' (id 3) and press Enter")
            restamp(plugged, "3")
            user.type()
            user.expect("Return Delay Time is 500 us")
            user.type()
            user.expect("connect all 3 servos and press Enter")
            restamp(plugged, "1-3")
            user.type()
            status = user.finish()
            errors = user.process.stderr.read()
    assert status == 0, errors + user.output
    table = user.output[user.output.index("3 servos found at 1000000 baud") :]
    assert [r[:4] for r in rows(table)] == [
        ["1000000", proto, str(i), joint]
        for proto, i, joint in (("2.0", 1, "pan"), ("2.0", 2, "tilt"), ("2.0", 3, "elbow"))
    ]


def test_setup_file_refuses_a_servo_of_another_model(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    proc = run_cli("setup", arm, "--port", "sim://?ids=1&model=1020&baud=factory", "--yes",
                   stdin=open(os.devnull))  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.endswith(
        "trajgen: error: joint 'pan': the file names model XL430-W250 (1060), but the servo "
        "connected is a XM430-W350 (1020); nothing was written\n"
    )


# -- reboot -----------------------------------------------------------------------------------


def test_reboot_clears_an_overload_and_shows_before_and_after():
    with sim_bus("--ids", "1,2", "--baud", "57600", "--fault", "hwerror:2=overload") as path:
        proc = run_cli("reboot", "--port", path, "--ids", "2")
        assert proc.returncode == 0, proc.stderr
        ((servo_id, name, *where, before, after1, after2),) = rows(proc.stdout)
        assert (servo_id, name, " ".join(where)) == ("2", "XL430-W250", "57600 baud, Protocol 2.0")
        assert (before, f"{after1} {after2}") == ("overload", "no error")
        again = run_cli("scan", "--port", path, "--baudrate", "57600", "--protocol", "2")
    assert again.returncode == 0, again.stdout


def test_reboot_on_protocol_1_says_to_power_cycle():
    proc = run_cli("reboot", "--port", "sim://?ids=1&protocol=1&baud=factory", "--ids", "1")
    assert proc.returncode == 2 and proc.stderr == (
        "trajgen: error: servo 1 speaks Protocol 1.0, which has no Reboot instruction: to clear "
        "a hardware error, unplug its power (or the cable) for a second and plug it in again; "
        "nothing was sent\n"
    )


def test_reboot_of_a_missing_servo_sends_nothing():
    proc = run_cli("reboot", "--port", "sim://?ids=1&baud=factory", "--ids", "1,5")
    assert proc.returncode == 2
    assert proc.stderr.startswith("trajgen: error: sim://?ids=1&baud=factory: no answer from ")


# -- the stream and the help ------------------------------------------------------------------


def test_stream_refuses_a_servo_of_another_model_before_moving(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    proc = run_cli("stream", arm, "--port", "sim://?ids=1-3&model=1060,3:1020", "--fast")
    assert proc.returncode == 2
    assert proc.stderr == (
        f"trajgen: error: {arm}:7: joint 'elbow' names model XL430-W250 (1060), but servo 3 is "
        "a XM430-W350 (1020); nothing was sent\n"
    )


@pytest.mark.parametrize(
    "command", ["validate", "sample", "plot", "stream", "ports", "scan", "setup", "reboot"]
)
def test_every_command_help_has_a_description_and_an_example(command):
    proc = run_cli(command, "--help")
    assert proc.returncode == 0
    description = proc.stdout.split("\n\n")[1]
    assert len(description) > 40 and "examples:\n  trajgen " + command in proc.stdout


def test_stream_runs_at_the_file_baudrate(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM.replace("baudrate: 1000000", "baudrate: 57600\nrate_hz: 20"))
    port = "sim://?ids=1-3&baud=57600"  # the servos hear 57 600 only
    proc = run_cli("stream", arm, "--port", port, "--fast")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("stream", arm, "--port", port, "--fast", "--baudrate", "1000000")
    assert proc.returncode == 2 and "no answer from servo id 1 (pan)" in proc.stderr
