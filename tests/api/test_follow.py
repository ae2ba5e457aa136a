"""Live targets on the simulated clock: targets pushed at 30 Hz from a smooth curve; the arm
passes through every target ``lag`` later, C1 and within the limits; starvation, dropped and
clamped targets."""

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tests.api.helpers import ScriptClock, assert_safe, open_bus
from trajgen import Arm
from trajgen.config import parse_plan

RATE = 300  # 10 ticks per target at 30 Hz
FOLLOW = f"""\
units: deg
rate_hz: {RATE}
joints:
  - {{name: pan, id: 1, limits: {{min: -90, max: 90, velocity: 120, acceleration: 600}}}}
  - {{name: tilt, id: 2, offset: 5, inverted: true, limits: {{min: -45, max: 45, velocity: 120,
      acceleration: 600}}}}
waypoints:
  - {{t: 0, q: [0, 5]}}
  - {{t: 1, q: [0, 5]}}
"""
START = [0.0, math.radians(5)]  # servos at 0: the tilt's offset


def target(t):
    """Smooth, from rest at the arm's start: 30 deg (1 - cos) on pan, a wave on tilt."""
    w = 2 * math.pi * 0.5
    return [30 * (1 - math.cos(w * t)), 5 + 10 * math.sin(w * t) * math.sin(w * t / 2)]


def timed(bus, clock):
    """Note the simulated time of every goal the bus sends."""
    bus.times = []
    write = bus.write_positions

    def write_positions(goals):
        write(goals)
        bus.times.append(clock.now())

    bus.write_positions = write_positions
    return bus


def follow_run(script, lag=0.1, clock=None):
    """Run ``script``: ``(t, action(follower))`` pairs from the loop's thread, then close
    right after the last."""
    script = list(script)
    script.append((max(t for t, _ in script) + 1e-6, lambda f: f.close(wait=False)))
    plan = parse_plan("follow.yaml", FOLLOW)
    clock = clock or ScriptClock()
    clock.go.clear()
    bus = timed(open_bus(plan, "ids=1,2"), clock)
    bus.serial.sim_bus.clock = clock.now
    held = {}
    clock.script = sorted(
        [(t, lambda action=action: action(held["f"])) for t, action in script],
        key=lambda item: item[0],
    )
    with Arm.open(plan, bus=bus, clock=clock) as arm:
        with arm.follow(lag=lag) as follower:
            held["f"] = follower
            clock.go.set()
            deadline = time.monotonic() + 60
            while clock.script and time.monotonic() < deadline:
                time.sleep(0.01)
        report = follower.report
    bus.close()
    return plan, bus, report


def pushes(times, pushed, q=target):
    def push(t):
        def action(follower):
            follower.push(q(t))
            pushed.append((follower.now(), q(t)))

        return action

    return [(0.1 + t - 1e-9, push(t)) for t in times]  # on the tick due then


def goals_at(bus, plan):
    goals = bus.goals([j.id for j in plan.joints]) / plan.radians_per_unit
    return np.array(bus.times), goals


def test_the_curve_passes_through_every_target_lag_later_within_the_limits():
    pushed = []
    plan, bus, report = follow_run(pushes([k / 30 for k in range(61)], pushed), lag=0.1)
    stats = report.follow
    assert stats.targets == 61 and stats.dropped == 0 and stats.clamped == 0
    assert stats.retimed == 0 and stats.delay == 0 and stats.starved == 0
    assert stats.interval == pytest.approx(1 / 30, rel=1e-6)
    assert_safe(plan, bus, START)  # C1, within the bounds on every tick
    times, goals = goals_at(bus, plan)
    for t, q in pushed:
        row = np.flatnonzero(np.abs(times - (t + 0.1)) < 1e-9)
        assert row.size, t
        np.testing.assert_allclose(goals[row[-1]], q, atol=1e-9)
    # Closing: at rest on the last target.
    np.testing.assert_allclose(goals[-1], pushed[-1][1], atol=1e-9)
    # Every target is used by the first goal of the segment that needs it, lag - T or less
    # after it came (lag 0.1 s at 30 Hz: the Catmull-Rom tangent of the knot before it).
    assert 0.0 < stats.latency(50) <= 0.1 and stats.latency(100) <= 0.1 + 1e-9


