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


def _slip_run(robot, correction: float, ticks: int = 300, h: float = 1e-3) -> float:
    """Hold a hand's side slip with the task's rows (q̈ the rows' least-norm correction of a
    fixed free motion), integrating semi-implicitly on the manifold; the worst |c| (m/s) after
    the first 10 ticks (the correction needs one tick to measure)."""
    rng = np.random.default_rng(5)
    q, v, free = random_state(robot, rng, spread=0.2)
    free *= 0.5
    task = VelocityConstraintTask(
        robot, PlanarSideSlip(robot, "r_hand"), gain=800.0, sampled_correction=correction
    )
    robot.update(q, v)
    A = task.jacobian()
    v = v - np.linalg.pinv(A) @ (A @ v)  # start without slip
    worst = 0.0
    for n in range(ticks):
        robot.update(q, v)
        task.advance(n * h)
        rows = task.rows()
        if n >= 10:
            worst = max(worst, abs(float(task.velocity()[0])))
        qdd = free + np.linalg.pinv(rows.A) @ (rows.b - rows.A @ free)
        v = v + h * qdd
        q = pin.integrate(robot.model, q, h * v)
    return worst


def test_sampled_correction_removes_the_residual_of_the_held_acceleration(talos):
    """Without the correction a tick leaves an O(h²) side-slip residual; measuring it at the
    next tick and subtracting it leaves at most a hundredth of it."""
    plain = _slip_run(talos, 0.0)
    corrected = _slip_run(talos, 10.0)
    assert plain >= 1e-6  # the residual the correction is for is there
    assert corrected <= 1e-2 * plain, (plain, corrected)


def test_sampled_correction_bookkeeping(talos):
    rng = np.random.default_rng(3)
    q, v, _ = random_state(talos, rng)
    constraint = FrameAxisVelocity(talos, "r_hand", linear_axes=[[0.0, 1.0, 0.0]])
    task = VelocityConstraintTask(talos, constraint, gain=50.0, sampled_correction=0.5)
    talos.update(q, v)
    task.advance(0.0)
    c0 = constraint.value(talos)
    np.testing.assert_array_equal(task.rate_correction, 0.0)  # no last tick yet
    talos.update(q, 1.0001 * v)
    task.advance(0.001)
    c1 = constraint.value(talos)
    expected = np.clip((c1 - c0) / 0.001 + 50.0 * c0, -0.5, 0.5)
    np.testing.assert_allclose(task.rate_correction, expected, rtol=1e-12)
    assert abs(expected[0]) < 0.5 or abs(task.rate_correction[0]) == 0.5
    rows = task.rows()
    np.testing.assert_allclose(rows.b, -task.drift() - 50.0 * c1 - expected, atol=1e-12)
    task.advance(0.001)  # the same tick again (a second solver): kept
    np.testing.assert_allclose(task.rate_correction, expected, rtol=1e-12)
    task.advance(0.0)  # a restart: cleared
    np.testing.assert_array_equal(task.rate_correction, 0.0)
    with pytest.raises(InvalidParameterError, match="sampled correction"):
        VelocityConstraintTask(talos, constraint, sampled_correction=-1.0)


def test_without_a_bound_advance_changes_nothing(talos):
    constraint = FrameAxisVelocity(talos, "r_hand", linear_axes=[[0.0, 1.0, 0.0]])
    task = VelocityConstraintTask(talos, constraint, gain=50.0)
    rng = np.random.default_rng(4)
    for t in (0.0, 0.001):
        q, v, _ = random_state(talos, rng)
        talos.update(q, v)
        task.advance(t)
    np.testing.assert_array_equal(task.rate_correction, 0.0)
