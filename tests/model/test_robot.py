"""Robot: the per-tick state against pinocchio's own algorithms, caching, validation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import fd_acceleration, random_state, rel_err

import wbc
from wbc.errors import InputError, InvalidParameterError, ModelError, NonFiniteError, ShapeError


def test_update_matches_pinocchio(any_robot):
    robot = any_robot
    rng = np.random.default_rng(0)
    q, v, a = random_state(robot, rng)
    robot.update(q, v)
    data = robot.model.createData()
    np.testing.assert_allclose(robot.M, robot.M.T)
    M = pin.crba(robot.model, data, q)
    np.testing.assert_allclose(robot.M, np.triu(M) + np.triu(M, 1).T, atol=1e-12)
    np.testing.assert_allclose(robot.h, pin.nonLinearEffects(robot.model, data, q, v), atol=1e-9)
    np.testing.assert_allclose(robot.L @ robot.L.T, robot.M, atol=1e-10)
    np.testing.assert_allclose(robot.M @ robot.a_free, -robot.h, atol=1e-8)
    np.testing.assert_allclose(robot.com, pin.centerOfMass(robot.model, data, q), atol=1e-12)
    np.testing.assert_allclose(
        robot.Jcom, pin.jacobianCenterOfMass(robot.model, data, q), atol=1e-12
    )
    fd = fd_acceleration(robot, q, v, a, lambda r: r.com_velocity)
    assert rel_err(robot.Jcom @ a + robot.com_drift, fd) <= 1e-6


def test_frame_terms_are_cached_per_tick(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    J1 = talos.frame_jacobian("l_hand")
    assert talos.frame_jacobian("l_hand") is J1
    talos.update(talos.q_standing, np.ones(talos.nv) * 0.1)
    assert talos.frame_jacobian("l_hand") is not J1


def test_quaternion_is_normalized_within_tolerance(talos):
    q = talos.q_standing.copy()
    q[3:7] *= 1.0 + 5e-4
    talos.update(q, np.zeros(talos.nv))
    assert abs(np.linalg.norm(talos.q[3:7]) - 1.0) < 1e-15
    q[3:7] *= 1.1
    with pytest.raises(InputError, match="norm"):
        talos.update(q, np.zeros(talos.nv))


def test_bad_states(talos):
    with pytest.raises(ShapeError, match=r"expected \(39,\)"):
        talos.update(np.zeros(38), np.zeros(talos.nv))
    with pytest.raises(ShapeError, match="v has shape"):
        talos.update(talos.q_standing, np.zeros(39))
    v = np.zeros(talos.nv)
    v[4] = np.nan
    with pytest.raises(NonFiniteError, match=r"indices \[4\]"):
        talos.update(talos.q_standing, v)


def test_torque_limits(talos):
    assert talos.tau_max.shape == (talos.na,)
    with pytest.raises(InvalidParameterError, match="leg_left_1_joint"):
        talos.set_torque_limits(np.ones(talos.na), np.zeros(talos.na))
    talos.set_joint_torque_limit("leg_left_4_joint", -10.0, 20.0)
    i = talos.joint_names.index("leg_left_4_joint")
    assert (talos.tau_min[i], talos.tau_max[i]) == (-10.0, 20.0)


def test_add_frame_is_a_rigid_tool_point(talos):
    offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.1]))
    talos.add_frame("l_tool", "l_hand", offset)
    talos.update(talos.q_standing, np.zeros(talos.nv))
    expected = talos.frame_placement("l_hand") * offset
    np.testing.assert_allclose(
        talos.frame_placement("l_tool").homogeneous, expected.homogeneous, atol=1e-12
    )
    with pytest.raises(InputError, match="already exists"):
        talos.add_frame("l_tool", "l_hand")


def test_model_without_free_flyer_is_rejected():
    model = pin.buildSampleModelManipulator()
    with pytest.raises(ModelError, match="free-flyer"):
        wbc.Robot(model, name="arm")


def test_urdf_errors(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        wbc.Robot.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='missing'/></joint></robot>"
    )
    with pytest.raises(ModelError, match="does not parse"):
        wbc.Robot.from_urdf(bad)


def test_state_bounds_are_refused_naming_the_entry(talos):
    from wbc.errors import StateBoundError
    from wbc.robot import MAX_COORDINATE, MAX_SPEED

    q, v = talos.q_standing.copy(), np.zeros(talos.nv)
    fast = v.copy()
    fast[9] = -1.5 * MAX_SPEED
    with pytest.raises(StateBoundError, match=r"v\[9\] = -1500 .*\|v_i\| <= 1000"):
        talos.check_state(q, fast)
    far = q.copy()
    far[0] = 2 * MAX_COORDINATE
    with pytest.raises(StateBoundError, match=r"q\[0\] = 20000"):
        talos.update(far, v)
    edge = v.copy()
    edge[:] = MAX_SPEED  # the bound itself is a valid state
    talos.update(q, edge)
    assert np.all(np.isfinite(talos.h))
    talos.update(q, v)


def test_frame_twist_and_drift_equal_pinocchio(any_robot):
    robot = any_robot
    q, v, _ = random_state(robot, np.random.default_rng(3))
    robot.update(q, v)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, v, np.zeros(robot.nv))
    pin.updateFramePlacements(robot.model, data)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for frame in list(robot.contacts)[:2]:
        fid = robot.frame_id(frame)
        _, twist, drift = robot.frame_terms(fid)
        ref_twist = pin.getFrameVelocity(robot.model, data, fid, lwa).vector
        ref_drift = pin.getFrameClassicalAcceleration(robot.model, data, fid, lwa).vector
        # the tick's cached terms against a separate forward pass (round-off margins)
        np.testing.assert_allclose(twist, ref_twist, rtol=0, atol=1e-12 * max(1.0, abs(v).max()))
        np.testing.assert_allclose(drift, ref_drift, rtol=0, atol=1e-10)