def test_segments_are_built_early_only_in_ticks_with_room_for_what_that_takes(monkeypatch):
    """Building a segment early is deferrable: it starts only where the tick has room for
    twice what it has been taking (capped at 3/4 of a period), so a slow build does not run
    into the next deadline; ticks with less room leave it to a later one."""
    from trajgen.stream.follow import FollowSource

    period, cost = 1 / RATE, 0.6 / RATE  # an early build takes 60 % of a tick
    # The rest of each tick's work, in periods: 7 of them, so that builds (every 10 ticks)
    # meet each in turn.
    used = [0.05, 0.3, 0.1, 0.45, 0.2, 0.35, 0.15]
    clock = ScriptClock()
    prepare, ahead = FollowSource.prepare, FollowSource.ahead
    builds = []  # clock time at the start of each early build

    def busy_prepare(self, k):
        prepare(self, k)
        clock.advance(used[k % len(used)] * period)

    def slow_ahead(self, k):
        start = clock.now()
        built = ahead(self, k)
        if built:
            builds.append(start)
            clock.advance(cost)
        return built

    monkeypatch.setattr(FollowSource, "prepare", busy_prepare)
    monkeypatch.setattr(FollowSource, "ahead", slow_ahead)
    pushed = []
    plan, bus, report = follow_run(pushes([k / 30 for k in range(61)], pushed), clock=clock)
    writes = np.array(bus.times)
    left = np.array([writes[np.searchsorted(writes, t, side="right")] - t for t in builds])
    assert len(left) > 30  # most segments are still built early
    # Once the cost is learned (a mean with weight 1/8), no build starts with less room than
    # 3/4 of a period; the half period alone lets them start with 60 % left, and overrun.
    assert left[10:].min() >= 0.75 * period - 1e-9
    assert report.follow.dropped == 0 and report.follow.starved == 0
    assert_safe(plan, bus, START)


def test_a_lag_of_one_interval_still_passes_through_every_target():
    pushed = []
    plan, bus, report = follow_run(pushes([k / 30 for k in range(31)], pushed), lag=1 / 30)
    # The tangent at the newest target is estimated backward; where that would accelerate
    # too hard the segment gets another tangent (counted), never another time.
    assert report.follow.delay == 0 and report.follow.dropped == 0
    assert_safe(plan, bus, START)
    times, goals = goals_at(bus, plan)
    for t, q in pushed:
        row = np.flatnonzero(np.abs(times - (t + 1 / 30)) < 1e-9)
        np.testing.assert_allclose(goals[row[-1]], q, atol=1e-9)


def test_starvation_decelerates_to_rest_holds_and_resumes_smoothly():
    pushed = []
    times = [k / 30 for k in range(31)] + [2.0 + k / 30 for k in range(31)]

    def paused_wave(t):  # the wave to its peak at 1 s (at rest there), on again from 2 s
        return target(t if t <= 1.0 else t - 1.0)

    plan, bus, report = follow_run(pushes(times, pushed, paused_wave), lag=0.1)
    stats = report.follow
    # The restart's first segment spans lag + a tick from rest; the next may be slowed once.
    assert stats.starved == 1 and stats.retimed <= 1
    assert_safe(plan, bus, START)
    t, goals = goals_at(bus, plan)
    gap = (t > 1.7) & (t < 2.1)  # no target from 1.1 s to 2.1 s, lag 0.1 s
    held = goals[gap]
    assert np.abs(np.diff(held, axis=0)).max() < 1e-12  # at rest, holding
    np.testing.assert_allclose(held[0], pushed[30][1], atol=1e-9)  # on the last target
    # Moving again after the gap.
    assert np.abs(goals[t > 2.3][-1] - held[0]).max() > 1.0


def test_a_follower_started_away_from_its_targets_goes_to_them_and_catches_up():
    """The first target 50 deg from the arm: the arm gets there within the limits (the
    segments slowed down, counted), then plays faster than the targets until it runs lag
    behind them again, not lag plus the time the move took."""
    pushed = []

    def far_wave(t):
        return [50 + 10 * math.sin(math.pi * t), 5 + 10 * math.sin(math.pi * t)]

    plan, bus, report = follow_run(pushes([k / 30 for k in range(151)], pushed, far_wave))
    stats = report.follow
    assert stats.retimed >= 1 and stats.dropped == 0
    assert stats.delay < 1e-9  # caught up
    assert_safe(plan, bus, START)
    times, goals = goals_at(bus, plan)
    late = [(t, q) for t, q in pushed if t > 0.1 + 3.5]
    assert late
    for t, q in late:
        row = np.flatnonzero(np.abs(times - (t + 0.1)) < 1e-9)
        assert row.size, t
        np.testing.assert_allclose(goals[row[-1]], q, atol=1e-9)


