"""Draw the concept figures of the documentation into ``docs/img/``.

Run from the repository root: ``python docs/gen_figures.py``. The positions come from
:mod:`tasks.ects_variables`, so the figures show what the code computes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

from tasks import Mode
from tasks.ects_variables import (
    absolute_position,
    absolute_rotation,
    exact_absolute_angular_map,
    relative_position,
)

IMG = Path(__file__).resolve().parent / "img"

# Two end effectors seen from above (world x forward, y left), metres.
P1 = np.array([0.32, 0.20, 0.8])  # hand 1 (left)
P2 = np.array([0.38, -0.20, 0.8])  # hand 2 (right)
MODES = (
    Mode.orthogonal(),
    Mode.parallel(),
    Mode.serial("left"),
    Mode.serial("right"),
    Mode.blended(0.3),
)


def _arrow(ax, start, end, colour, label):
    ax.annotate(
        "",
        xy=(end[1], end[0]),
        xytext=(start[1], start[0]),
        arrowprops={"arrowstyle": "->", "color": colour, "lw": 2},
    )
    mid = 0.5 * (start + end)
    ax.text(mid[1] + 0.02, mid[0] + 0.035, label, color=colour, fontsize=9)


def ects_modes(path: Path) -> None:
    """One panel per mode: the hands, the absolute point p_a and the relative vector p_r."""
    fig, axes = plt.subplots(1, len(MODES), figsize=(14, 3.6), sharey=True)
    origin = np.zeros(3)
    for ax, mode in zip(axes, MODES, strict=True):
        pa = absolute_position(P1, P2, mode)
        pr = relative_position(P1, P2, mode)
        ax.plot([P1[1], P2[1]], [P1[0], P2[0]], color="0.8", lw=1, zorder=0)
        ax.plot(P1[1], P1[0], "o", color="tab:blue", ms=9, label="hand 1 (left)")
        ax.plot(P2[1], P2[0], "o", color="tab:orange", ms=9, label="hand 2 (right)")
        ax.plot(pa[1], pa[0], "*", color="tab:green", ms=14, label="absolute $p_a$")
        start = origin if mode.beta == 0 else P1
        _arrow(ax, start, start + pr, "tab:red", "$p_r$")
        ax.plot(0, 0, "k+", ms=8)
        title = f"{mode.name}\n$\\alpha$ = {mode.alpha:g}, $\\beta$ = {mode.beta:g}"
        ax.set_title(title, fontsize=10)
        ax.set_xlim(0.35, -0.35)  # y to the left, as seen from above with x up
        ax.set_ylim(-0.08, 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("world y (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("world x (m)")
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle("ECTS variables of two end effectors, top view (+: world origin)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def absolute_orientation(path: Path) -> None:
    """Left: the absolute frame between the hands for α from 0 to 1 (top view). Right: how far the
    paper's absolute angular velocity is from the exact rate of R_a, against the relative angle."""
    R1 = pin.utils.rpyToMatrix(0.0, 0.0, 0.6)
    R2 = pin.utils.rpyToMatrix(0.0, 0.0, -0.5)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for alpha in np.linspace(0.0, 1.0, 5):
        mode = Mode.blended(float(alpha))
        p, R = absolute_position(P1, P2, mode), absolute_rotation(R1, R2, mode)
        x_axis = 0.06 * R[:, 0]
        colour = plt.cm.viridis(alpha)
        ax1.annotate(
            "",
            xy=(p[1] + x_axis[1], p[0] + x_axis[0]),
            xytext=(p[1], p[0]),
            arrowprops={"arrowstyle": "->", "color": colour, "lw": 2},
        )
        ax1.text(p[1] + 0.02, p[0] - 0.025, f"$\\alpha$={alpha:g}", fontsize=8, color=colour)
    for p, colour, name in ((P1, "tab:blue", "hand 1"), (P2, "tab:orange", "hand 2")):
        ax1.plot(p[1], p[0], "o", color=colour, ms=9, label=name)
    ax1.set_xlim(0.3, -0.3)
    ax1.set_ylim(0.25, 0.45)
    ax1.set_aspect("equal")
    ax1.set_xlabel("world y (m)")
    ax1.set_ylabel("world x (m)")
    ax1.set_title("$p_a$ and the x axis of $R_a$ (top view)", fontsize=10)
    ax1.legend(fontsize=8, loc="lower left")
    # Paper form α ω₁ + (1−α) ω₂ against the exact map, α = ½, relative rotation about z and a
    # relative angular velocity about x (perpendicular to it).
    angles = np.linspace(0.0, np.radians(170.0), 60)
    parallel, dw = Mode.parallel(), np.array([1.0, 0.0, 0.0])
    errors = []
    for theta in angles:
        G = exact_absolute_angular_map(np.eye(3), pin.utils.rotate("z", theta), parallel).G
        exact, paper = G @ dw, 0.5 * dw
        errors.append(np.linalg.norm(exact - paper) / np.linalg.norm(exact))
    ax2.plot(np.degrees(angles), 100.0 * np.array(errors), color="tab:red")
    ax2.set_xlabel("relative angle between the hands (deg)")
    ax2.set_ylabel("error of the paper's $\\omega_a$ (%)")
    ax2.set_title("paper form against the exact rate ($\\alpha$ = ½)", fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    """Write every figure."""
    IMG.mkdir(exist_ok=True)
    ects_modes(IMG / "ects_modes.png")
    absolute_orientation(IMG / "ects_alpha.png")
    print(f"figures written to {IMG}")


if __name__ == "__main__":
    main()
