"""How often the QP twin falls back on ticks where a limit binds, in closed-loop runs.

The benchmark cases whose limits bind by construction (``talos-torque-bound``: three joints
bounded at half their standing torque; ``hubo2plus-friction-bound``: μ = 0.02 under a lateral
CoM sway) are run as ``wbc bench`` runs them (the scheduler, the QP's q̈ integrated), with the
time budget off so that the count does not depend on the machine's load. A tick binds when some
stage of the QP ran a backend (the unconstrained cascade broke a limit). On those ticks a
fallback status (``partial``, ``closed_form``, ``relaxed``, ``budget``) must stay under 0.1 %,
and every fallback must come with a line in ``Command.warnings``. The same holds on the first
tick of random stacks at random states near standing with binding torque limits and friction
(the scheduler fuzz's stacks), and over the scenario runs with torque, friction and joint limits
on. The random binding cases of ``test_qp_reference.py`` already require a certified status on
every one of their 264 cases.

Run as a script, the module prints the work per tick of the benchmark cases, or the binding
ticks and fallbacks of the scenario runs (the tables of ``docs/concepts/qp-twin.md``)::

    python tests/solvers/test_qp_fallback_rate.py [TICKS]
    python tests/solvers/test_qp_fallback_rate.py scenarios
"""

from __future__ import annotations

import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbc.app.bench_cases import CASES
from wbc.scheduler import Scheduler
from wbc.solvers.qp.result import QPResult

#: Largest accepted share of binding ticks that end in a fallback.
FALLBACK_RATE = 1e-3

#: Ticks per run (the benchmark's own run length).
TICKS = 300

DT = 1e-3


@dataclass
class Tally:
    """Binding ticks of QP results and their fallbacks.

    Attributes:
        binding: Results where some stage ran a backend (a limit binds).
        fallbacks: Binding results with a fallback status.
        unwarned: Fallbacks without their line in ``Command.warnings``.
        calls: Backend calls of each binding result.
        iterations: Backend iterations of each binding result.
        statuses: Status counts of the fallbacks.
    """

    binding: int = 0
    fallbacks: int = 0
    unwarned: int = 0
    calls: list[int] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    statuses: Counter = field(default_factory=Counter)

    def add(self, cmd, config: str) -> None:
        """Count the QP result ``config`` of a command."""
        res = cmd.results[config]
        assert isinstance(res, QPResult)
        if all(st.status in ("unconstrained", "skipped") for st in res.stages):
            return
        self.binding += 1
        self.calls.append(int(res.counters["backend_calls"]))
        self.iterations.append(sum(st.iterations for st in res.stages))
        if res.fallback:
            self.fallbacks += 1
            self.statuses[res.status] += 1
            self.unwarned += not any(config in w and res.status in w for w in cmd.warnings)


def run_binding_ticks(case_name: str, config: str, ticks: int) -> Tally:
    """Run a benchmark case's configuration; the tally of its binding ticks."""
    from tasks import ContactTask

    case = CASES[case_name]()
    solvers, which = case.configs[config]
    stack = case.weighted if which == "weighted" else case.leveled
    robot = case.robot
    sched = Scheduler(
        robot,
        stack,
        solvers=solvers,
        torque_limits=True,
        friction=True,
        qp_options={"time_budget": None},
        **case.options,
    )
    q, v = case.q0.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    for task in stack:
        if isinstance(task, ContactTask):
            task.reset_reference()
    tally = Tally()
    for k in range(ticks):
        t = k * DT
        cmd = sched.step(q, v, t, prepare=lambda t=t: case.reference(t))
        tally.add(cmd, config)
        v_next = v + cmd.qdd * DT
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * DT)
        v = v_next
    return tally


@pytest.mark.slow
@pytest.mark.parametrize("config", ["qp", "hqp"])
@pytest.mark.parametrize("case", ["talos-torque-bound", "hubo2plus-friction-bound"])
def test_binding_ticks_rarely_fall_back(case, config):
    tally = run_binding_ticks(case, config, TICKS)
    # the limits bind on most ticks by construction (a run where they do not tests nothing)
    assert tally.binding >= 0.8 * TICKS, tally.binding
    assert tally.fallbacks <= FALLBACK_RATE * tally.binding, tally
    assert tally.unwarned == 0


