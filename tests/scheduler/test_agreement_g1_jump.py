"""G1's q̈ jump at 0.345 s in hands-cross (``tests/scenarios/test_hands_cross.py``, an expected
failure there) is the lexicographic optimum's own, not a solver's: on the ticks around it the
HQP's q̈ is the independent reference's (``lexicographic.py``: pinocchio's M and h, the same limit
rows, quadprog level by level) to 1e-9, so the reference jumps as the HQP does (1010 rad/s² at
0.345 s, 893 at 0.340 s). The wrists' row binds on the 0.340 s tick alone, between two ticks
where the torso's rows do, while the left sole sits at its cone's apex."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from lexicographic import lexicographic_optimum

import robots
import wbc.scheduler.dispatch as dispatch
from scenarios.hands_cross import build
from wbc import Scheduler
from wbc.scheduler.agreement import held_problem
from wbc.sim.factory import make_simulator

DT = 5e-3  # as tests/scenarios/test_hands_cross.py runs it
TICKS = (67, 68, 69)  # 0.335, 0.340, 0.345 s


@pytest.fixture(scope="module")
def run():
    """Per tick of ``TICKS``: the HQP's q̈ and the reference's x (the rigid simulator, the
    scene's settings)."""
    robot = robots.load("g1", geometry=False)
    robots.attach_self_collision(robot)
    setup = build(robot=robot)
    sched = Scheduler(
        robot,
        setup.stack,
        solvers=("gauss", "hqp"),
        torque_limits=True,
        friction=0.6,
        self_collision=True,
        collision_margin=0.02,
        qp_options={"time_budget": None},
    )
    out: dict = {}
    count, assess = [0], dispatch.assess

    def capturing(g, q, *, robot, rows, **kw):
        ag = assess(g, q, robot=robot, rows=rows, **kw)
        if count[0] in TICKS:
            blocks, Jc, _ = held_problem(q, robot, rows, kw["prioritized"], kw["active_tol"])
            ineq = q.inequalities
            data = pin.Data(robot.model)
            M = pin.crba(robot.model, data, robot.q)
            M = np.triu(M) + np.triu(M, 1).T
            h = pin.nonLinearEffects(robot.model, data, robot.q, robot.v)
            cx = ineq.times(q.x)
            lo, up = np.minimum(ineq.lower, cx) - 1e-12, np.maximum(ineq.upper, cx) + 1e-12
            x = lexicographic_optimum(M, h, Jc, robot.n_unactuated, blocks, ineq.C, lo, up, q.x)
            c = ineq.C @ x
            out[count[0]] = dict(
                qdd=q.qdd.copy(),
                ref=x[: robot.nv],
                violation=float(np.max(np.maximum(lo - c, c - up) / ineq.row_norm)),
                status=q.status,
                active={a.name for a in q.active if a.name.startswith("self_collision[")},
            )
        count[0] += 1
        return ag

    mp = pytest.MonkeyPatch()
    mp.setattr(dispatch, "assess", capturing)
    try:
        q, v = setup.q0.copy(), np.zeros(robot.nv)
        sim = make_simulator("rigid", robot, contacts=setup.contact_frames, dt=DT, q=q, v=v)
        current = -1
        for k in range(max(TICKS) + 1):
            current, prepare = setup.prepare_at(k * DT, current)
            cmd = sched.step(q, v, k * DT, prepare=prepare)
            q, v = sim.step(cmd.tau, cmd.qdd)
    finally:
        mp.undo()
    return out


def test_the_hqp_is_the_reference_on_the_jump_ticks(run):
    for tick in TICKS:
        r = run[tick]
        assert r["status"] in ("solved", "solved_after_retry")
        assert r["violation"] <= 1e-8  # the reference meets every row (the QP's tolerance)
        scale = max(float(np.linalg.norm(r["ref"])), 1.0)
        assert np.linalg.norm(r["qdd"] - r["ref"]) / scale <= 1e-9, tick


def test_the_reference_jumps_as_the_hqp_does(run):
    a, b, c = (run[t] for t in TICKS)
    # the wrists' row binds on the middle tick alone
    assert "self_collision[left_wrist|right_wrist]" in b["active"]
    assert "self_collision[left_wrist|right_wrist]" not in a["active"] | c["active"]
    for first, second in ((a, b), (b, c)):
        jump_qp = np.linalg.norm(second["qdd"] - first["qdd"])
        jump_ref = np.linalg.norm(second["ref"] - first["ref"])
        assert jump_ref > 800.0  # (893 and 1010 rad/s²: twice the run's other jumps)
        assert abs(jump_qp - jump_ref) <= 1e-6 * jump_ref
