"""The streamer end to end through the real Dynamixel backend and the simulated bus, with a
simulated clock (no sleeping). Safety invariants are checked on every command sent."""

import dataclasses
import math
import signal

import numpy as np
import pytest

from drivers.control_table import load_model
from drivers.dynamixel import DynamixelBus
from drivers.units import Calibration, rad_to_ticks
from tests.conftest import EXAMPLES
from trajgen.config import load_plan, parse_plan
from trajgen.motion import DEFAULT_STOP_ACCELERATION
from trajgen.sampling import sample_count
from trajgen.stream import (
    MotionFault,
    SetupError,
    SimulatedClock,
    Stopped,
    StopRequest,
    StreamOptions,
    run_stream,
)

ARM = """\
units: deg
rate_hz: 200
joints:
  - {name: shoulder, id: 1, limits: {min: -90, max: 90, velocity: 90, acceleration: 400}}
  - {name: elbow, id: 2, limits: {min: -120, max: 120, velocity: 120, acceleration: 600}}
  - {name: wrist, id: 3, offset: 10, inverted: true, limits: {min: -100, max: 100, velocity: 180}}
waypoints:
  - {t: 0.0, q: [0, 0, 0]}
  - {t: 1.0, q: [40, -30, 20]}
  - {t: 2.0, q: [10, 20, -40]}
  - {t: 3.0, q: [0, 0, 0]}
"""


