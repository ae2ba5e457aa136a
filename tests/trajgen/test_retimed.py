"""validate --retime -o: the retimed waypoint file keeps everything but the times, and passes."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajgen.config import LimitError, parse_plan
from trajgen.retimed import retime_lines, retimed_file

FAST = """\
# A pan that moves too fast in the middle.
units: deg
endpoints: rest
joints:
  - name: pan        # the base
    id: 1
    limits: {velocity: 30, acceleration: 100}
waypoints:
  - {t: 0, q: [0]}     # start
  - {t: 1.5, q: [20]}   # slow enough
  - {t: 2.5, q: [60]}   # too fast
  - {t: 4, q: [55]}
  - {t: 6.25, q: [0]}   # home
"""


def t_values(text):
    return [float(m) for m in re.findall(r"\{t: ([^,]+),", text)]


def test_only_the_times_change_and_the_comments_stay():
    result = retimed_file("fast.yaml", FAST)
    assert result.comments_kept
    old, new = FAST.splitlines(), result.text.splitlines()
    assert len(old) == len(new)
    for before, after in zip(old, new, strict=True):
        # Every line equals the input's once its time is put back.
        assert re.sub(r"\{t: [^,]+,", "{t: T,", before) == re.sub(r"\{t: [^,]+,", "{t: T,", after)
    assert t_values(result.text) == [0, 1.5, 3.19, 4.69, 7.189]
    assert t_values(result.text) == result.after.tolist()


def test_the_retimed_file_passes_and_no_segment_is_shorter_than_the_limits_need():
    result = retimed_file("fast.yaml", FAST)
    plan = parse_plan("out.yaml", result.text)  # raises if a limit breaks
    exact = parse_plan("fast.yaml", FAST, retime=True)
    assert np.all(np.diff(plan.times) >= np.diff(exact.times) - 1e-12)
    # Rounded up to the millisecond, never more than one per segment.
    assert np.allclose(plan.times * 1000, np.round(plan.times * 1000), atol=1e-6)
    assert np.all(np.diff(plan.times) - np.diff(exact.times) < 1e-3 + 1e-12)


def test_the_report_names_each_stretched_segment_and_its_factor():
    lines = retime_lines(retimed_file("fast.yaml", FAST))
    assert lines == [
        "  --retime: duration 6.25 s -> 7.189 s; 2 of 4 segments stretched:",
        "    segment 1-2: 1 s -> 1.69 s (x1.69)",
        "    segment 3-4: 2.25 s -> 2.499 s (x1.11)",
    ]


def test_a_file_that_meets_its_limits_comes_back_unchanged():
    passing = FAST.replace("{velocity: 30, acceleration: 100}", "{velocity: 300}")
    result = retimed_file("ok.yaml", passing)
    assert result.text == passing and not result.changed.any()
    assert retime_lines(result) == ["  --retime: no change: the file already meets its limits"]


def test_a_position_limit_still_broken_after_retiming_is_a_limit_error():
    text = FAST.replace("{velocity: 30", "{max: 60, velocity: 30")  # waypoint 2 on it
    with pytest.raises(LimitError) as info:
        retimed_file("fast.yaml", text)
    assert {v.kind for v in info.value.violations} == {"max"}


def test_the_file_s_own_precision_is_kept_for_segments_not_stretched():
    text = FAST.replace("t: 1.5,", "t: 1.5005,").replace("t: 4,", "t: 4.0002,")
    result = retimed_file("fine.yaml", text)
    before, after = np.diff(result.before), np.diff(result.after)
    kept = ~result.changed
    assert kept.any()
    np.testing.assert_allclose(after[kept], before[kept], rtol=0, atol=1e-12)
    assert t_values(result.text)[1] == 1.5005  # before the first stretch: untouched


def test_a_time_that_is_an_alias_is_written_from_the_data_and_says_so():
    text = FAST.replace("acceleration: 100}", "acceleration: &late 100}").replace(
        "{t: 6.25, q: [0]}", "{t: *late, q: [0]}"
    )
    result = retimed_file("alias.yaml", text)
    assert not result.comments_kept
    assert result.text.startswith("# Retimed by trajgen from alias.yaml, written from its data")
    plan = parse_plan("out.yaml", result.text)
    assert plan.joints[0].limits.acceleration == 100  # the anchor's other use is untouched
    assert plan.times[-1] > 100 and plan.times.tolist() == result.after.tolist()


def test_rate_overrides_the_plan_returned_and_not_the_file():
    result = retimed_file("fast.yaml", FAST, rate_hz=50)
    assert result.plan.rate_hz == 50
    assert parse_plan("out.yaml", result.text).rate_hz == 100


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.integers(-90, 90), min_size=3, max_size=7),
    spacing=st.lists(st.sampled_from([0.2, 0.5, 1, 1.25, 3]), min_size=6, max_size=6),
)
def test_any_retimed_file_passes_and_keeps_every_line_but_its_times(q, spacing):
    times = np.concatenate([[0.0], np.cumsum(spacing[: len(q) - 1])])
    text = "units: deg\njoints: [{name: a, limits: {velocity: 40, acceleration: 120}}]\n"
    text += "waypoints:\n" + "".join(
        f"  - {{t: {t:g}, q: [{p}]}}  # waypoint {k}\n"
        for k, (t, p) in enumerate(zip(times, q, strict=True))
    )
    result = retimed_file("any.yaml", text)
    parse_plan("out.yaml", result.text)
    assert result.comments_kept
    strip = lambda s: re.sub(r"\{t: [^,]+,", "{t: T,", s)  # noqa: E731
    assert strip(result.text) == strip(text)
