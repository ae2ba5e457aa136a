"""validate, plot and --retime that help fix a file, and plots of a run (issue 10, sections 3
and 4), through the command line."""

import re

import pytest

from tests.conftest import EXAMPLES, run_cli
from tests.trajgen.test_report import PICK
from tests.trajgen.test_retimed import FAST

PNG = b"\x89PNG\r\n\x1a\n"
PAN_TILT = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")


@pytest.fixture
def pick(tmp_path):
    path = tmp_path / "pick.yaml"
    path.write_text(PICK)
    return path


@pytest.fixture
def fast(tmp_path):
    path = tmp_path / "fast.yaml"
    path.write_text(FAST)
    return path


def test_validate_lists_every_violation_under_a_one_line_summary(pick):
    proc = run_cli("validate", pick)
    assert proc.returncode == 2 and proc.stdout == ""
    first, *details = proc.stderr.splitlines()
    assert first == f"trajgen: error: {pick}:8: 5 limit violations, each on a line below"
    assert len(details) == 5 and "more" not in proc.stderr
    assert all(line.startswith(f"  {pick}:") for line in details)
    assert "joint 'gripper' reaches q=-2.64076 deg, below its min 0 deg; hold: 0.5 on waypoint" \
        " 2 in place of waypoint 3 or tangents: monotone removes it" in details[1]  # fmt: skip
    assert details[-1].endswith(
        "joint 'base' velocity 126.918 deg/s exceeds its limit 90 deg/s; --retime stretches "
        "time to fit"
    )


def test_sample_keeps_one_line_and_points_at_validate(pick):
    proc = run_cli("sample", pick)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1
    assert lines[0].endswith("(and 4 more; trajgen validate lists them all)")


def test_plot_of_a_failing_file_draws_it_then_lists_the_violations_and_exits_2(pick, tmp_path):
    out = tmp_path / "pick.png"
    proc = run_cli("plot", pick, "-o", out)
    assert proc.returncode == 2
    assert out.read_bytes()[:8] == PNG
    first, *details = proc.stderr.splitlines()
    assert first == (
        f"trajgen: error: {pick}:8: 5 limit violations, each on a line below; drawn all the same "
        f"in {out}"
    )
    assert details == run_cli("validate", pick).stderr.splitlines()[1:]


def test_plot_of_a_file_that_does_not_parse_draws_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(PICK.replace("{t: 2.0,", "{t: 1.0,"))  # times must increase
    out = tmp_path / "bad.png"
    proc = run_cli("plot", bad, "-o", out)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1
    assert "times must increase" in proc.stderr
    assert not out.exists()


def test_retime_writes_a_file_that_validates_and_says_what_it_stretched(fast, tmp_path):
    out = tmp_path / "out.yaml"
    proc = run_cli("validate", fast, "--retime", "-o", out)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[3:] == [
        "  --retime: duration 6.25 s -> 7.189 s; 2 of 4 segments stretched:",
        "    segment 1-2: 1 s -> 1.69 s (x1.69)",
        "    segment 3-4: 2.25 s -> 2.499 s (x1.11)",
        f"  wrote {out}: {fast} with the new times",
    ]
    assert "# A pan that moves too fast in the middle." in out.read_text()
    assert "  - {t: 3.19, q: [60]}   # too fast" in out.read_text()
    again = run_cli("validate", out)
    assert again.returncode == 0, again.stderr
    # validate --retime showed the plan it wrote.
    assert again.stdout.splitlines()[1:3] == lines[1:3]


