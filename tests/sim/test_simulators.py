"""Simulation loops: τ → q̈ consistency of the rigid simulator with the closed form, integration."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from tasks import CoMTask, ContactTask, PostureTask
from wbc.errors import InvalidParameterError, ShapeError, UnknownFrameError, UnknownNameError
from wbc.sim import (
    DEFAULT_BAUMGARTE,
    KinematicSimulator,
    RigidContactSimulator,
    make_simulator,
)
from wbc.trajectory import MinJerkPoint

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(params=["talos", "hubo"])
def robot(request):
    """Talos and Hubo II+ in turn (fresh copies)."""
    return request.getfixturevalue(request.param)


def controller(robot, com_offset=(0.01, 0.02, -0.03)):
    """Two ContactTasks + CoMTask + PostureTask in three levels, solved in closed form."""
    robot.update(robot.q_standing, np.zeros(robot.nv))
    lc, rc = ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")
    com = CoMTask(robot)
    com.set_reference(robot.com + np.asarray(com_offset))
    post = PostureTask(robot)
    return wbc.Stack([[lc, rc], [com], [post]]), wbc.GaussSolver(), (lc, rc)


def rel(x, y) -> float:
    return float(np.linalg.norm(x - y) / max(np.linalg.norm(y), 1.0))


def feet_at_rest_velocity(robot, rng, scale=0.5):
    """A random velocity that leaves both soles at rest (null space of the contact Jacobian)."""
    robot.update(robot.q_standing, np.zeros(robot.nv))
    Jc = np.vstack([robot.frame_jacobian("l_sole"), robot.frame_jacobian("r_sole")])
    _, _, Vt = np.linalg.svd(Jc)
    N = Vt[Jc.shape[0] :].T
    return N @ rng.normal(0.0, scale, N.shape[1])


@pytest.mark.parametrize("moving", [False, True])
def test_rigid_qdd_matches_closed_form(robot, moving):
    """The rigid simulator's q̈ and contact forces under the closed form's τ are the closed
    form's, at rest and with joints moving (soles at rest: the drift terms agree too)."""
    v = feet_at_rest_velocity(robot, np.random.default_rng(3)) if moving else np.zeros(robot.nv)
    stack, solver, _ = controller(robot)
    robot.update(robot.q_standing, v)
    res = solver.solve(robot, stack)
    assert np.linalg.norm(res.qdd) > 0.1  # a real motion is asked for
    sim = RigidContactSimulator(robot, 1e-3, v=v)
    qdd, forces = sim.acceleration(res.tau)
    assert rel(qdd, res.qdd) < 1e-8
    f = np.concatenate([forces["l_sole"], forces["r_sole"]])
    np.testing.assert_allclose(f, res.f, rtol=0, atol=1e-8 * np.linalg.norm(res.f))


def test_rigid_dynamics_against_kkt(robot):
    """pin.constraintDynamics equals the KKT solve of pin.forwardDynamics with LWA Jacobians."""
    rng = np.random.default_rng(5)
    v = feet_at_rest_velocity(robot, rng)
    tau = rng.normal(0.0, 5.0, robot.na)
    sim = RigidContactSimulator(robot, 1e-3, v=v)
    qdd, forces = sim.acceleration(tau)
    model, data = robot.model, robot.model.createData()
    q = robot.q_standing
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, v, np.zeros(robot.nv))
    pin.updateFramePlacements(model, data)
    J, gamma = [], []
    for name in ("l_sole", "r_sole"):
        fid = model.getFrameId(name)
        J.append(pin.getFrameJacobian(model, data, fid, LWA))
        gamma.append(pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector)
    tau_full = np.concatenate([np.zeros(6), tau])
    # forwardDynamics solves M q̈ + h = τ + Jᵀλ with J q̈ = −γ, γ the drift J̇v.
    ref = pin.forwardDynamics(model, data, q, v, tau_full, np.vstack(J), np.concatenate(gamma))
    assert rel(qdd, ref) < 1e-9
    f = np.concatenate([forces["l_sole"], forces["r_sole"]])
    np.testing.assert_allclose(f, data.lambda_c, rtol=1e-9, atol=1e-9)


