"""``trajgen record`` as a user runs it: in a terminal (a pty that is the command's controlling
terminal, so Ctrl-C is a keystroke), with real pyserial against a ``trajgen sim-bus`` bridge
whose scripted hand moves the servos while their torque is off."""

import contextlib
import fcntl
import math
import os
import re
import signal
import subprocess
import sys
import termios
import threading
import time

import numpy as np
import pytest

from drivers.control_table import load_model
from drivers.dynamixel import DynamixelBus
from tests.conftest import ROOT, run_cli
from trajgen.config import load_plan
from trajgen.recording import read_recording

ARM = """\
units: deg
rate_hz: 100
joints:
  - {name: base, id: 1, offset: 10, limits: {min: -90, max: 90, velocity: 90, acceleration: 360}}
  - {name: elbow, id: 2, inverted: true, limits: {min: -90, max: 90, velocity: 90,
                                                  acceleration: 360}}
  - {name: wrist, id: 3, limits: {min: -90, max: 90}}
"""
XL430 = load_model(1060)  # the simulated servos' model
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: A loaded machine may starve the simulator's process; reads failing in a row have tests of
#: their own, so the others allow many.
PATIENT = ("--max-failures", "50")


@contextlib.contextmanager
def sim_bus(*args):
    """A ``trajgen sim-bus`` bridge; yields its pty path."""
    server = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sim-bus", *map(str, args)],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/"), server.stderr.read()
        yield path
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=30)


class Hand:
    """A ``--hand`` keyframe file, rewritten to move the free servos: one pose, or a motion."""

    def __init__(self, path):
        self.path, self.stamp = path, time.time_ns()

    def write(self, rows):
        self.path.write_text("t,id,rad\n" + "".join(f"{t!r},{i},{q!r}\n" for t, i, q in rows))
        self.stamp += 10**9  # a new stamp even within the file system's time resolution
        os.utime(self.path, ns=(self.stamp, self.stamp))

    def pose(self, rad):
        self.write([(0.0, servo_id, q) for servo_id, q in rad.items()])


class Terminal:
    """``python -m trajgen ARGS`` with a pty as its controlling terminal (stdin and stdout);
    what it prints is collected as it comes."""

    def __init__(self, *args):
        master, slave = os.openpty()
        self.master = master
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "trajgen", *map(str, args)],
            cwd=ROOT, env=ENV, stdin=slave, stdout=slave, stderr=subprocess.PIPE,
            start_new_session=True, preexec_fn=lambda: fcntl.ioctl(0, termios.TIOCSCTTY, 0),
        )  # fmt: skip
        os.close(slave)
        self.shown = bytearray()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:  # the command has exited: the pty is hung up
                return
            if not data:
                return
            self.shown.extend(data)

    @property
    def output(self):
        return self.shown.decode("utf-8", "replace")

    def expect(self, text, count=1, timeout=60):
        end = time.monotonic() + timeout
        while self.output.count(text) < count:
            if self.proc.poll() is not None or time.monotonic() > end:
                raise AssertionError(f"no {text!r} in:\n{self.output[-2000:]}")
            time.sleep(0.02)

    def type(self, keys):
        os.write(self.master, keys.encode())

    def wait(self, timeout=120):
        _, self.stderr = self.proc.communicate(timeout=timeout)
        self.stderr = self.stderr.decode()
        self.reader.join(timeout=10)
        os.close(self.master)
        return self.proc.returncode


def record(*args):
    return Terminal("record", *args)


def servo_state(path, ids):
    """Per servo: torque on, and whether its goal is its present position (nothing to jump to)."""
    with DynamixelBus(path) as bus:
        torque = bus.torque_enabled(ids)
        goal = bus.read_item(ids, "Goal Position")
        present = bus.read_item(ids, "Present Position")
    return {i: (torque[i], goal[i] == present[i]) for i in ids}


def joint_deg(rad, offset=0.0, inverted=False):
    """What a servo turned to ``rad`` reads as, in degrees with the joint's calibration."""
    ticks = round(XL430.zero + rad * XL430.ticks_per_rad)
    servo = math.degrees((ticks - XL430.zero) / XL430.ticks_per_rad)
    return offset + (-servo if inverted else servo)


