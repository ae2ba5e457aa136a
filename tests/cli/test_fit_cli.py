"""`trajgen fit`: a recording in, the fewest waypoints that reproduce it out, end to end."""

import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES, run_cli
from trajgen import CatmullRom
from trajgen.config import load_plan
from trajgen.recording import read_recording

JOINTS = """\
rate_hz: 50
tension: 0.5
units: deg
tangents: {tangents}
endpoints: neighbor
joints:
  - name: base
    id: 1
    limits: {{min: -90, max: 90, velocity: 200, acceleration: 2000}}
    offset: 12.5
  - name: gripper
    id: 2
    limits: {{min: 0, max: 60}}
    inverted: true
waypoints:
  - {{t: 0, q: [0, 10]}}
  - {{t: 1, q: [1, 10]}}
"""


def motion(rate=50.0, seconds=20.0):
    """A smooth demonstration: a sine on the base, the project's spline on the gripper."""
    t = np.arange(0.0, seconds + 1e-9, 1.0 / rate)
    base = 40.0 * np.sin(2 * np.pi * t / 7.0) * np.sin(np.pi * t / seconds) ** 2
    knots = seconds * np.array([0.0, 0.25, 0.3, 0.6, 0.65, 1.0])
    closed = [[10.0], [10.0], [45.0], [45.0], [10.0], [10.0]]
    gripper = CatmullRom(knots, closed, endpoints="rest")(t)[:, 0]
    return t, np.column_stack([base, gripper])


def write_log(path, t, commanded, measured=None, every=1):
    """A CSV in the format of `trajgen stream --log` (measured on every `every`-th row)."""
    lines = ["phase,t_plan,t_sent,base,gripper,base.measured,gripper.measured"]
    for k, (tk, q) in enumerate(zip(t.tolist(), commanded.tolist(), strict=True)):
        seen = ",".join(map(repr, measured[k].tolist())) if measured is not None else ","
        if measured is not None and k % every:
            seen = ","
        lines.append(f"trajectory,{tk!r},{tk + 1e-4!r},{q[0]!r},{q[1]!r},{seen}")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def joints(tmp_path):
    def make(tangents="catmull-rom", text=JOINTS):
        path = tmp_path / "arm.yaml"
        path.write_text(text.format(tangents=tangents))
        return path

    return make


def assert_reproduces(out, t, q, tolerance):
    plan = load_plan(out)
    assert plan.endpoints == "rest" and plan.times[0] == 0.0
    curve = plan.spline()(t - t[0])
    assert np.all(np.abs(curve - q) <= tolerance), (np.abs(curve - q) / tolerance).max()
    return plan


@pytest.mark.parametrize("tangents", ["catmull-rom", "monotone"])
def test_a_log_becomes_a_short_file_that_validates_and_reproduces_every_sample(
    tmp_path, joints, tangents
):
    t, q = motion()
    raw = tmp_path / "run.csv"
    write_log(raw, t + 3.0, q)  # a log's times start where streaming began
    out = tmp_path / "taught.yaml"
    done = run_cli("fit", raw, "--joints", joints(tangents), "-o", out)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    plan = assert_reproduces(out, t, q, 0.5)
    assert plan.tangents == tangents and plan.units == "deg" and plan.rate_hz == 50
    assert 4 <= len(plan.times) <= len(t) / 10
    # The joints block, with its calibration, is the --joints file's.
    source = load_plan(joints(tangents))
    assert plan.joints == source.joints
    text = out.read_text()
    assert text.startswith("# Fitted by `trajgen fit` from ")
    assert "its commanded positions, t_plan from 0" in text
    assert f"{len(t)} samples -> {len(plan.times)} waypoints" in text
    assert "within 0.5 deg of every sample" in text
    assert done.stdout.startswith(f"{out}: {len(plan.times)} waypoints from {len(t)} samples")
    validated = run_cli("validate", out)
    assert validated.returncode == 0, validated.stderr


