"""Teaching by hand through the real Dynamixel backend and the simulated bus, on a simulated
clock: the torque order (goal = present before torque on), the torque put back on every way
out, keyframes and demonstrations from a scripted hand, and the file they make."""

import math

import numpy as np
import pytest

from drivers.control_table import load_model
from drivers.dynamixel import DynamixelBus
from drivers.units import Calibration
from trajgen.config import parse_plan
from trajgen.errors import ConfigError
from trajgen.fit import curve_error
from trajgen.record.capture import RawLog
from trajgen.record.joints import file_joints, servo_joints
from trajgen.record.output import (
    Provenance,
    demonstration_header,
    fitted_file,
    keyframe_file,
    keyframe_header,
)
from trajgen.record.session import RecordOptions, SetupRefused, check_servos, teach
from trajgen.record.terminal import StopFlag
from trajgen.record.torque import TorqueKeeper
from trajgen.recording import read_recording
from trajgen.stream import SimulatedClock

JOINTS = """\
units: deg
rate_hz: 100
joints:
  - {name: base, id: 1, offset: 10, limits: {min: -90, max: 90, velocity: 90}}
  - {name: elbow, id: 2, inverted: true, limits: {min: -90, max: 90}}
  - {name: wrist, id: 3}
"""
XL430 = load_model(1060)  # the simulated servos' model


class ScriptedKeys:
    """Keys typed at given times on a simulated clock; a script step may run a function
    instead (a hand moving the arm) and return no key."""

    def __init__(self, clock, script, then="q"):
        self.clock, self.script, self.then = clock, list(script), then
        self.said, self.lives = [], []

    def key(self, timeout):
        if not self.script and self.then is not None:
            return self.then  # "q": as at the end of input
        now = self.clock.now()
        if self.script and self.script[0][0] <= now + max(timeout, 0.0):
            at, action = self.script.pop(0)
            self.clock.sleep_until(at)
            return action() if callable(action) else action
        self.clock.sleep_until(now + max(timeout, 0.0))
        return None

    def live(self, text):
        self.lives.append(text)

    def say(self, text):
        self.said.append(text)

    def end_live(self):
        pass


@pytest.fixture
def plan(tmp_path):
    path = tmp_path / "arm.yaml"
    path.write_text(JOINTS)
    return file_joints(str(path))


def open_bus(plan, query="ids=1-3", clock=None):
    calibration = {
        j.id: Calibration(j.offset * plan.radians_per_unit, j.inverted) for j in plan.joints
    }
    bus = DynamixelBus(f"sim://?{query}", calibration=calibration)
    if clock is not None:
        bus.serial.sim_bus.clock = clock.now
    return bus


def servo_deg(plan, j, rad):
    """The joint angle (deg) that a servo turned to ``rad`` reads as: its nearest tick."""
    ticks = round(XL430.zero + rad * XL430.ticks_per_rad)
    servo = math.degrees((ticks - XL430.zero) / XL430.ticks_per_rad)
    joint = plan.joints[j]
    return joint.offset + (-servo if joint.inverted else servo)


def torque_of(bus, *ids):
    return [bus.serial.sim_bus.servo(i).get("Torque Enable") for i in ids]


# -- joints ----------------------------------------------------------------------------------


def test_a_file_of_only_joints_is_read_with_its_units_and_calibration(plan):
    assert [j.name for j in plan.joints] == ["base", "elbow", "wrist"]
    assert plan.units == "deg" and plan.joints[0].offset == 10 and plan.joints[1].inverted


def test_a_waypoint_file_is_read_as_it_is(tmp_path):
    path = tmp_path / "with.yaml"
    path.write_text(JOINTS + "waypoints:\n  - {t: 0, q: [0, 0, 0]}\n  - {t: 1, q: [5, 5, 5]}\n")
    assert file_joints(str(path)).rate_hz == 100


