"""``wbc bench``: named benchmark cases, per-stage medians and p99, and ticks per second.

Each case is a robot, a task stack and a reference that moves every tick (sinusoids for the hands),
run in closed loop (the controller's own q̈ integrated, not timed) so that states are realistic.
For each solver configuration the :class:`~wbc.scheduler.Scheduler`'s own stage timings are
collected; the reference update is timed separately and is part of the whole tick.

Stages (µs): ``reference`` (setting the moving references), ``update`` (one pinocchio pass),
``rows`` (every task's rows), ``gauss`` / ``qp`` / ``hqp`` (the solve alone), ``tick_gauss``,
``tick_qp``, ``tick_hqp`` (reference + scheduler step with that solver alone) and ``tick_both``
(the default pairing: closed form and its QP twin, with the agreement report).

The closed loop of one configuration is :class:`wbc.app.bench_loop.ClosedLoop`; the ``--scale``
sweeps (tick against nv and against the task rows, interleaved) are in :mod:`wbc.app.bench_scale`.

Cases:

- ``talos-standing-hands``: Talos (nv = 38) standing, two 6D foot contacts with friction
  (μ = 0.3, sole wrench cone), CoM task, posture task, two hand SE(3) tasks tracking sinusoids,
  torque bounds. Gauss and QP run on one weighted level (contacts weighted 1e3, posture 1e-2); the
  HQP on three levels [contacts] > [CoM, hands] > [posture].
- ``g1-standing-hands``: the same on Unitree G1 (nv = 35).
- ``talos-ects``: the two hand tasks replaced by one ECTSTask (parallel mode).
- ``hubo2plus-scissors``: the scissors scenario's own stack and timeline (``tick_both`` is the
  default scheduler of ``wbc run scissors``: closed form + HQP).
- ``talos-torque-bound``: ``talos-standing-hands`` with the three most loaded joints bounded at
  half their standing torque, so that a torque limit binds on most ticks (the QP twin's
  certified path runs, not its unconstrained shortcut).
- ``hubo2plus-friction-bound``: Hubo II+ standing with moving hands, a 2 cm lateral CoM sway at
  1 Hz and μ = 0.02 on the soles, so that the friction cone binds on most ticks.
- ``talos-hands-cross``: the ``hands-cross`` scene on Talos (hands commanded through each other
  in front of the torso) with self-collision avoidance on (HQP). Its extra stage
  ``self_collision`` is the distances of all pairs, the engagement test and the damper rows of
  a tick, split into ``self_collision_distances`` (reading the bodies' placements, every pair's
  distance, rate and engagement test) and ``self_collision_rows`` (the engaged pairs' rows);
  ``collision`` reports the candidate pairs, the mean pair distances computed per tick (every
  candidate with capsules) and coal queries among them (0 with capsules), the rows per tick,
  and the stages' median costs per tick (µs).
"""

from __future__ import annotations

from importlib import metadata

import numpy as np

from wbc.app.bench_cases import CASES, BenchCase
from wbc.app.bench_cases import FRICTION as FRICTION
from wbc.app.bench_cases import FRICTION_BOUND_MU as FRICTION_BOUND_MU
from wbc.app.bench_cases import TORQUE_BOUND_FRACTION as TORQUE_BOUND_FRACTION
from wbc.app.bench_loop import ClosedLoop
from wbc.app.bench_scale import SCALE_CHAINS as SCALE_CHAINS
from wbc.app.bench_scale import SCALE_ROBOTS as SCALE_ROBOTS
from wbc.app.bench_scale import SCALE_TASKS as SCALE_TASKS
from wbc.app.bench_scale import scale as scale
from wbc.app.bench_scale import write_scale_plot as write_scale_plot
from wbc.app.peers.machine import machine_info as peer_machine_info
from wbc.errors import InvalidParameterError, UnknownNameError
from wbc.solvers.qp.proxsuite_build import loaded_build

#: Stages every configuration runs (besides ``self_collision*`` in the self-collision case).
SHARED_STAGES = ("update", "rows", "reference")


def _stats(samples_s: list[float]) -> dict[str, float]:
    x = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99))}