def expected_row(pose, wrist):
    return [joint_deg(pose[1], offset=10), joint_deg(pose[2], inverted=True), joint_deg(wrist)]


@pytest.fixture
def arm(tmp_path):
    path = tmp_path / "arm.yaml"
    path.write_text(ARM)
    return path


POSES = [{1: 0.1, 2: 0.2, 3: 0.5}, {1: 0.3, 2: -0.2, 3: 0.6}, {1: 0.6, 2: -0.5, 3: 0.7},
         {1: 0.4, 2: -0.3, 3: 0.8}]  # fmt: skip


def test_keyframes_are_the_hand_poses_undo_drops_one_and_the_file_streams(tmp_path, arm):
    hand = Hand(tmp_path / "poses.csv")
    hand.pose({1: 0.0, 2: 0.0, 3: 0.3})
    out = tmp_path / "taught.yaml"
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        run = record(arm, "--port", path, "-o", out, "--free", "base,elbow", "--dt", "1", *PATIENT)
        run.expect("torque off on base, elbow: support the arm, then press Enter")
        run.type("\n")
        run.expect("Move the arm to each pose")
        for k, pose in enumerate(POSES[:3]):
            hand.pose(pose)
            run.type("\n")
            run.expect(f"waypoint {k} at t={k}.00 s")
        run.type("u\n")
        run.expect("undid waypoint 2; 2 kept")
        hand.pose(POSES[3])
        run.type("\n")
        run.expect("waypoint 2 at t=2.00 s", count=2)
        run.type("q\n")
        assert run.wait() == 0, run.stderr
        assert run.stderr == ""
        assert run.output.rstrip().splitlines()[-1].strip() == (
            "torque: on, holding the present pose: base, elbow, wrist"
        )
        assert servo_state(path, [1, 2, 3]) == {1: (True, True), 2: (True, True), 3: (True, True)}
        plan = load_plan(out)
        assert plan.times.tolist() == [0.0, 1.0, 2.0] and plan.endpoints == "rest"
        # The wrist was held from the start: the hand could not turn it.
        for row, pose in zip(plan.positions, [POSES[0], POSES[1], POSES[3]], strict=True):
            assert row == pytest.approx(expected_row(pose, 0.3), abs=1e-9)
        text = out.read_text()
        assert text.startswith("# Recorded by `trajgen record` on ")
        assert f"from {path} (1000000 baud, protocol 2)." in text.splitlines()[0]
        assert "# Keyframe mode: 3 poses kept as waypoints, every 1 s (--dt)." in text
        assert "offset: 10.0" in text and "inverted: true" in text and "velocity: 90.0" in text
        streamed = run_cli("stream", out, "--port", path, "--max-failures", "50")
        assert streamed.returncode == 0, streamed.stderr
        assert "end: holding the final position" in streamed.stdout


def test_ctrl_c_finishes_keyframes_keeping_them_and_holding(tmp_path, arm):
    hand = Hand(tmp_path / "poses.csv")
    hand.pose(POSES[0])
    out = tmp_path / "taught.yaml"
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        run = record(arm, "--port", path, "-o", out, "--yes", *PATIENT)
        run.expect("Move the arm to each pose")
        run.type("\n")
        run.expect("waypoint 0 at t=0.00 s")
        for k, pose in enumerate(POSES[1:3], start=1):
            # Keyframes 0.5 s apart come close to the elbow's acceleration limit (362 deg/s^2
            # against 360 once under load, where a key read late shortens the next gap); 0.8 s
            # keeps clear of it.
            time.sleep(0.8)
            hand.pose(pose)
            run.type("\n")
            run.expect(f"waypoint {k} at")
        run.type("\x03")  # Ctrl-C, through the terminal
        assert run.wait() == 0, run.stderr
        assert "support the arm" not in run.output  # --yes: no question asked
        assert servo_state(path, [1, 2, 3]) == {1: (True, True), 2: (True, True), 3: (True, True)}
    plan = load_plan(out)
    assert len(plan.times) == 3
    assert np.all(np.diff(plan.times) >= 0.5)  # each waypoint's time is the time since the last
    for row, pose in zip(plan.positions, POSES[:3], strict=True):
        assert row == pytest.approx(expected_row(pose, pose[3]), abs=1e-9)


