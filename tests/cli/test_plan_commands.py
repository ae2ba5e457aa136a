import csv
import io
import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES, run_cli
from trajgen.config import load_plan

BAD_OVERSHOOT = """\
units: deg
joints:
  - {name: shoulder, limits: {min: -90, max: 90}}
  - {name: elbow, limits: {min: -90, max: 90}}
waypoints:
  - {t: 0.0, q: [0, 0]}
  - {t: 1.0, q: [10, 90]}
  - {t: 1.5, q: [20, 85]}
  - {t: 3.0, q: [0, 0]}
"""


def assert_one_line_error(proc, fragment):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("trajgen: error: ")
    assert fragment in lines[0]


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_every_example_validates_and_samples(example, tmp_path):
    proc = run_cli("validate", example)
    assert proc.returncode == 0, proc.stderr
    assert f"{example.name}: ok:" in proc.stdout
    assert "note:" not in proc.stdout  # every example starts and ends at rest
    plan = load_plan(example)
    out = tmp_path / "samples.csv"
    proc = run_cli("sample", example, "-o", out, "--derivatives")
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.reader(out.open()))
    names = [j.name for j in plan.joints]
    assert rows[0] == ["t", *names, *(n + ".vel" for n in names), *(n + ".acc" for n in names)]
    data = np.array(rows[1:], dtype=float)
    expected_t, q = plan.spline().sample(plan.rate_hz)[:2]
    np.testing.assert_array_equal(data[:, 0], expected_t)
    np.testing.assert_array_equal(data[:, 1 : 1 + len(names)], q)
    # Waypoints appear exactly, in the file's units.
    for t, p in zip(plan.times, plan.positions, strict=True):
        k = np.nonzero(data[:, 0] == t)[0]
        if k.size:
            np.testing.assert_allclose(data[k[0], 1 : 1 + len(names)], p, atol=1e-12)


def test_sample_to_stdout_with_rate_override_keeps_full_precision():
    example = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")
    proc = run_cli("sample", example, "--rate", "7")
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.reader(io.StringIO(proc.stdout)))
    assert rows[0] == ["t", "pan", "tilt"]
    t = np.array([float(r[0]) for r in rows[1:]])
    assert len(t) == math.ceil(4.0 * 7 - 1e-9) + 1
    plan = load_plan(example)
    q = plan.spline()(t)
    assert [float(x) for x in rows[3][1:]] == q[2].tolist()  # repr round-trips exactly


def test_validate_prints_peaks_beside_limits():
    example = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")
    proc = run_cli("validate", example)
    assert proc.returncode == 0
    line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith("shoulder"))
    assert "/ 60 deg/s" in line and "/ 240 deg/s^2" in line


def test_limit_violation_exits_2_and_writes_no_output(tmp_path):
    bad = tmp_path / "arm.yaml"
    bad.write_text(BAD_OVERSHOOT)
    out = tmp_path / "out.csv"
    proc = run_cli("sample", bad, "-o", out)
    assert_one_line_error(proc, f"{bad}:7: between waypoints 1 and 2")
    assert "joint 'elbow' reaches q=" in proc.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no temporary left behind
    assert proc.stdout == ""


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("joints: [\n", "invalid YAML"),
        ("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}]\n", "at least 2 waypoints"),
        ("joints: !!python/object/apply:os.system [ls]\n", "is not allowed"),
        ("a: &a [*a]\n", "recursive alias"),
        ("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: 1, q: [x]}]\n", "must be a number"),
    ],
)
def test_bad_files_exit_2_with_one_line(tmp_path, text, fragment):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    for command in ("validate", "sample"):
        assert_one_line_error(run_cli(command, bad), fragment)