def run_config(case: BenchCase, config: str, ticks: int, dt: float = 1e-3) -> dict:
    """Run one solver configuration of a case for ``ticks`` ticks (:class:`ClosedLoop`).

    Returns:
        ``{"stages": {stage: [seconds per tick]}, "rows": int, "qp_size": dict | None,
        "restarts": int}`` (:attr:`ClosedLoop.restarts`).
    """
    loop = ClosedLoop(case, config, dt)
    loop.run(ticks)
    return {
        "stages": loop.stages,
        "rows": loop.rows,
        "qp_size": loop.qp_size,
        "restarts": loop.restarts,
    }


def run_case(name: str, ticks: int = 2000, repeats: int = 1) -> dict:
    """Benchmark one case: every configuration, ``repeats`` × ``ticks`` ticks.

    Returns:
        ``{"stages_us": {stage: {"median", "p99"}}, "nv", "rows", "qp_size", "ticks_per_second",
        "default_tick", "restarts"}``.
    """
    if name not in CASES:
        raise UnknownNameError("benchmark case", name, CASES)
    if ticks < 1 or repeats < 1:
        raise InvalidParameterError(f"ticks and repeats must be >= 1, got {ticks}, {repeats}")
    from threadpoolctl import threadpool_limits

    case = CASES[name]()
    with threadpool_limits(limits=1):
        return _run_case(case, ticks, repeats)


def _run_case(case: BenchCase, ticks: int, repeats: int) -> dict:
    collected: dict[str, list[float]] = {}
    counts: dict[str, list[float]] = {}
    rows, qp_size = 0, None
    restarts = dict.fromkeys(case.configs, 0)
    for _ in range(repeats):
        for config in case.configs:
            out = run_config(case, config, ticks)
            restarts[config] += out["restarts"]
            rows = max(rows, out["rows"])
            qp_size = qp_size or out["qp_size"]
            for stage, values in out["stages"].items():
                if stage == "tick":
                    collected.setdefault(f"tick_{config}", []).extend(values)
                elif stage in SHARED_STAGES or stage == config or stage.startswith("self_"):
                    collected.setdefault(stage, []).extend(values)
                elif stage.startswith("collision_"):
                    counts.setdefault(stage[len("collision_") :], []).extend(values)
    stages_us = {stage: _stats(values) for stage, values in collected.items()}
    tick_key = "tick_both" if "tick_both" in stages_us else "tick_gauss"
    if tick_key not in stages_us:  # a case with one configuration only
        tick_key = next(k for k in stages_us if k.startswith("tick_"))
    out = {
        "stages_us": stages_us,
        "nv": int(case.robot.nv),
        "rows": int(rows),
        "qp_size": qp_size,
        "ticks_per_second": {
            k[5:]: 1e6 / v["median"] for k, v in stages_us.items() if k.startswith("tick_")
        },
        "default_tick": tick_key,
        "restarts": restarts,
    }
    if counts:
        out["collision"] = {
            "candidate_pairs": int(max(counts["candidates"])),
            "mean_queries_per_tick": float(np.mean(counts["queries"])),
            "mean_coal_queries_per_tick": float(np.mean(counts["coal_queries"])),
            "mean_rows_per_tick": float(np.mean(counts["rows"])),
            "stage_us_per_tick": stages_us["self_collision"]["median"],
            "distance_us_per_tick": stages_us["self_collision_distances"]["median"],
            "rows_us_per_tick": stages_us["self_collision_rows"]["median"],
        }
    return out


def machine_info() -> dict[str, object]:
    """The machine (:func:`wbc.app.peers.machine.machine_info`) and its BLAS thread settings."""
    info = peer_machine_info()
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [
            {k: d.get(k) for k in ("internal_api", "num_threads", "version")}
            for d in threadpool_info()
        ]
    except ImportError:
        pass
    return info


