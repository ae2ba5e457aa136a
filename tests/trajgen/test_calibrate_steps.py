"""The three hand steps on a simulated bus, with a scripted terminal and a hand in Python."""

import math
import re

import numpy as np
import pytest

import drivers.sim
from drivers.dynamixel import DynamixelBus
from drivers.errors import CommunicationError
from trajgen.calibrate.steps import MAX_POLL_FAILURES, measure
from trajgen.config import Joint

JOINTS = (Joint("pan", 1), Joint("tilt", 2))


class ScriptedTerminal:
    """Answers each wait for Enter by running the next motion of the hand, polling after it as
    the real terminal does while the user moves; a tuple of motions is made one by one."""

    def __init__(self, *motions):
        self.motions = list(motions)
        self.said, self.prompts, self.live = [], [], []

    def say(self, text=""):
        self.said.append(text)

    def wait_for_enter(self, prompt, poll=None):
        self.prompts.append(prompt)
        motions = self.motions.pop(0)
        for motion in motions if isinstance(motions, tuple) else (motions,):
            motion()
            if poll is not None:
                self.live.append(poll())

    def shown(self, text):
        return any(text in line for line in self.said)


class Arm:
    """Two servos on sim://, their joints mounted with ``offset`` (rad) and ``inverted``, held
    by a hand at joint angles ``pose`` (rad)."""

    def __init__(self, mounted, url="sim://?ids=1,2"):
        drivers.sim.register()
        self.bus = DynamixelBus(url)
        self.mounted = mounted
        self.pose = {name: 0.0 for name in mounted}
        sim = self.bus.serial.sim_bus
        for name, (servo_id, _, _) in mounted.items():
            sim.set_hand(servo_id, lambda t, name=name: self.servo(name))

    def servo(self, name):
        _, offset, inverted = self.mounted[name]
        return (-1 if inverted else 1) * (self.pose[name] - offset)

    def hold(self, **pose):
        return lambda: self.pose.update(pose)


MOUNTED = {"pan": (1, 0.4, True), "tilt": (2, -0.2, False)}


def run(arm, terminal, zero=(0.0, 0.0), margin=0.05):
    return measure(arm.bus, JOINTS, np.array(zero), "test pose", "rad", margin, terminal)


def test_an_inverted_joint_with_an_offset_and_a_plain_one():
    arm = Arm(MOUNTED)
    terminal = ScriptedTerminal(
        arm.hold(pan=0.0, tilt=0.0),  # step 1: zero pose
        arm.hold(pan=0.3),  # step 2: pan positive
        arm.hold(tilt=0.3),  # tilt positive
        # step 3: one end, seen while polling, then the other
        (arm.hold(pan=-1.0, tilt=-0.5), arm.hold(pan=1.1, tilt=0.9)),
    )
    pan, tilt = run(arm, terminal)
    tick = 2 * math.pi / 4096
    assert (pan.inverted, tilt.inverted) == (True, False)
    assert pan.offset == pytest.approx(0.4, abs=tick) and tilt.offset == pytest.approx(
        -0.2, abs=tick
    )
    assert (pan.measured_min, pan.measured_max) == pytest.approx((-1.0, 1.1), abs=tick)
    assert (tilt.min, tilt.max) == pytest.approx((-0.45, 0.85), abs=tick)
    assert terminal.shown("'pan' (id 1): servo turned -17.2 deg: inverted")
    assert terminal.shown("'tilt' (id 2): servo turned +17.2 deg: not inverted")
    shown = re.fullmatch(r"  pan (\S+)\.\.(\S+)  tilt (\S+)\.\.(\S+) rad", terminal.live[-2])
    assert [float(x) for x in shown.groups()] == pytest.approx([-1, 0.3, -0.5, 0.3], abs=tick)


def test_a_joint_that_did_not_move_is_asked_again():
    arm = Arm(MOUNTED)
    terminal = ScriptedTerminal(
        arm.hold(),
        arm.hold(pan=0.05),  # 2.9 deg: not enough
        arm.hold(pan=0.2),  # now 11 deg from where it started
        arm.hold(tilt=-0.3),  # tilt "positive" that turns its servo negative: inverted
        arm.hold(pan=-1, tilt=-1),
        arm.hold(pan=1, tilt=1),
    )
    pan, tilt = run(arm, terminal)
    assert pan.inverted is True and tilt.inverted is True
    assert (
        terminal.prompts[1]
        == terminal.prompts[2]
        == ("Move 'pan' (id 1) in its positive direction and press Enter")
    )
    assert terminal.shown("'pan' (id 1) did not move: its servo turned -2.9 deg, and needs more")


def test_a_range_too_narrow_for_the_margin_is_asked_again():
    arm = Arm(MOUNTED)
    terminal = ScriptedTerminal(
        arm.hold(),
        arm.hold(pan=0.2),
        arm.hold(tilt=0.2),
        arm.hold(pan=-0.05, tilt=-1.0),  # pan swept only 0.25 rad
        arm.hold(pan=1.0),
    )
    pan, tilt = run(arm, terminal, margin=0.2)
    assert terminal.prompts[-1] == "Move those joints through their whole range, then press Enter"
    assert terminal.shown(
        "'pan' (id 1) moved through 0.250 rad: limits need more than twice the margin (0.400 rad)"
    )
    assert pan.max == pytest.approx(0.8, abs=2e-3) and tilt.min == pytest.approx(-0.8, abs=2e-3)


def test_a_waypoint_zero_pose_sets_the_offset_from_its_values():
    arm = Arm(MOUNTED)
    arm.pose.update(pan=0.5, tilt=-0.3)
    terminal = ScriptedTerminal(
        arm.hold(),
        arm.hold(pan=0.8),
        arm.hold(tilt=0.0),
        arm.hold(pan=-1, tilt=-1),
        arm.hold(pan=1, tilt=1),
    )
    pan, tilt = run(arm, terminal, zero=(0.5, -0.3))
    assert pan.offset == pytest.approx(0.4, abs=2e-3) and tilt.offset == pytest.approx(
        -0.2, abs=2e-3
    )


def test_dropped_replies_while_polling_are_skipped():
    arm = Arm(MOUNTED, "sim://?ids=1,2&fault=silence:1/3")
    terminal = ScriptedTerminal(
        arm.hold(),
        arm.hold(pan=0.3),
        arm.hold(tilt=0.3),
        arm.hold(pan=-1, tilt=-1),
        arm.hold(pan=1, tilt=1),
    )
    pan, _ = run(arm, terminal)
    assert pan.offset == pytest.approx(0.4, abs=2e-3)


def test_a_servo_that_stays_silent_is_an_error():
    arm = Arm(MOUNTED)
    polls = []

    class Silent(ScriptedTerminal):
        def wait_for_enter(self, prompt, poll=None):
            if poll is None:
                return
            arm.bus.serial.sim_bus.inject("silence:2")
            for _ in range(MAX_POLL_FAILURES):
                polls.append(poll())

    with pytest.raises(CommunicationError, match="servo 2"):
        run(arm, Silent())
    assert polls[:-1] and all(line.endswith("no reply") for line in polls)