def test_sigterm_keeps_the_keyframes_and_holds_but_says_it_was_stopped(tmp_path, arm):
    hand = Hand(tmp_path / "poses.csv")
    hand.pose(POSES[0])
    out = tmp_path / "taught.yaml"
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        run = record(arm, "--port", path, "-o", out, "--yes", "--dt", "1", *PATIENT)
        run.expect("Move the arm to each pose")
        for k, pose in enumerate(POSES[:2]):
            hand.pose(pose)
            run.type("\n")
            run.expect(f"waypoint {k} at")
        run.proc.send_signal(signal.SIGTERM)
        assert run.wait() == 143
        assert run.stderr == f"trajgen: stopped by SIGTERM; {out} is written\n"
        assert servo_state(path, [1, 2, 3]) == {1: (True, True), 2: (True, True), 3: (True, True)}
    assert len(load_plan(out).times) == 2


def test_release_leaves_the_taught_servos_free_and_ids_record_raw_radians(tmp_path):
    hand = Hand(tmp_path / "poses.csv")
    out = tmp_path / "raw_angles.yaml"
    hand.pose({1: 0.25, 2: -0.5})
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        run = record("--ids", "1-3", "--free", "id1,id2", "--port", path, "-o", out, "--release",
                     "--yes", "--dt", "2", *PATIENT)  # fmt: skip
        run.expect("Move the arm to each pose")
        run.type("\n")
        run.expect("waypoint 0 at")
        hand.pose({1: 0.5, 2: -0.25})
        run.type("\n")
        run.expect("waypoint 1 at")
        run.type("q\n")
        assert run.wait() == 0, run.stderr
        assert run.output.rstrip().splitlines()[-1].strip() == (
            "torque: off on id1, id2 (--release): support the arm; "
            "on, holding the present pose: id3"
        )
        state = servo_state(path, [1, 2, 3])
        assert [state[i][0] for i in (1, 2, 3)] == [False, False, True]
    plan = load_plan(out)
    assert [j.name for j in plan.joints] == ["id1", "id2", "id3"] and plan.units == "rad"
    assert all(j.limits.min is None and j.limits.velocity is None for j in plan.joints)
    expected = [[joint_deg(0.25), joint_deg(-0.5), 0.0], [joint_deg(0.5), joint_deg(-0.25), 0.0]]
    assert np.degrees(plan.positions) == pytest.approx(np.array(expected), abs=1e-9)
    assert "# Joints: servo ids 1,2,3, raw servo angles (no calibration, no limits)." in (
        out.read_text()
    )


def test_ctrl_c_before_torque_goes_off_changes_nothing(tmp_path, arm):
    out = tmp_path / "never.yaml"
    with sim_bus("--ids", "1-3") as path:
        run = record(arm, "--port", path, "-o", out, "--free", "elbow", *PATIENT)
        run.expect("torque off on elbow: support the arm, then press Enter (q cancels)")
        run.type("\x03")
        assert run.wait() == 130
        assert run.stderr == "trajgen: stopped by SIGINT before recording; nothing was recorded\n"
        assert run.output.rstrip().splitlines()[-1].strip() == "torque: unchanged"
        assert [v[0] for v in servo_state(path, [1, 2, 3]).values()] == [False, False, False]
    assert not out.exists()


def smooth_motion(start, seconds=2.0, rows=100):
    """Hand keyframes for a rest-to-rest move of servos 1 and 2 that starts at ``start`` (bus
    seconds): a raised cosine, densely enough that the linear keyframes are smooth."""
    for k in range(rows + 1):
        s = 0.5 - 0.5 * math.cos(math.pi * k / rows)
        t = start + k * seconds / rows
        yield from ((t, 1, 0.2 + 0.6 * s), (t, 2, -0.1 - 0.4 * s))


