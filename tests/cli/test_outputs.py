"""Files and outputs from the command line (issue 8, section 4): what an output may replace,
signals while writing, write errors on stdout, what an input may be."""

import os
import resource
import signal
import stat
import subprocess
import sys
import time

import pytest

from tests.conftest import EXAMPLES, ROOT, run_cli
from trajgen.files import MAX_SOURCE_BYTES
from trajgen.plot import JOINTS_PER_FIGURE

PAN_TILT = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")

# Two hours of two joints at 1 kHz: seconds of writing, so a signal lands mid-write.
LONG = """\
rate_hz: 1000
joints: [{name: a}, {name: b}]
waypoints:
  - {t: 0, q: [0, 0]}
  - {t: 3600, q: [1, 2]}
  - {t: 7200, q: [0, 1]}
"""


def assert_one_line(proc, code, fragment):
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0], lines[0]


def temporaries(directory):
    return sorted(directory.glob(".trajgen-*"))


def snapshot(path):
    """What is at ``path`` itself: its kind, and its target or its content."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return ("link", os.readlink(path))
    if stat.S_ISREG(st.st_mode):
        return ("file", path.read_bytes())
    return (stat.S_IFMT(st.st_mode), st.st_ino, getattr(st, "st_rdev", 0))


def character_device(tmp_path):
    """A character device that trajgen must not replace (never one a system relies on)."""
    node = tmp_path / "full.png"
    try:
        os.mknod(node, 0o600 | stat.S_IFCHR, os.makedev(1, 7))
    except PermissionError:  # not root: /dev cannot be written either, so /dev/full is safe
        if os.access("/dev", os.W_OK):  # root without CAP_MKNOD: a regression would replace it
            pytest.skip("can write /dev but not create a device here")
        return None
    return node


@pytest.fixture
def plan_file(tmp_path):
    plan = tmp_path / "plan.png"  # an image extension, so that plot reaches the path check
    plan.write_text(PAN_TILT.read_text())
    return plan


def make_target(kind, tmp_path, plan_file):
    target = tmp_path / "out.png"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "symlink":
        (tmp_path / "real.png").write_text("keep me\n")
        target.symlink_to("real.png")
    elif kind == "dangling symlink":
        target.symlink_to("nowhere.png")
    elif kind == "directory":
        target.mkdir()
    elif kind == "device":
        target = character_device(tmp_path) or "/dev/full"
    elif kind == "the input":
        target = plan_file
    elif kind == "a hard link to the input":
        os.link(plan_file, target)
    return target


KINDS = [
    ("fifo", "named pipe"),
    ("symlink", "symbolic link"),
    ("dangling symlink", "symbolic link"),
    ("directory", "directory"),
    ("device", "character device"),
    ("the input", "is the input file"),
    ("a hard link to the input", "is the input file"),
]
COMMANDS = {
    "sample -o": lambda plan, out: ("sample", plan, "-o", out),
    "plot -o": lambda plan, out: ("plot", plan, "-o", out),
    "stream --log": lambda plan, out: ("stream", plan, "--dry-run", "--fast", "--log", out),
}


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("kind", "reason"), KINDS, ids=[k for k, _ in KINDS])
def test_an_output_replaces_only_a_regular_file_other_than_the_input(
    tmp_path, plan_file, command, kind, reason
):
    target = make_target(kind, tmp_path, plan_file)
    before = snapshot(target) if not str(target).startswith("/dev/") else None
    proc = run_cli(*COMMANDS[command](plan_file, target), timeout=60)
    assert_one_line(proc, 2, reason)
    assert f"{target}: " in proc.stderr
    if before is not None:
        assert snapshot(target) == before
    else:
        assert stat.S_ISCHR(os.lstat(target).st_mode)
    assert plan_file.read_text() == PAN_TILT.read_text()
    assert temporaries(tmp_path) == []
    assert proc.stdout == ""


@pytest.mark.parametrize("command", ["sample", "plot"])
def test_an_output_may_replace_a_regular_file(tmp_path, plan_file, command):
    out = tmp_path / "out.png"
    out.write_text("old\n")
    proc = run_cli(command, plan_file, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text(errors="replace") != "old\n"
    assert temporaries(tmp_path) == []


def start_and_signal(tmp_path, signum, *args, attempts=5):
    """Start ``trajgen ARGS``, send ``signum`` once its temporary output exists, and wait.

    On a loaded machine this test's own polling can be held up until the command has already
    written its output; such a race lost by the test is run again (the output removed), up to
    ``attempts`` times. A command that ignored the signal loses every time, and fails."""
    for _ in range(attempts):
        proc = subprocess.Popen(
            [sys.executable, "-m", "trajgen", *map(str, args)],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            # The test may run where SIGINT is ignored (a background job); the command would
            # rightly keep ignoring it.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            deadline = time.monotonic() + 120
            while not temporaries(tmp_path) and proc.poll() is None:
                assert time.monotonic() < deadline, "no temporary output appeared"
                time.sleep(0.01)
            if proc.poll() is None:
                proc.send_signal(signum)
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        if proc.returncode != 0:
            return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
        for written in tmp_path.glob("out.*"):  # it finished first: the signal came too late
            written.unlink()
    raise AssertionError(f"the command finished before the signal in {attempts} attempts")


@pytest.mark.parametrize("command", ["sample", "plot"])
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_while_writing_leaves_no_file_and_exits_with_one_line(
    tmp_path, command, signum, code
):
    plan = tmp_path / "long.yaml"
    # plot refuses more than 5 million values: a 12-minute plan is under it and still slow
    plan.write_text(
        LONG if command == "sample" else LONG.replace("3600", "350").replace("7200", "700")
    )
    out = tmp_path / "out.png"
    proc = start_and_signal(tmp_path, signum, command, plan, "-o", out)
    assert_one_line(proc, code, f"trajgen: stopped by {signal.Signals(signum).name}")
    assert "KeyboardInterrupt" not in proc.stderr
    assert not out.exists()
    assert temporaries(tmp_path) == []


def run_to(stdout, *args, **kwargs):
    """Run ``trajgen ARGS`` with its stdout on the open file ``stdout``."""
    return subprocess.run(
        [sys.executable, "-m", "trajgen", *map(str, args)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        **kwargs,
    )


def test_a_full_stdout_is_one_line_and_exit_2():
    with open("/dev/full", "w") as full:
        for args in (("sample", PAN_TILT), ("validate", PAN_TILT)):
            proc = run_to(full, *args)
            assert_one_line(proc, 2, "trajgen: error: cannot write to stdout: No space left")


def limit_file_size(size):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


def test_a_truncated_stdout_is_one_line_and_exit_2(tmp_path):
    plan = tmp_path / "plan.yaml"
    plan.write_text(PAN_TILT.read_text())
    csv = tmp_path / "samples.csv"
    with open(csv, "w") as out:
        proc = run_to(out, "sample", plan, "--rate", "2000", preexec_fn=limit_file_size(4096))
    assert_one_line(proc, 2, "cannot write to stdout: File too large")


def test_a_truncated_output_file_is_one_line_exit_2_and_no_file(tmp_path):
    plan = tmp_path / "plan.yaml"
    plan.write_text(PAN_TILT.read_text())
    out = tmp_path / "out.csv"
    proc = run_cli("sample", plan, "--rate", "2000", "-o", out, preexec_fn=limit_file_size(4096))
    assert_one_line(proc, 2, f"{out}: cannot write: File too large")
    assert not out.exists() and temporaries(tmp_path) == []


def test_a_closed_pipe_on_stdout_ends_quietly(tmp_path):
    plan = tmp_path / "long.yaml"
    plan.write_text(LONG)
    proc = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sample", str(plan)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert proc.stdout.read(100).startswith(b"t,a,b\n")
        proc.stdout.close()  # as `| head -c 100` does
        stderr = proc.stderr.read().decode()
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert stderr == ""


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


def test_plot_refuses_a_name_that_is_not_an_image_format(tmp_path):
    for out, fragment in (
        (tmp_path / "x.csv", "'.csv' is not an image format; use one of "),
        (tmp_path / "a.d" / "plot", "the name has no extension; use one of "),
    ):
        out.parent.mkdir(exist_ok=True)
        proc = run_cli("plot", PAN_TILT, "-o", out)
        assert_one_line(proc, 2, f"{out}: {fragment}")
        assert "png" in proc.stderr and "pdf" in proc.stderr and "svg" in proc.stderr
        assert not out.exists()


def many_joints(n):
    names = ", ".join(f"{{name: j{k}}}" for k in range(n))
    return (
        f"joints: [{names}]\nwaypoints:\n  - {{t: 0, q: [{', '.join(['0'] * n)}]}}\n"
        f"  - {{t: 1, q: [{', '.join(['1'] * n)}]}}\n"
    )


def test_plot_draws_more_than_a_page_of_joints_on_numbered_pages(tmp_path):
    plan = tmp_path / "big.yaml"
    plan.write_text(many_joints(JOINTS_PER_FIGURE + 1))
    out = tmp_path / "out.png"
    proc = run_cli("plot", plan, "-o", out)
    assert proc.returncode == 0, proc.stderr
    pages = [tmp_path / "out-1.png", tmp_path / "out-2.png"]
    for page in pages:
        assert page.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not out.exists() and not (tmp_path / "out-3.png").exists()
    assert f"wrote {pages[0]} .. {pages[1]}" in proc.stdout
    assert temporaries(tmp_path) == []


def test_plot_pages_are_written_together_or_not_at_all(tmp_path):
    plan = tmp_path / "big.yaml"
    plan.write_text(many_joints(JOINTS_PER_FIGURE + 1))
    os.mkfifo(tmp_path / "out-2.png")
    proc = run_cli("plot", plan, "-o", tmp_path / "out.png")
    assert_one_line(proc, 2, "out-2.png: is a named pipe (FIFO)")
    assert not (tmp_path / "out-1.png").exists()
    assert temporaries(tmp_path) == []


def test_plot_keeps_matplotlib_font_messages_off_the_terminal(tmp_path):
    # A joint named in a script the default font lacks, and a font cache not yet built.
    plan = tmp_path / "head.yaml"
    plan.write_text(
        "joints: [{name: 首}, {name: 肩}]\nwaypoints: [{t: 0, q: [0, 0]}, {t: 1, q: [1, 2]}]\n",
        encoding="utf-8",
    )
    out = tmp_path / "head.png"
    proc = run_cli("plot", plan, "-o", out, env={"MPLCONFIGDIR": str(tmp_path / "mpl")})
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
