"""validate, plot and --retime that help fix a file, and plots of a run (issue 10, sections 3
and 4), through the command line."""

import pytest

from tests.conftest import EXAMPLES, run_cli
from tests.trajgen.test_report import PICK

PNG = b"\x89PNG\r\n\x1a\n"
PAN_TILT = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")


@pytest.fixture
def pick(tmp_path):
    path = tmp_path / "pick.yaml"
    path.write_text(PICK)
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


def test_validate_warns_of_degrees_in_a_file_in_radians(tmp_path):
    f = tmp_path / "forgot.yaml"
    arm = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")
    f.write_text(arm.read_text().replace("units: deg\n", ""))
    proc = run_cli("validate", f)
    assert proc.returncode == 0, proc.stderr  # the limits scale with the angles: it passes
    last = proc.stdout.splitlines()[-1]
    assert last.startswith("  warning: the file's angles are in radians (units: rad, the default)")
    assert "joints 'base' (min -150, max 150, velocity 90, q=50 at waypoint 5), 'shoulder'" in last
