"""Cutter on Talos (``wbc run cutter --robot talos --qp-time-budget none``): on three ticks where
the head's torque limit binds, the HQP's q̈ is the lexicographic optimum of an independent
reference (``lexicographic.py``: pinocchio's M and h, the same limit rows, quadprog level by
level).

The middle level holds the head's torque row at its limit with a multiplier 3e-5 of its
largest one. That row keeps its value on the level's whole optimal set; left free, the posture
level below moves it 8e-4 off its limit along a direction that costs the middle level only
multiplier × distance, far below what the certificates resolve."""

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

TICKS = (391, 449, 450)
DT = 1e-3
HEAD = "torque[head_2_joint]"


@pytest.fixture(scope="module")
def captured():
    """Per tick of ``TICKS``: (QP result, q, v, rows, agreement options); and the robot."""
    out: dict[int, tuple] = {}
    assess, count = dispatch.assess, [0]

    def capturing(g, q, *, robot, rows, **kw):
        ag = assess(g, q, robot=robot, rows=rows, **kw)
        if count[0] in TICKS:
            out[count[0]] = (q, robot.q.copy(), robot.v.copy(), rows, kw)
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
def test_the_hqp_point_is_the_reference_optimum(captured, tick):
    robot, out = captured
    q, qpos, v, rows, kw = out[tick]
    assert q.status in ("solved", "solved_after_retry")
    blocks, Jc, _ = held_problem(q, robot, rows, kw["prioritized"], kw["active_tol"])
    M = pin.crba(robot.model, robot.model.createData(), qpos)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(robot.model, robot.model.createData(), qpos, v)
    ineq = q.inequalities
    cx = ineq.times(q.x)
    # the bounds widened by the QP's own violations (≤ 1e-8), so that its x is a feasible start
    lo, up = np.minimum(ineq.lower, cx) - 1e-12, np.maximum(ineq.upper, cx) + 1e-12
    x = lexicographic_optimum(M, h, Jc, robot.n_unactuated, blocks, ineq.C, lo, up, q.x)
    c = ineq.C @ x
    assert np.max(np.maximum(lo - c, c - up) / ineq.row_norm) <= 1e-8
    nv = robot.nv
    scale = max(float(np.linalg.norm(x[:nv])), 1.0)
    assert np.linalg.norm(q.qdd - x[:nv]) / scale <= EXACT_TOL
    # where the reference holds the head's torque row at its limit, so does the HQP
    i = ineq.names.index(HEAD)
    margin = lambda val: min(val - ineq.lower[i], ineq.upper[i] - val) / ineq.row_norm[i]  # noqa: E731
    if margin(c[i]) <= 1e-7:
        assert margin(cx[i]) <= 1e-7