def run_loop(robot, kind, ticks=400, dt=1e-3, **options):
    """A fast CoM shift (min-jerk, 3.7 cm in 0.3 s) in closed loop.

    Returns:
        (simulator, worst per-tick q̈ difference, max foot drift (m), final CoM error (m)).
    """
    stack, solver, (lc, rc) = controller(robot, com_offset=(0.0, 0.0, 0.0))
    com = stack.task("com")
    traj = MinJerkPoint(robot.com, [0.01, 0.02, -0.03], duration=0.3)
    sim = make_simulator(kind, robot, dt=dt, **options)
    worst = drift = 0.0
    for k in range(ticks):
        robot.update(sim.q, sim.v)
        s = traj.sample(k * dt)
        com.set_reference(s.position, s.velocity, s.acceleration)
        drift = max(drift, *(float(np.linalg.norm(c.error()[:3])) for c in (lc, rc)))
        res = solver.solve(robot, stack)
        sim.step(res.tau, res.qdd)
        if kind == "rigid":
            worst = max(worst, sim.last.qdd_rel_diff)
            assert sim.last.min_normal_force > 0.0
    robot.update(sim.q, sim.v)
    com_error = float(np.linalg.norm(com.error()))
    robot.update(robot.q_standing, np.zeros(robot.nv))
    return sim, worst, drift, com_error


def test_closed_loop_rigid_follows_the_controller(robot):
    """The controller's τ reproduces its q̈ every tick; both sims end in the same state."""
    rigid, worst, drift_rigid, com_rigid = run_loop(robot, "rigid")
    kin, _, drift_kin, com_kin = run_loop(robot, "kinematic")
    assert worst < 1e-6, worst
    # Same integrator, same τ ↔ q̈: the two levels drift alike (measured 1.7e-5 m on Talos,
    # 4.2e-5 m on Hubo for this fast shift); the bound is 0.1 mm.
    assert drift_rigid < 1e-4 and drift_kin < 1e-4, (drift_rigid, drift_kin)
    assert abs(drift_rigid - drift_kin) < 1e-8
    assert com_rigid < 1e-4 and com_kin < 1e-4
    assert np.linalg.norm(pin.difference(robot.model, kin.q, rigid.q)) < 1e-6


def test_substeps_reduce_the_contact_drift(robot):
    _, worst1, drift1, _ = run_loop(robot, "rigid")
    _, worst5, drift5, _ = run_loop(robot, "rigid", substeps=5)
    assert drift5 < 0.4 * drift1, (drift1, drift5)
    assert worst5 < worst1


def test_simulator_keeps_its_own_state(robot):
    robot.update(robot.q_standing, np.zeros(robot.nv))
    q_robot = robot.q.copy()
    sim = RigidContactSimulator(robot, 1e-3)
    q, _ = sim.step(np.zeros(robot.na))
    assert sim.ticks == 1 and sim.t == pytest.approx(1e-3)
    np.testing.assert_array_equal(robot.q, q_robot)
    q[:] = 0.0  # the returned arrays are copies
    assert np.any(sim.q != 0.0)
    sim.reset()
    np.testing.assert_array_equal(sim.q, robot.q_standing)
    assert sim.ticks == 0 and sim.t == 0.0


def test_default_baumgarte_matches_contact_task_defaults(robot):
    task = ContactTask(robot, "l_sole")
    assert DEFAULT_BAUMGARTE[0] == pytest.approx(task.kp[0])
    assert DEFAULT_BAUMGARTE[1] == pytest.approx(task.kd[0])


def test_baumgarte_pulls_back_to_the_anchor(talos):
    sim = RigidContactSimulator(talos, 1e-3, baumgarte=(100.0, 0.0))
    anchors = sim.anchors()
    q = talos.q_standing.copy()
    q[0] += 1e-4  # base (and both feet) 0.1 mm forward of the anchors
    sim.reset(q)  # re-anchors at the new pose: no pull
    qdd, _ = sim.acceleration(np.zeros(talos.na))
    sim2 = RigidContactSimulator(talos, 1e-3, baumgarte=(100.0, 0.0), q=q)
    sim2.set_contacts(["l_sole", "r_sole"], anchors)  # hold the old anchors
    qdd2, _ = sim2.acceleration(np.zeros(talos.na))
    assert sim2.anchors()["l_sole"].isApprox(anchors["l_sole"])
    data = talos.model.createData()
    for acc, expected in ((qdd, 0.0), (qdd2, -100.0 * 1e-4)):
        pin.forwardKinematics(talos.model, data, q, np.zeros(talos.nv), acc)
        pin.updateFramePlacements(talos.model, data)
        a = pin.getFrameClassicalAcceleration(
            talos.model, data, talos.frame_id("l_sole"), LWA
        ).vector
        assert a[0] == pytest.approx(expected, abs=1e-9)