def test_out_of_order_and_past_targets_are_dropped_and_outside_ones_clamped():
    pushed = []
    script = pushes([k / 30 for k in range(20)], pushed)
    script.append((0.1 + 0.3 + 1e-4, lambda f: f.push([10, 5], t=f.now() - 0.05)))  # older
    script.append((0.1 + 0.5 + 1e-4, lambda f: f.push([10, 5], t=f.now() - 1.0)))  # past
    script.append((0.1 + 20 / 30, lambda f: f.push({"tilt": 80})))  # above tilt's max 45
    plan, bus, report = follow_run(script, lag=0.1)
    stats = report.follow
    assert stats.dropped == 2 and stats.clamped == 1
    assert "joint 'tilt' 80 deg clamped to 45" in stats.last_clamp
    assert stats.retimed >= 1 and "stay within the limits" in stats.last_retime  # a jump
    assert_safe(plan, bus, START)
    _, goals = goals_at(bus, plan)
    assert goals[:, 1].max() <= 45 + 1e-9


def test_bad_pushes_raise_value_errors():
    plan = parse_plan("follow.yaml", FOLLOW)
    clock = ScriptClock()
    bus = open_bus(plan, "ids=1,2")
    bus.serial.sim_bus.clock = clock.now
    with Arm.open(plan, bus=bus, clock=clock) as arm:
        with pytest.raises(ValueError, match="lag must be a positive"):
            arm.follow(lag=0)
        with arm.follow(lag=0.1) as follower:
            with pytest.raises(ValueError, match="no joint named 'knee'"):
                follower.push({"knee": 1})
            with pytest.raises(ValueError, match="1 positions for 2 joints"):
                follower.push([1])
            with pytest.raises(ValueError, match="finite"):
                follower.push([math.nan, 0])
            with pytest.raises(RuntimeError, match="a motion is running"):
                arm.move_to({"pan": 1})
    bus.close()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    steps=st.lists(
        st.tuples(st.floats(0.001, 0.3), st.floats(-100, 100), st.floats(-60, 60)),
        min_size=1,
        max_size=25,
    ),
    lag=st.floats(0.01, 0.3),
)
def test_any_targets_at_any_times_never_trip_the_guard(steps, lag):
    """Jumps, targets outside the range, jittered and bursty timing, gaps: always inside."""
    script, t = [], 0.0
    for gap, pan, tilt in steps:
        t += gap
        script.append((0.05 + t, lambda f, q=(pan, tilt): f.push(list(q))))
    plan, bus, report = follow_run(script, lag=lag)
    assert report.follow.targets == len(steps)
    assert_safe(plan, bus, START)


@settings(max_examples=300, deadline=None)
@given(
    q=st.lists(st.floats(-60, 60), min_size=4, max_size=4),
    v=st.lists(st.floats(-200, 200), min_size=4, max_size=4),
    h=st.floats(0.002, 1.0),
)
def test_the_live_segment_check_agrees_with_extrema(q, v, h):
    from trajgen.limits import extrema
    from trajgen.spline import HermiteSpline
    from trajgen.stream.follow import _Cubic
    from trajgen.stream.guard import Bounds

    bounds = Bounds(np.array([-45.0, -45]), np.array([45.0, 45]), np.array([120.0, 120]),
                    np.array([600.0, 600]))  # fmt: skip
    qa, qb, va, vb = np.array(q[:2]), np.array(q[2:]), np.array(v[:2]), np.array(v[2:])
    ex = extrema(HermiteSpline([0.0, h], np.stack([qa, qb]), np.stack([va, vb])))

    def inside(margin):
        return bool(
            np.all(ex.low.min(axis=0) >= bounds.low - margin)
            and np.all(ex.high.max(axis=0) <= bounds.high + margin)
            and np.all(ex.peak_velocity <= bounds.velocity * (1 - 1e-9) + margin)
            and np.all(ex.peak_acceleration <= bounds.acceleration * (1 - 1e-9) + margin)
        )

    fits = _Cubic(0.0, h, qa, va, qb, vb).fits(bounds)
    if fits:
        assert inside(1e-6)
    else:
        assert not inside(-1e-6)


