"""Calibration written into a waypoint file: only the calibration changes, byte for byte."""

import difflib
import math
import os
import stat

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from tests.cli.test_contract import mutated
from trajgen.calibrate.maths import JointCalibration
from trajgen.calibrate.yamlfile import (
    EditError,
    calibrated_text,
    check_writable,
    write_calibrated,
)
from trajgen.config import parse_plan
from trajgen.errors import ConfigError
from trajgen.files import OutputPathError
from trajgen.limits import extrema


def results(*rows):
    return [JointCalibration(n, i, o, inv, lo, hi, lo - 5, hi + 5) for n, i, o, inv, lo, hi in rows]


RICH = """\
# My arm, calibrated by hand on the bench.
%YAML 1.1
---
rate_hz: 100          # control rate in Hz (default 100)
units: deg            # deg | rad

joints:
  # the shoulder turns on a bearing
  - name: shoulder
    id: 1                                                         # servo id on the bus
    limits: {min: -90, max: 90, velocity: 180, acceleration: 720}  # each optional
    offset: 0          # joint angle when the servo reads 0
    inverted: false    # true if the joint turns the other way

  # the elbow has no calibration yet
  - name: "elbow"
    id: 2
    limits:
      velocity: 1e2   # deg/s
      acceleration: 400

  # the wrist is a flow mapping
  - {name: wrist, id: 3}       # flow joint
  - name: gripper
    id: 4
# waypoints below
waypoints:
  - {t: 0.0, q: [0, 0, 0, 0]}
  - {t: 1.5, q: [30, -20, 5, 0], v: [null, 0, null, null]}   # v pins velocities
  - {t: 6.0, q: {shoulder: 50, elbow: 25, wrist: 40, gripper: 0}}  # a long line{LONG}
...
# after the document
""".replace("{LONG}", " that goes on past one hundred characters for sure")
RICH_RESULTS = results(
    ("shoulder", 1, 12.5, True, -80.25, 85.0),
    ("elbow", 2, -3.0, False, -30.0, 40.0),
    ("wrist", 3, 0.0, False, -10.0, 50.0),
    ("gripper", 4, 7.75, True, -1.5, 2.5),
)


def changes(old, new):
    """The lines removed and the lines added, each in file order."""
    diff = list(difflib.ndiff(old.splitlines(), new.splitlines()))
    return [d[2:] for d in diff if d[:2] == "- "], [d[2:] for d in diff if d[:2] == "+ "]


def test_only_the_calibration_changes_and_everything_else_is_kept():
    text = calibrated_text("arm.yaml", RICH, RICH_RESULTS)
    removed, added = changes(RICH, text)
    assert removed == [
        "    limits: {min: -90, max: 90, velocity: 180, acceleration: 720}  # each optional",
        "    offset: 0          # joint angle when the servo reads 0",
        "    inverted: false    # true if the joint turns the other way",
        "  - {name: wrist, id: 3}       # flow joint",
    ]
    assert added == [
        "    limits: {min: -80.25, max: 85.0, velocity: 180, acceleration: 720} # each optional",
        "    offset: 12.5       # joint angle when the servo reads 0",
        "    inverted: true     # true if the joint turns the other way",
        "      min: -30.0",
        "      max: 40.0",
        "    offset: -3.0",
        "    inverted: false",
        "  - {name: wrist, id: 3, limits: {min: -10.0, max: 50.0}, offset: 0.0, inverted: false}"
        " # flow joint",
        "    limits: {min: -1.5, max: 2.5}",
        "    offset: 7.75",
        "    inverted: true",
    ]
    # New keys go where the format lists them, and above the next joint's comment.
    assert "      acceleration: 400\n    offset: -3.0\n    inverted: false\n\n  # the wrist" in text
    assert "    id: 4\n    limits: {min: -1.5, max: 2.5}\n    offset: 7.75\n" in text
    assert "    inverted: true\n# waypoints below\nwaypoints:" in text
    plan = parse_plan("arm.yaml", text)
    assert [(j.offset, j.inverted) for j in plan.joints] == [
        (12.5, True), (-3.0, False), (0.0, False), (7.75, True)
    ]  # fmt: skip
    assert plan.joints[1].limits.velocity == 100 and plan.joints[0].limits.acceleration == 720


def test_writing_the_present_values_changes_nothing():
    text = calibrated_text("arm.yaml", RICH, RICH_RESULTS)
    assert calibrated_text("arm.yaml", text, RICH_RESULTS) == text


INDENTLESS = """\
units: rad
joints:
- name: pan
  id: 1
  limits:
    min: -1
    max: 1
- name: tilt
  id: 2
waypoints:
- t: 0
  q: [0, 0]
- t: 1
  q: [0.1, 0.2]
"""


def test_an_indentless_block_style_stays_so():
    text = calibrated_text(
        "pt.yaml",
        INDENTLESS,
        results(("pan", 1, 0.5, False, -0.9, 0.9), ("tilt", 2, 0.0, True, -1.0, 1.0)),
    )
    assert changes(INDENTLESS, text) == (
        ["    min: -1", "    max: 1"],
        ["    min: -0.9", "    max: 0.9", "  offset: 0.5", "  inverted: false",
         "  limits: {min: -1.0, max: 1.0}", "  offset: 0.0", "  inverted: true"],
    )  # fmt: skip


def test_limits_shared_through_an_alias_become_each_joints_own():
    source = (
        "joints:\n"
        "  - {name: a, id: 1, limits: &common {velocity: 2}}\n"
        "  - {name: b, id: 2, limits: *common}\n"
        "waypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [0.1, 0.1]}]\n"
    )
    text = calibrated_text(
        "x.yaml", source, results(("a", 1, 0.1, False, -1, 1), ("b", 2, 0.2, True, -2, 2))
    )
    plan = parse_plan("x.yaml", text)
    assert [(j.limits.min, j.limits.max, j.limits.velocity) for j in plan.joints] == [
        (-1, 1, 2), (-2, 2, 2)
    ]  # fmt: skip


