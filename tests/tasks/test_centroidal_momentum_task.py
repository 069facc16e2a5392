"""CentroidalMomentumTask: map, drift and rows against pinocchio's centroidal momentum."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state, rel_err

import robots
from tasks import CentroidalMomentumTask
from wbc.errors import InvalidParameterError


@pytest.fixture(scope="module", params=["talos", "hubo2plus"])
def robot(request):
    return robots.load(request.param, geometry=False)


def _momentum(robot, q, v) -> np.ndarray:
    data = robot.model.createData()
    return pin.computeCentroidalMomentum(robot.model, data, q, v).vector.copy()


def test_map_times_velocity_is_pinocchio_momentum(robot):
    rng = np.random.default_rng(3)
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    task = CentroidalMomentumTask(robot, mask="all")
    h_ref = _momentum(robot, q, v)
    np.testing.assert_allclose(task.jacobian() @ v, h_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(task.momentum(), h_ref, rtol=1e-10, atol=1e-10)
    # the map is ∂h/∂q̇: central differences in the velocity
    eps = 1e-6
    cols = [
        (_momentum(robot, q, v + eps * e) - _momentum(robot, q, v - eps * e)) / (2 * eps)
        for e in np.eye(robot.nv)
    ]
    assert rel_err(task.jacobian(), np.column_stack(cols)) < 1e-7


def test_drift_matches_time_variation_and_finite_differences(robot):
    rng = np.random.default_rng(4)
    q, v, a = random_state(robot, rng)
    robot.update(q, v)
    task = CentroidalMomentumTask(robot, mask="all")
    rate = task.jacobian() @ a + task.drift()
    data = robot.model.createData()
    dh = pin.computeCentroidalMomentumTimeVariation(robot.model, data, q, v, a)
    np.testing.assert_allclose(rate, dh.vector, rtol=1e-9, atol=1e-9)
    # along q(t) = q ⊕ v t, q̇(t) = v + a t
    eps = 1e-6
    hp = _momentum(robot, pin.integrate(robot.model, q, v * eps), v + a * eps)
    hm = _momentum(robot, pin.integrate(robot.model, q, -v * eps), v - a * eps)
    assert rel_err(rate, (hp - hm) / (2 * eps)) < 1e-6


def test_rows_follow_mask_and_reference(robot):
    rng = np.random.default_rng(5)
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    h_ref = np.arange(6.0)
    dh_ref = -np.arange(6.0)
    task = CentroidalMomentumTask(robot, gain=4.0, reference=h_ref, rate=dh_ref)
    assert task.dim == 3
    rows = task.rows()
    full = CentroidalMomentumTask(robot, mask="all", gain=4.0, reference=h_ref, rate=dh_ref)
    h = _momentum(robot, q, v)
    expected = dh_ref + 4.0 * (h_ref - h) - full.drift()
    np.testing.assert_allclose(rows.A, full.jacobian()[3:], atol=1e-12)
    np.testing.assert_allclose(rows.b, expected[3:], rtol=1e-9, atol=1e-9)
    lin = CentroidalMomentumTask(robot, mask="linear").rows()
    # the linear momentum is m ċ: its map is m J_com
    mass = pin.computeTotalMass(robot.model)
    np.testing.assert_allclose(lin.A, mass * robot.Jcom, rtol=1e-9, atol=1e-9)


def test_bad_mask_and_gain_are_named(robot):
    with pytest.raises(InvalidParameterError, match="unknown mask 'spin'"):
        CentroidalMomentumTask(robot, mask="spin")
    with pytest.raises(InvalidParameterError, match="gain"):
        CentroidalMomentumTask(robot, gain=-1.0)
