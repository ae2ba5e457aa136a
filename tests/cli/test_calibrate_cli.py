"""``trajgen calibrate`` as a user runs it: on a pty, Enter pressed at each prompt, while a
scripted hand (a keyframe file the simulator re-reads) turns the free servos."""

import difflib
import math
import os
import signal
import subprocess
import sys

import pytest

from drivers.dynamixel import DynamixelBus
from tests.cli.pty_terminal import PtyCommand
from tests.conftest import ROOT, run_cli
from trajgen.config import load_plan

ARM = """\
# A three-joint test arm.
units: deg
endpoints: rest
joints:
  - name: base         # turns on a bearing
    id: 1
    limits: {min: -150, max: 150, velocity: 90, acceleration: 360}
  - name: shoulder
    id: 2
    limits: {min: -90, max: 90, velocity: 60}   # mounted upside down
  # the elbow has no calibration yet
  - name: elbow
    id: 3

waypoints:
  - {t: 0.0, q: [0, 0, 0]}        # home
  - {t: 2.0, q: [30, -20, 40]}
  - {t: 4.0, q: [0, 0, 0]}        # home
"""
#: How the servos are really mounted: joint name -> (id, offset deg, inverted).
MOUNTED = {"base": (1, 0.0, False), "shoulder": (2, 30.0, True), "elbow": (3, -45.0, False)}
#: Where the hand takes the joints in step 3 (deg).
LOW = {"base": -100.0, "shoulder": -60.0, "elbow": -90.0}
HIGH = {"base": 120.0, "shoulder": 80.0, "elbow": 100.0}
HOME = {"base": 0.0, "shoulder": 0.0, "elbow": 0.0}
#: An X-series tick, deg: what a measured offset may be off by (twice, with rounding).
TICK = 360 / 4096


class Hand:
    """The keyframe file the simulator reads: holds each joint at a pose given in the file's
    units, turned into servo rad through the true mounting."""

    def __init__(self, path, mounted=MOUNTED, units="deg", home=HOME):
        self.path, self.mounted, self.writes = path, mounted, 0
        self.radians = math.radians if units == "deg" else float
        self.hold(home)

    def hold(self, pose):
        rows = ["t,id,rad", "#" * (self.writes + 1)]  # grows: the simulator sees every write
        for name, q in pose.items():
            servo_id, offset, inverted = self.mounted[name]
            servo = (-1 if inverted else 1) * (q - offset)
            rows.append(f"0,{servo_id},{self.radians(servo)!r}")
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text("\n".join(rows) + "\n")
        os.replace(tmp, self.path)
        self.writes += 1


def moved(pose, **changes):
    return {**pose, **changes}


@pytest.fixture
def sim_bus(tmp_path):
    """A `trajgen sim-bus` pty with servos 1-3 turned by a Hand; yields (path, hand)."""
    hand = Hand(tmp_path / "hand.csv")
    server = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sim-bus", "--ids", "1-3", "--hand", hand.path],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), server.stderr.read()
        yield path, hand
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=30)


def direction_steps(cmd, hand, skip_first_elbow=False):
    """Step 2: each joint in turn 20 deg positive, the others still."""
    for name in ("base", "shoulder", "elbow"):
        cmd.expect(rf"Move '{name}' \(id \d\) in its positive direction and press Enter")
        if name == "elbow" and skip_first_elbow:
            cmd.type("\n")  # not moved: asked again
            cmd.expect(r"'elbow' \(id 3\) did not move: its servo turned \+0\.0 deg")
            cmd.expect(r"Move 'elbow' \(id 3\) in its positive direction and press Enter")
        hand.hold(moved(HOME, **{name: 20.0}))
        cmd.type("\n")
        cmd.expect(rf"'{name}' \(id \d\): servo turned [-+]20\.\d deg: ")
        hand.hold(HOME)


def range_step(cmd, hand):
    """Step 3: every joint to its low end (seen on the live line), then its high end."""
    cmd.expect("Move every joint through its whole range, then press Enter")
    hand.hold(LOW)
    cmd.expect(
        r"base -(99\.9|100\.\d)\.\.\S+  shoulder -(59\.9|60\.\d)\.\.\S+  elbow -(89\.9|90\.\d)"
    )
    hand.hold(HIGH)
    cmd.type("\n")