def near_standing_fuzz(robot_name: str, samples: int) -> Tally:
    """First ticks of the scheduler fuzz's random stacks at random states near standing (joints
    within ±0.05 rad of it, joint speeds within ±0.2 rad/s), torque bounds at 20–100 % of the
    robot's, friction μ ∈ {0.3, 0.6, 1}, joint limits on half of the time; no time budget."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scheduler"))
    from test_fuzz_scheduler import _random_stack

    import robots
    from wbc import Scheduler

    robot = robots.load(robot_name, geometry=False)
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    tally = Tally()
    for seed in range(samples):
        rng = np.random.default_rng(seed)
        q = robot.q_standing.copy()
        q[7:] += rng.uniform(-0.05, 0.05, robot.na)
        v = np.zeros(robot.nv)
        v[6:] = rng.uniform(-0.2, 0.2, robot.na)
        robot.update(q, v)
        stack = _random_stack(robot, rng, str(rng.choice(["levels", "one level"])))
        scale = rng.uniform(0.2, 1.0, 2)
        mu = float(rng.choice([0.3, 0.6, 1.0]))
        config = "hqp" if stack.n_levels > 1 else "qp"
        robot.set_torque_limits(-scale[0] * hi0, scale[1] * hi0)
        try:
            sched = Scheduler(
                robot,
                stack,
                ("gauss", config),
                torque_limits=True,
                friction=mu if stack.contacts else None,
                joint_limits=bool(rng.random() < 0.5),
                qp_options={"time_budget": None},
            )
            tally.add(sched.step(q, v, 0.0), config)
        finally:
            robot.set_torque_limits(lo0, hi0)
    return tally


@pytest.mark.slow
@pytest.mark.parametrize("name", ["talos", "hubo2plus"])
def test_near_standing_fuzz_rarely_falls_back(name):
    tally = near_standing_fuzz(name, 150)
    assert tally.binding >= 50, tally.binding  # the bounds bind on a good share of them
    assert tally.fallbacks <= FALLBACK_RATE * tally.binding, tally
    assert tally.unwarned == 0


def scenario_run(name: str, robot_name: str, duration: float) -> Tally:
    """A scenario's closed-loop run (``wbc run``'s defaults: torque limits, the scenario's
    friction) with joint limits on and no time budget, for ``duration`` (s)."""
    import scenarios
    from wbc.app import runner

    setup = scenarios.get(name)(robot_name)
    tally = Tally()
    make = runner._scheduler

    def counted(setup, solver, options):
        sched = make(setup, solver, options)
        step = sched.step

        def step_and_count(*args, **kwargs):
            cmd = step(*args, **kwargs)
            for config in ("qp", "hqp"):
                if config in cmd.results:
                    tally.add(cmd, config)
            return cmd

        sched.step = step_and_count
        return sched

    runner._scheduler = counted
    try:
        options = {"joint_limits": True, "qp_options": {"time_budget": None}}
        runner.run_setup(setup, duration=duration, scheduler_options=options)
    finally:
        runner._scheduler = make
    return tally


@pytest.mark.slow
def test_scenario_runs_rarely_fall_back():
    import scenarios

    total = Tally()
    for name in scenarios.names():
        tally = scenario_run(name, "talos", 0.5)
        total.binding += tally.binding
        total.fallbacks += tally.fallbacks
        total.unwarned += tally.unwarned
    assert total.fallbacks <= FALLBACK_RATE * max(total.binding, 1), total
    assert total.unwarned == 0


def _work_table(ticks: int) -> str:
    """The work per binding tick of the benchmark cases, as a Markdown table."""
    lines = [
        "| Case | Solver | binding ticks | backend calls (median / max) "
        "| backend iterations (median / p99) | fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    for case in ("talos-torque-bound", "hubo2plus-friction-bound"):
        for config in ("qp", "hqp"):
            t = run_binding_ticks(case, config, ticks)
            calls, its = np.array(t.calls or [0]), np.array(t.iterations or [0])
            lines.append(
                f"| {case} | {config} | {t.binding} / {ticks} "
                f"| {np.median(calls):.0f} / {calls.max()} "
                f"| {np.median(its):.0f} / {np.percentile(its, 99):.0f} | {t.fallbacks} |"
            )
    return "\n".join(lines)


def _scenario_table() -> str:
    """Binding ticks and fallbacks of the Talos scenario runs, as a Markdown table."""
    import scenarios

    lines = ["| Scenario | binding ticks | fallbacks |", "|---|---|---|"]
    for name in scenarios.names():
        t = scenario_run(name, "talos", 0.5)
        lines.append(f"| {name} | {t.binding} | {t.fallbacks} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1:] == ["scenarios"]:
        print(_scenario_table())
    else:
        print(_work_table(int(sys.argv[1]) if len(sys.argv) > 1 else TICKS))