def test_free_fall_without_contacts(talos):
    sim = RigidContactSimulator(talos, 1e-3, contacts=[])
    qdd, forces = sim.acceleration(np.zeros(talos.na))
    assert forces == {}
    # Without torques or contacts, the base falls with g (no joint accelerations at rest).
    R = pin.Quaternion(talos.q_standing[3:7]).matrix()
    np.testing.assert_allclose(R @ qdd[:3], [0.0, 0.0, -9.81], atol=1e-9)
    np.testing.assert_allclose(qdd[3:], 0.0, atol=1e-9)


def test_kinematic_integration_on_the_manifold(talos):
    rng = np.random.default_rng(0)
    v0 = rng.normal(0.0, 0.5, talos.nv)
    a = rng.normal(0.0, 1.0, talos.nv)
    dt = 1e-3
    for integrator, step in (
        ("semi_implicit", (v0 + a * dt) * dt),
        ("trapezoid", v0 * dt + 0.5 * a * dt * dt),
    ):
        sim = KinematicSimulator(talos, dt, v=v0, integrator=integrator)
        q, v = sim.step(None, a)
        np.testing.assert_allclose(v, v0 + a * dt, rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            q, pin.integrate(talos.model, talos.q_standing, step), rtol=0, atol=1e-15
        )
    sim = KinematicSimulator(talos, 1e-2, v=v0)
    for _ in range(500):
        sim.step(np.zeros(talos.na), a)
    assert abs(np.linalg.norm(sim.q[3:7]) - 1.0) < 1e-12


def test_input_errors(talos):
    with pytest.raises(UnknownNameError, match="kinematic"):
        make_simulator("mujoco-ish", talos)
    with pytest.raises(InvalidParameterError, match=r"dt \(s\) must be finite and > 0, got 0.0"):
        make_simulator("kinematic", talos, dt=0.0)
    with pytest.raises(InvalidParameterError, match=r"dt \(s\) must be finite and > 0, got nan"):
        make_simulator("kinematic", talos, dt=float("nan"))
    with pytest.raises(InvalidParameterError, match="integrator"):
        make_simulator("rigid", talos, integrator="rk4")
    with pytest.raises(UnknownFrameError, match="unknown frame 'left_foot_of_nobody'"):
        make_simulator("rigid", talos, contacts=["left_foot_of_nobody"])
    with pytest.raises(InvalidParameterError, match=r"Baumgarte K_p must be finite and >= 0"):
        make_simulator("rigid", talos, baumgarte=(-1.0, 0.0))
    with pytest.raises(InvalidParameterError, match=r"baumgarte must be a pair \(K_p, K_d\)"):
        make_simulator("rigid", talos, baumgarte=30.0)
    with pytest.raises(InvalidParameterError, match="proximal accuracy must be finite and > 0"):
        make_simulator("rigid", talos, prox_accuracy=0.0)
    with pytest.raises(InvalidParameterError, match="substeps"):
        make_simulator("rigid", talos, substeps=0)
    with pytest.raises(InvalidParameterError, match="anchors"):
        rigid_sim = make_simulator("rigid", talos)
        rigid_sim.set_contacts(["l_sole"], {"r_sole": pin.SE3.Identity()})
    kin = make_simulator("kinematic", talos)
    with pytest.raises(InvalidParameterError, match="kinematic simulator needs the controller's q̈"):
        kin.step(np.zeros(talos.na))
    with pytest.raises(ShapeError, match=r"qdd has shape \(3,\)"):
        kin.step(None, np.zeros(3))
    rigid = make_simulator("rigid", talos)
    with pytest.raises(InvalidParameterError, match="rigid simulator needs the joint torques"):
        rigid.step()
    with pytest.raises(ShapeError, match=r"tau has shape \(33,\), expected \(32,\)"):
        rigid.step(np.zeros(talos.na + 1))
    with pytest.raises(ShapeError, match=r"q has shape \(3,\), expected \(39,\)"):
        make_simulator("rigid", talos, q=np.zeros(3))
