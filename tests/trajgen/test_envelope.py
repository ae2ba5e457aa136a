"""The safety envelope of a stream: planned motion never trips the command guard, whatever the
plan, the rate, the start and the stop; bad goals do, and end in a controlled stop. Faults while
streaming are always found, and always end cleanly."""

import errno
import math
import signal

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from tests.trajgen.test_stream import (
    HookClock,
    RecordingBus,
    assert_safe,
    open_bus,
    stream,
)
from trajgen.config import parse_plan
from trajgen.errors import ConfigError
from trajgen.stream import (
    MotionFault,
    SetupError,
    SimulatedClock,
    Stopped,
    StopRequest,
    StreamOptions,
    run_stream,
)
from trajgen.stream import sources as stream_sources
from trajgen.stream.log import TickLog

#: A bus with room for a health check beside the write at 2 kHz: 4 Mbps, no return delay.
FAST = {"baudrate": 4_000_000, "return_delay": 0}

PAN_TILT = """\
rate_hz: {rate}
units: deg
joints:
  - {{name: pan, id: 1, limits: {{min: -90, max: 90, velocity: 120, acceleration: 720}}}}
  - {{name: tilt, id: 2, limits: {{min: -45, max: 45, velocity: 120, acceleration: 720}}}}
waypoints:
  - {{t: 0.0, q: [0, 0]}}
  - {{t: 1.0, q: [30, 20]}}
  - {{t: 2.0, q: [-30, -20]}}
  - {{t: 3.0, q: [0, 10]}}
"""


def test_a_trajectory_that_starts_and_ends_moving_is_run_in_and_out_within_the_limits():
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=100))
    assert np.any(plan.spline().velocities[0] != 0)  # endpoints: neighbor starts moving
    report, bus = stream(plan, "ids=1,2")
    assert_safe(plan, bus, [0.0, 0.0])  # acceleration within 720 deg/s^2 on every tick
    assert report.approach_duration > 0 and report.run_out_duration > 0
    goals = bus.goals([1, 2]) / plan.radians_per_unit
    np.testing.assert_allclose(goals[-1], plan.positions[-1], atol=1e-9)  # ends on it, at rest


@pytest.mark.parametrize("rate", [100, 1000])
def test_a_start_a_hair_from_waypoint_0_is_a_planned_move(rate):
    text = PAN_TILT.format(rate=rate).replace("rate_hz", "endpoints: rest\nrate_hz")
    plan = parse_plan("pan_tilt.yaml", text)
    start = math.radians(0.18)  # inside the old 0.5 deg tolerance: a one-tick jump before
    report, bus = stream(plan, f"ids=1,2&pos=1:{start}", bus_options=FAST)
    assert report.approach_duration > 0
    assert_safe(plan, bus, [start, 0.0])


def test_a_moving_start_that_cannot_be_reached_from_rest_is_refused_before_moving():
    text = PAN_TILT.format(rate=100).replace("q: [0, 0]", "q: [-90, 0]")  # at its min, moving up
    plan = parse_plan("pan_tilt.yaml", text, retime=True)
    with pytest.raises(SetupError) as info:
        stream(plan, f"ids=1,2&pos=1:{math.radians(-80)}")
    message = str(info.value)
    assert "joint 'pan' starts moving at" in message and "endpoints: rest" in message
    assert info.value.bus.calls == []


def test_a_moving_end_with_no_room_to_stop_is_refused_before_moving():
    text = PAN_TILT.format(rate=100).replace("q: [0, 10]", "q: [0, 45]")  # at tilt's max, rising
    plan = parse_plan("pan_tilt.yaml", text)
    with pytest.raises(SetupError) as info:
        stream(plan, "ids=1,2")
    message = str(info.value)
    assert "joint 'tilt' ends moving at" in message and "the last waypoint" in message
    assert info.value.bus.calls == []


def test_a_trajectory_above_a_default_bound_is_refused_with_the_limit_to_set():
    text = (
        "rate_hz: 100\nunits: deg\njoints:\n  - {name: a, id: 1}\nendpoints: rest\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 0.5, q: [60]}\n"
    )
    plan = parse_plan("a.yaml", text)
    with pytest.raises(SetupError, match=r"reaches acceleration 1440 deg/s\^2, above the default"):
        stream(plan, "ids=1")