def test_a_demonstration_is_fitted_within_tolerance_of_every_sample_and_streams(tmp_path, arm):
    hand = Hand(tmp_path / "motion.csv")
    hand.pose({1: 0.2, 2: -0.1})
    out, raw = tmp_path / "demo.yaml", tmp_path / "raw.csv"
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        served = time.monotonic()  # the hand's clock started just before: within a few ms
        run = record(arm, "--port", path, "-o", out, "--free", "base,elbow", "--continuous",
                     "--duration", "4", "--raw", raw, *PATIENT)  # fmt: skip
        run.expect("support the arm, then press Enter")
        run.type("\n")
        run.expect("Recording at 50 Hz: move the arm; Enter (or Ctrl-C) stops, or after 4 s.")
        hand.write(smooth_motion(time.monotonic() - served + 0.8))
        assert run.wait() == 0, run.stderr
        assert servo_state(path, [1, 2, 3]) == {1: (True, True), 2: (True, True), 3: (True, True)}
    recording = read_recording(raw, ["base", "elbow", "wrist"])
    plan = load_plan(out)
    assert recording.kind == "measured" and recording.times[0] == 0.0
    error = np.abs(plan.spline()(recording.times) - recording.positions)
    assert np.all(error <= 0.5), error.max(axis=0)
    samples = len(recording.times)
    assert samples > 100 and len(plan.times) <= samples / 10
    moved = recording.positions[-1] - recording.positions[0]
    assert moved[0] == pytest.approx(np.degrees(0.6), abs=0.2)  # the whole move was recorded
    assert np.all(recording.positions[:, 2] == 0.0)  # the held wrist
    assert f"{samples} samples at 50 Hz" in out.read_text()
    assert f"-> {len(plan.times)} waypoints: the curve passes within 0.5 deg" in out.read_text()
    # The raw samples refit offline to the same waypoints.
    again = run_cli("fit", raw, "--joints", out, "-o", tmp_path / "again.yaml")
    assert again.returncode == 0, again.stderr
    refit = load_plan(tmp_path / "again.yaml")
    assert np.array_equal(refit.times, plan.times)
    assert np.array_equal(refit.positions, plan.positions)
    streamed = run_cli("stream", out, "--dry-run", "--fast")
    assert streamed.returncode == 0, streamed.stderr


def test_a_servo_that_goes_silent_ends_the_recording_with_what_was_captured(tmp_path, arm):
    out, raw = tmp_path / "cut.yaml", tmp_path / "raw.csv"
    with sim_bus("--ids", "1-3", "--fault", "silence:2@120") as path:
        run = record(arm, "--port", path, "-o", out, "--continuous", "--duration", "30",
                     "--raw", raw, "--yes")  # fmt: skip
        assert run.wait() == 1
        lines = run.stderr.splitlines()
        assert len(lines) == 1, run.stderr
        assert lines[0].startswith("trajgen: error: servo 2 (joint 'elbow'): sync read ")
        assert "5 reads in a row failed; the recording ended there, with the " in lines[0]
        assert f"samples captured written to {out}" in lines[0]
        assert (
            run.output.rstrip()
            .splitlines()[-1]
            .strip()
            .startswith(
                "torque: on, holding the present pose: base, wrist; NOT back on for elbow (servo 2:"
            )
        )
        with DynamixelBus(path) as bus:
            assert bus.torque_enabled([1, 3]) == {1: True, 3: True}
    plan = load_plan(out)
    recording = read_recording(raw, ["base", "elbow", "wrist"])
    assert len(recording.times) > 50
    assert plan.times[-1] == recording.times[-1]
    assert "# Ended early: servo 2 (joint 'elbow')" in out.read_text()