class RecordingBus(DynamixelBus):
    """The real backend, noting every command it is asked to send (joint radians)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls = []

    def write_positions(self, goals):
        super().write_positions(goals)
        self.calls.append(("goal", dict(goals)))

    def torque(self, ids, on):
        super().torque(ids, on)
        self.calls.append(("torque", tuple(ids), on))

    def goals(self, ids):
        return np.array([[g[i] for i in ids] for kind, g, *_ in self.calls if kind == "goal"])


class HookClock(SimulatedClock):
    """Simulated time that runs ``action()`` once when it passes ``at`` seconds."""

    def __init__(self, at=math.inf, action=None):
        super().__init__()
        self.at, self.action = at, action

    def sleep_until(self, deadline):
        super().sleep_until(deadline)
        if self.action is not None and self.time >= self.at:
            action, self.action = self.action, None
            action()


def open_bus(plan, query, baudrate=1_000_000, return_delay=None):
    """The real backend on simulated servos; ``return_delay`` sets their Return Delay Time."""
    calibration = {
        j.id: Calibration(j.offset * plan.radians_per_unit, j.inverted) for j in plan.joints
    }
    bus = RecordingBus(f"sim://?{query}", baudrate, calibration=calibration)
    if return_delay is not None:
        for servo in bus.serial.sim_bus.servos:
            servo.set("Return Delay Time", return_delay)
    return bus


def bus_with_fault_at(plan, at, fault):
    """A bus on simulated servos, and a clock that injects ``fault`` at ``at`` seconds."""
    bus = open_bus(plan, "ids=1,2,3")
    sim = bus.serial.sim_bus
    clock = HookClock(at=at, action=lambda: sim.inject(fault))
    sim.clock = clock.now
    return bus, clock


def stream(plan, query="ids=1,2,3", clock=None, stop=None, bus_options=None, **options):
    clock = clock or HookClock()
    bus = open_bus(plan, query, **(bus_options or {}))
    bus.serial.sim_bus.clock = clock.now
    try:
        report = run_stream(plan, bus, StreamOptions(**options), clock, stop)
        return report, bus
    except BaseException as exc:
        exc.bus = bus
        raise
    finally:
        bus.close()


def assert_safe(plan, bus, start_rad):
    """The four safety invariants on the commands actually sent."""
    ids = [j.id for j in plan.joints]
    goals = bus.goals(ids) / plan.radians_per_unit  # back to file units
    assert len(goals) > 1
    # The first command is where the servo already was.
    tick = 2 * math.pi / 4096 / plan.radians_per_unit  # the servo reports whole ticks
    np.testing.assert_allclose(goals[0], np.asarray(start_rad) / plan.radians_per_unit, atol=tick)
    # It was written before torque came on.
    assert bus.calls[0][0] == "goal" and bus.calls[1][0] == "torque" and bus.calls[1][2] is True
    period = 1.0 / plan.rate_hz
    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        if lim.min is not None:
            assert goals[:, j].min() >= lim.min - 1e-9
        if lim.max is not None:
            assert goals[:, j].max() <= lim.max + 1e-9
        if lim.velocity is not None:
            step = np.abs(np.diff(goals[:, j])).max()
            assert step <= lim.velocity * period * (1 + 1e-6), (joint.name, step)
        bound = lim.acceleration or DEFAULT_STOP_ACCELERATION / plan.radians_per_unit
        second = np.abs(np.diff(goals[:, j], 2)).max(initial=0.0) / period**2
        assert second <= bound * (1 + 1e-6), (joint.name, second, bound)


def streamed_ticks(report, plan):
    """Ticks of a run with no skipped slot: the run-in, then the trajectory and its run-out."""
    run_in = round(report.approach_duration * plan.rate_hz)
    assert run_in == pytest.approx(report.approach_duration * plan.rate_hz, abs=1e-6)
    end = plan.duration + report.run_out_duration
    return run_in + sample_count(0.0, end, plan.rate_hz)


def present(bus, ids):
    sim = bus.serial.sim_bus
    return [sim.servo(i).position for i in ids]


def test_whole_sequence_ends_holding_the_last_waypoint(tmp_path):
    plan = parse_plan("arm.yaml", ARM)
    report, bus = stream(plan, feedback=1, log_path=str(tmp_path / "log.csv"))
    assert_safe(plan, bus, [0.0, 0.0, math.radians(10)])  # the wrist's offset: servo at 0
    assert report.approach_duration > 0 and report.run_out_duration > 0
    assert report.ticks == streamed_ticks(report, plan)
    assert report.lateness.missed == 0 and report.lateness.late == 0
    sim = bus.serial.sim_bus
    final = plan.positions[-1] * plan.radians_per_unit
    model = load_model(1060)
    for joint, q in zip(plan.joints, final, strict=True):
        servo = sim.servo(joint.id)
        calibration = Calibration(math.radians(joint.offset), joint.inverted)
        assert servo.get("Goal Position") == rad_to_ticks(q, model, calibration)
        assert servo.get("Torque Enable") == 1  # holding
        assert servo.get("Bus Watchdog") == 0  # disarmed at the end
    np.testing.assert_allclose(bus.goals([1, 2, 3])[-1], final, atol=1e-12)
    assert report.tracking.reads == report.ticks
    assert report.watchdog_ms == 100


def test_approach_from_away_is_a_planned_move_within_limits():
    plan = parse_plan("arm.yaml", ARM.replace("rate_hz: 200", "rate_hz: 100"))
    query = "ids=1,2,3&pos=1:0.9,2:-1.2,3:0.5"
    report, bus = stream(plan, query)
    start = [0.9, -1.2, math.radians(10) - 0.5]  # joint angles for those servo angles
    assert_safe(plan, bus, start)
    first = plan.positions[0] * plan.radians_per_unit
    run_in = round(report.approach_duration * plan.rate_hz)
    goals = bus.goals([1, 2, 3])[1:]  # after the goal = present write before torque on
    np.testing.assert_allclose(goals[run_in], first, atol=1e-12)
    # From rest, fastest in the middle, then into waypoint 0 at the trajectory's own speed.
    steps = np.abs(np.diff(goals[: run_in + 1], axis=0)).max(axis=1)
    assert steps[0] < 0.05 * steps.max()
    v0 = plan.spline().velocities[0] * plan.radians_per_unit
    into = (goals[run_in] - goals[run_in - 1]) * plan.rate_hz
    a = np.radians([400, 600, 360])
    assert np.all(np.abs(into - v0) <= a / plan.rate_hz * (1 + 1e-6))


def test_no_approach_refuses_and_moves_nothing():
    plan = parse_plan("arm.yaml", ARM)
    with pytest.raises(SetupError, match="from waypoint 0.*--no-approach") as info:
        stream(plan, "ids=1,2,3&pos=0.5", approach=False)
    bus = info.value.bus
    assert bus.calls == []
    assert all(bus.serial.sim_bus.servo(i).get("Torque Enable") == 0 for i in (1, 2, 3))


def test_release_turns_torque_off_at_the_end():
    plan = parse_plan("arm.yaml", ARM)
    report, bus = stream(plan, release=True)
    assert report.released
    assert bus.calls[-1] == ("torque", (1, 2, 3), False)


def test_missing_servo_is_named_and_nothing_is_sent():
    plan = parse_plan("arm.yaml", ARM)
    with pytest.raises(
        SetupError, match=r"no answer from servo id 3 \(wrist\); nothing was sent"
    ) as info:
        stream(plan, "ids=1,2")
    assert info.value.exit_code == 2 and info.value.bus.calls == []


def test_servo_not_in_position_mode_is_refused():
    plan = parse_plan("arm.yaml", ARM)
    bus = open_bus(plan, "ids=1,2,3")
    bus.serial.sim_bus.servo(2).set("Operating Mode", 1)
    with pytest.raises(SetupError, match=r"servo 2 \(joint 'elbow'\) is in velocity mode"):
        run_stream(plan, bus, StreamOptions(), SimulatedClock())
    assert bus.serial.sim_bus.servo(2).get("Torque Enable") == 0
    bus.close()


def test_goals_outside_the_servo_range_are_refused_before_moving():
    plan = parse_plan("arm.yaml", ARM)
    bus = open_bus(plan, "ids=1,2,3")
    address = bus.serial.sim_bus.servo(1)
    address.set("Max Position Limit", 2048 + 200)  # about +17.6 deg
    with pytest.raises(
        SetupError, match=r"^arm.yaml:\d+: joint .shoulder. moves over .* accepts goals in"
    ):
        run_stream(plan, bus, StreamOptions(), SimulatedClock())
    bus.close()


def test_budget_refuses_an_impossible_rate():
    plan = parse_plan("arm.yaml", ARM.replace("rate_hz: 200", "rate_hz: 2000"))
    with pytest.raises(
        SetupError, match="bus budget: at 2000 Hz a tick has 500 us, but a feedback tick needs"
    ) as info:
        stream(plan, feedback=1)
    assert "lower --rate to" in str(info.value) and info.value.bus.calls == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_stop_request_decelerates_without_a_jump_and_holds(signum):
    plan = parse_plan("arm.yaml", ARM)
    stop = StopRequest()
    clock = HookClock(at=1.2, action=lambda: stop.request(signum))
    with pytest.raises(Stopped) as info:
        stream(plan, clock=clock, stop=stop)
    assert info.value.exit_code == 128 + signum
    assert f"stopped by {signal.Signals(signum).name} at t=1." in str(info.value)
    bus = info.value.bus
    assert_safe(plan, bus, [0.0, 0.0, math.radians(10)])
    goals = bus.goals([1, 2, 3])
    steps = np.abs(np.diff(goals, axis=0))
    brake = np.radians([400, 600, 360]) / plan.rate_hz**2  # a step shrinks by a T^2 per tick
    assert np.all(steps[-1] <= brake * 1.01)  # at rest at the end
    # Deceleration within each joint's acceleration limit (file: deg/s^2).
    v = np.diff(goals, axis=0) * plan.rate_hz
    a = np.abs(np.diff(v, axis=0)) * plan.rate_hz
    tail = a[-40:] / plan.radians_per_unit
    assert tail[:, 0].max() <= 400 * 1.05 and tail[:, 1].max() <= 600 * 1.05
    assert len(goals) < 601
    assert all(bus.serial.sim_bus.servo(i).get("Torque Enable") == 1 for i in (1, 2, 3))


def test_second_stop_request_holds_at_once():
    plan = parse_plan("arm.yaml", ARM)
    stop = StopRequest()

    def twice():
        stop.request(signal.SIGINT)
        clock.at, clock.action = clock.time + 0.011, lambda: stop.request(signal.SIGINT)

    clock = HookClock(at=1.2, action=twice)
    with pytest.raises(Stopped, match="stopped at once by a second SIGINT"):
        stream(plan, clock=clock, stop=stop)


def test_communication_fault_mid_motion_stops_and_names_the_servo():
    plan = parse_plan("arm.yaml", ARM)
    bus, clock = bus_with_fault_at(plan, 1.0, "silence:2")
    with pytest.raises(MotionFault) as info:
        run_stream(plan, bus, StreamOptions(feedback=1, max_failures=3), clock)
    message = str(info.value)
    assert info.value.exit_code == 1
    assert "servo 2" in message and "3 consecutive failures at t=1.0" in message
    assert message.endswith("stopped and holding")
    goals = bus.goals([1, 2, 3])
    assert np.abs(np.diff(goals, axis=0)).max() <= math.radians(180) / 200 * (1 + 1e-6)
    bus.close()


def test_lost_port_mid_motion_is_a_fault_not_a_traceback():
    plan = parse_plan("arm.yaml", ARM)
    bus, clock = bus_with_fault_at(plan, 0.5, "disconnect")
    with pytest.raises(MotionFault, match=r"port lost .* at t=0\.\d+ s; the servos keep") as info:
        run_stream(plan, bus, StreamOptions(), clock)
    assert "bus watchdog stops them within 100 ms" in str(info.value)


@pytest.mark.parametrize("feedback", [1, 0])
def test_hardware_error_mid_motion_stops_and_names_servo_and_error(feedback):
    plan = parse_plan("arm.yaml", ARM)
    bus, clock = bus_with_fault_at(plan, 1.5, "hwerror:3=overload")
    with pytest.raises(MotionFault) as info:
        run_stream(plan, bus, StreamOptions(feedback=feedback), clock)
    message = str(info.value)
    assert "servo 3" in message and "overload" in message and "holding" in message
    goals = bus.goals([1, 2, 3])
    steps = np.abs(np.diff(goals, axis=0)).max(axis=0)
    assert steps.max() <= math.radians(180) / 200 * (1 + 1e-6)
    bus.close()


def test_late_ticks_send_their_own_sample_never_a_burst():
    plan = parse_plan("arm.yaml", ARM)

    class Stall(HookClock):
        def sleep_until(self, deadline):
            super().sleep_until(deadline)
            if 1.0 <= self.time < 1.001:
                self.time += 0.0125  # the system stalls for 2.5 periods once

    report, bus = stream(plan, clock=Stall())
    assert report.lateness.missed == 2
    assert report.ticks == streamed_ticks(report, plan) - 2
    # No drift: the stream still ends on its planned deadline.
    assert report.elapsed == pytest.approx(streamed_ticks(report, plan) / 200, abs=1e-9)
    # The guard measured the jump over the skipped slots against the time they took.


def test_log_records_every_tick_in_file_units(tmp_path):
    plan = parse_plan("arm.yaml", ARM)
    log = tmp_path / "log.csv"
    report, bus = stream(plan, "ids=1,2,3&pos=0.2", feedback=3, log_path=str(log))
    rows = [line.split(",") for line in log.read_text().splitlines()]
    names = ["shoulder", "elbow", "wrist"]
    assert rows[0] == ["phase", "t_plan", "t_sent", *names, *(n + ".measured" for n in names)]
    body = rows[1:]
    assert len(body) == report.ticks
    phases = [r[0] for r in body]
    assert phases[0] == "approach" and phases[-1] == "trajectory"
    assert phases == sorted(phases)  # approach rows, then trajectory rows
    commanded = np.array([[float(x) for x in r[3:6]] for r in body])
    sent = bus.goals([1, 2, 3])[1:] / plan.radians_per_unit
    np.testing.assert_allclose(commanded, sent, atol=1e-9)
    t_plan = np.array([float(r[1]) for r in body])
    np.testing.assert_array_equal(t_plan, np.arange(len(body)) / plan.rate_hz)
    measured = [r[6:] for r in body]
    assert all(m != ["", "", ""] for m in measured[::3])
    assert all(m == ["", "", ""] for k, m in enumerate(measured) if k % 3)
    traj = [r for r in body if r[0] == "trajectory"]
    expected = plan.spline().sample(plan.rate_hz)[1]
    np.testing.assert_allclose(  # then the run-out, back to rest on the last waypoint
        np.array([[float(x) for x in r[3:6]] for r in traj[: len(expected)]]), expected, atol=1e-9
    )
    np.testing.assert_allclose([float(x) for x in traj[-1][3:6]], plan.positions[-1], atol=1e-9)


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_every_example_streams_safely(example):
    plan = load_plan(example)
    ids = ",".join(str(j.id) for j in plan.joints)
    report, bus = stream(plan, f"ids={ids}&pos=0.1", feedback=2)
    start = [0.1 + j.offset * plan.radians_per_unit for j in plan.joints]
    assert_safe(plan, bus, start)
    assert report.lateness.missed == 0


# -- edge cases found in review --------------------------------------------------------------


def test_stop_requested_before_moving_sends_no_motion():
    plan = parse_plan("arm.yaml", ARM)
    stop = StopRequest()
    stop.request(signal.SIGINT)
    with pytest.raises(Stopped, match="stopped by SIGINT before moving") as info:
        stream(plan, stop=stop)
    assert info.value.exit_code == 130
    assert info.value.bus.calls == []
    assert all(info.value.bus.serial.sim_bus.servo(i).get("Torque Enable") == 0 for i in (1, 2, 3))


def test_stop_during_the_approach_does_not_run_the_trajectory():
    plan = parse_plan("arm.yaml", ARM)
    stop = StopRequest()
    clock = HookClock(at=0.05, action=lambda: stop.request(signal.SIGINT))
    with pytest.raises(Stopped, match="stopped by SIGINT"):
        stream(plan, "ids=1,2,3&pos=0.6", clock=clock, stop=stop, log_path=None)


@pytest.mark.parametrize("feedback", [0, 2])
def test_a_dead_servo_is_found_with_sparse_reads_or_polls(feedback):
    plan = parse_plan("arm.yaml", ARM)
    bus, clock = bus_with_fault_at(plan, 0.5, "silence:2")
    with pytest.raises(MotionFault, match="servo 2") as info:
        run_stream(plan, bus, StreamOptions(feedback=feedback, max_failures=3), clock)
    assert "consecutive failures" in str(info.value) and "stopped and holding" in str(info.value)
    bus.close()


def test_a_start_just_off_waypoint_0_on_a_slow_joint_gets_an_approach():
    text = (
        "units: deg\nrate_hz: 100\njoints:\n  - {name: slow, id: 1, limits: {velocity: 2}}\n"
        "waypoints:\n  - {t: 0, q: [0]}\n  - {t: 10, q: [10]}\n"
    )
    plan = parse_plan("slow.yaml", text)
    report, bus = stream(plan, f"ids=1&pos={math.radians(0.45)}")
    assert report.approach_duration > 0
    goals = bus.goals([1])[:, 0]
    assert np.abs(np.diff(goals)).max() <= math.radians(2) / 100 * (1 + 1e-6)


def test_stop_stays_inside_the_servo_range_when_the_file_has_no_limits():
    text = (
        "rate_hz: 100\njoints:\n  - {name: a, id: 1, limits: {acceleration: 20}}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 0.5, q: [0.9]}\n  - {t: 1, q: [0]}\n"
    )
    plan = parse_plan("a.yaml", text)
    bus = open_bus(plan, "ids=1")
    sim = bus.serial.sim_bus
    sim.servo(1).set("Max Position Limit", 2048 + round(0.92 * 4096 / (2 * math.pi)))
    stop = StopRequest()
    clock = HookClock(at=0.3, action=lambda: stop.request(signal.SIGINT))
    sim.clock = clock.now
    with pytest.raises(Stopped, match="decelerated to rest"):
        run_stream(plan, bus, StreamOptions(), clock, stop)
    assert bus.goals([1]).max() <= 0.92 + 1e-3
    bus.close()


def test_a_servo_parked_outside_its_range_is_refused_cleanly():
    plan = parse_plan("arm.yaml", ARM.replace("{min: -90, max: 90, velocity: 90", "{velocity: 90"))
    bus = open_bus(plan, "ids=1,2,3&pos=1:1.0")
    bus.serial.sim_bus.servo(1).set("Max Position Limit", 2048 + 600)  # about 0.92 rad
    with pytest.raises(SetupError, match="joint 'shoulder' is at .* outside"):
        run_stream(plan, bus, StreamOptions(), SimulatedClock())
    assert bus.calls == []
    bus.close()


def test_a_watchdog_tripped_earlier_does_not_stop_this_stream():
    plan = parse_plan("arm.yaml", ARM)
    bus = open_bus(plan, "ids=1,2,3")
    sim = bus.serial.sim_bus
    clock = HookClock()
    sim.clock = clock.now
    for i in (1, 2, 3):
        servo = sim.servo(i)
        servo.set("Torque Enable", 1)
        servo.set("Bus Watchdog", 1)
    clock.advance(1.0)
    for i in (1, 2, 3):
        sim.servo(i).update(clock.now())
        assert sim.servo(i).watchdog_tripped
        sim.servo(i).set("Torque Enable", 0)
    run_stream(plan, bus, StreamOptions(), clock)
    clock.advance(2.0)
    for i in (1, 2, 3):
        sim.servo(i).update(clock.now())
    final = plan.positions[-1] * plan.radians_per_unit
    wrist = math.radians(10) - final[2]  # calibration: offset 10 deg, inverted
    np.testing.assert_allclose(
        [sim.servo(1).position, sim.servo(2).position, sim.servo(3).position],
        [final[0], final[1], wrist],
        atol=2 * math.pi / 4096,  # to the tick
    )
    bus.close()


def test_watchdog_is_not_armed_when_a_tick_outlasts_it():
    text = (
        "rate_hz: 1\njoints:\n  - {name: a, id: 1}\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 8, q: [0.1]}\n"
    )
    # 0.25 Hz is below the file format's range (1 Hz); a plan built in Python may still ask it.
    plan = dataclasses.replace(parse_plan("a.yaml", text), rate_hz=0.25)
    report, bus = stream(plan, "ids=1")
    assert report.watchdog_ms == 0
    assert any("bus watchdog not armed" in w for w in report.warnings)
    assert bus.serial.sim_bus.servo(1).get("Bus Watchdog") == 0


def test_an_unwritable_log_is_refused_before_anything_moves(tmp_path):
    plan = parse_plan("arm.yaml", ARM)
    with pytest.raises(SetupError, match="cannot write the log") as info:
        stream(plan, log_path=str(tmp_path / "missing" / "log.csv"))
    assert info.value.exit_code == 2 and info.value.bus.calls == []


def test_no_log_is_left_when_setup_refuses(tmp_path):
    plan = parse_plan("arm.yaml", ARM)
    log = tmp_path / "log.csv"
    with pytest.raises(SetupError):
        stream(plan, "ids=1,2,3&pos=0.5", approach=False, log_path=str(log))
    assert not log.exists()


def test_release_is_honoured_after_a_stop():
    plan = parse_plan("arm.yaml", ARM)
    stop = StopRequest()
    clock = HookClock(at=1.0, action=lambda: stop.request(signal.SIGTERM))
    with pytest.raises(Stopped, match="torque released") as info:
        stream(plan, clock=clock, stop=stop, release=True)
    assert info.value.bus.calls[-1] == ("torque", (1, 2, 3), False)