def test_a_goal_that_breaks_the_envelope_is_replaced_by_a_controlled_stop(monkeypatch):
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=100))
    original = stream_sources.CurveSource.at
    calls = {"n": 0}

    def jumpy(self, k):  # an upstream bug: one sample 5 degrees off
        q, v = original(self, k)
        calls["n"] += 1
        if calls["n"] == 120:
            q = q + np.array([0.0, 5.0])
        return q, v

    monkeypatch.setattr(stream_sources.CurveSource, "at", jumpy)
    with pytest.raises(MotionFault) as info:
        stream(plan, "ids=1,2")
    message = str(info.value)
    assert message.startswith("joint 'tilt': commanded velocity")
    assert "above its bound 120" in message and message.endswith("stopped and holding")
    bus = info.value.bus
    assert_safe(plan, bus, [0.0, 0.0])  # the bad goal was never sent; the stop is smooth
    assert all(bus.serial.sim_bus.servo(i).get("Torque Enable") == 1 for i in (1, 2))


@pytest.mark.parametrize("goal", [[math.nan, 0.0], [0.0, 50.0]], ids=["nan", "beyond the max"])
def test_non_finite_and_out_of_range_goals_never_reach_the_bus(monkeypatch, goal):
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=100))
    original = stream_sources.CurveSource.at

    def bad(self, k):
        q, v = original(self, k)
        return (np.array(goal), v) if k == 150 else (q, v)

    monkeypatch.setattr(stream_sources.CurveSource, "at", bad)
    with pytest.raises(MotionFault, match="stopped and holding") as info:
        stream(plan, "ids=1,2")
    goals = info.value.bus.goals([1, 2])
    assert np.all(np.isfinite(goals))
    assert_safe(plan, info.value.bus, [0.0, 0.0])


plans = st.builds(
    lambda qs, gaps, endpoints: (qs, gaps, endpoints),
    st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=2, max_size=5),
    st.lists(st.floats(0.3, 1.2), min_size=4, max_size=4),
    st.sampled_from(["neighbor", "rest"]),
)


def plan_text(qs, gaps, endpoints, rate):
    t, rows = 0.0, []
    for k, (a, b) in enumerate(qs):
        rows.append(f"  - {{t: {t!r}, q: [{a!r}, {b!r}]}}")
        t += gaps[k % len(gaps)]
    return (
        f"rate_hz: {rate!r}\nunits: deg\nendpoints: {endpoints}\njoints:\n"
        "  - {name: pan, id: 1, limits: {min: -90, max: 90, velocity: 400, acceleration: 4000}}\n"
        "  - {name: tilt, id: 2, limits: {min: -60, max: 60, velocity: 400, acceleration: 4000}}\n"
        "waypoints:\n" + "\n".join(rows) + "\n"
    )


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    spec=plans,
    rate=st.floats(10.0, 2000.0),
    start=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
    stop_at=st.one_of(st.none(), st.floats(0.0, 3.0)),
)
def test_planned_motion_never_trips_the_guard(spec, rate, start, stop_at):
    try:
        plan = parse_plan("p.yaml", plan_text(*spec, rate), retime=True)
    except ConfigError:
        assume(False)  # overshoots a position limit: not a valid plan
    stop = StopRequest()
    clock = HookClock(
        at=math.inf if stop_at is None else stop_at, action=lambda: stop.request(signal.SIGINT)
    )
    try:
        query = f"ids=1,2&pos=1:{start[0]!r},2:{start[1]!r}"
        report, bus = stream(plan, query, clock, stop, bus_options=FAST)
    except SetupError as exc:
        # Refused before moving: only an end that no ramp inside the range can reach.
        assert "moving at" in str(exc) and exc.bus.calls == []
        event("refused: an end no ramp reaches inside the range")
        return
    except Stopped as exc:
        assert "decelerated to rest" in str(exc) or "before moving" in str(exc)
        bus = exc.bus
        if len(bus.goals([1, 2])) < 2:
            return  # stopped before the first tick
        event("stopped")
    else:
        event("ran to the end")
    assert_safe(plan, bus, list(start))