def test_retime_with_nothing_to_change_writes_a_copy_and_says_no_change(tmp_path):
    out = tmp_path / "out.yaml"
    proc = run_cli("validate", PAN_TILT, "--retime", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "  --retime: no change: the file already meets its limits" in proc.stdout
    assert f"  wrote {out}: a copy of {PAN_TILT}" in proc.stdout
    assert out.read_text() == PAN_TILT.read_text()


def test_retime_output_refuses_the_input_and_needs_retime(fast, tmp_path):
    before = fast.read_text()
    proc = run_cli("validate", fast, "--retime", "-o", fast)
    assert proc.returncode == 2 and "is the input file; refusing to overwrite it" in proc.stderr
    assert fast.read_text() == before
    proc = run_cli("validate", fast, "-o", tmp_path / "out.yaml")
    assert proc.returncode == 2 and "-o writes the retimed file: give --retime too" in proc.stderr
    assert not (tmp_path / "out.yaml").exists()


def test_retime_that_cannot_fix_a_position_writes_nothing(pick, tmp_path):
    out = tmp_path / "out.yaml"
    proc = run_cli("validate", pick, "--retime", "-o", out)
    assert proc.returncode == 2 and not out.exists()
    first, *details = proc.stderr.splitlines()
    assert first.endswith("each on a line below; --retime cannot fix a position; nothing written")
    assert details and all("below its min" in d for d in details)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pick.yaml"]  # no temporary left


def test_validate_warns_of_degrees_in_a_file_in_radians(tmp_path):
    f = tmp_path / "forgot.yaml"
    arm = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")
    f.write_text(arm.read_text().replace("units: deg\n", ""))
    proc = run_cli("validate", f)
    assert proc.returncode == 0, proc.stderr  # the limits scale with the angles: it passes
    last = proc.stdout.splitlines()[-1]
    assert last.startswith("  warning: the file's angles are in radians (units: rad, the default)")
    assert "joints 'base' (min -150, max 150, velocity 90, q=50 at waypoint 5), 'shoulder'" in last


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    """A dry run of pan_tilt with a read every other tick, and the summary it printed."""
    log = tmp_path_factory.mktemp("run") / "run.csv"
    proc = run_cli("stream", PAN_TILT, "--dry-run", "--fast", "--feedback", "2", "--log", log)
    assert proc.returncode == 0, proc.stderr
    return log, proc.stdout


def test_plot_of_a_run_writes_the_png_and_the_tracking_it_found(run_log, tmp_path):
    log, streamed = run_log
    out = tmp_path / "run.png"
    proc = run_cli("plot", "--log", log, "-o", out, "--joints", PAN_TILT)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == PNG
    lines = proc.stdout.splitlines()
    assert re.fullmatch(rf"{re.escape(str(log))}: \d+ ticks over [\d.]+ s at 100 Hz; late ticks "
                        r"\d+, missed ticks \d+", lines[0])  # fmt: skip
    # The peaks are the ones the stream itself reported, from the same reads.
    reported = re.search(
        r"tracking error \(peak over (\d+) reads\): pan (\S+) rad, tilt (\S+)", streamed
    )
    reads, pan, tilt = reported.groups()
    assert lines[1].startswith(f"  tracking error pan: peak {pan} rad, RMS ")
    assert lines[1].endswith(f" over {reads} reads")
    assert lines[2].startswith(f"  tracking error tilt: peak {tilt} rad, RMS ")


def test_plot_of_a_run_without_feedback_says_commanded_only(tmp_path):
    log = tmp_path / "run.csv"
    assert run_cli("stream", PAN_TILT, "--dry-run", "--fast", "--log", log).returncode == 0
    proc = run_cli("plot", "--log", log, "-o", tmp_path / "run.png")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[1] == (
        "  note: no measured positions (streamed without --feedback): commanded only"
    )
    assert (tmp_path / "run.png").read_bytes()[:8] == PNG


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["plot", PAN_TILT, "--log", "{log}"], "give a waypoint FILE or --log RUN.csv, not both"),
        (["plot", "--log", "{log}", "--rate", "50"], "--rate and --retime plan a FILE"),
        (["plot", PAN_TILT, "--joints", PAN_TILT], "--joints goes with --log RUN.csv"),
        (["plot"], "give a waypoint FILE to plot, or --log RUN.csv"),
        (["plot", "--log", "{log}", "--joints", "{log}"], "the file must be a mapping"),
        (["plot", "--log", PAN_TILT], "not a trajgen stream log"),
        (["plot", "--log", "{missing}"], "no such file"),
    ],
)
def test_plot_of_a_run_refuses_what_it_cannot_draw_in_one_line(run_log, tmp_path, args, message):
    log, _ = run_log
    args = [str(a).format(log=log, missing=tmp_path / "none.csv") for a in args]
    out = tmp_path / "out.png"
    proc = run_cli(*args, "-o", out)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("trajgen: error: ") and message in proc.stderr
    assert not out.exists()


def test_plot_of_a_run_never_replaces_its_log(run_log, tmp_path):
    log, _ = run_log
    copy = tmp_path / "run.png"  # an image name, so that the format check passes
    copy.write_bytes(log.read_bytes())
    proc = run_cli("plot", "--log", copy, "-o", copy)
    assert proc.returncode == 2 and "is the input file" in proc.stderr
    assert copy.read_bytes() == log.read_bytes()
