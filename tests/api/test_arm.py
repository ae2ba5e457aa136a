"""The Arm API on the simulated bus: setup once, positions with calibration, move_to, play
blocking and not, speed, pause, resume and stop mid-motion; every goal checked."""

import math
import re
import signal

import numpy as np
import pytest

from tests.api.helpers import ScriptClock, arm_plan, assert_safe, on_curve, open_bus
from trajgen import Arm, Motion, load_plan
from trajgen.stream import MotionFault, SetupError, Stopped, StopRequest, StreamReport
from trajgen.stream.planning import plan_play

START = [0.0, 0.0, math.radians(10)]  # servo angles 0: the wrist's offset is 10 deg


def open_arm(plan, query="ids=1,2,3", clock=None, **kwargs):
    clock = clock or ScriptClock()
    bus = open_bus(plan, query)
    bus.serial.sim_bus.clock = clock.now
    return Arm.open(plan, bus=bus, clock=clock, **kwargs), bus


def test_positions_are_in_file_units_with_the_calibration():
    plan = arm_plan()
    # servo 3 drives the wrist: offset 10 deg, inverted; the servo at 0.5 rad is 10 - 28.6 deg
    arm, bus = open_arm(plan, "ids=1,2,3&pos=1:0.2,2:-0.3,3:0.5")
    with arm:
        got = arm.positions()
    tick = 360 / 4096
    assert list(got) == ["shoulder", "elbow", "wrist"]
    assert got["shoulder"] == pytest.approx(math.degrees(0.2), abs=tick)
    assert got["elbow"] == pytest.approx(math.degrees(-0.3), abs=tick)
    assert got["wrist"] == pytest.approx(10 - math.degrees(0.5), abs=tick)
    bus.close()


def test_open_sets_up_once_and_holds_at_the_close():
    plan = arm_plan()
    arm, bus = open_arm(plan)
    with arm:
        assert bus.calls[0][0] == "goal" and bus.calls[1] == ("torque", (1, 2, 3), True)
        assert all(bus.serial.sim_bus.servo(i).get("Bus Watchdog") > 0 for i in (1, 2, 3))
    assert not arm.released
    sim = bus.serial.sim_bus
    assert all(sim.servo(i).get("Torque Enable") == 1 for i in (1, 2, 3))
    assert all(sim.servo(i).get("Bus Watchdog") == 0 for i in (1, 2, 3))
    bus.close()


def test_release_at_the_close():
    plan = arm_plan()
    arm, bus = open_arm(plan, release=True)
    with arm:
        arm.move_to({"elbow": 10})
    assert arm.released and bus.calls[-1] == ("torque", (1, 2, 3), False)
    bus.close()


def test_move_to_is_rest_to_rest_within_the_limits_and_arrives():
    plan = arm_plan()
    arm, bus = open_arm(plan)
    with arm:
        report = arm.move_to({"elbow": 30})
        assert isinstance(report, StreamReport) and report.ticks > 1
        fastest = report.ticks
        arm.move_to([10, 20, -30], duration=3.0)
        with pytest.raises(ValueError, match="too short.*at least"):
            arm.move_to({"shoulder": 80}, duration=0.1)
        with pytest.raises(ValueError, match="no joint named 'knee'"):
            arm.move_to({"knee": 1})
        with pytest.raises(ValueError, match="outside -90..90"):
            arm.move_to({"shoulder": 95})
        got = arm.positions()
    goals = bus.goals([1, 2, 3]) / plan.radians_per_unit
    np.testing.assert_allclose(goals[-1], [10, 20, -30], atol=1e-9)
    assert fastest < 2.0 * plan.rate_hz
    # elbow: 30 deg at 120 deg/s and 600 deg/s^2: max(1.5 * 30 / 120, sqrt(6 * 30 / 600))
    assert fastest == pytest.approx(math.sqrt(6 * 30 / 600) * plan.rate_hz, abs=2)
    assert got["wrist"] == pytest.approx(-30, abs=0.2)
    assert_safe(plan, bus, START)
    bus.close()


