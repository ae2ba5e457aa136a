"""``trajgen stream`` speed override: ``--speed``, and keys on a terminal (space, -, +)."""

import os
import re
import subprocess
import sys
import termios
import time

from tests.conftest import EXAMPLES, ROOT, run_cli

PINNED = next(p for p in EXAMPLES if p.name == "pinned_velocities.yaml")
ARM = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")


def ticks(out):
    return int(re.search(r"(\d+) ticks in", out)[1])


def test_half_speed_plays_the_same_path_in_about_twice_the_ticks(tmp_path):
    full = run_cli("stream", PINNED, "--dry-run", "--fast")
    half = run_cli("stream", PINNED, "--dry-run", "--fast", "--speed", "0.5")
    assert full.returncode == 0 and half.returncode == 0, half.stderr
    assert 1.9 * ticks(full.stdout) < ticks(half.stdout) < 2.1 * ticks(full.stdout)


def test_speed_out_of_range_is_refused():
    proc = run_cli("stream", PINNED, "--dry-run", "--speed", "0")
    assert proc.returncode == 2 and "--speed takes 0.1 to 1" in proc.stderr


def test_keys_pause_resume_and_slow_down_on_a_terminal():
    master, slave = os.openpty()
    before = termios.tcgetattr(slave)
    proc = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "stream", str(ARM), "--dry-run"],
        cwd=ROOT, stdin=slave, stdout=subprocess.PIPE, stderr=slave, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    shown = b""

    def read_for(seconds):
        nonlocal shown
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            import select

            ready, _, _ = select.select([master], [], [], 0.05)
            if ready:
                try:
                    shown += os.read(master, 65536)
                except OSError:
                    return

    try:
        read_for(2.5)
        os.write(master, b" ")  # pause
        read_for(2.0)
        os.write(master, b"-")
        os.write(master, b"-")
        os.write(master, b" ")  # resume at 80%
        read_for(1.5)
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=60)
        read_for(0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
    after = termios.tcgetattr(slave)
    os.close(slave)
    os.close(master)
    text = shown.decode(errors="replace")
    assert "paused" in text and "speed   0%" in text, text[-2000:]
    assert re.search(r"speed  80%  playing", text), text[-2000:]
    assert proc.returncode == 130
    assert after == before  # the terminal's mode is restored
