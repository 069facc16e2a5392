"""PostureTask: rows select the actuated joints, error uses the configuration difference."""

from __future__ import annotations

import numpy as np
from fdcheck import check_task_derivatives, random_state

from tasks import PostureTask


def test_jacobian_and_drift_match_finite_differences(any_robot):
    task = PostureTask(any_robot)
    check_task_derivatives(task, np.random.default_rng(4), lambda r: r.q[7:].copy())


def test_attractor(talos):
    q, v, _ = random_state(talos, np.random.default_rng(5), spread=0.1)
    talos.update(q, v)
    task = PostureTask(talos, kp=4.0, kd=1.0)
    rows = task.rows()
    expected = 4.0 * (talos.q_standing[7:] - q[7:]) - v[6:]
    np.testing.assert_allclose(rows.b, expected, atol=1e-12)
    np.testing.assert_array_equal(rows.A[:, :6], 0.0)
    np.testing.assert_array_equal(rows.A[:, 6:], np.eye(talos.na))
