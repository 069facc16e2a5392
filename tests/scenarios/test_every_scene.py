"""Every scene of the library on every robot, as ``wbc run NAME --robot ROBOT --sim SIM`` runs it
(closed form and HQP compared, the whole timeline): the QP certifies every tick (no fallback,
no disagreement), every torque is finite, the robot stands and the tasks track within the
paper's bounds (Park & Lee 2015: 1.89 mm, 1e-3 rad). The cutter on Talos is an expected failure,
its scene's documented limit.

Slow: 42 runs of 2–4 s of simulated time each (≈ 30 min on a loaded machine); run with
``pytest -m slow tests/scenarios/test_every_scene.py``.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from conftest import fresh_robot

import scenarios
from wbc.app.runner import run_setup
from wbc.scheduler.dispatch import Scheduler

SCENES = (
    "scissors",
    "box-carry",
    "bottle-open",
    "wheel-turn",
    "pour",
    "cutter",
    "hands-cross",
)
ROBOTS = ("hubo2plus", "talos", "g1")
#: The paper's tracking bounds (m, rad): the worst error of any task over the whole run.
POSITION_M = 1.89e-3
ORIENTATION_RAD = 1e-3
#: Largest displacement of a held foot (m): the scenes' own tests hold 1 µm on Hubo II+;
#: hands-cross, which drives the hands through each other, moves them by 30 µm in the rigid
#: simulator.
FEET_DRIFT_M = 1e-4
#: The cutter's known limit on Talos (docs/scenarios/cutter.md): in its approach torque limits
#: bind; the QP certifies every tick, but its q̈ differs from the closed form re-solved with its
#: active rows held (completed with the rows that closed form breaks) on 2 of 2500 ticks
#: (0.453 and 0.527 s; disagree, 159 explained): on both the QP's point is the independent
#: lexicographic reference's (quadprog, level by level) to 3e-11, and the re-solve misses a
#: direction of the optimum (tests/scheduler/test_agreement_reference.py).
CUTTER_LIMIT = pytest.mark.xfail(
    strict=True,
    reason="cutter on Talos: torque limits bind in the approach and on 2 of 2500 ticks the QP's "
    "point (the independent reference's optimum) differs from the closed form with its active "
    "rows held by 1e-8 to 2e-8: the re-solve misses a direction of the optimum "
    "(docs/scenarios/cutter.md, known limit)",
)

EXPECTED_FAILURES = {("cutter", "talos"): CUTTER_LIMIT}


def _cases() -> list:
    cases = []
    for scene in SCENES:
        for robot in ROBOTS:
            known = EXPECTED_FAILURES.get((scene, robot))
            marks = [known] if known is not None else []
            cases.append(pytest.param(scene, robot, marks=marks, id=f"{scene}-{robot}"))
    return cases


@pytest.fixture
def verdicts(monkeypatch) -> Counter:
    """Counts of the ticks' agreement verdicts, and of ticks with a non-finite torque."""
    counts: Counter = Counter()
    step = Scheduler.step

    def counting_step(self, *args, **kwargs):
        cmd = step(self, *args, **kwargs)
        if cmd.agreement is not None:
            counts[cmd.agreement.verdict] += 1
        counts["non-finite torque"] += int(not np.all(np.isfinite(cmd.tau)))
        return cmd

    monkeypatch.setattr(Scheduler, "step", counting_step)
    return counts


@pytest.mark.slow
@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
@pytest.mark.parametrize(("scene", "robot"), _cases())
def test_every_scene_runs_on_every_robot(scene, robot, sim, verdicts):
    result = run_setup(
        scenarios.get(scene)(robot, robot=fresh_robot(robot)), solver="both", sim=sim
    )
    s = result.summary
    assert verdicts["fallback"] == 0 and verdicts["disagree"] == 0, dict(verdicts)
    assert verdicts["non-finite torque"] == 0
    assert sum(verdicts.values()) == s["ticks"]  # every tick compared
    assert s["fell"] is False
    assert s["feet_max_drift_m"] <= FEET_DRIFT_M
    for name, task in s["tasks"].items():
        assert task["max_position_error_m"] <= POSITION_M, (name, task)
        ori = task["max_orientation_error_rad"]
        assert ori is None or ori <= ORIENTATION_RAD, (name, task)
    assert np.isfinite(s["torque"]["max_abs_Nm"])
