"""VelocityConstraintTask: FD checks of its rows against a velocity computed independently."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import fd_acceleration, random_state, rel_err

from tasks import FrameAxisVelocity, PlanarSideSlip, VelocityConstraintTask
from wbc.errors import InvalidParameterError, ShapeError, UnknownFrameError

LOCAL = pin.ReferenceFrame.LOCAL


def local_velocity(robot, fid: int, linear: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """The constrained components straight from pinocchio's body-frame twist (not the task's)."""
    pin.forwardKinematics(robot.model, robot.data, robot.q, robot.v)
    twist = pin.getFrameVelocity(robot.model, robot.data, fid, LOCAL)
    return np.concatenate([linear @ twist.linear, angular @ twist.angular])


AXES = {
    "lateral": (np.array([[0.0, 1.0, 0.0]]), np.zeros((0, 3))),
    "mixed": (
        np.array([[0.0, 1.0, 0.0], [0.6, 0.0, 0.8]]),
        np.array([[0.0, 0.0, 1.0]]),
    ),
}


@pytest.mark.parametrize("axes", list(AXES))
@pytest.mark.parametrize("frame", ["r_hand", "l_sole"])
def test_rows_match_finite_differences(any_robot, frame, axes):
    robot = any_robot
    lin, ang = AXES[axes]
    task = VelocityConstraintTask(
        robot, FrameAxisVelocity(robot, frame, linear_axes=lin, angular_axes=ang), gain=0.0
    )
    fid = robot.frame_id(frame)
    rng = np.random.default_rng(7)
    worst_c = worst_d = 0.0
    for _ in range(3):
        q, v, a = random_state(robot, rng)
        robot.update(q, v)
        c = local_velocity(robot, fid, lin, ang)
        worst_c = max(worst_c, rel_err(task.velocity(), c))
        np.testing.assert_allclose(task.jacobian() @ v, task.velocity(), atol=1e-12)
        fd = fd_acceleration(robot, q, v, a, lambda r: local_velocity(r, fid, lin, ang))
        robot.update(q, v)
        worst_d = max(worst_d, rel_err(task.jacobian() @ a + task.drift(), fd))
    assert worst_c <= 1e-12
    assert worst_d <= 1e-6, f"drift FD relative error {worst_d:.2e}"


def test_rows_pull_a_violation_back(talos):
    rng = np.random.default_rng(2)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    constraint = FrameAxisVelocity(talos, "r_hand", linear_axes=[[0.0, 1.0, 0.0]])
    task = VelocityConstraintTask(talos, constraint, gain=50.0, weight=3.0, name="no_slip")
    rows = task.rows()
    c = constraint.value(talos)
    assert rows.dim == 1 and rows.weight == 3.0 and not rows.is_contact
    np.testing.assert_allclose(rows.b, -task.drift() - 50.0 * c, atol=1e-12)
    np.testing.assert_allclose(task.error(), -c)
    assert abs(c[0]) > 1e-3  # a random state violates it: the correction term is exercised


def test_bad_constraints_are_rejected(talos):
    with pytest.raises(InvalidParameterError, match="no axis"):
        FrameAxisVelocity(talos, "r_hand")
    with pytest.raises(InvalidParameterError, match="unit vectors"):
        FrameAxisVelocity(talos, "r_hand", linear_axes=[[0.0, 2.0, 0.0]])
    with pytest.raises(ShapeError, match="linear axes"):
        FrameAxisVelocity(talos, "r_hand", linear_axes=[[0.0, 1.0]])
    with pytest.raises(UnknownFrameError, match="no_such_frame"):
        FrameAxisVelocity(talos, "no_such_frame", linear_axes=[[0.0, 1.0, 0.0]])
    with pytest.raises(InvalidParameterError, match="VelocityConstraint"):
        VelocityConstraintTask(talos, "r_hand")  # type: ignore[arg-type]
    ok = FrameAxisVelocity(talos, "r_hand", linear_axes=[0.0, 0.0, 1.0])
    with pytest.raises(InvalidParameterError, match="gain"):
        VelocityConstraintTask(talos, ok, gain=-1.0)


def planar_slip(robot, fid: int) -> np.ndarray:
    """Sideways velocity of a blade along the frame's x on the floor plane, from the body twist."""
    pin.forwardKinematics(robot.model, robot.data, robot.q, robot.v)
    pin.updateFramePlacements(robot.model, robot.data)
    twist = pin.getFrameVelocity(robot.model, robot.data, fid, LOCAL)
    R = robot.data.oMf[fid].rotation
    d = R[:, 0]
    across = np.array([-d[1], d[0], 0.0]) / np.hypot(d[0], d[1])  # z × d, normalized
    return np.array([across @ (R @ twist.linear)])


@pytest.mark.parametrize("frame", ["r_hand", "l_sole"])
def test_planar_side_slip_rows_match_finite_differences(any_robot, frame):
    robot = any_robot
    task = VelocityConstraintTask(robot, PlanarSideSlip(robot, frame), gain=0.0)
    fid = robot.frame_id(frame)
    rng = np.random.default_rng(11)
    for _ in range(3):
        q, v, a = random_state(robot, rng)
        robot.update(q, v)
        assert rel_err(task.velocity(), planar_slip(robot, fid)) <= 1e-12
        np.testing.assert_allclose(task.jacobian() @ v, task.velocity(), atol=1e-12)
        fd = fd_acceleration(robot, q, v, a, lambda r: planar_slip(r, fid))
        robot.update(q, v)
        assert rel_err(task.jacobian() @ a + task.drift(), fd) <= 1e-6


def test_planar_side_slip_undefined_when_rolling_along_the_normal(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    R = talos.frame_placement("l_sole").rotation
    slip = PlanarSideSlip(talos, "l_sole", rolling_axis=R.T @ np.array([0.0, 0.0, 1.0]))
    with pytest.raises(FloatingPointError, match="sideways is undefined"):
        slip.terms(talos)
