"""The exact agreement on a binding tick of cutter on Talos, against an independent reference.

At 0.461 s the closed form with the QP's active rows alone breaks the torque limit of
leg_left_3_joint by 7 (row units), a row the QP's point meets; completed with the rows it breaks,
it is the QP's point to 1e-9, and so is the lexicographic optimum built from pinocchio's M and h
and solved level by level by quadprog (``lexicographic.py``).

The reference is the judge of the other binding ticks too: it meets every row on each of them
(at 0.364, 0.379, 0.388, 0.404 and 0.448 s it used to return points that broke rows by up to 18
row units), and on the four ticks where the QP and the closed form re-solved with its active
rows held disagree (0.373, 0.442, 0.444 and 0.527 s) it sides with the QP."""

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
#: Binding ticks where quadprog, given all the rows of a flat stage, returned points that broke
#: rows (the reference now checks every step and leaves out what a stage's cost cannot see).
REFERENCE_TICKS = (364, 379, 388, 404, 448)
#: The ticks whose verdict is ``disagree`` (kinematic simulator, no time budget).
DISAGREE_TICKS = (373, 442, 444, 527)
DT = 1e-3


@pytest.fixture(scope="module")
def captured():
    """Per tick of ``TICKS``: (agreement, QP result, q, v, M, h, rows, options)."""
    out: dict[int, tuple] = {}
    assess, count = dispatch.assess, [0]

    def capturing(g, q, *, robot, rows, **kw):
        ag = assess(g, q, robot=robot, rows=rows, **kw)
        if count[0] in TICKS + REFERENCE_TICKS + DISAGREE_TICKS:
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
        last = max(TICKS + REFERENCE_TICKS + DISAGREE_TICKS)
        run_setup(setup, dt=DT, duration=(last + 1.5) * DT, scheduler_options=options)
    finally:
        mp.undo()
    return robot, out


@pytest.mark.parametrize("tick", TICKS)
def test_completed_closed_form_and_the_reference_are_the_qp_point(captured, tick):
    robot, out = captured
    ag, q, _, _, M, h, rows, kw = out[tick]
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
    x = _reference(robot, out[tick])
    assert _qdd_gap(robot, q, x) <= EXACT_TOL


def _qdd_gap(robot, q, x: np.ndarray) -> float:
    """|q̈ of the QP result q − the q̈ part of x| relative to max(1, |that part|)."""
    ref = x[: robot.nv]
    return float(np.linalg.norm(q.qdd - ref)) / max(float(np.linalg.norm(ref)), 1.0)


def _reference(robot, captured_tick) -> np.ndarray:
    """The lexicographic reference's x of a captured tick, checked to meet every row."""
    _, q, qpos, v, M, _, rows, kw = captured_tick
    blocks, Jc, _ = held_problem(q, robot, rows, kw["prioritized"], kw["active_tol"])
    ineq = q.inequalities
    # from pinocchio's M and h, with the QP's x as a (nearly) feasible start: the bounds widened
    # by the QP's own violations (≤ 1e-8) so that the start is feasible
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
    return x


@pytest.mark.parametrize("tick", REFERENCE_TICKS)
def test_the_reference_meets_every_row_and_is_the_qp_point(captured, tick):
    robot, out = captured
    ag, q = out[tick][:2]
    assert q.status in ("solved", "solved_after_retry") and q.active
    x = _reference(robot, out[tick])  # (meets every row)
    assert _qdd_gap(robot, q, x) <= EXACT_TOL
    assert ag.verdict in ("agree", "explained")


@pytest.mark.parametrize("tick", DISAGREE_TICKS)
def test_on_the_disagreeing_ticks_the_reference_is_the_qp_point(captured, tick):
    robot, out = captured
    q = out[tick][1]
    x = _reference(robot, out[tick])
    # the QP's point is the exact optimum: the reference's, to 5.8e-11, 6.5e-10, 1.5e-10 and
    # 3.4e-11 measured ...
    assert _qdd_gap(robot, q, x) <= 1e-9


@pytest.mark.xfail(
    strict=True,
    reason="the closed form re-solved with the QP's active rows held misses a direction of the "
    "optimum. 373, 527: the base rows with the held rows leave a contact-force direction whose "
    "q̈ part is 1.3e-11 / 1.6e-10 per unit step (the two yaw-torque rows of a foot), which the "
    "re-solve drops as force-only; combined with the level-0 directions that undo its effect "
    "on level 0 it moves q̈ and improves level 2. The QP's null spaces, orthonormal in (q̈, f), "
    "keep it. 442, 444: the re-solve's level 1 is the others' to round-off (6e-14 and 2e-14 "
    "relative) for a level 2 lower by 6.5e-8 and 1.7e-8 relative: a direction that the "
    "re-solve counts in level 1's null space and the QP and the reference do not "
    "(docs/scenarios/cutter.md)",
)
@pytest.mark.parametrize("tick", DISAGREE_TICKS)
def test_on_the_disagreeing_ticks_the_held_row_closed_form_is_the_reference(captured, tick):
    robot, out = captured
    ag = out[tick][0]
    x = _reference(robot, out[tick])
    q = out[tick][1]
    # ... so the re-solve, exact_rel away from the QP, is that far from the optimum
    assert ag.exact_rel <= EXACT_TOL and _qdd_gap(robot, q, x) <= 1e-9
