"""The closed form's point as the QP twin's unconstrained cascade (:mod:`wbc.solvers.qp.shared`).

The reference is the QP's own LAPACK shortcut (``share_closed_form = False``): an independent
computation of the same cascade in q̈-coordinates. The two agree to round-off (margin: 1e-10
relative, observed ≤ 3e-15).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc import GaussSolver, HQPSolver, LimitConfig, QPSolver, Scheduler, Stack
from wbc.errors import InvalidParameterError, ShapeError
from wbc.solvers.limits import ContactForceBounds
from wbc.solvers.qp.shared import shareable

REL = 1e-10
LIMITS = LimitConfig(torque=True, friction=0.3)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1.0))


def moving_stack(robot, levels: bool = True) -> Stack:
    """Two flat feet, CoM and a hand a little off their poses, posture; at rest."""
    robot.update(robot.q_standing, np.zeros(robot.nv))
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    com = CoMTask(robot)
    com.set_reference(robot.com + np.array([0.0, 0.005, -0.005]))
    hand = FrameTask(robot, "l_hand", kp=50)
    target = hand.reference_pose.copy()
    target.translation += [0.0, 0.0, 0.01]
    hand.set_reference(target)
    posture = PostureTask(robot, weight=1e-2)
    if levels:
        return Stack([feet, [com, hand], [posture]])
    for f in feet:
        f.set_weight(1e3)
    return Stack([[*feet, com, hand, posture]])


def own_shortcut(cls):
    solver = cls(LIMITS)
    solver.share_closed_form = False
    return solver


@pytest.mark.parametrize("name", ["talos", "g1", "hubo"])
@pytest.mark.parametrize("cls", [QPSolver, HQPSolver])
def test_closed_form_point_is_the_shortcut_point(request, name, cls):
    """Given or run inside, the closed form's point is the shortcut's: x, stage ranks, sizes and
    costs to round-off, and the result says where the point came from."""
    robot = request.getfixturevalue(name)
    stack = moving_stack(robot, levels=cls is HQPSolver)
    rows = stack.rows()
    ref = own_shortcut(cls).solve(robot, stack, rows)
    g = GaussSolver(prioritized=cls.prioritized).solve(robot, stack, rows)
    inside = cls(LIMITS).solve(robot, stack, rows)
    given = cls(LIMITS).solve(robot, stack, rows, closed_form=g)
    assert ref.info["unconstrained"] == "shortcut"
    for res in (inside, given):
        assert res.status == "solved" and not res.fallback
        assert res.info["unconstrained"] == "closed_form"
        assert rel(res.x, ref.x) <= REL
        assert rel(res.tau, ref.tau) <= REL
        assert [s.name for s in res.stages] == [s.name for s in ref.stages]
        for s, r in zip(res.stages, ref.stages, strict=True):
            assert (s.n, s.rank, s.status) == (r.n, r.rank, r.status)
            assert abs(s.objective - r.objective) <= REL * max(1.0, abs(r.objective))
        assert res.max_violation == 0.0
        # the result's dynamics and residuals, taken from the closed form, are the shortcut's
        assert rel(res.u, ref.u) <= REL
        assert abs(res.gauss_cost - ref.gauss_cost) <= REL * max(1.0, ref.gauss_cost)
        assert res.residuals.keys() == ref.residuals.keys()
        for name, r in ref.residuals.items():
            assert np.linalg.norm(res.residuals[name] - r) <= 1e-9 * max(1.0, np.linalg.norm(r))
        assert np.allclose(res.level_residuals, ref.level_residuals, rtol=1e-9, atol=1e-9)
        assert res.base_residual <= 1e-9 * max(1.0, float(np.linalg.norm(robot.h)))


def test_given_closed_form_is_not_solved_again(talos, monkeypatch):
    """With the closed form handed in, no closed form and no shortcut level runs in the QP."""
    stack = moving_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    solver = HQPSolver(LIMITS)
    calls = []
    monkeypatch.setattr(GaussSolver, "solve", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(solver, "_joint_space_levels", lambda *a, **k: calls.append(a))
    res = solver.solve(talos, stack, rows, closed_form=g)
    assert not calls
    assert np.array_equal(res.qdd, g.qdd) and np.array_equal(res.f, g.f)


def test_rank_decision_falls_back_to_the_shortcut(talos):
    """A level whose rows are rank deficient (two copies of a task): the closed form truncated a
    direction, so its point is not taken; the shortcut's is (and agrees with the reference)."""
    stack = moving_stack(talos)
    rows = stack.rows()
    twin = FrameTask(talos, "l_hand", kp=50, name="l_hand_copy")
    twin.set_reference(stack.task("l_hand").reference_pose)
    stack = Stack([list(stack.levels[0]), [*stack.levels[1], twin], list(stack.levels[2])])
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    assert sum(d.truncated for d in g.levels) > 0
    assert not shareable(g, len(rows))
    res = HQPSolver(LIMITS).solve(talos, stack, rows, closed_form=g)
    ref = own_shortcut(HQPSolver).solve(talos, stack, rows)
    assert res.info["unconstrained"] == "shortcut"
    assert rel(res.x, ref.x) <= REL


