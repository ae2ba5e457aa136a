"""Files and outputs from the command line (issue 8, section 4): what an output may replace,
signals while writing, write errors on stdout, what an input may be."""

import os
import resource

from tests.conftest import EXAMPLES, run_cli
from trajgen.files import MAX_SOURCE_BYTES

PAN_TILT = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")


def assert_one_line(proc, code, fragment):
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0], lines[0]


def test_a_fifo_input_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "plan.yaml"
    os.mkfifo(fifo)
    for command in ("validate", "sample", "plot"):
        args = (command, fifo) if command != "plot" else (command, fifo, "-o", tmp_path / "a.png")
        assert_one_line(run_cli(*args, timeout=60), 2, f"{fifo}: is a named pipe (FIFO)")


def limit_memory():
    # Today's code reads /dev/zero until memory runs out; let that fail in seconds.
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


def test_a_device_input_is_refused_without_reading_it():
    proc = run_cli("validate", "/dev/zero", timeout=60, preexec_fn=limit_memory)
    assert_one_line(proc, 2, "/dev/zero: is a character device, not a waypoint file")


def test_an_input_above_the_cap_is_refused_for_its_size(tmp_path):
    # 1.1 M waypoints, 46 MB: today it composes for minutes at 3.5 GB, then blames aliases.
    big = tmp_path / "big.yaml"
    with big.open("w") as f:
        f.write("units: deg\njoints: [{name: a}, {name: b}]\nwaypoints:\n")
        line = "  - {{t: {:.2f}, q: [12.50031, -7.25012]}}\n"
        f.writelines(line.format(i / 100) for i in range(1_100_000))
    size = big.stat().st_size
    assert size > 45e6
    proc = run_cli("validate", big, timeout=60)
    assert_one_line(proc, 2, f"{big}: is {size:,} bytes; waypoint files are limited to 16 MiB")
    assert "alias" not in proc.stderr


def test_the_cap_is_inclusive(tmp_path):
    text = PAN_TILT.read_text()
    padding = "# padding\n"
    for size, code in ((MAX_SOURCE_BYTES, 0), (MAX_SOURCE_BYTES + 1, 2)):
        plan = tmp_path / f"plan{size}.yaml"
        fill = size - len(text) - len(padding)
        plan.write_text(text + padding + "#" * (fill - 1) + "\n")
        assert plan.stat().st_size == size
        proc = run_cli("validate", plan, timeout=60)
        assert proc.returncode == code, proc.stderr
