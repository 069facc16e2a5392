"""How often the QP twin falls back on ticks where a limit binds, in closed-loop runs.

The benchmark cases whose limits bind by construction (``talos-torque-bound``: three joints
bounded at half their standing torque; ``hubo2plus-friction-bound``: μ = 0.02 under a lateral
CoM sway) are run as ``wbc bench`` runs them (the scheduler, the QP's q̈ integrated), with the
time budget off so that the count does not depend on the machine's load. A tick binds when some
stage of the QP ran a backend (the unconstrained cascade broke a limit). On those ticks a
fallback status (``partial``, ``closed_form``, ``relaxed``, ``budget``) must stay under 0.1 %,
and every fallback must come with a line in ``Command.warnings``. The random binding cases of
``test_qp_reference.py`` already require a certified status on every one of their 264 cases.
"""

from __future__ import annotations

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


def run_binding_ticks(case_name: str, config: str, ticks: int) -> tuple[int, int, int]:
    """Run a benchmark case's configuration; (binding ticks, fallbacks, fallbacks unwarned)."""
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
    binding = fallbacks = unwarned = 0
    for k in range(ticks):
        t = k * DT
        cmd = sched.step(q, v, t, prepare=lambda t=t: case.reference(t))
        res = cmd.results[config]
        assert isinstance(res, QPResult)
        if any(st.status not in ("unconstrained", "skipped") for st in res.stages):
            binding += 1
            if res.fallback:
                fallbacks += 1
                unwarned += not any(config in w and res.status in w for w in cmd.warnings)
        v_next = v + cmd.qdd * DT
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * DT)
        v = v_next
    return binding, fallbacks, unwarned


@pytest.mark.slow
@pytest.mark.parametrize("config", ["qp", "hqp"])
@pytest.mark.parametrize("case", ["talos-torque-bound", "hubo2plus-friction-bound"])
def test_binding_ticks_rarely_fall_back(case, config):
    binding, fallbacks, unwarned = run_binding_ticks(case, config, TICKS)
    # the limits bind on most ticks by construction (a run where they do not tests nothing)
    assert binding >= 0.8 * TICKS, binding
    assert fallbacks <= FALLBACK_RATE * binding, (fallbacks, binding)
    assert unwarned == 0