def test_the_measured_positions_are_used_when_every_row_has_them(tmp_path, joints):
    t, q = motion(seconds=10.0)
    measured = q + np.array([2.0, -1.5])  # lagging servos, far beyond the tolerance
    raw = tmp_path / "run.csv"
    write_log(raw, t, q, measured)
    out = tmp_path / "taught.yaml"
    assert run_cli("fit", raw, "--joints", joints(), "-o", out).returncode == 0
    assert_reproduces(out, t, measured, 0.5)
    assert "its measured positions" in out.read_text()
    # Measured on every other row only: the commanded ones.
    write_log(raw, t, q, measured, every=2)
    assert run_cli("fit", raw, "--joints", joints(), "-o", out).returncode == 0
    assert_reproduces(out, t, q, 0.5)
    assert "its commanded positions" in out.read_text()


def test_per_joint_tolerances_in_the_files_units(tmp_path, joints):
    t, q = motion(seconds=10.0)
    raw = tmp_path / "run.csv"
    write_log(raw, t, q)
    loose = tmp_path / "loose.yaml"
    tight = tmp_path / "tight.yaml"
    assert (
        run_cli("fit", raw, "--joints", joints(), "-o", loose, "--tolerance", "2").returncode == 0
    )
    done = run_cli("fit", raw, "--joints", joints(), "-o", tight, "--tolerance", "2,base=0.05")
    assert done.returncode == 0, done.stderr
    assert_reproduces(loose, t, q, 2.0)
    assert_reproduces(tight, t, q, np.array([0.05, 2.0]))
    assert len(load_plan(tight).times) > len(load_plan(loose).times)
    assert "base 0.05, gripper 2 deg of every sample" in tight.read_text()


def test_radians_default_to_half_a_degree(tmp_path):
    example = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")
    plan = load_plan(example)
    t = np.arange(0.0, 4.0001, 0.01)
    raw = tmp_path / "t.csv"  # the output of `trajgen sample`: t,<joint>...
    q = plan.spline()(t)
    rows = (f"{a!r},{b!r},{c!r}\n" for a, (b, c) in zip(t.tolist(), q.tolist(), strict=True))
    raw.write_text("t,pan,tilt\n" + "".join(rows))
    out = tmp_path / "pan.yaml"
    done = run_cli("fit", raw, "--joints", example, "-o", out)
    assert done.returncode == 0, done.stderr
    assert_reproduces(out, t, q, math.radians(0.5))
    assert "within 0.00873 rad" in out.read_text()


def test_a_fit_that_breaks_a_limit_is_written_and_named_with_exit_2(tmp_path, joints):
    t, q = motion(seconds=10.0)
    raw = tmp_path / "run.csv"
    write_log(raw, t, q)
    slow = joints(text=JOINTS.replace("velocity: 200", "velocity: 10"))
    out = tmp_path / "taught.yaml"
    done = run_cli("fit", raw, "--joints", slow, "-o", out)
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"trajgen: error: {out}:")
    assert "joint 'base' velocity" in lines[0] and "exceeds its limit 10 deg/s" in lines[0]
    assert lines[0].endswith(f"({out} is written anyway, to edit or to use with --retime)")
    assert out.exists()
    retimed = run_cli("validate", out, "--retime")
    assert retimed.returncode == 0, retimed.stderr


