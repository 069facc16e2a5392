"""The run figure, after the paper's Fig. 5: joint torques per limb, tracking errors, modes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wbc.app.recorder import PAPER_ORIENTATION_ERROR_RAD, PAPER_POSITION_ERROR_M, Recorder


def phase_spans(recorder: Recorder) -> list[tuple[str, float, float]]:
    """Consecutive (label, start, end) spans of the phase labels over time."""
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


def write_figure(
    recorder: Recorder, limbs: dict[str, np.ndarray], path: str | Path, title: str
) -> Path:
    """Write the PNG: torques per limb, position/orientation errors, the scenario's own series
    (one panel each) and the mode timeline.

    Args:
        recorder: The run's samples.
        limbs: Per limb, indices of its joints in τ.
        path: Output PNG path.
        title: Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, tau = recorder.t, recorder.tau
    errors = recorder.task_errors()
    series = recorder.series()
    n_limb, n_series = len(limbs), len(series)
    n_rows = n_limb + n_series + 3
    fig, axes = plt.subplots(
        n_rows,
        1,
        figsize=(9, 2.0 * n_rows),
        sharex=True,
        gridspec_kw={"height_ratios": [2] * (n_rows - 1) + [0.6]},
    )
    for ax, (limb, idx) in zip(axes[:n_limb], limbs.items(), strict=False):
        ax.plot(t, tau[:, idx], lw=0.8)
        ax.set_ylabel(f"{limb}\nτ (N·m)")
        ax.grid(alpha=0.3)
    ax_p, ax_o, ax_m = axes[n_limb], axes[n_limb + 1], axes[-1]
    draw_series(axes[n_limb + 2 : n_limb + 2 + n_series], t, series)
    for name, err in errors.items():
        if np.isfinite(err[:, 0]).any():
            ax_p.semilogy(t, np.maximum(err[:, 0] * 1e3, 1e-9), lw=0.8, label=name)
        if np.isfinite(err[:, 1]).any():
            ax_o.semilogy(t, np.maximum(err[:, 1], 1e-12), lw=0.8, label=name)
    ax_p.axhline(PAPER_POSITION_ERROR_M * 1e3, color="k", ls="--", lw=0.8, label="paper")
    ax_o.axhline(PAPER_ORIENTATION_ERROR_RAD, color="k", ls="--", lw=0.8, label="paper")
    ax_p.set_ylabel("position\nerror (mm)")
    ax_o.set_ylabel("orientation\nerror (rad)")
    for ax in (ax_p, ax_o):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=4, loc="upper right")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    labels: dict[str, str] = {}
    for label, a, b in phase_spans(recorder):
        color = labels.setdefault(label, colors[len(labels) % len(colors)])
        ax_m.axvspan(a, b + (t[1] - t[0] if len(t) > 1 else 0.0), color=color, alpha=0.6)
        ax_m.text(0.5 * (a + b), 0.5, label, ha="center", va="center", fontsize=8)
    ax_m.set_yticks([])
    ax_m.set_ylabel("mode")
    ax_m.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
