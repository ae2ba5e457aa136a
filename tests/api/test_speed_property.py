"""Speed changes, pauses and resumes never break the envelope, whatever the plan and timing:
random plans, rates, speeds and command times, on the simulated clock."""

import math

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tests.api.helpers import ScriptClock, assert_safe, open_bus
from tests.trajgen.test_envelope import FAST, plan_text, plans
from trajgen import Arm
from trajgen.config import parse_plan
from trajgen.errors import ConfigError
from trajgen.stream import SetupError

commands = st.lists(
    st.tuples(
        st.floats(0.0, 4.0),
        st.one_of(
            st.tuples(st.just("speed"), st.floats(0.1, 1.0)),
            st.tuples(st.just("pause"), st.none()),
            st.tuples(st.just("resume"), st.none()),
        ),
    ),
    max_size=6,
)


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    spec=plans,
    rate=st.floats(20.0, 1000.0),
    script=commands,
    stop_at=st.one_of(st.none(), st.floats(0.0, 5.0)),
)
def test_speed_and_pause_never_trip_the_guard(spec, rate, script, stop_at):
    try:
        plan = parse_plan("p.yaml", plan_text(*spec, rate), retime=True)
    except ConfigError:
        assume(False)
    held = {}

    def command(kind, value):
        motion = held["m"]
        if kind == "speed":
            return lambda: motion.set_speed(value)
        return getattr(motion, kind)

    actions = [(t, lambda kind=kind, value=value: command(kind, value)()) for t, (kind, value)
               in script]  # fmt: skip
    if stop_at is not None:
        actions.append((stop_at, lambda: held["m"].stop()))
    clock = ScriptClock(actions)
    clock.go.clear()
    bus = open_bus(plan, "ids=1,2&pos=1:0.1,2:-0.1", **FAST)
    bus.serial.sim_bus.clock = clock.now
    try:
        with Arm.open(plan, bus=bus, clock=clock) as arm:
            try:
                motion = arm.play(plan, wait=False)
            except SetupError as exc:
                assert "moving at" in str(exc)
                clock.go.set()
                return
            held["m"] = motion
            clock.go.set()
            # Paused at the end of the script: resume, so the motion ends.
            clock.script.append((6.0, lambda: held["m"].resume()))
            clock.script.append((6.0, lambda: held["m"].set_speed(1.0)))
            report = motion.wait(timeout=600)
        assert report.ticks > 0
        assert_safe(plan, bus, [0.1, -0.1])
    finally:
        bus.close()
    assert math.isfinite(report.elapsed)
