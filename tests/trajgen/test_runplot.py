"""Plots of a run: reading the stream's log, its figures, and the picture's content."""

import os

import matplotlib
import numpy as np
import pytest

from trajgen.config import Joint
from trajgen.limits import JointLimits
from trajgen.plot import JOINTS_PER_FIGURE
from trajgen.runplot import (
    LogError,
    _envelope,
    phase_spans,
    plot_run,
    read_log,
    run_figure,
    run_series,
    summarise,
)
from trajgen.stream.log import TickLog

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
PERIOD = 0.01


def write_log(path, names=("pan", "tilt"), ticks=None):
    """A log written by the streamer's own writer: ``ticks`` of (phase, k, late, q, measured)."""
    log = TickLog(str(path), list(names))
    for phase, k, late, q, measured in ticks:
        log.write(phase, k * PERIOD, k * PERIOD + late, np.array(q), measured)
    log.close()
    return path


def simple_ticks():
    """Approach 0-4, trajectory 5-14 (tick 9 and 10 never sent), stop 15-17; a read every
    other tick, the measured position 0.1 behind on pan and 0.2 ahead on tilt."""
    out = []
    for k in [*range(0, 9), *range(11, 18)]:
        phase = "approach" if k < 5 else "trajectory" if k < 15 else "stop"
        q = [0.5 * k, -0.25 * k]
        late = 0.007 if k in (3, 12) else 0.001
        measured = np.array([q[0] - 0.1, q[1] + 0.2]) if k % 2 == 0 else None
        out.append((phase, k, late, q, measured))
    return out


def test_a_log_is_read_as_the_streamer_wrote_it(tmp_path):
    log = read_log(str(write_log(tmp_path / "run.csv", ticks=simple_ticks())))
    assert log.joints == ("pan", "tilt")
    assert log.phase.tolist()[:6] == ["approach"] * 5 + ["trajectory"]
    np.testing.assert_array_equal(log.commanded[:, 0], 0.5 * np.round(log.t_plan / PERIOD))
    read = np.isfinite(log.measured[:, 0])
    assert read.tolist() == [round(t / PERIOD) % 2 == 0 for t in log.t_plan]
    assert log.has_feedback and not log.cut_short


def test_late_and_missed_ticks_and_the_tracking_error(tmp_path):
    summary = summarise(read_log(str(write_log(tmp_path / "run.csv", ticks=simple_ticks()))))
    assert summary.ticks == 16 and summary.period == pytest.approx(PERIOD)
    assert summary.late == 2  # 7 ms late on a 10 ms period; 1 ms is not late
    assert summary.missed == 2  # ticks 9 and 10
    assert summary.reads.tolist() == [8, 8]  # even ticks of 0..17 but 10
    np.testing.assert_allclose(summary.peak, [0.1, 0.2])
    np.testing.assert_allclose(summary.rms, [0.1, 0.2])


def test_rms_and_peak_differ_when_the_error_varies(tmp_path):
    errors = [0.0, 0.3, -0.4, 0.0]
    ticks = [("trajectory", k, 0.0, [0.0], np.array([e])) for k, e in enumerate(errors)]
    summary = summarise(read_log(str(write_log(tmp_path / "run.csv", ["a"], ticks))))
    assert summary.peak[0] == pytest.approx(0.4)
    assert summary.rms[0] == pytest.approx(np.sqrt(np.mean(np.square(errors))))


def test_phases_are_spans_that_meet(tmp_path):
    log = read_log(str(write_log(tmp_path / "run.csv", ticks=simple_ticks())))
    assert phase_spans(log) == [
        ("approach", 0.0, pytest.approx(0.05)),
        ("trajectory", pytest.approx(0.05), pytest.approx(0.15)),
        ("stop", pytest.approx(0.15), pytest.approx(0.17)),
    ]


def test_a_log_without_measured_columns_or_reads_is_commanded_only(tmp_path):
    path = tmp_path / "bare.csv"
    path.write_text("phase,t_plan,t_sent,a\ntrajectory,0.0,0.0,1.5\ntrajectory,0.01,0.01,2.5\n")
    log = read_log(str(path))
    assert log.measured is None and not log.has_feedback
    np.testing.assert_array_equal(log.commanded[:, 0], [1.5, 2.5])
    ticks = [("trajectory", k, 0.0, [k], None) for k in range(3)]
    log = read_log(str(write_log(tmp_path / "nofb.csv", ["a"], ticks)))
    assert log.measured is not None and not log.has_feedback
    assert np.isnan(summarise(log).peak[0])


