"""FrameTask: FD checks of Jacobian and drift, masks, attractor, reference validation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import check_task_derivatives, random_state

from tasks import FrameTask
from wbc.errors import InputError, InvalidParameterError, UnknownFrameError


@pytest.mark.parametrize("frame", ["l_hand", "r_sole", "torso"])
def test_jacobian_and_drift_match_finite_differences(any_robot, frame):
    task = FrameTask(any_robot, frame)
    fid = task.frame_index

    def pose(robot):
        M = robot.frame_placement(fid)
        return M.translation.copy(), M.rotation.copy()

    check_task_derivatives(task, np.random.default_rng(1), pose)


def test_masks_select_rows(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    full = FrameTask(talos, "l_hand").rows()
    pos = FrameTask(talos, "l_hand", mask="position", name="p").rows()
    ori = FrameTask(talos, "l_hand", mask="orientation", name="o").rows()
    axes = FrameTask(talos, "l_hand", mask=[1, 0, 1, 0, 0, 1], name="a").rows()
    assert (full.dim, pos.dim, ori.dim, axes.dim) == (6, 3, 3, 3)
    np.testing.assert_array_equal(pos.A, full.A[:3])
    np.testing.assert_array_equal(ori.A, full.A[3:])
    np.testing.assert_array_equal(axes.A, full.A[[0, 2, 5]])


def test_attractor_matches_the_pd_formula(talos):
    rng = np.random.default_rng(3)
    q, v, _ = random_state(talos, rng, spread=0.1)
    talos.update(q, v)
    task = FrameTask(talos, "r_hand", kp=[10, 20, 30, 40, 50, 60], kd=3.0)
    M = talos.frame_placement("r_hand")
    target = pin.SE3(
        pin.exp3(np.array([0.1, -0.2, 0.3])) @ M.rotation, M.translation + [0.05, -0.02, 0.01]
    )
    vd, ad = rng.normal(size=6), rng.normal(size=6)
    task.set_reference(target, vd, ad)
    e = np.concatenate(
        [target.translation - M.translation, pin.log3(target.rotation @ M.rotation.T)]
    )
    expected = (
        ad + 3.0 * (vd - talos.frame_velocity("r_hand")) + np.array([10, 20, 30, 40, 50, 60]) * e
    )
    np.testing.assert_allclose(task.desired_acceleration(), expected, rtol=1e-12, atol=1e-12)
    rows = task.rows()
    np.testing.assert_allclose(rows.b, expected - talos.frame_drift("r_hand"), atol=1e-12)


def test_separate_orientation_gains(talos):
    task = FrameTask(talos, "l_hand", kp=100.0, kp_orientation=25.0)
    np.testing.assert_array_equal(task.kp, [100, 100, 100, 25, 25, 25])
    np.testing.assert_allclose(task.kd, [20, 20, 20, 10, 10, 10])


def test_bad_input_raises_clear_errors(talos):
    with pytest.raises(UnknownFrameError, match="l_sole"):
        FrameTask(talos, "left_hand_typo")
    with pytest.raises(InvalidParameterError, match="kp"):
        FrameTask(talos, "l_hand", kp=-1.0)
    with pytest.raises(InvalidParameterError, match="valid masks"):
        FrameTask(talos, "l_hand", mask="positions")
    task = FrameTask(talos, "l_hand")
    bad = np.eye(4)
    bad[:3, :3] *= 1.1
    with pytest.raises(InputError, match="SE\\(3\\)"):
        task.set_reference(bad)
    with pytest.raises(InputError, match="twist"):
        task.set_reference(pin.SE3.Identity(), twist=[np.nan] * 6)
