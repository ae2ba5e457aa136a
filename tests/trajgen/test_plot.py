"""The plan plot: the data it is drawn from, and the figure's legend, labels, marks and title."""

import matplotlib
import numpy as np
import pytest

from tests.conftest import EXAMPLES
from tests.trajgen.test_report import PICK, limit_error
from trajgen.config import load_plan
from trajgen.plot import plan_figure, plan_panels, plot_plan

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ARM = next(p for p in EXAMPLES if p.name == "arm_6dof.yaml")
PNG = b"\x89PNG\r\n\x1a\n"


def test_waypoints_are_marked_on_all_three_columns_with_the_curve_s_own_values():
    plan = load_plan(ARM)
    spline = plan.spline()
    for j, (q, v, a) in enumerate(plan_panels(plan)):
        np.testing.assert_array_equal(q.waypoint_times, plan.times)
        np.testing.assert_array_equal(q.waypoint_values, plan.positions[:, j])
        np.testing.assert_allclose(v.waypoint_values, spline(plan.times, nu=1)[:, j], atol=1e-9)
        # C1, not C2: the acceleration jumps at each interior waypoint, so both sides are marked.
        inner = plan.times[1:-1]
        assert a.waypoint_times.tolist() == np.repeat(plan.times, 2)[1:-1].tolist()
        left = spline(inner - 1e-7, nu=2)[:, j]
        right = spline(inner + 1e-7, nu=2)[:, j]
        np.testing.assert_allclose(a.waypoint_values[1:-1:2], left, atol=1e-3)
        np.testing.assert_allclose(a.waypoint_values[2:-1:2], right, atol=1e-3)
    # The jump is real on this file: a mark on each side, apart.
    _, _, a = plan_panels(plan)[5]
    assert np.max(np.abs(a.waypoint_values[1:-1:2] - a.waypoint_values[2:-1:2])) > 50


def test_limits_are_the_joint_s_own():
    plan = load_plan(ARM)
    q, v, a = plan_panels(plan)[1]  # shoulder: min -90, max 90, velocity 60, acceleration 240
    assert (q.limits, v.limits, a.limits) == ((-90, 90), (-60, 60), (-240, 240))
    assert (q.marks, v.marks, a.marks) == ((), (), ())


def test_each_violation_is_a_mark_at_its_time_and_value_on_its_column():
    exc = limit_error(PICK)
    rows = plan_panels(exc.plan, violations=exc.violations)
    base, gripper = rows
    assert [m.label for m in base[0].marks] == ["-63 < min -60", "-64.9 < min -60"]
    assert [m.label for m in gripper[0].marks] == ["-2.64 < min 0"]
    assert [m.label for m in base[1].marks] == ["|v| 127 > 90"]
    assert [m.label for m in base[2].marks] == ["|a| 533 > 360"]
    assert gripper[1].marks == gripper[2].marks == ()
    # The mark sits on the curve (on one side of an acceleration's jump at a waypoint).
    spline = exc.plan.spline()
    for row in rows:
        for nu, panel in enumerate(row):
            for mark in panel.marks:
                sides = spline([mark.time - 1e-9, mark.time + 1e-9], nu=nu)[:, panel.joint]
                assert np.min(np.abs(sides - mark.value)) < 1e-5
    dip = gripper[0].marks[0]
    assert dip.value == pytest.approx(gripper[0].values.min(), abs=1e-3)


def figure_of(plan, violations=()):
    rows = plan_panels(plan, violations=violations)
    return plan_figure(plt, plan, rows, "the title")


def test_the_figure_has_a_legend_servo_ids_and_named_marks():
    exc = limit_error(PICK)
    fig = figure_of(exc.plan, exc.violations)
    try:
        legends = [leg for ax in fig.axes if (leg := ax.get_legend())]
        (legend,) = legends
        assert [t.get_text() for t in legend.get_texts()] == [
            "trajectory", "waypoints", "limits", "limit broken",
        ]  # fmt: skip
        labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
        assert labels == ["base (id 1)", "gripper (id 6)"]
        notes = [t.get_text() for ax in fig.axes for t in ax.texts]
        assert sorted(notes) == sorted(
            ["-63 < min -60", "-64.9 < min -60", "-2.64 < min 0", "|v| 127 > 90", "|a| 533 > 360"]
        )
        # The acceleration column shows its waypoint marks.
        accel = [ax for ax in fig.axes if ax.get_title().startswith("acceleration")][0]
        marked = [ln for ln in accel.lines if ln.get_marker() == "o"]
        assert marked and len(marked[0].get_xdata()) == 2 * (len(exc.plan.times) - 1)
    finally:
        plt.close(fig)


def test_the_title_and_the_legend_leave_the_column_headers_clear():
    plan = load_plan(ARM)
    fig = figure_of(plan)
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        title = fig._suptitle.get_window_extent(renderer)
        (legend,) = [leg for ax in fig.axes if (leg := ax.get_legend())]
        box = legend.get_window_extent(renderer)
        headers = [ax.title.get_window_extent(renderer) for ax in fig.axes if ax.get_title()]
        assert len(headers) == 3
        for header in headers:
            assert title.y0 > box.y1 > box.y0 > header.y1  # title, then legend, then headers
    finally:
        plt.close(fig)


def test_plot_plan_writes_a_png_of_a_failing_plan(tmp_path):
    exc = limit_error(PICK)
    out = tmp_path / "pick.png"
    assert plot_plan(exc.plan, str(out), violations=exc.violations) == [str(out)]
    assert out.read_bytes()[:8] == PNG
    image = plt.imread(out)
    assert image.shape[0] > 400 and image.shape[1] > 1000