def test_a_flow_style_joints_list_and_a_flow_file():
    source = (
        "{units: rad, joints: [{name: a, id: 1}], waypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]}\n"
    )
    text = calibrated_text("x.yaml", source, results(("a", 1, 0.25, True, -2, 2)))
    assert parse_plan("x.yaml", text).joints[0].offset == 0.25
    assert text.count("\n") == 1


def test_joints_that_do_not_match_are_refused():
    with pytest.raises(EditError, match="joint 0 is 'shoulder', not 'base'"):
        calibrated_text("arm.yaml", RICH, results(("base", 1, 0, False, -1, 1)) * 4)
    with pytest.raises(EditError, match="has 4 joints, calibrated 1"):
        calibrated_text("arm.yaml", RICH, results(("shoulder", 1, 0, False, -1, 1)))


def test_a_name_that_yaml_reads_as_a_number_is_asked_in_quotes():
    source = "joints: [{name: -.inf, id: 1}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n"
    with pytest.raises(EditError, match=r"joint 0: its name '-.inf' reads as -inf to ruamel"):
        calibrated_text("x.yaml", source, results(("-.inf", 1, 0, False, -1, 1)))


def test_a_name_that_ruamel_cannot_read_is_refused_with_one_line():
    # trajgen's loader reads 0b_ as a name (it takes numbers in decimal only); ruamel.yaml's
    # resolver takes it for a binary int and fails inside its constructor.
    source = "joints: [{name: 0b_, id: 1}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n"
    with pytest.raises(EditError, match=r"x.yaml: ruamel.yaml cannot edit it: .* in quotes"):
        calibrated_text("x.yaml", source, results(("0b_", 1, 0, False, -1, 1)))


def test_in_place_keeps_the_original_as_bak_its_line_ends_and_its_permissions(tmp_path):
    path = tmp_path / "arm.yaml"
    original = RICH.replace("\n", "\r\n").encode()
    path.write_bytes(original)
    path.chmod(0o640)
    text = calibrated_text(str(path), RICH, RICH_RESULTS)
    written = write_calibrated(str(path), original, text, None)
    assert written == [str(path), str(path) + ".bak"]
    assert (tmp_path / "arm.yaml.bak").read_bytes() == original
    assert path.read_bytes() == text.replace("\n", "\r\n").encode()
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert sorted(os.listdir(tmp_path)) == ["arm.yaml", "arm.yaml.bak"]  # no temporary left


def test_a_new_file_leaves_the_input_alone(tmp_path):
    path, out = tmp_path / "arm.yaml", tmp_path / "new.yaml"
    path.write_text(RICH)
    text = calibrated_text(str(path), RICH, RICH_RESULTS)
    assert write_calibrated(str(path), RICH.encode(), text, str(out)) == [str(out)]
    assert path.read_text() == RICH and out.read_text() == text
    assert not (tmp_path / "arm.yaml.bak").exists()


def test_a_file_changed_meanwhile_is_not_overwritten(tmp_path):
    path = tmp_path / "arm.yaml"
    path.write_text(RICH + "# edited meanwhile\n")
    text = calibrated_text(str(path), RICH, RICH_RESULTS)
    with pytest.raises(EditError, match="changed while it was being calibrated; nothing written"):
        write_calibrated(str(path), RICH.encode(), text, None)
    assert path.read_text().endswith("# edited meanwhile\n")
    assert not (tmp_path / "arm.yaml.bak").exists()


def test_outputs_are_checked_before_anything_starts(tmp_path):
    path = tmp_path / "arm.yaml"
    path.write_text(RICH)
    check_writable(str(path), None)
    (tmp_path / "arm.yaml.bak").mkdir()
    with pytest.raises(OutputPathError, match="arm.yaml.bak: is a directory"):
        check_writable(str(path), None)
    with pytest.raises(OutputPathError, match="is the input file"):
        check_writable(str(path), str(path))
    link = tmp_path / "link.yaml"
    link.symlink_to(path)
    with pytest.raises(OutputPathError, match="link.yaml: is a symbolic link"):
        check_writable(str(link), None)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_any_file_trajgen_reads_is_edited_exactly_or_refused(case):
    name, source = case
    try:
        plan = parse_plan(name, source)
    except ConfigError:
        assume(False)
    reach = extrema(plan.spline())  # limits that hold the whole curve, overshoot and all
    low, high = reach.low.min(axis=0), reach.high.max(axis=0)
    wanted = [
        JointCalibration(
            j.name,
            j.id,
            1.25 * k,
            k % 2 == 0,
            float(math.floor(low[k]) - 1),
            float(math.ceil(high[k]) + 1),
            0,
            0,
        )  # fmt: skip
        for k, j in enumerate(plan.joints)
    ]
    try:
        text = calibrated_text(name, source, wanted)
    except EditError:
        return
    edited = parse_plan(name, text)
    assert [(j.offset, j.inverted, j.limits.min, j.limits.max) for j in edited.joints] == [
        (w.offset, w.inverted, w.min, w.max) for w in wanted
    ]
    assert [(j.limits.velocity, j.limits.acceleration) for j in edited.joints] == [
        (j.limits.velocity, j.limits.acceleration) for j in plan.joints
    ]
    np.testing.assert_array_equal(edited.positions, plan.positions)
    np.testing.assert_array_equal(edited.times, plan.times)