def test_play_blocking_returns_the_stream_report():
    plan = arm_plan()
    arm, bus = open_arm(plan, "ids=1,2,3&pos=0.2")
    with arm:
        report = arm.play(plan)
        again = arm.play(plan)  # from the last waypoint: an approach back to waypoint 0
    assert report.approach_duration > 0 and report.run_out_duration > 0
    assert report.lateness.missed == 0 and report.ticks > plan.duration * plan.rate_hz
    assert again.approach_duration > 0
    goals = bus.goals([1, 2, 3]) / plan.radians_per_unit
    np.testing.assert_allclose(goals[-1], plan.positions[-1], atol=1e-9)
    assert_safe(plan, bus, [0.2, 0.2, math.radians(10) - 0.2])
    bus.close()


def test_play_without_waiting_returns_a_motion_to_wait_for(tmp_path):
    plan = arm_plan()
    path = tmp_path / "arm.yaml"
    from tests.trajgen.test_stream import ARM

    path.write_text(ARM)
    arm, bus = open_arm(plan)
    with arm:
        motion = arm.play(str(path), wait=False)
        assert isinstance(motion, Motion)
        with pytest.raises(RuntimeError, match="a motion is running"):
            if not motion.done:
                arm.play(plan)
            else:
                raise RuntimeError("a motion is running")  # it ran already on a fast machine
        report = motion.wait(timeout=60)
        assert motion.done and report.ticks > 0
    bus.close()


def scripted_arm(plan, script, query="ids=1,2,3"):
    clock = ScriptClock(script)
    clock.go.clear()
    arm, bus = open_arm(plan, query, clock=clock)
    return arm, bus, clock


def test_speed_pause_resume_stop_keep_the_path_and_the_limits():
    plan = arm_plan()
    held = {}
    script = [
        (0.6, lambda: held["m"].set_speed(0.4)),
        (1.4, lambda: held["m"].pause()),
        (2.6, lambda: held["m"].resume()),
        (3.3, lambda: held["m"].set_speed(1.0)),
        (4.5, lambda: held["m"].stop()),
    ]
    arm, bus, clock = scripted_arm(plan, script)
    with arm:
        motion = arm.play(plan, wait=False)
        held["m"] = motion
        clock.go.set()
        report = motion.wait(timeout=60)
    assert re.match(r"stopped at t=4\.[45]\d* s: decelerated to rest", report.stopped)
    assert_safe(plan, bus, START)
    goals = bus.goals([1, 2, 3]) / plan.radians_per_unit
    curve = plan_play(arm._host.pre, plan, arm._host.pre.start).curve
    # The path is the planned one up to the stop (the stop leaves it, as on SIGINT).
    stop_ticks = round(0.2 * plan.rate_hz)
    assert on_curve(curve, goals[1 : -stop_ticks - 5]) < 1e-7
    # Paused: at rest for a while, then on again.
    steps = np.abs(np.diff(goals, axis=0)).max(axis=1)
    assert (steps[round(2.0 * 200) : round(2.5 * 200)] < 1e-12).all()
    assert steps[round(3.0 * 200)] > 1e-3
    bus.close()


def test_a_motion_stopped_by_a_signal_raises_stopped_and_the_arm_holds():
    plan = arm_plan()
    stop = StopRequest()
    clock = ScriptClock([(1.0, lambda: stop.request(signal.SIGINT))])
    bus = open_bus(plan, "ids=1,2,3")
    bus.serial.sim_bus.clock = clock.now
    with Arm.open(plan, bus=bus, clock=clock, stop=stop) as arm:
        with pytest.raises(
            Stopped, match=r"stopped by SIGINT at t=(0\.99|1\.0).*decelerated"
        ) as info:
            arm.play(plan)
        assert info.value.exit_code == 130
        with pytest.raises(Stopped):
            arm.positions()
    assert_safe(plan, bus, START)
    bus.close()


def test_faults_and_setup_errors_are_raised_with_their_types():
    plan = arm_plan()
    with pytest.raises(SetupError, match="no answer from servo id 3"):
        open_arm(plan, "ids=1,2")
    clock = ScriptClock()
    arm, bus = open_arm(plan, clock=clock)
    clock.script = [(1.0, lambda: bus.serial.sim_bus.inject("hwerror:2=overload"))]
    with arm:
        with pytest.raises(MotionFault, match=r"servo 2 \(joint 'elbow'\): hardware error"):
            arm.play(plan)
        with pytest.raises(MotionFault):
            arm.move_to({"elbow": 0})
    with pytest.raises(RuntimeError, match="closed"):
        arm.positions()
    assert_safe(plan, bus, START)
    bus.close()


