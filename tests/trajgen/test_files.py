"""The waypoint file read within a cap; outputs that replace only regular files, atomically."""

import os
import random

import pytest

from trajgen.config import ConfigError, load_plan
from trajgen.files import (
    MAX_SOURCE_BYTES,
    read_source,
)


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
