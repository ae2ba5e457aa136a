"""``trajgen stream`` as a user runs it: in a subprocess, through the simulated bus by URL and
through the pty bridge with real pyserial; signals sent mid-motion."""

import csv
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.conftest import EXAMPLES, ROOT, run_cli

ARM = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")


def popen_cli(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "trajgen", *map(str, args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_dry_run_streams_every_example(example):
    proc = run_cli("stream", example, "--dry-run", "--fast", "--feedback", "1")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    out = proc.stdout
    assert f"trajgen: streamed {example.relative_to(ROOT)}" in out or "trajgen: streamed" in out
    assert "missed ticks 0" in out and "tracking error" in out
    assert "end: holding the final position" in out


def test_dry_run_in_real_time_meets_its_deadlines(tmp_path):
    example = next(p for p in EXAMPLES if p.name == "pinned_velocities.yaml")
    proc = run_cli("stream", example, "--dry-run")
    assert proc.returncode == 0, proc.stderr
    # 1.6 s at 100 Hz: 161 ticks (fewer only if the machine stalled), no drift past a period.
    match = re.search(r"(\d+) ticks in (\d+\.\d+) s", proc.stdout)
    assert 155 <= int(match[1]) <= 161
    # Drift is tested exactly with a simulated clock; here a real one may be stalled by a busy
    # machine at the last tick, so allow a few periods.
    assert 1.61 <= float(match[2]) < 1.66


def wait_for_rows(log, phase, rows, timeout=20):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if log.exists() and log.read_text().count(phase) >= rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"no {phase} rows in {log}")


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_motion_decelerates_and_exits(tmp_path, signum, code):
    log = tmp_path / "log.csv"
    proc = popen_cli("stream", ARM, "--dry-run", "--log", log)
    wait_for_rows(log, "trajectory", 200)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith(f"trajgen: stopped by {signal.Signals(signum).name} at t=")
    assert "decelerated to rest" in lines[0] and "holding" in lines[0]
    rows = list(csv.DictReader(log.open()))
    assert rows[-1]["phase"] == "stop"
    q = np.array([[float(r["base"]), float(r["gripper"])] for r in rows])
    t = np.array([float(r["t_plan"]) for r in rows])  # a late tick skips slots: gaps > 5 ms
    v = np.diff(q, axis=0) / np.diff(t)[:, None]  # deg/s
    assert np.abs(v).max() <= 120 * 1.000001  # never a jump
    assert np.abs(v[-1]).max() < 2.0  # at rest at the end


def test_second_sigint_stops_at_once(tmp_path):
    log = tmp_path / "log.csv"
    slow = tmp_path / "slow.yaml"
    slow.write_text(
        "units: deg\nrate_hz: 100\njoints:\n  - {name: pan, id: 1, limits: {acceleration: 20}}\n"
        "waypoints:\n  - {t: 0, q: [0]}\n  - {t: 4, q: [60]}\n  - {t: 8, q: [0]}\n"
    )
    proc = popen_cli("stream", slow, "--dry-run", "--log", log)
    wait_for_rows(log, "trajectory", 60)
    proc.send_signal(signal.SIGINT)
    wait_for_rows(log, "stop", 3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert "stopped at once by a second SIGINT" in err


def test_missing_servo_exits_2_and_sends_nothing():
    proc = run_cli("stream", ARM, "--port", "sim://?ids=1-5")
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "trajgen: error: sim://?ids=1-5: no answer from servo id 6 (gripper); nothing was sent"
    )


def test_impossible_rate_is_refused_with_the_numbers():
    proc = run_cli("stream", ARM, "--dry-run", "--rate", "2000", "--feedback", "1")
    assert proc.returncode == 2
    assert "bus budget: at 2000 Hz a tick has 500 us" in proc.stderr
    assert "lower --rate to" in proc.stderr and proc.stderr.count("\n") == 1


def test_servos_set_up_without_return_delay_fit_a_rate_factory_ones_do_not(tmp_path):
    """At 1 kHz with twelve servos a health read of a factory servo (500 us before it answers)
    does not fit beside the write; simulated servos with delay=0, as setup leaves them, do."""
    joints = "\n".join(f"  - {{name: j{i}, id: {i}}}" for i in range(1, 13))
    plan = tmp_path / "twelve.yaml"
    plan.write_text(
        f"rate_hz: 1000\nunits: deg\njoints:\n{joints}\nwaypoints:\n"
        f"  - {{t: 0, q: [{', '.join(['0'] * 12)}]}}\n"
        f"  - {{t: 0.5, q: [{', '.join(['10'] * 12)}]}}\n"
    )
    factory = run_cli("stream", plan, "--port", "sim://?ids=1-12", "--fast", "--baudrate", 4000000)
    assert factory.returncode == 2 and "bus budget" in factory.stderr
    set_up = run_cli(
        "stream", plan, "--port", "sim://?ids=1-12&delay=0", "--fast", "--baudrate", 4000000
    )
    assert set_up.returncode == 0, set_up.stderr
    assert "end: holding the final position" in set_up.stdout


def test_bad_file_exits_2_before_opening_any_port(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [{name: a, id: 1}]\nwaypoints: [{t: 0, q: [0]}]\n")
    proc = run_cli("stream", bad, "--port", "/dev/ttyUSB-not-there")
    assert proc.returncode == 2 and "at least 2 waypoints" in proc.stderr


def test_port_that_cannot_be_opened():
    proc = run_cli("stream", ARM, "--port", "/dev/ttyUSB-not-there")
    assert proc.returncode == 2 and "/dev/ttyUSB-not-there" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_fault_mid_motion_exits_1_naming_the_servo():
    proc = run_cli("stream", ARM, "--port", "sim://?ids=1-6&fault=hwerror:4=overheat@400",
                   "--feedback", "1")  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "servo 4 (joint 'wrist_pitch'): hardware error: " in proc.stderr
    assert "overheat" in proc.stderr and "holding" in proc.stderr
    assert "trajgen reboot --port 'sim://?ids=1-6&fault=hwerror:4=overheat@400' --ids 4" in (
        proc.stderr
    )


def test_stream_through_a_pty_with_real_pyserial(tmp_path):
    server = popen_cli("sim-bus", "--ids", "1-6", "--pos", "0.2")
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        log = tmp_path / "log.csv"
        # A loaded machine may starve the simulator's process for a while; the failure policy
        # has tests of its own, so this one allows many failed reads in a row.
        proc = run_cli(
            "stream", ARM, "--port", path, "--feedback", "5", "--log", log, "--max-failures", "50"
        )
        assert proc.returncode == 0, proc.stderr
        assert "approach:" in proc.stdout and "tracking error" in proc.stdout
        rows = list(csv.DictReader(log.open()))
        assert rows[0]["phase"] == "approach" and rows[-1]["phase"] == "trajectory"
        assert float(rows[0]["base"]) == pytest.approx(np.degrees(0.2), abs=0.1)
        assert float(rows[-1]["gripper"]) == 10.0
        measured = [r for r in rows if r["base.measured"]]
        # Every 5th tick reads; a read may time out on a loaded machine, and is then retried
        # on the next feedback tick.
        assert 0.9 * len(rows) / 5 <= len(measured) <= len(rows) / 5 + 1
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=10)


def test_dry_run_never_streams_to_a_real_port():
    proc = run_cli("stream", ARM, "--dry-run", "--port", "/dev/ttyUSB0")
    assert proc.returncode == 2
    assert "--dry-run streams to simulated servos, not to /dev/ttyUSB0" in proc.stderr


def test_fast_only_on_simulated_servos():
    proc = run_cli("stream", ARM, "--port", "/dev/ttyUSB0", "--fast")
    assert proc.returncode == 2 and "only on simulated servos" in proc.stderr
    proc = run_cli("stream", ARM, "--port", "sim://?ids=1-6", "--fast")
    assert proc.returncode == 0, proc.stderr


def test_max_failures_must_be_positive():
    proc = run_cli("stream", ARM, "--dry-run", "--max-failures", "0")
    assert proc.returncode == 2 and "--max-failures takes N >= 1" in proc.stderr


def test_a_setup_bus_error_exits_2_since_nothing_moved():
    proc = run_cli("stream", ARM, "--port", "sim://?ids=1-6&fault=crc:3")
    assert proc.returncode == 2, proc.stderr
    assert "servo 3" in proc.stderr and "nothing moved" in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_progress_on_a_terminal(tmp_path):
    example = next(p for p in EXAMPLES if p.name == "pinned_velocities.yaml")
    master, slave = os.openpty()
    proc = subprocess.run(
        [sys.executable, "-m", "trajgen", "stream", str(example), "--dry-run"],
        cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
        timeout=60, text=True,
    )  # fmt: skip
    os.close(slave)
    shown = os.read(master, 65536).decode()
    os.close(master)
    assert proc.returncode == 0
    frames = [f for f in shown.split("\r") if " / 1.60 s" in f]
    assert frames, shown
    assert re.search(r"\d+\.\d+ / 1\.60 s +\d+\.\d Hz", frames[-1])


PAN_TILT = next(p for p in EXAMPLES if p.name == "pan_tilt.yaml")


@pytest.mark.parametrize(
    ("fault", "servo"),
    [("silence@100", "servo 1 (joint 'pan')"), ("silence:2@100;hwerror:1=overload@250", "servo 2")],
)
def test_a_silent_servo_without_feedback_is_a_fault_not_a_success(fault, servo):
    proc = run_cli("stream", PAN_TILT, "--port", f"sim://?ids=1,2&fault={fault}", "--fast")
    assert proc.returncode == 1
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), proc.stderr
    assert servo in lines[0] and "stopped and holding" in lines[0]
    assert "streamed" not in proc.stdout