# -- faults while streaming -------------------------------------------------------------------


@pytest.mark.parametrize(
    "fault", ["silence:2@100", "silence:2@100;hwerror:1=overload@250"], ids=["silence", "both"]
)
def test_a_silent_servo_is_found_without_feedback(fault):
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=1000))
    with pytest.raises(MotionFault) as info:
        stream(plan, f"ids=1,2&fault={fault}", bus_options=FAST)
    message = str(info.value)
    assert "servo 2 (joint 'tilt'): read Hardware Error Status: no reply" in message
    assert "5 consecutive failures" in message and message.endswith("stopped and holding")


def test_a_silent_servo_stops_the_motion_within_the_stated_time():
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=1000))
    bus = open_bus(plan, "ids=1,2", **FAST)
    clock = HookClock(at=0.5, action=lambda: bus.serial.sim_bus.inject("silence:2"))
    bus.serial.sim_bus.clock = clock.now
    with pytest.raises(MotionFault, match=r"servo id 2|servo 2") as info:
        run_stream(plan, bus, StreamOptions(), clock)
    at = float(str(info.value).split("at t=")[1].split(" ")[0])
    assert at - 0.5 <= (5 + 1) * 0.1  # (max failures + 1) health intervals
    bus.close()


class GlitchyBus(RecordingBus):
    """The real backend, with one health read in three failing as a noisy bus would."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.reads = 0

    def read_errors(self, ids):
        self.reads += 1
        if self.reads % 3 == 0:
            from drivers.errors import CommunicationError

            raise CommunicationError("no reply (timeout)", ids[0], "read", -3001)
        return super().read_errors(ids)


def test_scattered_read_failures_do_not_add_up():
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=1000))
    bus = GlitchyBus("sim://?ids=1,2", FAST["baudrate"])
    for servo in bus.serial.sim_bus.servos:
        servo.set("Return Delay Time", 0)
    clock = SimulatedClock()
    bus.serial.sim_bus.clock = clock.now
    report = run_stream(plan, bus, StreamOptions(max_failures=2), clock)
    assert bus.reads > 30 and report.hardware_polled
    bus.close()


def test_a_log_that_fails_mid_stream_ends_in_a_controlled_stop(tmp_path, monkeypatch):
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=100))
    written = {"rows": 0}
    original = TickLog.write

    def full_disk(self, *args):
        written["rows"] += 1
        if written["rows"] > 80:
            raise OSError(errno.ENOSPC, "No space left on device")
        original(self, *args)

    monkeypatch.setattr(TickLog, "write", full_disk)
    log = tmp_path / "run.csv"
    with pytest.raises(MotionFault) as info:
        stream(plan, "ids=1,2", log_path=str(log))
    message = str(info.value)
    assert "run.csv: the log could not be written (No space left on device)" in message
    assert "stopped and holding" in message
    bus = info.value.bus
    assert_safe(plan, bus, [0.0, 0.0])
    assert all(bus.serial.sim_bus.servo(i).get("Bus Watchdog") == 0 for i in (1, 2))
    assert len(log.read_text().splitlines()) == 81  # the header and every row before


def test_after_a_hardware_error_the_message_says_which_servo_has_no_torque():
    plan = parse_plan("pan_tilt.yaml", PAN_TILT.format(rate=100))
    bus = open_bus(plan, "ids=1,2")
    clock = HookClock(at=1.0, action=lambda: bus.serial.sim_bus.inject("hwerror:2=overload"))
    bus.serial.sim_bus.clock = clock.now
    with pytest.raises(MotionFault) as info:
        run_stream(plan, bus, StreamOptions(), clock)
    message = str(info.value)
    sim = bus.serial.sim_bus
    assert sim.servo(2).get("Torque Enable") == 0  # overload is in its Shutdown mask
    assert sim.servo(1).get("Torque Enable") == 1
    assert "servo 2 (joint 'tilt'): hardware error: overload" in message
    assert "torque is off on servo 2 (tilt)" in message and "reboot" in message
    assert message.endswith("the others are holding")
    bus.close()