def _bounds():
    from trajgen.stream.guard import Bounds

    return Bounds(np.array([-45.0, -45]), np.array([45.0, 45]), np.array([120.0, 120]),
                  np.array([600.0, 600]))  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(
    q=st.lists(st.floats(-60, 60), min_size=4, max_size=4),
    va=st.lists(st.floats(-150, 150), min_size=2, max_size=2),
    candidates=st.lists(
        st.tuples(st.floats(0.002, 1.0), st.floats(-150, 150), st.floats(-150, 150)),
        min_size=1,
        max_size=12,
    ),
)
def test_the_batched_check_picks_the_first_candidate_that_fits_alone(q, va, candidates):
    """The loop tests a group of candidate segments in one batch: the one it picks is the
    first that passes the check on its own, and none when none does."""
    from trajgen.stream.follow import _Cubic, _Envelope, first_fit

    bounds = _bounds()
    qa, qb, va = np.array(q[:2]), np.array(q[2:]), np.array(va)
    alone = [_Cubic(0.0, h, qa, va, qb, np.array([v0, v1])).fits(bounds)
             for h, v0, v1 in candidates]  # fmt: skip
    h = np.array([c[0] for c in candidates])
    vb = np.array([c[1:] for c in candidates])
    index = first_fit(_Envelope(bounds), h, qa, va, qb, vb)
    assert index == (alone.index(True) if True in alone else None)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(
        st.tuples(
            st.sampled_from([1 / 30, 1 / 30, 1 / 60, 0.05, 0.3]),
            st.floats(-80, 80),
            st.floats(-40, 40),
        ),
        min_size=2,
        max_size=40,
    ),
    lag=st.sampled_from([0.04, 0.1, 0.2]),
)
# Committed ahead, a segment starts on a tick's curve time to within rounding (0.3 against
# 120/300 - 0.1): that goal is still the previous segment's end, not the first to use it.
@example(steps=[(0.3, 0.0, 2.0), (1 / 30, 0.0, 0.0), (1 / 30, 0.0, 0.0)], lag=0.1)
def test_committing_segments_ahead_plays_the_same_curve(steps, lag):
    """The loop commits a follower's next segment early when it has room; the curve it plays,
    the counts and the latencies are those of committing each segment only when it is due."""
    from trajgen.limits import JointLimits
    from trajgen.stream.follow import FollowSource

    bounds = _bounds()
    limits = [JointLimits(-45, 45, 120, 600)] * 2
    rate = 300

    def play(ahead: bool):
        source = FollowSource(np.zeros(2), bounds, limits, limits, rate, lag, 0.5,
                              ["pan", "tilt"], "deg", math.pi / 180)  # fmt: skip
        source.start(0.0)
        script, t = [], 0.0
        for gap, pan, tilt in steps:
            t += gap
            script.append((t - lag, [pan, tilt]))  # pushed at its own time, on the arm's clock
        samples, k = [], 0
        while source.count is None and k < 100 * rate:
            tau = k / rate - lag
            while script and script[0][0] <= tau:
                when, q = script.pop(0)
                source.push(q, when + lag)
            if not script and not source.closing:
                source.close()
            samples.append(source.at(k))
            k += 1
            source.prepare(k)
            if ahead:
                source.ahead(k)
        return np.array([np.concatenate(s) for s in samples]), source.stats

    eager, due = play(True), play(False)
    assert eager[0].shape == due[0].shape
    np.testing.assert_allclose(eager[0], due[0], atol=1e-9)
    for name in ("targets", "dropped", "clamped", "retimed", "starved"):
        assert getattr(eager[1], name) == getattr(due[1], name), name
    np.testing.assert_allclose(eager[1].latencies, due[1].latencies, atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(
    steps=st.lists(
        st.tuples(
            st.sampled_from([1e-4, 1 / 60, 1 / 30, 1 / 30, 0.05, 0.3]),
            st.sampled_from([0.0, 0.0, 0.002, 0.03, 0.12]),
            st.floats(-80, 80),
            st.floats(-60, 60),
        ),
        min_size=2,
        max_size=40,
    ),
    skips=st.dictionaries(st.integers(0, 600), st.integers(1, 12), max_size=8),
    lag=st.sampled_from([0.04, 0.1, 0.2]),
    origin=st.sampled_from([0.0, 21626.1, 1e6 + 1 / 3]),
)
def test_late_targets_and_skipped_slots_never_trip_the_guard(steps, skips, lag, origin):
    """What a real host does to a follower: targets that reach the loop late (after their own
    time) and in bursts, ticks that wake late so slots are skipped, and a clock that reads
    hours or days since boot (``origin``). Every goal still passes the command guard, against
    the goals before it whatever the gaps, and the follower ends at rest."""
    from trajgen.limits import JointLimits
    from trajgen.stream.follow import FollowSource
    from trajgen.stream.guard import CommandGuard

    bounds = _bounds()
    limits = [JointLimits(-45, 45, 120, 600)] * 2
    rate = 300
    source = FollowSource(np.zeros(2), bounds, limits, limits, rate, lag, 0.5, ["pan", "tilt"],
                          "deg", math.pi / 180)  # fmt: skip
    source.start(origin)
    guard = CommandGuard(bounds, 1 / rate)
    guard.start(np.zeros(2))
    arrivals, t = [], 0.0
    for gap, late, pan, tilt in steps:
        t += gap
        arrivals.append((t + late, t, [pan, tilt]))  # (reaches the loop, its time, target)
    arrivals.sort(key=lambda item: item[0])
    k, sampled = 0, 0
    while source.count is None and k < 200 * rate:
        k += skips.get(sampled, 0)  # the tick woke that many slots late
        sampled += 1
        goal, _ = source.at(k)
        guard.check(goal, k)  # raises GuardTrip
        now = (k + 1) / rate  # from tick 0, due at ``origin`` on the loop's clock
        while arrivals and arrivals[0][0] <= now:
            _, when, q = arrivals.pop(0)
            source.push(q, origin + when)
        if not arrivals and not source.closing:
            source.close()
        k += 1
        source.prepare(k)
        if k % 3:
            source.ahead(k)
    assert source.count is not None


@settings(max_examples=300, deadline=None)
@given(
    q=st.lists(st.floats(-45, 45), min_size=2, max_size=2),
    w=st.lists(st.floats(-100, 100), min_size=2, max_size=2),
    share=st.floats(0.5, 1.0),
    h=st.floats(0.01, 0.2),
    delay=st.floats(0.001, 0.3),
)
def test_a_segment_that_catches_up_still_leaves_room_to_stop(q, w, share, h, delay):
    """Behind after a retime, the follower plays segments faster, their tangents scaled up to
    match: targets moving at ``w`` with the arm already moving at ``w / share``. Each segment
    still ends where full deceleration stops every joint inside its range, as every committed
    tangent must (a stop, a starvation or a replan may start there)."""
    from hypothesis import assume

    from trajgen.limits import JointLimits
    from trajgen.stream.follow import FollowSource

    bounds = _bounds()
    limits = [JointLimits(-45, 45, 120, 600)] * 2
    q_a, w = np.array(q), np.array(w)
    v_a = np.clip(w / share, -120, 120)
    a = bounds.acceleration

    def room(position, velocity):
        turn = position + velocity * np.abs(velocity) / (2 * a)
        return bool(np.all((turn >= bounds.low - 1e-9) & (turn <= bounds.high + 1e-9)))

    assume(room(q_a, v_a))  # where a committed segment ends
    source = FollowSource(q_a, bounds, limits, limits, 300, 0.1, 0.5, ["pan", "tilt"], "deg",
                          math.pi / 180)  # fmt: skip
    source.start(0.0)
    source._end, source._first = (0.0, q_a, v_a), False  # moving, 'delay' behind the targets
    source.stats.delay = delay
    source.push(np.clip(q_a + w * h, -45, 45), h - delay)  # reached at curve time h
    source.push(np.clip(q_a + 2 * w * h, -45, 45), 2 * h - delay)
    source.prepare(0)
    _, q_b, v_b = source._end
    assert room(q_b, v_b), (q_b, v_b)