def test_a_joints_file_keeps_its_own_errors_and_lines(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("units: deg\njoints:\n  - {name: a, id: 1}\n  - {name: a, id: 2}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:4: joint 'a': the name is used by joint 0"):
        file_joints(str(path))
    path.write_text("units: deg\njoints:\n  - {name: a}\n")
    with pytest.raises(ConfigError, match="joint 'a' has no servo id"):
        file_joints(str(path))
    path.write_text("{units: deg, joints: [{name: a, id: 1}]}\n")  # flow style: no padding
    with pytest.raises(ConfigError, match="missing 'waypoints'"):
        file_joints(str(path))


def test_a_joints_file_with_limits_away_from_zero_is_read(tmp_path):
    path = tmp_path / "grip.yaml"
    path.write_text("units: deg\njoints:\n  - {name: grip, id: 1, limits: {min: 10, max: 60}}\n")
    assert file_joints(str(path)).joints[0].limits.min == 10


def test_servo_ids_become_joints_in_radians_without_limits():
    plan = servo_joints([3, 7])
    assert [(j.name, j.id) for j in plan.joints] == [("id3", 3), ("id7", 7)]
    assert plan.units == "rad" and all(j.limits.max is None for j in plan.joints)
    assert plan.source == "--ids 3,7"


# -- the servos and the torque ---------------------------------------------------------------


def test_a_missing_servo_or_a_wrong_mode_is_refused_before_anything_changes(plan):
    with open_bus(plan, "ids=1,2") as bus, pytest.raises(SetupRefused, match=r"id 3 \(wrist\)"):
        check_servos(bus, plan)
    with open_bus(plan) as bus:
        bus.serial.sim_bus.servo(2).set("Operating Mode", 1)
        with pytest.raises(SetupRefused, match="servo 2 .*velocity mode"):
            check_servos(bus, plan)
        assert torque_of(bus, 1, 2, 3) == [0, 0, 0]


def test_holding_writes_the_present_position_as_goal_before_torque_so_nothing_jumps(plan):
    clock = SimulatedClock()
    with open_bus(plan, "ids=1-3", clock) as bus:
        sim = bus.serial.sim_bus
        sim.servo(1).set("Goal Position", 3000)  # a stale goal far from where the arm is
        sim.set_hand(1, lambda t: 0.4)
        clock.advance(0.1)
        keeper = TorqueKeeper(bus, {1: "base"})
        keeper.hold([1])
        present = bus.read_item([1], "Present Position")[1]
        assert bus.read_item([1], "Goal Position")[1] == present == 2048 + 261
        clock.advance(1.0)
        assert bus.read_item([1], "Present Position")[1] == present  # it stayed: no jump
        assert torque_of(bus, 1) == [1]


def test_finish_holds_every_released_servo_and_says_so(plan):
    with open_bus(plan) as bus:
        keeper = TorqueKeeper(bus, {1: "base", 2: "elbow", 3: "wrist"})
        keeper.hold([3])
        keeper.release([1, 2])
        assert torque_of(bus, 1, 2, 3) == [0, 0, 1]
        keeper.finish(release=False)
        assert torque_of(bus, 1, 2, 3) == [1, 1, 1]
        assert keeper.state(False) == "torque: on, holding the present pose: base, elbow, wrist"


def test_release_leaves_the_taught_servos_off_and_the_held_ones_on(plan):
    with open_bus(plan) as bus:
        keeper = TorqueKeeper(bus, {1: "base", 2: "elbow", 3: "wrist"})
        keeper.hold([3])
        keeper.release([1, 2])
        keeper.finish(release=True)
        assert torque_of(bus, 1, 2, 3) == [0, 0, 1]
        assert keeper.state(True) == (
            "torque: off on base, elbow (--release): support the arm; "
            "on, holding the present pose: wrist"
        )


def test_a_servo_that_stops_answering_is_named_and_the_others_are_held(plan):
    with open_bus(plan) as bus:
        keeper = TorqueKeeper(bus, {1: "base", 2: "elbow", 3: "wrist"})
        keeper.release([1, 2, 3])
        bus.serial.sim_bus.inject("silence:2")
        keeper.finish(release=False)
        bus.serial.sim_bus.clear_faults()
        assert torque_of(bus, 1, 2, 3) == [1, 0, 1]
        state = keeper.state(False)
        assert state.startswith("torque: on, holding the present pose: base, wrist; ")
        assert "NOT back on for elbow (servo 2: read Present Position: no reply" in state


def test_nothing_touched_says_unchanged(plan):
    with open_bus(plan) as bus:
        assert TorqueKeeper(bus, {}).state(False) == "torque: unchanged"


# -- keyframes -------------------------------------------------------------------------------


UNCONFIRMED = RecordOptions(confirm=False)


def teach_keyframes(plan, script, clock, options=UNCONFIRMED, query="ids=1-3"):
    with open_bus(plan, query, clock) as bus:
        keys = ScriptedKeys(clock, script(bus.serial.sim_bus))
        keeper = TorqueKeeper(bus, {j.id: j.name for j in plan.joints})
        taught = teach(bus, plan, options, keeper, keys, clock.now, StopFlag())
        return taught, keys, keeper, torque_of(bus, 1, 2, 3)


def hand_poses(sim, pose):
    for servo_id, rad in zip((1, 2, 3), pose, strict=True):
        sim.set_hand(servo_id, lambda t, rad=rad: rad)


def test_keyframes_are_the_hand_poses_at_the_times_between_presses(plan):
    clock = SimulatedClock()
    poses = [(0.1, 0.2, 0.3), (0.3, -0.2, 0.6), (0.5, -0.4, 0.9), (0.4, -0.3, 0.2)]

    def script(sim):
        def at(pose):
            return lambda: hand_poses(sim, pose)

        return [(0.5, at(poses[0])), (1.0, ""), (2.0, at(poses[1])), (2.5, ""),
                (3.0, at(poses[2])), (4.0, ""), (4.5, "u"), (5.0, at(poses[3])), (6.0, ""),
                (6.5, "x"), (7.0, "q")]  # fmt: skip

    taught, keys, _, torque = teach_keyframes(plan, script, clock)
    times, positions = taught.captured.arrays()
    assert times.tolist() == pytest.approx([0.0, 1.5, 5.0], abs=1e-9)
    for row, pose in zip(positions, [poses[0], poses[1], poses[3]], strict=True):
        expected = [servo_deg(plan, j, rad) for j, rad in enumerate(pose)]
        assert row == pytest.approx(expected, abs=1e-9)
    assert "undid waypoint 2; 2 kept" in keys.said
    assert any(line.startswith("'x': Enter keeps the pose") for line in keys.said)
    assert keys.lives and "base" in keys.lives[-1] and "[3 kept]" in keys.lives[-1]
    assert torque == [1, 1, 1] and taught.failures == 0


def test_keyframes_with_dt_are_evenly_spaced_and_a_held_joint_stays(plan):
    clock = SimulatedClock()

    def script(sim):
        return [(0.2, lambda: hand_poses(sim, (0.1, 0.1, 0.1))), (0.3, ""),
                (0.4, lambda: hand_poses(sim, (0.2, 0.2, 0.8))), (2.0, ""),
                (9.0, ""), (9.5, "q")]  # fmt: skip

    options = RecordOptions(confirm=False, dt=0.75, free=("base", "elbow"))
    taught, _, keeper, torque = teach_keyframes(plan, script, clock, options)
    times, positions = taught.captured.arrays()
    assert times.tolist() == [0.0, 0.75, 1.5]
    assert positions[:, 2].tolist() == [0.0, 0.0, 0.0]  # held: the hand cannot turn it
    assert positions[1, 0] == pytest.approx(servo_deg(plan, 0, 0.2), abs=1e-9)
    assert torque == [1, 1, 1] and keeper.holding == {1, 2, 3}


def test_a_silent_servo_ends_keyframes_with_what_was_kept_and_torque_restored(plan):
    clock = SimulatedClock()

    def script(sim):
        return [(0.2, ""), (0.5, ""), (0.7, lambda: sim.inject("silence:2")), (5.0, "q")]

    options = RecordOptions(confirm=False, max_failures=3)
    taught, _, keeper, _ = teach_keyframes(plan, script, clock, options)
    assert len(taught.captured) == 2 and taught.failures == 3
    assert "servo 2 (joint 'elbow'): sync read Present Position: no reply" in str(
        taught.captured.ended
    )
    assert "3 reads in a row failed" in str(taught.captured.ended)
    assert keeper.holding == {1, 3} and set(keeper.failed) == {2}


def test_an_error_while_recording_still_puts_torque_back(plan):
    clock = SimulatedClock()

    def boom():
        raise RuntimeError("a bug")

    with pytest.raises(RuntimeError):
        teach_keyframes(plan, lambda sim: [(0.2, ""), (0.3, boom)], clock)
    with open_bus(plan, "ids=1-3", clock) as bus:  # a new bus: check the keeper's work
        keeper = TorqueKeeper(bus, {1: "base", 2: "elbow", 3: "wrist"})
        keys = ScriptedKeys(clock, [(clock.now() + 0.1, boom)])
        with pytest.raises(RuntimeError):
            teach(bus, plan, RecordOptions(confirm=False), keeper, keys, clock.now, StopFlag())
        assert torque_of(bus, 1, 2, 3) == [1, 1, 1]


def test_cancelling_the_confirmation_changes_nothing(plan):
    clock = SimulatedClock()
    taught, keys, keeper, torque = teach_keyframes(
        plan, lambda sim: [(0.5, "q")], clock, RecordOptions(free=("elbow",))
    )
    assert taught.captured is None and torque == [0, 0, 0]
    assert keys.said == ["torque off on elbow: support the arm, then press Enter (q cancels)"]
    assert keeper.state(False) == "torque: unchanged"


# -- demonstrations --------------------------------------------------------------------------


def demonstrate(plan, tmp_path, options, query="ids=1-3", script=()):
    clock = SimulatedClock()
    with open_bus(plan, query, clock) as bus:
        sim = bus.serial.sim_bus
        sim.set_hand(1, lambda t: 0.25 * (1 - math.cos(min(t, 2.0) * math.pi / 2)))
        sim.set_hand(2, lambda t: -0.3 * math.sin(math.pi * min(t, 2.0)))
        raw = RawLog(str(tmp_path / "raw.csv"), [j.name for j in plan.joints])
        keeper = TorqueKeeper(bus, {j.id: j.name for j in plan.joints})
        keys = ScriptedKeys(clock, script, then=None)
        try:
            taught = teach(bus, plan, options, keeper, keys, clock.now, StopFlag(), raw)
        finally:
            raw.close()
        return taught, keeper, torque_of(bus, 1, 2, 3)


def test_a_demonstration_samples_at_the_rate_until_its_duration(plan, tmp_path):
    options = RecordOptions(confirm=False, continuous=True, rate_hz=50, duration=2.5)
    taught, keeper, torque = demonstrate(plan, tmp_path, options)
    times, positions = taught.captured.arrays()
    assert len(times) == 126 and np.allclose(np.diff(times), 0.02)
    assert times[-1] == pytest.approx(2.5)
    assert positions[-1, 0] == pytest.approx(servo_deg(plan, 0, 0.5), abs=1e-9)
    assert torque == [1, 1, 1] and taught.captured.missed == 0
    recording = read_recording(tmp_path / "raw.csv", ["base", "elbow", "wrist"])
    assert recording.kind == "measured"
    assert np.array_equal(recording.times, times) and np.array_equal(recording.positions, positions)


def test_enter_ends_a_demonstration(plan, tmp_path):
    options = RecordOptions(confirm=False, continuous=True, rate_hz=20)
    taught, _, _ = demonstrate(plan, tmp_path, options, script=[(1.0, "?"), (1.01, "")])
    assert len(taught.captured) == 21


def test_failed_reads_are_read_again_and_counted(plan, tmp_path):
    options = RecordOptions(confirm=False, continuous=True, rate_hz=50, duration=2.0)
    taught, _, _ = demonstrate(plan, tmp_path, options, query="ids=1-3&fault=silence:1/9@40")
    assert taught.failures > 5 and taught.captured.ended is None
    assert len(taught.captured) == 101 - taught.failures


def test_the_fitted_file_keeps_every_sample_within_tolerance(plan, tmp_path):
    options = RecordOptions(confirm=False, continuous=True, rate_hz=50, duration=3.0)
    taught, _, _ = demonstrate(plan, tmp_path, options)
    times, positions = taught.captured.arrays()
    tolerance = np.array([0.5, 0.5, 0.5])
    provenance = Provenance("2024-01-01 00:00:00 +0000", "sim://", 1000000, 2, "arm.yaml",
                            ("base", "elbow", "wrist"), ())  # fmt: skip
    recorded = fitted_file(
        plan, times, positions, tolerance, "out.yaml",
        lambda fit: demonstration_header(provenance, fit, 50, tolerance, plan),
    )  # fmt: skip
    assert recorded.problem is None
    loaded = parse_plan("out.yaml", recorded.text)
    assert np.all(np.abs(loaded.spline()(times) - positions) <= tolerance)
    assert len(loaded.times) < len(times) / 10
    error = curve_error(times, positions, recorded.waypoints.indices, endpoints="rest")
    assert np.all(error <= tolerance)
    assert recorded.text.startswith(
        "# Recorded by `trajgen record` on 2024-01-01 00:00:00 +0000 from sim:// (1000000 baud, "
        "protocol 2).\n# Demonstration mode: 151 samples at 50 Hz over 3 s -> "
    )


def test_a_keyframe_file_that_breaks_a_limit_says_which(plan):
    provenance = Provenance("now", "sim://", 1000000, 2, "arm.yaml", ("base",), ("elbow", "wrist"))
    header = keyframe_header(provenance, 2, 0.1)
    recorded = keyframe_file(
        plan, np.array([0.0, 0.1]), np.array([[0.0, 0, 0], [30.0, 0, 0]]), "out.yaml", header
    )
    assert "joint 'base' velocity" in str(recorded.problem) and "--retime" in str(recorded.problem)
    assert "# Keyframe mode: 2 poses kept as waypoints, every 0.1 s (--dt)." in recorded.text
    assert "# Taught with torque off: base; held: elbow, wrist." in recorded.text