def test_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [\n")
    proc = run_cli("--debug", "validate", bad)
    assert proc.returncode == 2 and "Traceback" in proc.stderr


def test_missing_file(tmp_path):
    assert_one_line_error(run_cli("validate", tmp_path / "none.yaml"), "none.yaml: no such file")


def test_retime_reports_the_new_duration(tmp_path):
    f = tmp_path / "fast.yaml"
    f.write_text(
        "units: deg\njoints: [{name: pan, limits: {velocity: 30, acceleration: 100}}]\n"
        "waypoints: [{t: 0, q: [0]}, {t: 1, q: [60]}, {t: 2, q: [0]}]\n"
    )
    proc = run_cli("validate", f)
    assert proc.returncode == 2 and "--retime stretches time to fit" in proc.stderr
    proc = run_cli("validate", f, "--retime")
    assert proc.returncode == 0, proc.stderr
    assert "  --retime: duration 2 s -> " in proc.stdout and proc.stderr == ""
    # sample reports on stderr, its stdout being the CSV
    proc = run_cli("sample", f, "--retime")
    assert proc.returncode == 0 and "retimed" in proc.stderr and "duration 2 s ->" in proc.stderr


def test_plot_writes_a_png(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "arm.png"
    proc = run_cli("plot", EXAMPLES[0], "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_without_matplotlib_says_how_to_get_it(tmp_path):
    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "matplotlib.py").write_text("raise ImportError('matplotlib is not installed')\n")
    out = tmp_path / "arm.png"
    proc = run_cli(
        "plot", EXAMPLES[0], "-o", out, env={"PYTHONPATH": f"{blocker}:{EXAMPLES[0].parents[2]}"}
    )
    assert_one_line_error(proc, "pip install 'trajgen[plot]'")
    assert not out.exists()


def test_output_into_a_path_that_is_not_a_directory(tmp_path):
    (tmp_path / "file").write_text("")
    proc = run_cli("sample", EXAMPLES[0], "-o", tmp_path / "file" / "out.csv")
    assert_one_line_error(proc, "cannot write")


ONE_JOINT = "joints: [{name: a}]\nwaypoints:\n"
LAST = "  - {t: 5, q: [1]}\n"
WAYPOINTS = "waypoints: [{t: 0, q: [0]}, {t: 1, q: [1]}]\n"
#: Issue 8's reproducers that crashed or planned nonsense (file text, extra arguments, the line
#: the error names, what it says); the message-only ones are in tests/trajgen/test_config.py.
REFUSED = [
    (  # validate said ok (0..10 deg); the curve reaches 1.5e154 deg
        "units: deg\njoints: [{name: pan, limits: {min: -30, max: 30}}]\nwaypoints:\n"
        "  - {t: 0, q: [0], v: [1e155]}\n  - {t: 1, q: [10]}\n",
        [], 4, "reaches q=1.48148e+154 deg, above its max 30 deg",
    ),
    (  # validate said ok with nan..nan
        "units: deg\njoints: [{name: pan, limits: {velocity: 30}}]\nwaypoints:\n"
        "  - {t: 0, q: [0]}\n  - {t: 1e-200, q: [90]}\n",
        [], 4, "between waypoints 0 and 1 (t=0..1e-200): joint 'pan': the curve overflows",
    ),
    (  # the CSV was all nan
        "tension: 1e308\n" + ONE_JOINT + "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n"
        "  - {t: 2, q: [0]}\n",
        [], 4, "the curve overflows",
    ),
    ("rate_hz: 1e-308\n" + ONE_JOINT, [], 1, "rate_hz must be 1 to 10000 Hz, got 1e-308"),
    ("rate_hz: 1e9\n" + ONE_JOINT, [], 1, "rate_hz must be 1 to 10000 Hz, got 1e+09"),
    (ONE_JOINT + "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n", ["--rate", "1e-9"], None,
     "--rate must be 1 to 10000 Hz, got 1e-09"),
    (ONE_JOINT + "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}\n", ["--rate", "1e308"], None,
     "--rate must be 1 to 10000 Hz, got 1e+308"),
    (ONE_JOINT + "  - {t: -1e308, q: [0]}\n  - {t: 1, q: [1]}\n", [], 3,
     "too many samples to count"),
    (ONE_JOINT + "  - {t: 0b_, q: [0]}\n" + LAST, [], 3, "t must be a number in decimal, got"),
    (ONE_JOINT + "  - {t: 0x_, q: [0]}\n" + LAST, [], 3, "t must be a number in decimal, got"),
    (ONE_JOINT + "  - {t: 0x" + "F" * 300 + ", q: [0]}\n" + LAST, [], 3, "in decimal, got '0xFF"),
    ("joints: [{name: a, id: " + "7" * 5000 + "}]\n" + WAYPOINTS, [], 1, "id 7777"),
    (ONE_JOINT + "  - {t: 0, q: [0]}\n  - {t: 1, q: [1]}  # \x01\n", [], 4,
     "invalid YAML: U+0001 is a control"),
    (ONE_JOINT + "  - {t: 0, q: [0]}\n---\n", [], 4, "expected a single document in the stream"),
    (
        "joints: [{name: a, limits: {velocity: 5e-324}}]\nwaypoints:\n  - {t: 0, q: [0]}\n"
        "  - {t: 1, q: [1]}\n  - {t: 2, q: [0]}\n",
        ["--retime"], None, "retiming overflows",
    ),
]  # fmt: skip


@pytest.mark.parametrize(("text", "extra", "line", "fragment"), REFUSED)
def test_numbers_that_overflow_or_degenerate_are_one_line_errors(
    tmp_path, text, extra, line, fragment
):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text, encoding="utf-8")
    out = tmp_path / "out.csv"
    proc = run_cli("sample", bad, "-o", out, *extra)
    assert_one_line_error(proc, f"{bad}:{line}: " if line else f"{bad}: ")
    assert fragment in proc.stderr and len(proc.stderr) < 400  # no warning, no whole value
    assert not out.exists()


def test_an_empty_file_name_says_so():
    assert_one_line_error(run_cli("validate", ""), "trajgen: error: empty file name")


def test_retime_says_when_nothing_changed_and_shows_a_real_change(tmp_path):
    example = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")  # within its limits
    proc = run_cli("validate", example, "--retime")
    assert proc.returncode == 0, proc.stderr
    assert "  --retime: no change: the file already meets its limits\n" in proc.stdout
    assert proc.stderr == ""
    proc = run_cli("sample", example, "--retime")
    assert proc.stderr == f"trajgen: --retime: {example} already meets its limits; no change " \
        "(duration 4 s)\n"  # fmt: skip
    f = tmp_path / "hair.yaml"
    f.write_text(  # peak velocity 1.5 x 1.000001: the new duration differs in its 7th digit
        "endpoints: rest\njoints: [{name: a, limits: {velocity: 1.5}}]\n"
        "waypoints: [{t: 0, q: [0]}, {t: 1, q: [1.000001]}]\n"
    )
    proc = run_cli("sample", f, "--retime")
    assert proc.returncode == 0, proc.stderr
    before, after = proc.stderr.strip().split("duration ")[1].split(" -> ")
    assert before == "1 s" and after != "1 s" and float(after[:-2]) > 1.0
    proc = run_cli("validate", f, "--retime")  # validate writes whole milliseconds
    assert "    segment 0-1: 1 s -> 1.001 s (x1.001)" in proc.stdout


def test_validate_prints_a_range_that_starts_at_a_waypoint_exactly():
    example = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")
    proc = run_cli("validate", example)
    elbow = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith("elbow"))
    assert " 0..56.3 deg" in elbow  # not -7.105e-15..56.3


