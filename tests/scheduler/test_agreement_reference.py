"""The exact agreement on a binding tick of cutter on Talos, against an independent reference.

At 0.461 s the closed form with the QP's active rows alone breaks the torque limit of
leg_left_3_joint by 7 (row units), a row the QP's point meets; completed with the rows it breaks,
it is the QP's point to 1e-9, and so is the lexicographic optimum built from pinocchio's M and h
and solved level by level by quadprog (``lexicographic.py``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from lexicographic import lexicographic_optimum

import robots
import scenarios
import wbc.scheduler.dispatch as dispatch
from wbc.app.runner import run_setup
from wbc.scheduler.agreement import EXACT_TOL, held_problem
from wbc.solvers.constrained_form import closed_form_with_rows

TICKS = (461,)
DT = 1e-3


@pytest.fixture(scope="module")
def captured():
    """Per tick of ``TICKS``: (agreement, QP result, q, v, M, h, rows, options)."""
    out: dict[int, tuple] = {}
    assess, count = dispatch.assess, [0]

    def capturing(g, q, *, robot, rows, **kw):
        ag = assess(g, q, robot=robot, rows=rows, **kw)
        if count[0] in TICKS:
            state = (robot.q.copy(), robot.v.copy(), robot.M.copy(), robot.h.copy())
            out[count[0]] = (ag, q, *state, rows, kw)
        count[0] += 1
        return ag

    robot = robots.load("talos", geometry=False)
    setup = scenarios.get("cutter")("talos", robot=robot)
    mp = pytest.MonkeyPatch()
    mp.setattr(dispatch, "assess", capturing)
    try:
        options = {"qp_options": {"time_budget": None}}
        run_setup(setup, dt=DT, duration=(max(TICKS) + 1.5) * DT, scheduler_options=options)
    finally:
        mp.undo()
    return robot, out


@pytest.mark.parametrize("tick", TICKS)
def test_completed_closed_form_and_the_reference_are_the_qp_point(captured, tick):
    robot, out = captured
    ag, q, qpos, v, M, h, rows, kw = out[tick]
    assert q.status in ("solved", "solved_after_retry") and q.active
    # the closed form with the active rows alone breaks a row the QP's point meets
    blocks, Jc, held = held_problem(q, robot, rows, kw["prioritized"], kw["active_tol"])
    plain = closed_form_with_rows(M, h, Jc, blocks, held, rcond=kw["rcond"], nu=robot.n_unactuated)
    xp = np.concatenate([plain.qdd, plain.f])
    ineq = q.inequalities
    cp = ineq.times(xp)
    assert np.max(np.maximum(ineq.lower - cp, cp - ineq.upper) / ineq.row_norm) > 1.0
    # completed: that torque row held at its bound, and the QP's q̈ to EXACT_TOL
    assert ag.verdict == "explained" and ag.exact_rel <= EXACT_TOL, str(ag)
    assert any("held at their bounds: torque[leg_left_3_joint]" in r for r in ag.reasons)
    # the reference, from pinocchio's M and h, with the QP's x as a (nearly) feasible start: the
    # bounds widened by the QP's own violations (≤ 1e-8) so that the start is feasible
    Mp = pin.crba(robot.model, robot.model.createData(), qpos)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    hp = pin.nonLinearEffects(robot.model, robot.model.createData(), qpos, v)
    assert np.abs(Mp - M).max() <= 1e-12 * np.abs(M).max()
    cx = ineq.times(q.x)
    lo, up = np.minimum(ineq.lower, cx) - 1e-12, np.maximum(ineq.upper, cx) + 1e-12
    x = lexicographic_optimum(Mp, hp, Jc, robot.n_unactuated, blocks, ineq.C, lo, up, q.x)
    c = ineq.C @ x
    # within the QP's own feasibility tolerance (quadprog works with a slack of up to 1e-9)
    assert np.max(np.maximum(lo - c, c - up) / ineq.row_norm) <= 1e-8
    scale = max(float(np.linalg.norm(x[: robot.nv])), 1.0)
    assert np.linalg.norm(q.qdd - x[: robot.nv]) / scale <= EXACT_TOL
