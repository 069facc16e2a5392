"""ContactTask: FD checks, drift correction, point contacts, unknown contacts."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import check_task_derivatives

from tasks import ContactTask
from wbc.errors import InvalidParameterError, UnknownFrameError


@pytest.mark.parametrize("kind", ["6d", "point"])
def test_jacobian_and_drift_match_finite_differences(any_robot, kind):
    task = ContactTask(any_robot, "l_sole", kind=kind)
    fid = task.frame_index

    def pose(robot):
        M = robot.frame_placement(fid)
        return (M.translation.copy(), M.rotation.copy()) if kind == "6d" else M.translation.copy()

    check_task_derivatives(task, np.random.default_rng(6), pose)


def test_rows_hold_the_frame_and_correct_drift(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    task = ContactTask(talos, "r_sole", kp=30.0, kd=10.0)
    assert task.is_contact and task.rows().is_contact
    np.testing.assert_allclose(task.rows().b, -talos.frame_drift("r_sole"), atol=1e-12)
    moved = talos.frame_placement("r_sole").copy()
    moved.translation += [0.0, 0.0, 1e-3]
    task.reset_reference(moved)
    b = task.rows().b
    np.testing.assert_allclose(b[:3], [0.0, 0.0, 30.0 * 1e-3], atol=1e-12)


def test_contact_on_any_frame_and_bad_input(talos):
    task = ContactTask(talos, "l_hand", kind="point", mu=0.4)
    assert task.dim == 3 and task.mu == 0.4
    with pytest.raises(UnknownFrameError, match="l_sole"):
        ContactTask(talos, "no_such_foot")
    with pytest.raises(InvalidParameterError, match="friction"):
        ContactTask(talos, "l_sole", mu=0.0)
    assert isinstance(task.reference_pose, pin.SE3)
