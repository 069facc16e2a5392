"""The elastic (slack) solve naming the rows of an infeasible stage."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

import robots
from tasks import ContactTask, FrameTask, PostureTask
from wbc import HQPSolver, LimitConfig, Stack
from wbc.errors import InvalidParameterError
from wbc.solvers.limits import SelfCollisionModel
from wbc.solvers.qp.elastic import conflicting_rows


def _feasible(C, lower, upper, A_eq=None, b_eq=None) -> bool:
    """Phase-1 feasibility of l ≤ C x ≤ u, A x = b by linear programming (the reference)."""
    n = C.shape[1]
    lo, hi = np.isfinite(lower), np.isfinite(upper)
    A_ub = np.vstack([-C[lo], C[hi]])
    b_ub = np.concatenate([-lower[lo], upper[hi]])
    res = linprog(
        np.zeros(n), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=[(None, None)] * n
    )
    return res.status == 0


def test_two_contradicting_bounds_are_named_and_the_rest_left_out():
    # x0 ≥ 1 and x0 + x1 ≤ 0 with x1 = 0 (equality): the two conflict; x1 ≤ 5, x2 ≥ −3 don't
    C = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    lower = np.array([1.0, -np.inf, -np.inf, -3.0])
    upper = np.array([np.inf, 0.0, 5.0, np.inf])
    labels = ["a:x0>=1", "b:x0+x1<=0", "c:x1<=5", "d:x2>=-3"]
    A_eq, b_eq = np.array([[0.0, 1.0, 0.0]]), np.array([0.0])
    rep = conflicting_rows(C, lower, upper, labels, A_eq, b_eq)
    assert not rep.feasible
    assert set(rep.conflicting) == {"a:x0>=1", "b:x0+x1<=0"}
    assert len(rep.slacked) == 1 and rep.slacked[0] in rep.conflicting
    assert rep.total_slack == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-6)  # unit-norm rows
    assert "infeasible" in str(rep) and rep.slacked[0] in str(rep)
    # the named rows with the equalities are infeasible; without them the rest is feasible
    keep = [i for i, n in enumerate(labels) if n not in rep.conflicting]
    named = [i for i, n in enumerate(labels) if n in rep.conflicting]
    assert not _feasible(C[named], lower[named], upper[named], A_eq, b_eq)
    assert _feasible(C[keep], lower[keep], upper[keep], A_eq, b_eq)


def test_feasible_stage_names_nothing_and_the_objective_picks_the_point():
    C = np.eye(2)
    rep = conflicting_rows(
        C, np.array([-1.0, -1.0]), np.array([1.0, 1.0]), ["x", "y"], H=np.eye(2), g=-3 * np.ones(2)
    )
    assert rep.feasible and rep.slacked == () and rep.conflicting == ()
    np.testing.assert_allclose(rep.x, [1.0, 1.0], atol=1e-6)  # argmin ½‖x‖² − 3·1ᵀx in the box


def test_random_infeasible_boxes_certificate_is_infeasible():
    """Random rows with a planted contradiction: the named rows are infeasible on their own."""
    rng = np.random.default_rng(0)
    for trial in range(10):
        n, m = 5, 12
        C = rng.normal(size=(m, n))
        x0 = rng.normal(size=n)
        lower, upper = C @ x0 - rng.uniform(0.1, 1, m), C @ x0 + rng.uniform(0.1, 1, m)
        C[-1] = -C[0]  # row m−1 contradicts row 0: −C0 x ≥ −(lower0) + 1
        lower[-1], upper[-1] = -lower[0] + 1.0, np.inf
        labels = [f"r{i}" for i in range(m)]
        rep = conflicting_rows(C, lower, upper, labels)
        assert not rep.feasible, trial
        idx = [labels.index(n) for n in rep.conflicting]
        assert not _feasible(C[idx], lower[idx], upper[idx])
        assert f"r{m - 1}" in rep.conflicting  # without it x0 satisfies every row


def test_bad_input_is_named():
    with pytest.raises(InvalidParameterError, match="2 row labels for 1 inequality rows"):
        conflicting_rows(np.eye(1, 2), [0.0], [1.0], ["a", "b"])
    with pytest.raises(InvalidParameterError, match="NaN"):
        conflicting_rows(np.eye(2), [np.nan, 0.0], [1.0, 1.0], ["a", "b"])


def test_infeasible_stack_with_self_collision_hard_names_the_conflict():
    """Hubo II+ with a chest sphere overlapping the left hand: the damper asks for an
    acceleration the joints' acceleration limits cannot give; the QP result names both sides."""
    robot = robots.load("hubo2plus", geometry=False)
    robot.update(robot.q_standing, np.zeros(robot.nv))
    model = robot.model
    M_hand = robot.frame_placement("l_hand")
    geom = pin.GeometryModel()
    jid = model.getJointId("LWP")
    hand = model.frames[model.getFrameId("l_hand")].placement  # in the LWP joint frame
    geom.addGeometryObject(
        pin.GeometryObject("l_hand", jid, model.getFrameId("l_hand"), hand, coal.Sphere(0.04))
    )
    # a sphere on the torso under the hand, overlapping it by 3 cm: the hand falls into it
    trunk = robot.data.oMi[1]  # the free flyer carries the torso
    centre = trunk.actInv(M_hand.translation + np.array([0.0, 0.0, -0.05]))
    geom.addGeometryObject(
        pin.GeometryObject(
            "chest", 1, model.getFrameId("torso"), pin.SE3(np.eye(3), centre), coal.Sphere(0.04)
        )
    )
    robot.self_collision = SelfCollisionModel(model, geom)
    feet = [ContactTask(robot, s) for s in ("l_sole", "r_sole")]
    stack = Stack(
        [feet, [FrameTask(robot, "l_hand", mask=[1, 1, 1, 0, 0, 0])], [PostureTask(robot)]]
    )
    # 3 cm into the chest a stiff damper asks for d̈ ≥ 500 m/s², more than joints limited to
    # 30 rad/s² can give
    limits = LimitConfig(
        torque=True,
        friction=0.6,
        joint_limits=True,
        horizon=0.005,
        joint_acceleration=30.0,
        self_collision=True,
        collision_kp=1e4,
    )
    qp = HQPSolver(limits)
    res = qp.solve(robot, stack)
    assert res.status == "relaxed" and res.fallback
    named = res.info["conflicting_rows"]
    assert "self_collision[l_hand|chest]" in named
    assert any(n.startswith("joint_limit[L") for n in named)  # the left arm's joints
    assert np.all(np.isfinite(res.qdd))
