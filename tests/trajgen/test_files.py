"""The waypoint file read within a cap; outputs that replace only regular files, atomically."""

import os
import random
import stat

import pytest

from trajgen.config import ConfigError, load_plan
from trajgen.files import (
    MAX_SOURCE_BYTES,
    OutputPathError,
    atomic_output,
    check_output,
    read_source,
)
from trajgen.plot import JOINTS_PER_FIGURE, figure_paths, image_format


def test_read_source_reads_line_ends_as_open_does(tmp_path):
    f = tmp_path / "plan.yaml"
    f.write_bytes("a: 1\r\nb: 2\rc: é\n".encode())
    assert read_source(str(f)) == "a: 1\nb: 2\nc: é\n"


@pytest.mark.parametrize(("make", "fragment"), [
    (os.mkfifo, "is a named pipe (FIFO), not a waypoint file"),
    (lambda p: p.write_bytes(b"#" * (MAX_SOURCE_BYTES + 1)), "limited to 16 MiB"),
])  # fmt: skip
def test_read_source_refuses_what_is_no_waypoint_file(tmp_path, make, fragment):
    f = tmp_path / "plan.yaml"
    make(f)
    with pytest.raises(ConfigError) as info:
        read_source(str(f))
    assert fragment in str(info.value) and info.value.path == str(f)


def test_a_device_is_refused_before_it_is_opened():
    with pytest.raises(ConfigError, match="/dev/zero: is a character device"):
        read_source("/dev/zero")


def test_load_plan_keeps_its_messages_for_missing_files_and_directories(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_plan(tmp_path / "none.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_plan(tmp_path)
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError, match="cannot read it: Not a directory"):
        load_plan(tmp_path / "file" / "plan.yaml")


def test_ten_thousand_waypoints_of_twelve_joints_are_well_within_the_cap(tmp_path):
    rng = random.Random(8)
    lines = ["units: deg", "joints:", *(f"  - {{name: j{k}, id: {k + 1}}}" for k in range(12))]
    lines.append("waypoints:")
    for i in range(10_000):
        q = ", ".join(repr(rng.uniform(-90.0, 90.0)) for _ in range(12))  # full precision
        lines.append(f"  - {{t: {i / 10!r}, q: [{q}]}}")
    f = tmp_path / "big.yaml"
    f.write_text("\n".join(lines) + "\n")
    assert f.stat().st_size < MAX_SOURCE_BYTES / 4
    plan = load_plan(f)
    assert plan.positions.shape == (10_000, 12)


def test_check_output_takes_a_new_path_or_a_regular_file(tmp_path):
    check_output(str(tmp_path / "new.csv"))
    (tmp_path / "old.csv").write_text("x")
    check_output(str(tmp_path / "old.csv"), [str(tmp_path / "plan.yaml")])  # input is missing


@pytest.mark.parametrize("kind", ["fifo", "symlink", "directory", "input", "hard link", "link in"])
def test_check_output_refuses(tmp_path, kind):
    plan = tmp_path / "plan.yaml"
    plan.write_text("joints: []\n")
    out = tmp_path / "out.csv"
    inputs = [str(plan)]
    if kind == "fifo":
        os.mkfifo(out)
    elif kind == "symlink":
        out.symlink_to(plan)
    elif kind == "directory":
        out.mkdir()
    elif kind == "input":
        out = plan
    elif kind == "hard link":
        os.link(plan, out)
    elif kind == "link in":  # the input named through a symbolic link
        (tmp_path / "link.yaml").symlink_to(plan)
        out, inputs = plan, [str(tmp_path / "link.yaml")]
    with pytest.raises(OutputPathError, match=f"^{out}: is "):
        check_output(str(out), inputs)


def test_check_output_refuses_a_device():
    with pytest.raises(OutputPathError, match="^/dev/full: is a character device"):
        check_output("/dev/full")


def test_check_output_refuses_an_empty_path():
    with pytest.raises(OutputPathError, match="cannot be empty"):
        check_output("")


def test_atomic_output_moves_the_file_in_only_on_success(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic_output(str(out)) as f:
        f.write("partial")
        raise KeyboardInterrupt
    assert out.read_text() == "old\n"
    assert sorted(tmp_path.iterdir()) == [out]
    with atomic_output(str(out)) as f:
        f.write("new\n")
    assert out.read_text() == "new\n"
    assert sorted(tmp_path.iterdir()) == [out]


def test_atomic_output_gives_the_permissions_open_would(tmp_path):
    umask = os.umask(0o027)
    try:
        with atomic_output(str(tmp_path / "out.csv")) as f:
            f.write("x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "out.csv").stat().st_mode) == 0o640


def test_atomic_output_checks_its_path(tmp_path):
    os.mkfifo(tmp_path / "out.csv")
    with pytest.raises(OutputPathError), atomic_output(str(tmp_path / "out.csv")):
        pass
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_figure_paths_number_the_pages_before_the_extension():
    assert figure_paths("a/out.png", JOINTS_PER_FIGURE) == ["a/out.png"]
    assert figure_paths("a/out.png", JOINTS_PER_FIGURE + 1) == ["a/out-1.png", "a/out-2.png"]
    assert len(figure_paths("out.svg", 300)) == -(-300 // JOINTS_PER_FIGURE)


def test_image_format_follows_the_extension():
    assert image_format("a.d/out.PNG") == "png"
    assert image_format("out.pdf") == "pdf"
    for bad in ("out.csv", "a.d/plot", "out."):
        with pytest.raises(OutputPathError, match="use one of .*png"):
            image_format(bad)
