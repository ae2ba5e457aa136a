"""``trajgen follow`` over a pipe: JSON lines in, a bad line in the middle skipped with one
line on stderr, end of input = rest on the last target."""

import csv
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from tests.conftest import EXAMPLES, ROOT, run_cli

ARM = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")


def producer_lines():
    lines = []
    for i in range(45):
        t = i / 30
        if i == 15:
            lines.append("{not json")
        if i == 25:
            lines.append('{"q": [1, 2]}')  # 2 positions for 6 joints
        lines.append(json.dumps({"q": {"base": 20 * (1 - math.cos(math.pi * t / 1.5))}, "t": t}))
    return lines


def test_follow_over_a_pipe_skips_bad_lines_and_rests_on_the_last_target(tmp_path):
    log = tmp_path / "log.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "follow", str(ARM), "--dry-run", "--log", str(log)],
        cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    for line in producer_lines():
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
        time.sleep(1 / 30)
    proc.stdin.close()
    out = proc.stdout.read()
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 0, err
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert lines[0].startswith("trajgen: follow: line 16: not JSON") and "skipped" in lines[0]
    assert lines[1].startswith("trajgen: follow: line 27: 2 positions for 6 joints")
    assert "trajgen: followed 45 targets" in out and "end: holding the last target" in out
    rows = list(csv.DictReader(log.open()))
    base = np.array([float(r["base"]) for r in rows])
    t = np.array([float(r["t_plan"]) for r in rows])
    assert base[-1] == 20 * (1 - math.cos(math.pi * 44 / 30 / 1.5))  # at rest on the last
    v = np.diff(base) / np.diff(t)
    assert np.abs(v).max() <= 90 * (1 + 1e-6)  # the file's base velocity limit


def test_follow_needs_a_port_or_dry_run():
    proc = run_cli("follow", ARM, input="")
    assert proc.returncode == 2 and "--port" in proc.stderr


def test_empty_input_holds_where_the_arm_is():
    proc = run_cli("follow", ARM, "--dry-run", input="")
    assert proc.returncode == 0, proc.stderr
    assert "followed 0 targets" in proc.stdout