def test_calibrate_end_to_end_through_the_sim_bus_pty(tmp_path, sim_bus):
    port, hand = sim_bus
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", port)
    cmd.expect(r"Torque is off on every joint \(ids 1, 2, 3\)")
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\n")
    direction_steps(cmd, hand, skip_first_elbow=True)
    range_step(cmd, hand)
    cmd.expect(r"shoulder +2 +(\S+) +true +(\S+) +(\S+)")
    cmd.expect(rf"Write them into {arm} \(the original kept as {arm}.bak\)\? \[y/N\]")
    cmd.type("y\n")
    cmd.expect(f"Wrote {arm}")
    cmd.expect("Torque is off on every joint and stays off: the arm is in your hands")
    code, err = cmd.finish()
    assert code == 0 and err == "", err

    assert (tmp_path / "arm.yaml.bak").read_text() == ARM
    plan = load_plan(arm)  # the written file validates
    for joint in plan.joints:
        servo_id, offset, inverted = MOUNTED[joint.name]
        assert joint.id == servo_id
        assert joint.inverted is inverted, joint.name
        assert joint.offset == pytest.approx(offset, abs=2 * TICK), joint.name
        # Limits: the measured range less the 5 deg margin (a tick for the readings).
        assert joint.limits.min == pytest.approx(LOW[joint.name] + 5, abs=2 * TICK)
        assert joint.limits.max == pytest.approx(HIGH[joint.name] - 5, abs=2 * TICK)
    assert [j.limits.velocity for j in plan.joints] == [90, 60, None]
    assert plan.joints[0].limits.acceleration == 360

    # Only the calibration changed: every other line is the user's, comments and all.
    text = arm.read_text()
    changed = [
        line
        for line in difflib.ndiff(ARM.splitlines(), text.splitlines())
        if line.startswith(("- ", "+ "))
    ]
    assert all(
        any(key in line for key in ("limits:", "offset:", "inverted:")) for line in changed
    ), changed
    for kept in ("# A three-joint test arm.", "# turns on a bearing", "# mounted upside down",
                 "  # the elbow has no calibration yet\n  - name: elbow", "# home"):  # fmt: skip
        assert kept in text
    assert "limits: {min: -95" in text  # flow style stays flow style
    assert text.index("name: shoulder") < text.index("offset: 29.9") < text.index("elbow")

    # It streams: the hand brings the arm home (inside the new limits), then torque goes on.
    hand.hold(HOME)
    proc = run_cli("stream", arm, "--port", port, "--feedback", "5", "--max-failures", "50")
    assert proc.returncode == 0, proc.stderr
    assert "tracking error" in proc.stdout


def test_torque_that_is_on_goes_off_after_a_warning_and_stays_off(tmp_path, sim_bus):
    port, _ = sim_bus
    with DynamixelBus(port) as bus:
        bus.torque([2], True)
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", port)
    cmd.expect(r"Torque is on \(ids 2\)\. Hold the arm: it goes limp when torque goes off\. "
               r"Press Enter to turn it off")  # fmt: skip
    cmd.type("\n")
    cmd.expect(r"Torque is off on every joint \(ids 1, 2, 3\): the arm is free")
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\x03")
    code, err = cmd.finish()
    assert code == 130, err
    assert cmd.shown.rstrip().endswith("Torque is off on every joint and stays off: the arm is "
                                       "in your hands (trajgen stream turns it on).")  # fmt: skip
    with DynamixelBus(port) as bus:
        assert bus.torque_enabled([1, 2, 3]) == {1: False, 2: False, 3: False}


def sim_url(hand):
    return f"sim://?ids=1-3&hand={hand.path}"


@pytest.mark.parametrize(
    ("key", "code", "line"),
    [
        ("\x03", 130, "trajgen: stopped by SIGINT; nothing written"),  # Ctrl-C
        ("\x04", 2, "trajgen: error: the terminal's input ended (Ctrl-D); nothing written"),
    ],
)
def test_ctrl_c_or_ctrl_d_write_nothing(tmp_path, key, code, line):
    hand = Hand(tmp_path / "hand.csv")
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", sim_url(hand))
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\n")
    cmd.expect(r"Move 'base' \(id 1\) in its positive direction and press Enter")
    cmd.expect(r"servo turned \+0\.0 deg")  # the live line: polling while it waits
    cmd.type(key)
    cmd.expect("Torque is off on every joint and stays off")
    returncode, err = cmd.finish()
    assert returncode == code
    assert err.splitlines() == [line]
    assert arm.read_text() == ARM
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.yaml", "hand.csv"]