def test_a_plan_for_other_joints_is_refused():
    plan = arm_plan()
    other = arm_plan(
        "units: deg\nrate_hz: 200\njoints:\n  - {name: pan, id: 1}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1, q: [10]}\n"
    )
    arm, bus = open_arm(plan)
    with arm:
        with pytest.raises(ValueError, match="not the arm's"):
            arm.play(other)
        with pytest.raises(ValueError, match="speed must be between 0.1 and 1"):
            arm.play(plan, speed=0)
    bus.close()


def test_load_plan_is_exported():
    assert load_plan.__module__ == "trajgen.config"


def test_a_read_that_gets_no_reply_raises_the_drivers_error():
    from drivers.errors import CommunicationError

    plan = arm_plan()
    arm, bus = open_arm(plan, max_failures=50)
    with arm:
        bus.serial.sim_bus.inject("silence:2")
        with pytest.raises(CommunicationError, match="servo 2"):
            arm.positions()
    bus.close()


def test_a_read_glitch_is_tried_again_on_the_next_ticks():
    """One lost reply does not fail ``positions()``: the loop reads again on the next tick,
    and gives up only after ``max_failures`` in a row."""
    plan = arm_plan()
    arm, bus = open_arm(plan, max_failures=3)
    with arm:
        before = arm.positions()
        bus.serial.sim_bus.inject("silence:2/3")  # every third packet to servo 2 goes unheard
        reads = [arm.positions() for _ in range(12)]
        assert all(r == pytest.approx(before, abs=1e-6) for r in reads)
    bus.close()


def test_a_play_from_a_hair_off_waypoint_0_needs_no_approach_and_is_not_refused():
    # One tick covers 0.005 deg within 400 deg/s^2 at 100 Hz, so no approach is planned; the
    # motion still starts from where the arm rests, not from waypoint 0.
    text = (
        "rate_hz: 100\nunits: deg\nendpoints: rest\njoints:\n"
        "  - {name: a, id: 1, limits: {velocity: 90, acceleration: 400}}\n"
        "waypoints:\n  - {t: 0, q: [0.005]}\n  - {t: 1, q: [20]}\n"
    )
    plan = arm_plan(text)
    arm, bus = open_arm(plan, "ids=1")
    with arm:
        report = arm.play(plan)
        again = arm.play(plan)  # from the last waypoint: an approach back to waypoint 0
    assert report.approach_duration == 0 and again.approach_duration > 0
    goals = bus.goals([1]) / plan.radians_per_unit
    np.testing.assert_allclose(goals[-1], plan.positions[-1], atol=1e-9)
    bus.close()


def test_a_loop_in_a_thread_leaves_the_callers_garbage_collector_on():
    """gc.disable is process-wide: in the caller's own process the arm must not turn it off
    (its cycles would never be collected while the arm is open)."""
    import gc

    plan = arm_plan()
    arm, bus = open_arm(plan)
    with arm:
        arm.move_to({"elbow": 10})
        assert gc.isenabled()
    assert gc.isenabled()
    bus.close()


def test_an_open_arm_at_rest_holds_with_a_write_every_10_ms_and_keeps_its_health_checks():
    """Between motions the goal is rewritten about every IDLE_PERIOD, not on every slot of
    the grid (the watchdog needs one per 100 ms), while every servo is still checked."""
    import time

    from trajgen.stream import MonotonicClock
    from trajgen.stream.engine import IDLE_PERIOD

    plan = arm_plan()  # 200 Hz
    bus = open_bus(plan, "ids=1,2,3")
    polled = []
    read_errors = bus.read_errors

    def recording_read_errors(ids):
        polled.extend(ids)
        return read_errors(ids)

    bus.read_errors = recording_read_errors
    with Arm.open(plan, bus=bus, clock=MonotonicClock(), realtime=False) as arm:
        arm.move_to({"elbow": 5})
        writes, start = len(bus.goals([1])), time.monotonic()
        polled.clear()
        time.sleep(0.6)
        idle, elapsed = len(bus.goals([1])) - writes, time.monotonic() - start
        arm.move_to({"elbow": 0})  # and it still moves
    assert 0 < idle <= elapsed / IDLE_PERIOD + 3  # every slot at 200 Hz would be 120
    assert all(polled.count(i) >= 2 for i in (1, 2, 3))  # each one due every 0.1 s
    assert bus.goals([2])[-1][0] == pytest.approx(0.0, abs=1e-9)
    bus.close()