def test_ramp_weights_split_the_forces_the_qp_way(talos):
    """A contact ramping out weighs 1/s² in the force choice: the forces are the QP's weighted
    split of the closed form's base force, the same as its own shortcut's."""
    stack = moving_stack(talos)
    rows = stack.rows()
    bounds = {"l_sole": ContactForceBounds(f_max=1e4, scale=0.5)}
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    res = HQPSolver(LIMITS).solve(talos, stack, rows, contact_bounds=bounds, closed_form=g)
    ref = own_shortcut(HQPSolver).solve(talos, stack, rows, contact_bounds=bounds)
    assert res.info["unconstrained"] == "closed_form"
    assert rel(res.f, ref.f) <= REL
    assert rel(res.f, g.f) > 1e-3  # not the closed form's unweighted split


def test_binding_limit_runs_the_constrained_cascade(talos):
    """A torque bound at half the closed form's torque: its point breaks the bound, the
    constrained cascade runs and meets it."""
    stack = moving_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    k = int(np.argmax(np.abs(g.tau) * (np.abs(g.tau) < 0.5 * talos.tau_max)))
    bound = 0.5 * abs(float(g.tau[k]))
    talos.set_joint_torque_limit(talos.joint_names[k], -bound, bound)
    res = HQPSolver(LIMITS).solve(talos, stack, rows, closed_form=g)
    assert res.status == "solved"
    assert "unconstrained" not in res.info
    assert abs(res.tau[k]) <= bound + 1e-6
    assert any(a.name == f"torque[{talos.joint_names[k]}]" for a in res.active)


@pytest.mark.parametrize("solvers", [("gauss", "qp"), ("gauss", "hqp")])
def test_scheduler_shares_its_closed_form(talos, solvers):
    """The default pairing: the QP takes the closed form's point, the agreement is exact."""
    stack = moving_stack(talos, levels=solvers[1] == "hqp")
    sched = Scheduler(talos, stack, solvers=solvers, friction=0.3)
    cmd = sched.step(talos.q, talos.v, 0.0)
    res = cmd.results[solvers[1]]
    assert res.info["unconstrained"] == "closed_form"
    assert cmd.agreement is not None and cmd.agreement.verdict == "agree"
    assert cmd.agreement.qdd_abs == 0.0
    ref = own_shortcut(HQPSolver if solvers[1] == "hqp" else QPSolver).solve(talos, stack)
    assert rel(cmd.qdd, ref.qdd) <= REL


def test_scheduler_without_sharing_compares_two_solves(talos):
    """``share_closed_form=False``: the QP solves its levels itself (its own shortcut) and the
    agreement compares two computations (round-off apart, not bit-equal: observed 1e-16)."""
    stack = moving_stack(talos)
    sched = Scheduler(talos, stack, solvers=("gauss", "hqp"), share_closed_form=False)
    cmd = sched.step(talos.q, talos.v, 0.0)
    res = cmd.results["hqp"]
    assert res.info["unconstrained"] == "shortcut"  # its own LAPACK shortcut, in q̈
    assert not np.array_equal(res.qdd, cmd.results["gauss"].qdd)  # round-off apart
    assert cmd.agreement is not None and cmd.agreement.verdict == "agree"
    assert cmd.agreement.qdd_rel <= 1e-10


BAD = st.sampled_from(["type", "qdd", "u", "f", "levels", "nan_qdd", "nan_f", "inf_u"])


@settings(
    max_examples=24,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(bad=BAD, size=st.integers(0, 3))
def test_bad_closed_form_is_refused_or_not_used(talos, bad, size):
    """A closed form of the wrong type or sizes raises a typed error naming it; a non-finite one
    is not used (the QP solves its levels itself): never NaN, the shortcut's answer."""
    stack = moving_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    ref = own_shortcut(HQPSolver).solve(talos, stack, rows)
    if bad == "type":
        with pytest.raises(InvalidParameterError, match="closed_form"):
            HQPSolver(LIMITS).solve(talos, stack, rows, closed_form=g.qdd)  # type: ignore[arg-type]
        return
    if bad in ("qdd", "u", "f", "levels"):
        value = g.levels[:size] if bad == "levels" else np.zeros(size)
        if bad == "levels" and size == 3:
            value = g.levels[:1]
        wrong = dataclasses.replace(g, **{bad: value})
        with pytest.raises(ShapeError, match=f"closed_form.{bad}"):
            HQPSolver(LIMITS).solve(talos, stack, rows, closed_form=wrong)
        return
    field, value = {"nan_qdd": ("qdd", np.nan), "nan_f": ("f", np.nan), "inf_u": ("u", np.inf)}[bad]
    arr = getattr(g, field).copy()
    arr[size % arr.shape[0]] = value
    broken = dataclasses.replace(g, **{field: arr})
    res = HQPSolver(LIMITS).solve(talos, stack, rows, closed_form=broken)
    assert np.all(np.isfinite(res.x)) and res.status == "solved"
    assert res.info["unconstrained"] == "shortcut"
    assert rel(res.x, ref.x) <= REL
