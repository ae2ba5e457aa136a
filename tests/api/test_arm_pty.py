"""The Arm API in real time over a pty with real pyserial, the loop in its own process:
calibration, move_to, play, speed, pause and stop; every logged goal within the limits."""

import csv
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.api.helpers import arm_plan
from tests.conftest import ROOT
from trajgen import Arm
from trajgen.motion import DEFAULT_STOP_ACCELERATION
from trajgen.stream import SetupError


@pytest.fixture
def pty_bus():
    server = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sim-bus", "--ids", "1,2,3", "--pos", "1:0.2,3:0.5"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        yield path
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=10)


def logged_goals(path):
    rows = list(csv.DictReader(open(path)))
    t = np.array([float(r["t_plan"]) for r in rows])
    q = np.array([[float(r[n]) for n in ("shoulder", "elbow", "wrist")] for r in rows])
    return rows, t, q


def assert_within_limits(plan, t, q):
    """Divided differences over the logged grid times (a late tick skips some)."""
    for j, joint in enumerate(plan.joints):
        lim = joint.limits
        assert q[:, j].min() >= lim.min - 1e-9 and q[:, j].max() <= lim.max + 1e-9
        # Consecutive rows of one motion; motions are apart in time, each from rest.
        h = np.diff(t)
        same = h < 0.5
        v = np.diff(q[:, j]) / h
        bound = lim.velocity
        assert np.abs(v[same]).max() <= bound * (1 + 1e-6)
        a_bound = lim.acceleration or DEFAULT_STOP_ACCELERATION / plan.radians_per_unit
        a = np.diff(v) / (0.5 * (h[1:] + h[:-1]))
        both = same[1:] & same[:-1]
        assert np.abs(a[both]).max() <= a_bound * (1 + 1e-6), joint.name


def test_the_api_over_a_pty_in_its_own_process(pty_bus, tmp_path):
    plan = arm_plan()
    log = tmp_path / "log.csv"
    with Arm.open(plan, port=pty_bus, log=str(log), max_failures=50) as arm:
        got = arm.positions()
        assert got["shoulder"] == pytest.approx(math.degrees(0.2), abs=0.1)
        assert got["wrist"] == pytest.approx(10 - math.degrees(0.5), abs=0.1)  # inverted, +10
        report = arm.move_to({"elbow": 30, "wrist": 0})
        assert report.ticks > 0
        motion = arm.play(plan, wait=False)
        time.sleep(0.8)
        motion.set_speed(0.5)
        time.sleep(0.6)
        motion.pause()
        time.sleep(1.0)
        assert arm.status["state"] == "paused"
        motion.resume()
        time.sleep(0.5)
        motion.stop()
        report = motion.wait(timeout=60)
        assert report.stopped
        end = arm.positions()
    rows, t, q = logged_goals(log)
    assert {r["phase"] for r in rows} >= {"move", "approach", "trajectory", "stop"}
    assert_within_limits(plan, t, q)
    np.testing.assert_allclose(list(end.values()), q[-1], atol=0.2)


def test_setup_errors_cross_from_the_engine_process(pty_bus):
    from tests.trajgen.test_stream import ARM

    plan = arm_plan(ARM.replace("id: 3", "id: 7"))
    with pytest.raises(SetupError, match=r"no answer from servo id 7 \(wrist\)"):
        Arm.open(plan, port=pty_bus)
