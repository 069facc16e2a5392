"""The agreement record names the self-collision pair that binds and its distance, and the closed
form with the active self-collision rows held explains every tick where they bind."""

from __future__ import annotations

import numpy as np
import pytest

import robots
import scenarios
from scenarios.hands_cross import build
from wbc import Scheduler
from wbc.app.runner import run_setup
from wbc.sim.factory import make_simulator
from wbc.solvers.qp.proxsuite_build import loaded_build

DT = 5e-3


def test_agreement_names_the_binding_pair_and_its_distance():
    robot = robots.load("hubo2plus", geometry=False)
    robots.attach_self_collision(robot)
    setup = build(robot=robot)
    sched = Scheduler(
        robot, setup.stack, solvers=("gauss", "hqp"), friction=0.6, self_collision=True
    )
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    sim = make_simulator("rigid", robot, contacts=setup.contact_frames, dt=DT, q=q, v=v)
    current, seen = -1, 0
    for k in range(round(0.9 / DT)):
        current, prepare = setup.prepare_at(k * DT, current)
        cmd = sched.step(q, v, k * DT, prepare=prepare)
        ag, res = cmd.agreement, cmd.results["hqp"]
        rows = res.inequalities.collisions
        active = [a.name for a in res.active if a.name.startswith("self_collision[")]
        if not active:
            assert ag.binding_collision is None
        else:
            pair, d = ag.binding_collision
            assert f"self_collision[{pair}]" in active
            # the closest of the binding rows, at the distance its row was built with
            bound = [rows.distance[rows.labels.index(a[15:-1])] for a in active]
            assert d == min(bound)
            assert f"self-collision binds: {pair} at {d:.4f} m" in str(ag)
            seen += 1
        q, v = sim.step(cmd.tau, cmd.qdd)
    assert seen > 10  # the hands' row binds while they are held apart


@pytest.mark.xfail(
    loaded_build() not in ("plain", None),
    strict=False,
    reason="on proxsuite's vectorized builds the last digits decide which point of the degenerate "
    "vertex at 0.340 s (the left sole at its cone's apex) the QP certifies "
    "(docs/features/self-collision.md)",
)
def test_the_closed_form_with_the_active_rows_held_explains_every_binding_tick():
    # G1's hands press on each other with the hand and the wrist capsules of one arm both near
    # the other hand: two nearly parallel active rows, held at the values the QP gives them
    setup = scenarios.get("hands-cross")("g1", robot=robots.load("g1", geometry=False))
    robots.attach_self_collision(setup.robot)
    # as `wbc run hands-cross --robot g1 --self-collision` runs it, through the hold phase
    result = run_setup(setup, duration=1.2, scheduler_options={"self_collision": True})
    s = result.summary
    assert set(s["statuses"]["hqp"]) <= {"solved", "solved_after_retry"}  # every tick certified
    assert s["self_collision"]["binding_pair"] == "left_hand|right_hand"
    assert s["agreement"]["verdicts"]["explained"] > 100
    assert set(s["agreement"]["verdicts"]) <= {"agree", "explained"}, s["agreement"]
