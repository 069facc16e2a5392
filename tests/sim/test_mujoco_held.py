"""A held free body in MuJoCo: its state against pinocchio's, its welds and their wrenches."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from scenarios.box_carry import BOX_MASS, box_body
from wbc.errors import InvalidParameterError
from wbc.free_body import body_configuration, with_free_body
from wbc.sim.factory import make_simulator

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def held():
    robot = with_free_body(robots.load("hubo2plus", geometry=False), box_body())
    centre = robot.frame_placement("torso").translation + np.array([0.35, 0.0, 0.0])
    q0 = body_configuration(robot, robot.q_standing, pin.SE3(np.eye(3), centre))
    robot.update(q0, np.zeros(robot.nv))
    return robot, q0


def _random_state(robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.q_standing, 0.3 * rng.standard_normal(robot.nv))
    return q, rng.standard_normal(robot.nv)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_box_state_round_trips_and_matches_pinocchio(held, seed):
    robot, _ = held
    q, v = _random_state(robot, seed)
    sim = make_simulator("mujoco", robot, q=q, v=v)
    q_back, v_back = sim.map.q(sim.mj_data.qpos), sim.map.v(sim.mj_data.qpos, sim.mj_data.qvel)
    np.testing.assert_allclose(pin.difference(robot.model, q, q_back), 0.0, atol=1e-12)
    np.testing.assert_allclose(v_back, v, atol=1e-12)
    # independent reference: pinocchio's kinematics of the box against MuJoCo's body state
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, v)
    pin.updateFramePlacements(robot.model, data)
    fid = robot.frame_id("box")
    bid = mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_BODY, "box")
    np.testing.assert_allclose(sim.mj_data.xpos[bid], data.oMf[fid].translation, atol=1e-12)
    R_mj = np.asarray(sim.mj_data.xmat[bid]).reshape(3, 3)
    np.testing.assert_allclose(R_mj, data.oMf[fid].rotation, atol=1e-12)
    twist = pin.getFrameVelocity(robot.model, data, fid, pin.LOCAL)
    res = np.zeros(6)  # MuJoCo: [angular; linear] in the body frame, at the body origin
    mujoco.mj_objectVelocity(sim.mj_model, sim.mj_data, mujoco.mjtObj.mjOBJ_XBODY, bid, res, 1)
    np.testing.assert_allclose(res[3:], twist.linear, atol=1e-10)
    np.testing.assert_allclose(res[:3], twist.angular, atol=1e-10)


def test_a_world_hold_carries_the_box_weight(held):
    robot, q0 = held
    sim = make_simulator("mujoco", robot, contacts=["l_sole", "r_sole", "box_bottom"], q=q0)
    assert list(sim.anchors()) == ["box_bottom"]
    start = sim.anchors()["box_bottom"].translation.copy()
    for _ in range(50):
        sim.step(np.zeros(robot.na))
    wrench = sim.last.forces["box_bottom"]
    # the weld alone holds the 2 kg box: its force on the box balances the weight (1 % margin
    # for the soft weld's residual motion), and the box stays where it was welded (0.1 mm)
    np.testing.assert_allclose(wrench[:3], [0.0, 0.0, BOX_MASS * 9.81], atol=0.01 * BOX_MASS * 9.81)
    pin.framesForwardKinematics(robot.model, sim.data, sim.q)
    moved = sim.data.oMf[robot.frame_id("box_bottom")].translation - start
    assert np.linalg.norm(moved) <= 1e-4
    assert sim.last.min_normal_force is not None  # the soles', the weld is not a sole


def test_without_its_hold_the_box_falls(held):
    robot, q0 = held
    sim = make_simulator("mujoco", robot, q=q0)
    z0 = sim.mj_data.xpos[mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_BODY, "box")][2]
    for _ in range(100):  # 0.1 s of free fall: 4.9 cm
        sim.step(np.zeros(robot.na))
    z = sim.mj_data.xpos[mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_BODY, "box")][2]
    assert z0 - z == pytest.approx(0.5 * 9.81 * 0.1**2, rel=0.02)
    assert "box_bottom" not in sim.last.forces


def test_an_undeclared_weld_is_refused(held):
    robot, q0 = held
    sim = make_simulator("mujoco", robot, q=q0)
    with pytest.raises(InvalidParameterError, match="not declared"):
        sim.set_contacts(["l_sole", "r_sole"], grasps={"grasp": ("l_hand", "box_left")})


def test_grasps_need_a_held_body():
    robot = robots.load("hubo2plus", geometry=False)
    with pytest.raises(InvalidParameterError, match="free body"):
        make_simulator("mujoco", robot, grasps={"grasp": ("l_hand", "r_hand")})