def test_a_port_that_disappears_mid_stream_is_one_line_and_keeps_the_log(tmp_path):
    server = popen_cli("sim-bus", "--ids", "1-6")
    try:
        path = server.stdout.readline().strip()
        log = tmp_path / "log.csv"
        proc = popen_cli("stream", ARM, "--port", path, "--log", log)
        wait_for_rows(log, "trajectory", 20)
        server.kill()  # as a pulled USB adapter: the pty's other side is gone
        server.communicate(timeout=10)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if server.poll() is None:
            server.kill()
    assert proc.returncode == 1, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), stderr
    assert f"{path}: port lost" in lines[0] and "the servos keep their last goal" in lines[0]
    rows = list(csv.DictReader(log.open()))
    assert rows[0]["phase"] in ("approach", "trajectory") and len(rows) >= 20
    assert all(len(row) == len(rows[0]) and None not in row.values() for row in rows)


def test_a_log_that_hits_the_file_size_limit_ends_in_a_controlled_stop(tmp_path):
    import resource

    log = tmp_path / "log.csv"
    limit = 20_000  # bytes: the header and some rows, then EFBIG as on a full disk

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = run_cli("stream", PAN_TILT, "--dry-run", "--fast", "--log", log, preexec_fn=small_files)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), proc.stderr
    assert f"{log}: the log could not be written (File too large)" in lines[0]
    assert "stopped and holding" in lines[0]
    rows = log.read_text().splitlines()
    assert 10 < len(rows) and log.stat().st_size <= limit
