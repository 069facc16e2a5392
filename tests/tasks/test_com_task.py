"""CoMTask: FD checks of Jacobian and drift, xy mask, attractor."""

from __future__ import annotations

import numpy as np
import pytest
from fdcheck import check_task_derivatives

from tasks import CoMTask
from wbc.errors import InvalidParameterError


def test_jacobian_and_drift_match_finite_differences(any_robot):
    task = CoMTask(any_robot)
    check_task_derivatives(task, np.random.default_rng(2), lambda r: r.com.copy())


def test_xy_mask_and_attractor(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    task = CoMTask(talos, kp=50.0, mask="xy")
    task.set_reference(talos.com + [0.01, -0.02, 0.5])
    rows = task.rows()
    assert rows.dim == 2
    np.testing.assert_allclose(
        rows.b, 50.0 * np.array([0.01, -0.02]) - talos.com_drift[:2], atol=1e-12
    )


def test_bad_gain(talos):
    with pytest.raises(InvalidParameterError, match=r"task 'com' kd must be finite and >= 0"):
        CoMTask(talos, kd=[1.0, np.inf, 1.0])