@pytest.mark.parametrize(
    ("csv", "where", "message"),
    [
        ("t_plan,base\n0,1\n1,2\n", ":1: ", "no column for joint 'gripper'"),
        ("t_plan,base,gripper,wrist\n0,1,2,3\n1,2,3,4\n", ":1: ", "column 'wrist' is not a joint"),
        ("phase,base,gripper\nx,1,2\nx,2,3\n", ":1: ", "no time column"),
        ("t_plan,base,gripper\n0,1,2\n1,x,3\n", ":3: ", "base must be a number, got 'x'"),
        ("t_plan,base,gripper\n0,1,2\n1,nan,3\n", ":3: ", "base must be finite, got nan"),
        ("t_plan,base,gripper\n0,1,2\n1,2\n", ":3: ", "the row has 2 values for 3 columns"),
        ("t_plan,base,gripper\n0,1,2\n1,2,3\n1,2,3\n", ":4: ", "t_plan 1.0 does not increase"),
        ("t_plan,base,gripper\n0,1,2\n", ":1: ", "at least 2 rows, got 1"),
        ("", ": ", "the file is empty"),
        (
            "t_plan,base,gripper,base.measured,gripper.measured\n0,1,,1,2\n1,1,2,,\n",
            ":2: ",
            "gripper must be a number, got nothing",
        ),
    ],
)
def test_a_bad_recording_is_one_line_with_its_line_and_writes_nothing(
    tmp_path, joints, csv, where, message
):
    raw = tmp_path / "run.csv"
    raw.write_text(csv)
    out = tmp_path / "taught.yaml"
    done = run_cli("fit", raw, "--joints", joints(), "-o", out)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [done.stderr.strip()]
    assert done.stderr.startswith(f"trajgen: error: {raw}{where}"), done.stderr
    assert message in done.stderr, done.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("tolerance", "message"),
    [
        ("0", "--tolerance: a tolerance must be a positive number, got 0"),
        ("-1", "a tolerance must be a positive number"),
        ("nan", "a tolerance must be a positive number"),
        ("fast", "'fast' is not a number"),
        ("0.5,elbow=1", "no joint 'elbow' in the waypoint file"),
        ("base=1,base=2", "joint 'base' is given twice"),
        ("0.5,1", "two values for every joint"),
        ("", "an empty entry"),
    ],
)
def test_a_bad_tolerance_is_refused(tmp_path, joints, tolerance, message):
    t, q = motion(seconds=2.0)
    raw = tmp_path / "run.csv"
    write_log(raw, t, q)
    out = tmp_path / "taught.yaml"
    done = run_cli("fit", raw, "--joints", joints(), "-o", out, "--tolerance", tolerance)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.splitlines()) == 1 and not out.exists()


def test_inputs_are_never_overwritten_and_missing_files_are_named(tmp_path, joints):
    t, q = motion(seconds=2.0)
    raw = tmp_path / "run.csv"
    write_log(raw, t, q)
    before = raw.read_text()
    done = run_cli("fit", raw, "--joints", joints(), "-o", raw)
    assert done.returncode == 2 and "is the recording" in done.stderr
    assert raw.read_text() == before
    done = run_cli("fit", raw, "--joints", joints(), "-o", joints())
    assert done.returncode == 2 and "is the --joints file" in done.stderr
    done = run_cli("fit", tmp_path / "none.csv", "--joints", joints(), "-o", tmp_path / "o.yaml")
    assert done.returncode == 2
    assert done.stderr.strip() == f"trajgen: error: {tmp_path / 'none.csv'}: no such file"
    done = run_cli("fit", raw, "--joints", tmp_path / "none.yaml", "-o", tmp_path / "o.yaml")
    assert done.returncode == 2 and "none.yaml: no such file" in done.stderr


def test_a_stream_log_of_an_example_fits_back(tmp_path):
    example = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")
    log = tmp_path / "run.csv"
    streamed = run_cli("stream", example, "--dry-run", "--fast", "--log", log)
    assert streamed.returncode == 0, streamed.stderr
    recording = read_recording(log, ["pan", "tilt"])
    assert recording.kind == "commanded" and len(recording.times) == 401
    out = tmp_path / "again.yaml"
    done = run_cli("fit", log, "--joints", example, "-o", out)
    assert done.returncode == 0, done.stderr
    plan = assert_reproduces(out, recording.times, recording.positions, math.radians(0.5))
    assert len(plan.times) < 401 / 10
    again = run_cli("stream", out, "--dry-run", "--fast")
    assert again.returncode == 0, again.stderr