def test_a_file_that_breaks_a_limit_is_written_and_the_limit_named(tmp_path, arm):
    hand = Hand(tmp_path / "poses.csv")
    hand.pose({1: 0.0, 2: 0.0})
    out = tmp_path / "fast.yaml"
    with sim_bus("--ids", "1-3", "--hand", hand.path) as path:
        run = record(arm, "--port", path, "-o", out, "--yes", "--dt", "0.1", *PATIENT)
        run.expect("Move the arm to each pose")
        run.type("\n")
        run.expect("waypoint 0 at")
        hand.pose({1: 0.5, 2: 0.0})
        run.type("\n")
        run.expect("waypoint 1 at")
        run.type("q\n")
        assert run.wait() == 2
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"trajgen: error: {out}:"), run.stderr
    broken = r"joint 'base' (velocity|acceleration) \S+ deg/s(\^2)? exceeds its limit"
    assert re.search(broken, lines[0])
    assert lines[0].endswith(
        f"({out} is written: `trajgen validate {out} --retime -o RETIMED.yaml` writes it retimed)"
    )
    assert out.exists()
    retimed = run_cli("validate", out, "--retime")
    assert retimed.returncode == 0, retimed.stderr


def test_without_a_terminal_it_refuses_before_opening_the_port(tmp_path, arm):
    out = tmp_path / "out.yaml"
    proc = run_cli("record", arm, "--port", "/dev/ttyUSB-not-there", "-o", out,
                   stdin=subprocess.DEVNULL)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr == (
        "trajgen: error: stdin is not a terminal: record reads Enter, u and q there; run it in "
        "a terminal (a demonstration with --duration S --yes needs none)\n"
    )
    assert proc.stdout == "" and not out.exists()


def test_a_timed_demonstration_needs_no_terminal(tmp_path):
    out = tmp_path / "sway.yaml"
    port = "sim://?ids=1,2&hand=1:sine(0.2,0.5)"
    proc = run_cli("record", "--ids", "1,2", "--port", port, "-o", out, "--continuous",
                   "--duration", "1", "--yes", "--tolerance", "0.01",
                   stdin=subprocess.DEVNULL)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "torque: on, holding the present pose: id1, id2"
    assert "\x1b" not in proc.stdout and "\r" not in proc.stdout  # no live line off a terminal
    assert len(load_plan(out).times) >= 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give a waypoint FILE whose joints to record, or --ids 1,2,3 (not both)"),
        (["ARM", "--ids", "1"], "(not both)"),
        (["ARM", "--continuous", "--dt", "1"], "--dt spaces keyframes"),
        (["ARM", "--rate", "20"], "--rate is for a demonstration: add --continuous"),
        (["ARM", "--raw", "r.csv"], "--raw is for a demonstration: add --continuous"),
        (["ARM", "--dt", "0"], "--dt takes a positive number of seconds, not 0"),
        (["ARM", "--continuous", "--duration", "nan"], "--duration takes a positive number"),
        (["ARM", "--continuous", "--rate", "5000"], "--rate takes 1 to 1000 Hz, not 5000"),
        (["ARM", "--max-failures", "0"], "--max-failures takes N >= 1"),
        (["ARM", "--free", "knee"], "--free: no joint 'knee' in"),
        (["ARM", "--free", "base,"], "--free: an empty name in 'base,'"),
        (["ARM", "--continuous", "--tolerance", "-1"], "--tolerance: a tolerance must be"),
        (["ARM", "--continuous", "--raw", "OUT"], "--raw and -o name the same file"),
        (["--ids", "1,1"], "--ids: ids: servo id 1 is given twice"),
        (["ARM", "-o", "ARM"], "is the input file; refusing to overwrite it"),
        (["ARM", "-o", "/nowhere/out.yaml"], "/nowhere/out.yaml: no such directory /nowhere"),
    ],
)
def test_options_that_do_not_fit_are_one_line_before_anything_moves(tmp_path, arm, args, message):
    out = tmp_path / "out.yaml"
    args = [str(arm) if a == "ARM" else str(out) if a == "OUT" else a for a in args]
    if "-o" not in args:
        args += ["-o", str(out)]
    proc = run_cli("record", *args, "--port", "/dev/ttyUSB-not-there", stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), proc.stderr
    assert message in lines[0]
