"""A free body among the unactuated dofs: the model, and every solver against pinocchio.

The references are pinocchio's own: M and h of the augmented model against the robot's and the
box's separately (the box is a leaf, so the robot's block of M is unchanged and the box's is its
spatial inertia), and the dynamics of a solved tick against ``pin.rnea`` (M q̈ + h − J_cᵀ f must be
zero on all 12 unactuated rows and equal τ on the joints).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import fresh_robot

from tasks import ContactTask, GraspTask, PostureTask
from wbc import GaussSolver, HQPSolver, QPSolver, Stack
from wbc.free_body import FreeBody, body_configuration, with_free_body
from wbc.solvers.gauss import contact_jacobian

MASS, SIZE = 2.0, (0.2, 0.3, 0.2)


def held_box(name: str = "hubo2plus"):
    """A robot holding a box between its hands at the standing posture, and its stack."""
    robot = fresh_robot(name)
    hands = [robot.frame_placement(h).copy() for h in ("l_hand", "r_hand")]
    centre = 0.5 * (hands[0].translation + hands[1].translation)
    frames = {}
    for side, M in zip(("left", "right"), hands, strict=True):
        n = np.sign(M.translation[1] - centre[1]) * np.array([0.0, 1.0, 0.0])
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).matrix()
        frames[f"box_{side}"] = pin.SE3(R, M.translation - centre)
    body = FreeBody("box", MASS, SIZE, frames)
    rb = with_free_body(robot, body)
    q = body_configuration(rb, rb.q_standing, pin.SE3(np.eye(3), centre))
    rb.update(q, np.zeros(rb.nv))
    for side, hand in (("left", "l_hand"), ("right", "r_hand")):
        M_hand = rb.frame_placement(hand)
        rb.add_frame(f"{hand}_grasp", hand, M_hand.actInv(rb.frame_placement(f"box_{side}")))
    return robot, rb, centre


def test_model_keeps_the_robot_and_orders_the_box_among_the_unactuated_dofs():
    robot, rb, centre = held_box()
    assert rb.n_unactuated == 12 and rb.na == robot.na
    assert rb.joint_names == robot.joint_names
    assert rb.nv == robot.nv + 6 and rb.nq == robot.nq + 7
    np.testing.assert_allclose(rb.frame_placement("box").translation, centre, atol=1e-12)
    for frame in ("l_hand", "r_sole", "torso"):
        np.testing.assert_allclose(
            rb.frame_placement(frame).homogeneous,
            robot.frame_placement(frame).homogeneous,
            atol=1e-12,
        )


def test_mass_matrix_and_bias_against_pinocchio_of_the_parts():
    robot, rb, _ = held_box()
    rng = np.random.default_rng(3)
    v = rng.normal(size=rb.nv)
    rb.update(rb.q, v)
    keep = np.r_[0:6, 12 : rb.nv]
    robot.update(robot.q_standing, v[keep])
    # the robot's own rows and columns do not see the box's coordinates (the box is a leaf)
    np.testing.assert_allclose(rb.M[np.ix_(keep[6:], keep[6:])], robot.M[6:, 6:], atol=1e-10)
    # with the base still, the box block is its spatial inertia in its own frame
    np.testing.assert_allclose(
        rb.M[6:12, 6:12], pin.Inertia.FromBox(MASS, *SIZE).matrix(), atol=1e-12
    )
    np.testing.assert_allclose(rb.h, pin.rnea(rb.model, rb.data, rb.q, v, np.zeros(rb.nv)))


def _stack(rb, squeeze: float = 0.0) -> Stack:
    feet = [ContactTask(rb, c) for c in ("l_sole", "r_sole")]
    grasps = [
        GraspTask(rb, f"{h}_grasp", f"box_{s}", squeeze=squeeze)
        for h, s in (("l_hand", "left"), ("r_hand", "right"))
    ]
    return Stack([[*feet, *grasps], [PostureTask(rb, weight=1.0)]])


SOLVERS = {
    "gauss-kernel": GaussSolver,
    "gauss-python": lambda: GaussSolver(engine="python"),
    "qp": QPSolver,
    "hqp": HQPSolver,
}


@pytest.mark.parametrize("name", list(SOLVERS))
def test_solvers_meet_the_dynamics_of_pinocchio(name):
    solver = SOLVERS[name]()
    _, rb, _ = held_box()
    rng = np.random.default_rng(5)
    rb.update(rb.q, 0.1 * rng.normal(size=rb.nv))
    stack = _stack(rb, squeeze=20.0)
    res = solver.solve(rb, stack)
    rows = [r for level in stack.rows() for r in level if r.is_contact]
    Jc = contact_jacobian(rows, rb.nv)
    generalized = pin.rnea(rb.model, rb.data, rb.q, rb.v, res.qdd) - Jc.T @ res.f
    scale = float(np.abs(pin.rnea(rb.model, rb.data, rb.q, rb.v, res.qdd)).max())
    # 1e-9 relative: the solvers' own residuals are at rounding level (≈1e-12)
    assert np.abs(generalized[:12]).max() <= 1e-9 * scale
    np.testing.assert_allclose(generalized[12:], res.tau, atol=1e-9 * scale)
    if getattr(solver, "prioritized", True):  # the weighted QP trades them against the posture
        for r in rows:  # the grasp rows hold: the hands accelerate with the box
            np.testing.assert_allclose(r.A @ res.qdd, r.b, atol=1e-8)


def test_gauss_and_qp_agree_on_the_motion_and_the_qp_squeezes():
    _, rb, _ = held_box()
    stack = _stack(rb, squeeze=20.0)
    g = GaussSolver().solve(rb, stack)
    q = HQPSolver().solve(rb, stack)
    assert np.linalg.norm(q.qdd - g.qdd) <= 1e-8 * max(np.linalg.norm(g.qdd), 1.0)
    grasps = [t for t in stack if isinstance(t, GraspTask)]
    squeeze_qp = [t.normal_force(q.forces[t.name]) for t in grasps]
    squeeze_gauss = [t.normal_force(g.forces[t.name]) for t in grasps]
    # the QP's force choice meets the 20 N set value (within 1e-6 N: an equality of its force
    # stage); the closed form's minimum-norm split squeezes far less
    np.testing.assert_allclose(squeeze_qp, 20.0, atol=1e-6)
    assert max(abs(s) for s in squeeze_gauss) < 5.0


def test_agreement_names_the_squeeze_as_the_reason_the_forces_differ():
    from wbc.scheduler import Scheduler

    _, rb, _ = held_box()
    stack = _stack(rb, squeeze=20.0)
    sched = Scheduler(rb, stack, solvers=("gauss", "hqp"), torque_limits=True, friction=True)
    cmd = sched.step(rb.q, rb.v, 0.0)
    ag = cmd.agreement
    assert ag is not None and ag.verdict in ("agree", "explained")
    assert ag.qdd_rel <= 1e-8
    assert ag.force_abs > 1.0  # 20 N of squeeze per hand against the minimum-norm split
    assert any("force references" in r for r in ag.reasons), ag.reasons
    # the command's forces are the QP's: the squeeze at its set value
    grasps = [t for t in stack if isinstance(t, GraspTask)]
    for t in grasps:
        assert t.normal_force(cmd.forces[t.name]) == pytest.approx(20.0, abs=1e-6)


def test_mujoco_takes_a_robot_with_a_free_body():
    mujoco = pytest.importorskip("mujoco")
    from wbc.sim import make_simulator

    _, rb, _ = held_box()
    sim = make_simulator("mujoco", rb, dt=1e-3)
    # the body is a MuJoCo body of its own with its free joint: the same dofs and mass
    assert sim.mj_model.nv == rb.nv
    bid = mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_BODY, rb.model.names[2])
    assert sim.mj_model.body_mass[bid] == pytest.approx(rb.model.inertias[2].mass)


def test_a_second_free_body_and_a_taken_name_are_refused():
    from wbc.errors import InputError, InvalidParameterError

    robot, rb, _ = held_box()
    with pytest.raises(InvalidParameterError, match="one free body"):
        with_free_body(rb, FreeBody("other", 1.0, (0.1, 0.1, 0.1), {}))
    with pytest.raises(InputError, match="l_hand"):
        with_free_body(robot, FreeBody("l_hand", 1.0, (0.1, 0.1, 0.1), {}))


@pytest.mark.parametrize("squeeze", [0.0, 20.0])
def test_rigid_simulator_with_grasps_reproduces_the_solved_tick(squeeze):
    """pinocchio's constrained dynamics with the hands welded to the box, driven by the solver's
    τ, give back the solver's q̈ and contact forces (closed form and QP: any squeeze)."""
    from wbc.sim.simulators import RigidContactSimulator

    _, rb, _ = held_box()
    stack = _stack(rb, squeeze=squeeze)
    res = (HQPSolver() if squeeze else GaussSolver()).solve(rb, stack)
    sim = RigidContactSimulator(rb, 1e-3, ["l_sole", "r_sole"], q=rb.q)
    grasps = {t.name: (t.hand, t.frame) for t in stack if isinstance(t, GraspTask)}
    sim.set_contacts(["l_sole", "r_sole"], grasps=grasps)
    qdd, forces = sim.acceleration(res.tau)
    assert np.linalg.norm(qdd - res.qdd) <= 1e-8 * max(np.linalg.norm(res.qdd), 1.0)
    for name in grasps:  # the wrench on the hand, world axes, as the grasp task reports it
        np.testing.assert_allclose(forces[name], res.forces[name], atol=1e-6)