def test_without_a_terminal_it_refuses_in_one_line(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    for extra in ((), ("--yes",)):
        proc = run_cli("calibrate", arm, "--port", "sim://?ids=1-3", *extra,
                       stdin=subprocess.DEVNULL)  # fmt: skip
        assert proc.returncode == 2
        assert proc.stderr.startswith("trajgen: error: calibrate needs a terminal")
        assert proc.stderr.count("\n") == 1 and proc.stdout == ""
    assert arm.read_text() == ARM


RAD_ARM = """\
units: rad
joints:
  - {name: pan, id: 1, limits: {velocity: 2.0}}   # pan
  - {name: tilt, id: 2}
waypoints:
  - {t: 0.0, q: [0.2, -0.1]}
  - {t: 1.0, q: [0.5, 0.3]}
"""


def test_a_new_file_with_yes_a_waypoint_as_zero_pose_and_a_rad_margin(tmp_path):
    mounted = {"pan": (1, 0.5, True), "tilt": (2, -0.25, False)}
    start = {"pan": 0.2, "tilt": -0.1}  # waypoint 0
    hand = Hand(tmp_path / "hand.csv", mounted, "rad", start)
    arm = tmp_path / "pan_tilt.yaml"
    arm.write_text(RAD_ARM)
    out = tmp_path / "calibrated.yaml"
    url = f"sim://?ids=1,2&hand={hand.path}"
    cmd = PtyCommand("calibrate", arm, "--port", url, "--zero", "0", "--margin", "0.05rad",
                     "-o", out, "--yes")  # fmt: skip
    cmd.expect(r"zero pose \(waypoint 0 \(t=0 s\): pan 0\.2, tilt -0\.1 rad\)")
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\n")
    for name in ("pan", "tilt"):
        cmd.expect(rf"Move '{name}'.*and press Enter")
        hand.hold({**start, name: start[name] + 0.5})
        cmd.type("\n")
    cmd.expect("whole range, then press Enter")
    hand.hold({"pan": -1.0, "tilt": -0.8})
    cmd.expect(r"pan -(0\.99\d|1\.00\d)\.\.")
    hand.hold({"pan": 1.2, "tilt": 0.9})
    cmd.type("\n")
    cmd.expect(f"Wrote {out}")
    code, err = cmd.finish()
    assert code == 0, err
    assert "[y/N]" not in cmd.shown  # --yes answered
    assert arm.read_text() == RAD_ARM and not (tmp_path / "pan_tilt.yaml.bak").exists()
    plan = load_plan(out)
    pan, tilt = plan.joints
    tick = math.radians(2 * TICK)
    assert (pan.inverted, tilt.inverted) == (True, False)
    assert pan.offset == pytest.approx(0.5, abs=tick)
    assert tilt.offset == pytest.approx(-0.25, abs=tick)
    assert pan.limits.min == pytest.approx(-1.0 + 0.05, abs=tick)
    assert pan.limits.max == pytest.approx(1.2 - 0.05, abs=tick)
    assert tilt.limits.min == pytest.approx(-0.8 + 0.05, abs=tick)
    assert tilt.limits.max == pytest.approx(0.9 - 0.05, abs=tick)
    assert pan.limits.velocity == 2.0
    text = out.read_text()
    assert "  - {name: pan, id: 1, limits: {min: " in text and "# pan" in text
    proc = run_cli("stream", out, "--dry-run", "--fast")
    assert proc.returncode == 0, proc.stderr


def test_limits_that_would_leave_the_waypoints_outside_are_refused(tmp_path):
    hand = Hand(tmp_path / "hand.csv")
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", sim_url(hand), "--yes")
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\n")
    direction_steps(cmd, hand)
    cmd.expect("Move every joint through its whole range, then press Enter")
    hand.hold({"base": 25.0, "shoulder": -30.0, "elbow": 50.0})  # base never reaches 30
    cmd.type("\n")
    code, err = cmd.finish()
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "with these limits the file would not load" in lines[0]
    assert "joint 'base'" in lines[0] and lines[0].endswith("or change the waypoints)")
    assert arm.read_text() == ARM and not (tmp_path / "arm.yaml.bak").exists()


def test_answering_no_writes_nothing(tmp_path):
    hand = Hand(tmp_path / "hand.csv")
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", sim_url(hand))
    cmd.expect("Put the arm in its zero pose and press Enter")
    cmd.type("\n")
    direction_steps(cmd, hand)
    range_step(cmd, hand)
    cmd.expect(r"\[y/N\]")
    cmd.type("\n")
    cmd.expect("Nothing written.")
    code, err = cmd.finish()
    assert code == 0, err
    assert arm.read_text() == ARM and not (tmp_path / "arm.yaml.bak").exists()


def test_a_missing_servo_is_refused_before_torque_goes_off(tmp_path):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    cmd = PtyCommand("calibrate", arm, "--port", "sim://?ids=1,2")
    code, err = cmd.finish()
    assert code == 2
    assert (
        err
        == "trajgen: error: sim://?ids=1,2: no answer from servo id 3 (elbow); nothing was sent\n"
    )
    assert "Torque" not in cmd.shown


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--margin", "5"), "--margin takes an angle with its unit, such as 5deg or 0.1rad"),
        (("--margin=-1deg",), "--margin must be a finite angle of 0 or more"),
        (("--zero", "home"), "--zero takes zero, first, last or a waypoint index (0 to 2)"),
        (("--zero", "7"), "--zero 7: "),
        (("--port=",), "--port is empty; give a serial device"),
        (("-o", ""), "an output path cannot be empty"),
    ],
)
def test_bad_options_are_one_line_before_the_port_opens(tmp_path, args, message):
    arm = tmp_path / "arm.yaml"
    arm.write_text(ARM)
    proc = run_cli("calibrate", arm, "--port", "/dev/ttyUSB-not-there", *args)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"trajgen: error: {message}") and proc.stderr.count("\n") == 1


def test_help_describes_the_steps_with_an_example():
    proc = run_cli("calibrate", "--help")
    assert proc.returncode == 0
    assert "1. put the arm in its zero pose" in proc.stdout
    assert "example:\n  trajgen calibrate arm.yaml --port /dev/ttyUSB0" in proc.stdout