def versions() -> dict:
    """Versions of the libraries that set the speed, and the proxsuite build loaded
    (``proxsuite_build``: ``"plain"``, ``"avx2"``, ``"avx512"``, or None before any QP ran)."""
    out: dict[str, str | None] = {}
    for dist in ("ects-wbc", "pin", "proxsuite", "qpsolvers", "numpy", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    out["proxsuite_build"] = loaded_build()
    return out


def compare_with(
    peer: str, names: list[str], *, ticks: int, repeats: int, ours: dict, console=None
) -> dict:
    """Run the same cases in another library, interleaved with ours, and form ratios.

    Each repeat runs our case, then the peer's, so that slow drift of the machine cancels in the
    ratios. A peer that is not set up (or cannot run a case) is reported, not fatal.

    Returns:
        ``{"peer", "available", "reason", "versions", "cases": {name → {"ours_us", "theirs_us",
        "ratio"}}}`` where the ``*_us`` are medians of the whole tick (with the reference update)
        per solver configuration, ``ratio`` = ours / theirs and ``versions`` the peer's package
        versions as its environment reports them (empty when it did not run). A case with
        lowered torque limits also has ``"torque_bound_ticks"``: per run, the peer's ticks where
        one of them is at its bound.
    """
    from wbc.app.peers import venv as peers
    from wbc.errors import PeerUnavailableError

    out: dict = {"peer": peer, "available": True, "reason": "", "versions": {}, "cases": {}}
    for name in names:
        if not peers.supports(peer, name):
            out["cases"][name] = {"skipped": f"{peer} has no version of case {name!r}"}
            continue
        ours_runs: dict[str, list[float]] = {}
        theirs_runs: list[float] = []
        bound_ticks: list[int] = []  # the peer's ticks with a lowered torque limit at its bound
        try:
            for k in range(repeats):
                mine = ours[name] if k == 0 else run_case(name, ticks=ticks)
                for key, st in mine["stages_us"].items():
                    if key.startswith("tick_"):
                        ours_runs.setdefault(key[5:], []).append(st["median"])
                theirs = peers.run_peer(peer, name, ticks)
                theirs_runs.append(float(theirs["tick_us"]["median"]))
                if "torque_bound_ticks" in theirs:
                    bound_ticks.append(int(theirs["torque_bound_ticks"]))
                out["versions"] = dict(theirs.get("versions") or {})
                if console is not None:
                    console.print(f"[dim]{name}: {peer} tick {theirs_runs[-1]:.0f} µs[/dim]")
        except PeerUnavailableError as exc:
            out["available"] = False
            out["reason"] = str(exc)
            break
        theirs_med = float(np.median(theirs_runs))
        ours_med = {cfg: float(np.median(v)) for cfg, v in ours_runs.items()}
        out["cases"][name] = {
            "ours_us": ours_med,
            "theirs_us": theirs_med,
            "ratio": {cfg: v / theirs_med for cfg, v in ours_med.items()},
            "repeats": len(theirs_runs),
        }
        if bound_ticks:
            out["cases"][name]["torque_bound_ticks"] = bound_ticks
    return out


def print_comparison(vs: dict, console) -> None:
    """Print the ours / theirs table of :func:`compare_with`."""
    from rich.table import Table

    if not vs["available"]:
        console.print(f"[yellow]{vs['peer']} skipped: {vs['reason']}[/yellow]")
        return
    table = Table(
        title=f"ours / {vs['peer']} (whole tick, median µs, interleaved)", title_justify="left"
    )
    for col in ("case", vs["peer"], "gauss", "qp", "hqp", "both"):
        table.add_column(col, justify="right" if col != "case" else "left")
    for name, c in vs["cases"].items():
        if "skipped" in c:
            table.add_row(name, c["skipped"], "", "", "", "")
            continue
        cells = []
        for cfg in ("gauss", "qp", "hqp", "both"):
            if cfg in c["ours_us"]:
                cells.append(f"{c['ours_us'][cfg]:.0f} ({c['ratio'][cfg]:.2f}×)")
            else:
                cells.append("—")
        table.add_row(name, f"{c['theirs_us']:.0f}", *cells)
    console.print(table)
    for name, c in vs["cases"].items():
        if c.get("torque_bound_ticks"):
            runs = ", ".join(str(n) for n in c["torque_bound_ticks"])
            peer = vs["peer"]
            console.print(f"{name}: {peer}'s lowered torque limits bind on {runs} ticks (per run)")
