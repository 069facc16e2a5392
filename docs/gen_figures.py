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
from tasks.ects_variables import absolute_position, absolute_rotation, relative_position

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
    """The absolute frame's yaw between the two hands' yaws, for α from 0 to 1."""
    R1 = pin.utils.rpyToMatrix(0.0, 0.0, 0.6)
    R2 = pin.utils.rpyToMatrix(0.0, 0.0, -0.4)
    alphas = np.linspace(0.0, 1.0, 41)
    yaw = [pin.rpy.matrixToRpy(absolute_rotation(R1, R2, Mode.blended(a)))[2] for a in alphas]
    pos = [absolute_position(P1, P2, Mode.blended(a))[1] for a in alphas]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    ax1.plot(alphas, pos, color="tab:green")
    ax1.axhline(P1[1], color="tab:blue", ls="--", label="hand 1")
    ax1.axhline(P2[1], color="tab:orange", ls="--", label="hand 2")
    ax1.set_xlabel("$\\alpha$")
    ax1.set_ylabel("$p_a$, world y (m)")
    ax1.legend(fontsize=8)
    ax2.plot(alphas, yaw, color="tab:green")
    ax2.axhline(0.6, color="tab:blue", ls="--", label="hand 1")
    ax2.axhline(-0.4, color="tab:orange", ls="--", label="hand 2")
    ax2.set_xlabel("$\\alpha$")
    ax2.set_ylabel("yaw of $R_a$ (rad)")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.suptitle("The absolute variable goes from hand 2 ($\\alpha$ = 0) to hand 1 ($\\alpha$ = 1)")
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
