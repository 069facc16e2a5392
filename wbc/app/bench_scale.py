"""``wbc bench --scale``: how the tick grows with nv and with the number of tasks.

Three sweeps, each point a case run in closed loop by the closed form (``gauss``), the weighted
QP (``qp``) and the HQP (``hqp``):

- ``nv``: our robots standing with moving hands (Hubo II+ 31, G1 35, Talos 38, Talos with
  hands 50);
- ``chains``: Talos with 0 … 5 extra serial chains of 12 joints (:mod:`robots.synthetic`,
  nv = 38 … 98), each chain's tip tracking a moving pose (6 more task rows per chain);
- ``tasks``: Talos with 0, 2, 4, 8 extra 6D frame tasks holding the torso, head and legs
  still (59 … 107 task rows).

Every (case, solver) point keeps its own robot, stack and closed-loop state, and the points run
interleaved: round-robin, ``SCALE_BLOCK`` ticks each per round, the order reversed every other
round, so that slow drift of a shared machine spreads over all points. A case that appears in
several sweeps (Talos alone) is run once.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from wbc.app.bench_cases import BenchCase, _chains, _standing_hands
from wbc.app.bench_loop import ClosedLoop
from wbc.errors import InvalidParameterError

SCALE_ROBOTS = ("hubo2plus", "g1", "talos", "talos_full")
SCALE_TASKS = (0, 2, 4, 8)
#: Extra serial chains of the synthetic nv sweep (nv = 38 + 12 per chain).
SCALE_CHAINS = (0, 1, 2, 3, 4, 5)
#: Solver configurations of every point.
SCALE_CONFIGS = ("gauss", "qp", "hqp")
#: Ticks a point runs per round of the interleaving.
SCALE_BLOCK = 100


def _points() -> tuple[dict[str, Callable[[], BenchCase]], dict[str, dict[str, str]]]:
    """The distinct cases (id → factory) and each sweep's points (sweep → key → case id)."""
    cases: dict[str, Callable[[], BenchCase]] = {}
    sweeps: dict[str, dict[str, str]] = {"nv": {}, "tasks": {}, "chains": {}}
    for name in SCALE_ROBOTS:
        cases[name] = partial(_standing_hands, name)
        sweeps["nv"][name] = name
    for n in SCALE_TASKS:
        cid = "talos" if n == 0 else f"talos+{n}tasks"
        cases.setdefault(cid, partial(_standing_hands, "talos", extra_tasks=n))
        sweeps["tasks"][str(n)] = cid
    for n in SCALE_CHAINS:
        cid = "talos" if n == 0 else f"talos+{n}chains"
        cases.setdefault(cid, partial(_chains, n))
        sweeps["chains"][str(n)] = cid
    return cases, sweeps


def scale(ticks: int = 2000, block: int = SCALE_BLOCK) -> dict:
    """Run the three sweeps, interleaved, ``ticks`` timed ticks per (case, solver) point.

    Args:
        ticks: Ticks per point (>= 1).
        block: Ticks a point runs before the next point's turn (>= 1).

    Returns:
        ``{"nv": {robot: point}, "tasks": {n: point}, "chains": {n: point}, "ticks",
        "block"}``, each point ``{"nv", "rows", "tick_us": {config: median},
        "p99_us": {config: p99}, "cpu_us": {config: median}, "backend_calls_per_tick":
        {"qp", "hqp"}}``: the whole tick's median and 99th percentile (µs, wall clock), its
        median CPU time (µs) and the mean QP backend calls per tick (0 when the QP's
        unconstrained shortcut held on every tick).

    Raises:
        InvalidParameterError: ``ticks`` or ``block`` < 1.
    """
    if ticks < 1 or block < 1:
        raise InvalidParameterError(
            f"the scale sweep needs ticks >= 1 and block >= 1, got {ticks}, {block}"
        )
    from threadpoolctl import threadpool_limits

    factories, sweeps = _points()
    with threadpool_limits(limits=1):
        loops = {
            (cid, config): ClosedLoop(factory(), config)
            for cid, factory in factories.items()
            for config in SCALE_CONFIGS
        }
        order = list(loops.values())
        done = 0
        while done < ticks:
            n = min(block, ticks - done)
            for loop in order:
                loop.run(n)
            order.reverse()
            done += n
    points = {cid: _summary(cid, loops) for cid in factories}
    result: dict = {
        sweep: {k: points[c] for k, c in keys.items()} for sweep, keys in sweeps.items()
    }
    result["ticks"] = ticks
    result["block"] = block
    return result


def _summary(cid: str, loops: dict[tuple[str, str], ClosedLoop]) -> dict:
    """One case's point: its nv, rows and per-solver tick statistics (µs)."""
    first = loops[(cid, SCALE_CONFIGS[0])]
    out: dict = {"nv": int(first.case.robot.nv), "rows": int(first.rows)}
    for key in ("tick_us", "p99_us", "cpu_us", "backend_calls_per_tick"):
        out[key] = {}
    for config in SCALE_CONFIGS:
        loop = loops[(cid, config)]
        x = np.asarray(loop.stages["tick"]) * 1e6
        out["tick_us"][config] = float(np.median(x))
        out["p99_us"][config] = float(np.percentile(x, 99))
        out["cpu_us"][config] = float(np.median(loop.stages["tick_cpu"]) * 1e6)
        if loop.backend_calls:
            out["backend_calls_per_tick"][config] = float(np.mean(loop.backend_calls))
    return out


def write_scale_plot(data: dict, path) -> str:
    """Plot :func:`scale`'s result into a PNG: the median tick against nv (the synthetic chain
    family as lines, our robots as markers) and against the task rows (Talos + extra tasks)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = dict(zip(SCALE_CONFIGS, ("C0", "C1", "C2"), strict=True))
    chains = sorted(data.get("chains", {}).values(), key=lambda d: d["nv"])
    robots = sorted(data["nv"].items(), key=lambda kv: kv[1]["nv"])
    for config, color in colors.items():
        if chains:
            ax1.plot(
                [d["nv"] for d in chains],
                [d["tick_us"][config] for d in chains],
                "o-",
                color=color,
                label=f"{config}, Talos + 0…{len(chains) - 1} chains",
            )
        ax1.plot(
            [d["nv"] for _, d in robots],
            [d["tick_us"][config] for _, d in robots],
            "s",
            color=color,
            mfc="none",
            label=f"{config}, robots",
        )
    ax1.set_xlabel("nv (chains of 12 joints; robots: " + ", ".join(k for k, _ in robots) + ")")
    ax1.set_ylabel("median tick (µs)")
    tasks = sorted(data["tasks"].items(), key=lambda kv: int(kv[0]))
    for config, color in colors.items():
        ax2.plot(
            [d["rows"] for _, d in tasks],
            [d["tick_us"][config] for _, d in tasks],
            "o-",
            color=color,
            label=config,
        )
    ax2.set_xlabel("task rows (Talos + " + ", ".join(k for k, _ in tasks) + " extra 6D tasks)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_ylim(bottom=0)
    fig.suptitle(f"{data.get('ticks', '?')} ticks per point, interleaved", fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return str(out)
