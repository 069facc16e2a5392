"""The run figure, after the paper's Fig. 5: joint torques per limb, tracking errors, modes.

One panel per limb with one line per joint (each joint of the robot its own colour, named in the
panel's legend), then the position and orientation errors of the tracked tasks on log scales
with the paper's reported errors as dashed bounds, then the mode timeline. Legends sit to the
right of the panels, so they hide no curve and no bound. Errors below the plotting floor (exact
zeros of a task that is met to rounding) are drawn on the floor, which is marked and labelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wbc.app.files import atomic_path
from wbc.app.recorder import PAPER_ORIENTATION_ERROR_RAD, PAPER_POSITION_ERROR_M, Recorder

#: Plotting floors of the log-scale error panels: smaller errors are drawn on the floor.
POSITION_FLOOR_MM = 1e-9
ORIENTATION_FLOOR_RAD = 1e-12

#: Legend font size (pt).
LEGEND_SIZE = 7


def phase_spans(recorder: Recorder) -> list[tuple[str, float, float]]:
    """Consecutive (label, start, end) spans of the phase labels over time (s)."""
    spans: list[tuple[str, float, float]] = []
    for s in recorder.samples:
        if spans and spans[-1][0] == s.label:
            spans[-1] = (s.label, spans[-1][1], s.t)
        else:
            spans.append((s.label, s.t, s.t))
    return spans


def draw_series(axes, t: np.ndarray, series: dict[str, np.ndarray]) -> None:
    """One panel per scenario series (its components as lines), labelled with its name."""
    for ax, (name, values) in zip(axes, series.items(), strict=True):
        ax.plot(t, values, lw=0.8)
        ax.set_ylabel(name.replace(" (", "\n("), fontsize=8)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))


def joint_colors(n: int) -> list[Any]:
    """``n`` distinct colours: matplotlib's qualitative palettes one after the other, then hues.

    Each palette's colours differ strongly from each other, so a limb's joints (consecutive
    indices) get clearly different colours, and no two joints of the robot share one.
    """
    from matplotlib import colormaps

    palette: list[Any] = []
    for name in ("tab10", "Dark2", "Set1", "Set2", "Accent"):
        cmap = colormaps[name]
        palette += [c for c in (cmap(i) for i in range(cmap.N)) if c not in palette]
    if n > len(palette):
        hsv = colormaps["hsv"]
        palette += [hsv(x) for x in np.linspace(0.0, 1.0, n - len(palette), endpoint=False)]
    return palette[:n]


def short_joint_name(name: str) -> str:
    """A joint name for a legend: without the ``_joint`` suffix."""
    return name.removesuffix("_joint")


def _torque_panels(axes, t, tau, limbs, joint_names) -> None:
    colors = joint_colors(tau.shape[1] if tau.ndim == 2 else 0)
    for ax, (limb, idx) in zip(axes, limbs.items(), strict=False):
        for j in np.asarray(idx, dtype=int):
            label = short_joint_name(joint_names[j]) if joint_names else f"joint {j}"
            ax.plot(t, tau[:, j], lw=0.8, color=colors[j], label=label)
        ax.set_ylabel(f"{limb}\nτ (N·m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=LEGEND_SIZE, loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=2)


def _error_panels(ax_p, ax_o, t, errors: dict[str, np.ndarray]) -> None:
    colors = joint_colors(max(len(errors), 1))
    for k, (name, err) in enumerate(errors.items()):
        if np.isfinite(err[:, 0]).any():
            y = np.maximum(err[:, 0] * 1e3, POSITION_FLOOR_MM)
            ax_p.semilogy(t, y, lw=0.8, color=colors[k], label=name)
        if np.isfinite(err[:, 1]).any():
            y = np.maximum(err[:, 1], ORIENTATION_FLOOR_RAD)
            ax_o.semilogy(t, y, lw=0.8, color=colors[k], label=name)
    bounds = (
        (ax_p, PAPER_POSITION_ERROR_M * 1e3, f"paper: {PAPER_POSITION_ERROR_M * 1e3:.2f} mm"),
        (ax_o, PAPER_ORIENTATION_ERROR_RAD, f"paper: {PAPER_ORIENTATION_ERROR_RAD:.0e} rad"),
    )
    for ax, bound, text in bounds:
        ax.axhline(bound, color="k", ls="--", lw=1.2, label=text, zorder=3)
        ax.set_ylim(top=max(ax.get_ylim()[1], 10.0 * bound))  # the bound inside, not on the edge
    floors = ((ax_p, POSITION_FLOOR_MM, "mm"), (ax_o, ORIENTATION_FLOOR_RAD, "rad"))
    for ax, floor, unit in floors:
        ax.axhline(floor, color="0.5", ls=":", lw=1.0, label=f"floor {floor:.0e} {unit}")
        ax.text(
            0.005,
            floor,
            f" errors below {floor:.0e} {unit} are drawn on this floor",
            transform=ax.get_yaxis_transform(),
            fontsize=6,
            color="0.35",
            va="bottom",
        )
        ax.set_ylim(bottom=floor / 10.0)
    ax_p.set_ylabel("position\nerror (mm)")
    ax_o.set_ylabel("orientation\nerror (rad)")
    for ax in (ax_p, ax_o):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=LEGEND_SIZE, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def _mode_timeline(ax, recorder: Recorder, t: np.ndarray) -> None:
    import matplotlib.pyplot as plt

    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    labels: dict[str, str] = {}
    step = t[1] - t[0] if len(t) > 1 else 0.0
    for label, a, b in phase_spans(recorder):
        color = labels.setdefault(label, colors[len(labels) % len(colors)])
        ax.axvspan(a, b + step, color=color, alpha=0.6)
        ax.text(0.5 * (a + b), 0.5, label, ha="center", va="center", fontsize=8)
    ax.set_yticks([])
    ax.set_ylabel("mode")
    ax.set_xlabel("time (s)")


def build_figure(
    recorder: Recorder,
    limbs: dict[str, np.ndarray],
    title: str,
    joint_names: Sequence[str] | None = None,
):
    """The run figure (a matplotlib ``Figure``): torques per limb, errors, the scenario's own
    series (one panel each), modes.

    Args:
        recorder: The run's samples.
        limbs: Per limb, indices of its joints in τ.
        title: Figure title.
        joint_names: Names of the actuated joints, in τ's order, for the legends (default
            ``joint <index>``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, tau = recorder.t, recorder.tau
    series = recorder.series()
    n_limb, n_series = len(limbs), len(series)
    n_rows = n_limb + n_series + 3
    fig, axes = plt.subplots(
        n_rows,
        1,
        figsize=(11, 2.0 * (n_limb + n_series + 3)),
        sharex=True,
        gridspec_kw={"height_ratios": [2] * (n_rows - 1) + [0.6]},
    )
    _torque_panels(axes[:n_limb], t, tau, limbs, joint_names)
    _error_panels(axes[n_limb], axes[n_limb + 1], t, recorder.task_errors())
    draw_series(axes[n_limb + 2 : n_limb + 2 + n_series], t, series)
    _mode_timeline(axes[-1], recorder, t)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def write_figure(
    recorder: Recorder,
    limbs: dict[str, np.ndarray],
    path: str | Path,
    title: str,
    joint_names: Sequence[str] | None = None,
) -> Path:
    """Write the PNG of :func:`build_figure` atomically.

    Returns:
        The written path.
    """
    import matplotlib.pyplot as plt

    fig = build_figure(recorder, limbs, title, joint_names)
    out = Path(path)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return out