def test_validate_notes_a_trajectory_that_does_not_start_or_end_at_rest(tmp_path):
    f = tmp_path / "moving.yaml"
    f.write_text(
        "units: deg\njoints: [{name: pan, id: 1}, {name: tilt, id: 2}]\nwaypoints:\n"
        "  - {t: 0, q: [0, 0]}\n  - {t: 1, q: [63, 10]}\n  - {t: 2, q: [0, 5]}\n"
    )
    proc = run_cli("validate", f)
    assert proc.returncode == 0 and proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert lines[-2] == (
        "  note: the trajectory starts moving (joint 'pan' at 31.5 deg/s); trajgen stream plans "
        "a run-in to that velocity, or set endpoints: rest / a pinned v at waypoint 0"
    )
    assert lines[-1].startswith("  note: the trajectory ends moving (joint 'pan' at -31.5 deg/s)")
    assert lines[-1].endswith("or set endpoints: rest / a pinned v at waypoint 2")


@pytest.mark.parametrize(
    ("command", "rate", "message"),
    [
        ("sample", "10000", "sample would make 50,000,001 samples x 2 columns, above its limit "
         "of 50,000,000 values"),
        ("plot", "1000", "plot would make 5,000,001 samples x 4 columns, above its limit of "
         "5,000,000 values"),
    ],
)  # fmt: skip
def test_sample_and_plot_refuse_an_output_above_their_size_before_allocating(
    tmp_path, command, rate, message
):
    f = tmp_path / "long.yaml"
    f.write_text("joints: [{name: a}]\nwaypoints: [{t: 0, q: [0]}, {t: 5000, q: [1]}]\n")
    out = tmp_path / ("out.csv" if command == "sample" else "out.png")
    proc = run_cli(command, f, "--rate", rate, "-o", out, timeout=30)
    assert_one_line_error(proc, f"{f}: {message}; lower --rate or split the file")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--port", ""], "--port is empty"),
        (["--dry-run", "--log", ""], "--log is empty"),
        (["--dry-run", "--sim-model", "0"], "--sim-model takes a model number such as 1060, not 0"),
    ],
)
def test_stream_refuses_empty_options_instead_of_taking_defaults(tmp_path, args, message):
    example = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")
    proc = run_cli("stream", example, "--fast", *args)
    assert_one_line_error(proc, message)
    assert proc.stdout == ""


def test_stream_names_the_file_and_line_of_a_joint_without_an_id(tmp_path):
    f = tmp_path / "noid.yaml"
    f.write_text(
        "joints:\n  - {name: pan, id: 1}\n  - {name: tilt}\n"
        "waypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [0.1, 0.1]}]\n"
    )
    proc = run_cli("stream", f, "--dry-run", "--fast")
    assert_one_line_error(proc, f"{f}:3: joint 'tilt' has no servo id")