def test_a_last_line_cut_short_is_left_out(tmp_path):
    path = write_log(tmp_path / "run.csv", ticks=simple_ticks())
    with open(path, "a") as f:
        f.write("trajectory,0.18,0.18,9.0,-4")
    log = read_log(str(path))
    assert log.cut_short and len(log.t_plan) == 16


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty"),
        ("t,a,b\n0,1,2\n", ":1: not a trajgen stream log: the header must be phase,t_plan,"),
        ("phase,t_plan,t_sent,a,b.measured\n", ":1: the header's measured columns must follow"),
        ("phase,t_plan,t_sent,a\n", "holds no ticks"),
        ("phase,t_plan,t_sent,a\ntrajectory,0,0,1\ntrajectory,0.01,x,2\n", ":3: a tick must have"),
        ("phase,t_plan,t_sent,a\ntrajectory,0,0,1,5\n", ":2: a tick must have a phase and 3"),
    ],
)
def test_a_file_that_is_not_a_log_says_where_and_why(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogError, match=message.replace("(", r"\(")):
        read_log(str(path))


def test_a_fifo_or_an_oversized_log_is_refused_without_reading(tmp_path, monkeypatch):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(LogError, match="not a regular file"):
        read_log(str(fifo))
    path = write_log(tmp_path / "run.csv", ticks=simple_ticks())
    monkeypatch.setattr("trajgen.runplot.MAX_LOG_BYTES", 100)
    with pytest.raises(LogError, match="logs are plotted up to"):
        read_log(str(path))


def test_a_long_run_is_drawn_as_an_envelope_that_keeps_every_peak():
    t = np.arange(200_000) * 1e-3
    y = np.sin(t)
    y[123_457] = 5.0
    y[7] = -3.0
    shown_t, shown_y = _envelope(t, y, points=2000)
    assert len(shown_t) <= 2000
    assert shown_y.max() == 5.0 and shown_y.min() == -3.0
    assert np.all(np.diff(shown_t) > 0)
    assert _envelope(t[:100], y[:100], points=2000)[1].tolist() == y[:100].tolist()


def test_limits_and_ids_come_from_the_waypoint_file(tmp_path):
    log = read_log(str(write_log(tmp_path / "run.csv", ticks=simple_ticks())))
    joints = {"pan": Joint("pan", 7, JointLimits(min=-1, max=2))}
    pan, tilt = run_series(log, joints)
    assert (pan.label, pan.limits) == ("pan (id 7)", (-1, 2))
    assert (tilt.label, tilt.limits) == ("tilt", ())
    t, error = pan.error
    np.testing.assert_allclose(error, -0.1)
    assert len(t) == 8


def test_the_figure_shades_phases_and_titles_the_figures(tmp_path):
    log = read_log(str(write_log(tmp_path / "run.csv", ticks=simple_ticks())))
    summary = summarise(log)
    fig = run_figure(plt, log, summary, run_series(log), "deg", "the title")
    try:
        (legend,) = [leg for ax in fig.axes if (leg := ax.get_legend())]
        texts = [t.get_text() for t in legend.get_texts()]
        assert texts == [
            "commanded", "measured", "tracking error", "approach", "trajectory", "stop",
        ]  # fmt: skip
        titles = [ax.get_title("left") for ax in fig.axes if ax.get_title("left")]
        assert titles == [
            "pan: tracking error peak 0.1 deg, RMS 0.1 deg over 8 reads",
            "tilt: tracking error peak 0.2 deg, RMS 0.2 deg over 8 reads",
        ]
        assert len(fig.axes) == 1 + 4  # the legend strip, position and error per joint
    finally:
        plt.close(fig)


def test_plot_run_writes_the_png_and_says_what_it_saw(tmp_path):
    path = write_log(tmp_path / "run.csv", ticks=simple_ticks())
    out = tmp_path / "run.png"
    lines = plot_run(str(path), str(out))
    assert out.read_bytes()[:8] == PNG
    assert lines == [
        f"{path}: 16 ticks over 0.170 s at 100 Hz; late ticks 2, missed ticks 2",
        "  tracking error pan: peak 0.1, RMS 0.1 over 8 reads",
        "  tracking error tilt: peak 0.2, RMS 0.2 over 8 reads",
    ]


def test_plot_run_pages_past_twelve_joints(tmp_path):
    names = [f"j{k}" for k in range(JOINTS_PER_FIGURE + 1)]
    zeros = [0.0] * len(names)
    ticks = [("trajectory", k, 0.0, zeros, np.array(zeros)) for k in range(3)]
    path = write_log(tmp_path / "run.csv", names, ticks)
    lines = plot_run(str(path), str(tmp_path / "run.png"))
    pages = [tmp_path / "run-1.png", tmp_path / "run-2.png"]
    assert all(p.read_bytes()[:8] == PNG for p in pages)
    assert not (tmp_path / "run.png").exists()
    assert lines[-1] == f"  wrote {pages[0]} .. {pages[1]}"
