"""The run figure: named and distinctly coloured joints, visible bounds, a labelled floor."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba

from wbc.app.plots import (
    ORIENTATION_FLOOR_RAD,
    POSITION_FLOOR_MM,
    build_figure,
    joint_colors,
    write_figure,
)
from wbc.app.recorder import (
    PAPER_ORIENTATION_ERROR_RAD,
    PAPER_POSITION_ERROR_M,
    Recorder,
    TickSample,
)

LIMBS = {"left leg": np.array([0, 1, 2]), "right leg": np.array([3, 4, 5]), "waist": np.array([6])}
NAMES = ["hip_joint", "knee_joint", "ankle_joint", "r_hip_joint", "r_knee_joint", "r_ankle_joint",
         "waist_joint"]  # fmt: skip


def recorder(n: int = 50) -> Recorder:
    """Synthetic samples: sinusoidal torques; a tracked task that is met exactly (zero error)."""
    rec = Recorder()
    for k in range(n):
        t = 0.01 * k
        rec.add(
            TickSample(
                t=t,
                tau=np.sin(t + np.arange(7)),
                errors={"hand": (1e-4 * (1 + k), 1e-6), "exact": (0.0, 0.0)},
                feet_drift=0.0,
                compared=False,
                limits_active=False,
                rel_qdd_diff=float("nan"),
                tick_s=1e-3,
                switch=False,
                label="reach" if k < n // 2 else "turn",
                base_height=0.8,
            )
        )
    return rec


@pytest.fixture()
def figure():
    fig = build_figure(recorder(), LIMBS, "synthetic", joint_names=NAMES)
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def test_torque_panels_name_every_joint_in_its_own_colour(figure):
    axes = figure.axes[: len(LIMBS)]
    colours = []
    for ax, idx in zip(axes, LIMBS.values(), strict=True):
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == [NAMES[j].removesuffix("_joint") for j in idx]
        colours += [to_rgba(line.get_color()) for line in ax.get_lines()]
    assert len(colours) == 7 and len(set(colours)) == 7


def test_paper_bounds_are_drawn_inside_and_not_under_a_legend(figure):
    n = len(LIMBS)
    for ax, bound in ((figure.axes[n], PAPER_POSITION_ERROR_M * 1e3),
                      (figure.axes[n + 1], PAPER_ORIENTATION_ERROR_RAD)):  # fmt: skip
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert len(dashed) == 1 and dashed[0].get_ydata()[0] == pytest.approx(bound)
        low, high = ax.get_ylim()
        assert low < bound < high / 3.0  # inside the panel, clear of its top edge
        legend_box = ax.get_legend().get_window_extent()
        assert legend_box.x0 >= ax.get_window_extent().x1  # beside the panel, hiding nothing
        assert any(t.get_text().startswith("paper: ") for t in ax.get_legend().get_texts())


def test_floor_is_marked_and_labelled(figure):
    n = len(LIMBS)
    for ax, floor in ((figure.axes[n], POSITION_FLOOR_MM),
                      (figure.axes[n + 1], ORIENTATION_FLOOR_RAD)):  # fmt: skip
        texts = [t.get_text() for t in ax.texts]
        assert any(f"below {floor:.0e}" in t and "floor" in t for t in texts)
        exact = next(ln for ln in ax.get_lines() if ln.get_label() == "exact")
        np.testing.assert_array_equal(exact.get_ydata(), floor)  # exact zeros sit on the floor
        assert ax.get_ylim()[0] < floor


def test_many_joints_get_distinct_colours():
    colours = [to_rgba(c) for c in joint_colors(60)]
    assert len(set(colours)) == 60


def test_write_figure_writes_a_png_and_no_temporary_file(tmp_path):
    path = write_figure(recorder(), LIMBS, tmp_path / "fig.png", "t", joint_names=NAMES)
    assert path.read_bytes().startswith(b"\x89PNG")
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
