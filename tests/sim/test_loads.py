"""Held axis inertias: the rigid simulator's closed-chain dynamics, checked against pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from wbc.errors import InvalidParameterError, ShapeError
from wbc.sim.loads import AxisInertia
from wbc.sim.simulators import RigidContactSimulator

AXIS = np.array([-0.5, 0.0, np.sqrt(3.0) / 2.0])


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus", geometry=False)


def moving_state(robot, seed: int = 3):
    rng = np.random.default_rng(seed)
    q = robot.q_standing.copy()
    q[7:] += 0.05 * rng.standard_normal(robot.nv - 6)
    return q, 0.3 * rng.standard_normal(robot.nv)


def body(robot, inertia=0.06, damping=1.0):
    frames = (robot.frame_id("l_hand"), robot.frame_id("r_hand"))
    return AxisInertia(frames, AXIS, inertia, damping, held=True)


def test_terms_are_the_axis_rate_and_its_drift(hubo):
    """J_θ q̇ is the mean angular rate about the axis; η by finite differences along q̇."""
    wheel = body(hubo)
    q, v = moving_state(hubo)
    data = hubo.model.createData()
    t = wheel.terms_at(hubo.model, data, q, v)
    assert t.rate == pytest.approx(float(t.jacobian @ v), rel=1e-12)
    eps = 1e-6
    q2 = pin.integrate(hubo.model, q, v * eps)
    t2 = wheel.terms_at(hubo.model, hubo.model.createData(), q2, v)
    # d/dt (J_θ q̇) at q̈ = 0 is η; the change of J_θ along q̇ gives it to O(eps)
    fd = float((t2.jacobian - t.jacobian) @ v) / eps
    assert fd == pytest.approx(t.drift, rel=1e-4, abs=1e-6)


def test_rigid_dynamics_with_a_held_body_close_the_wheel_equation(hubo):
    """M q̈ + h = Sᵀτ + J_cᵀ λ − J_θᵀ τ_w and τ_w = I (J_θ q̈ + η) + d θ̇, independently."""
    wheel = body(hubo)
    q, v = moving_state(hubo)
    sim = RigidContactSimulator(hubo, 1e-3, ["l_sole", "r_sole"], q=q, v=v, loads=[wheel])
    tau = np.random.default_rng(1).standard_normal(hubo.na) * 5.0
    qdd, forces = sim.acceleration(tau)
    tau_w = sim.load_torques[0]
    model, data = hubo.model, hubo.model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, v)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    Jc = [pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)
          for f in ("l_sole", "r_sole")]  # fmt: skip
    t = wheel.terms_at(model, model.createData(), q, v)
    gen = np.concatenate([np.zeros(6), tau]) + sum(
        J.T @ forces[f] for J, f in zip(Jc, ("l_sole", "r_sole"), strict=True)
    )
    residual = M @ qdd + h - gen + t.jacobian * tau_w
    assert np.abs(residual).max() <= 1e-8 * max(1.0, float(np.abs(h).max()))
    expected = 0.06 * (float(t.jacobian @ qdd) + t.drift) + 1.0 * t.rate
    assert tau_w == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert abs(tau_w) > 1e-3  # the body does load the robot in this state


def test_an_unheld_body_does_not_load_the_robot(hubo):
    q, v = moving_state(hubo)
    wheel = body(hubo)
    wheel.held = False
    tau = np.zeros(hubo.na)
    loaded = RigidContactSimulator(hubo, 1e-3, q=q, v=v, loads=[wheel]).acceleration(tau)[0]
    free = RigidContactSimulator(hubo, 1e-3, q=q, v=v).acceleration(tau)[0]
    np.testing.assert_array_equal(loaded, free)


def test_bad_bodies_are_refused(hubo):
    fid = hubo.frame_id("l_hand")
    with pytest.raises(InvalidParameterError, match="axis"):
        AxisInertia((fid,), np.zeros(3), 0.1)
    with pytest.raises(InvalidParameterError, match="inertia"):
        AxisInertia((fid,), AXIS, -1.0)
    with pytest.raises(InvalidParameterError, match="holding frame"):
        AxisInertia((), AXIS, 0.1)
    with pytest.raises(ShapeError):
        AxisInertia((fid,), np.ones(2), 0.1)


def test_a_generalized_force_enters_the_nonlinear_effects(hubo):
    q, v = moving_state(hubo)
    hubo.update(q, v)
    h, a = hubo.h.copy(), hubo.a_free.copy()
    F = np.linspace(-1.0, 1.0, hubo.nv)
    hubo.add_generalized_force(F)
    np.testing.assert_allclose(hubo.h, h - F)
    np.testing.assert_allclose(hubo.M @ (hubo.a_free - a), F, atol=1e-9)
    with pytest.raises(ShapeError):
        hubo.add_generalized_force(np.ones(3))
    hubo.update(q, v)
    np.testing.assert_array_equal(hubo.h, h)  # until the next update only


def test_a_named_load_is_replaced_not_added_twice(hubo):
    q, v = moving_state(hubo)
    hubo.update(q, v)
    h, a = hubo.h.copy(), hubo.a_free.copy()
    F = np.linspace(-1.0, 1.0, hubo.nv)
    G = np.linspace(2.0, -0.5, hubo.nv)
    hubo.add_generalized_force(F, name="wheel")
    hubo.add_generalized_force(F, name="wheel")  # a hook run twice: still one load
    np.testing.assert_allclose(hubo.h, h - F, atol=1e-12)
    hubo.add_generalized_force(G, name="wheel")  # a new value replaces it
    hubo.add_generalized_force(F)  # unnamed forces add up
    hubo.add_generalized_force(F)
    np.testing.assert_allclose(hubo.h, h - G - 2 * F, atol=1e-12)
    np.testing.assert_allclose(hubo.M @ (hubo.a_free - a), G + 2 * F, atol=1e-9)
    assert set(hubo.loads) == {"wheel"}
    np.testing.assert_array_equal(hubo.loads["wheel"], G)
    hubo.update(q, v)
    assert hubo.loads == {}
    np.testing.assert_array_equal(hubo.h, h)


def test_the_wheel_load_counts_once_when_its_hook_runs_twice():
    """The wheel scene's load hook run twice in one tick leaves h as after one run."""
    from scenarios.wheel import APPROACH_DURATION, build_with_timeline

    setup, timeline = build_with_timeline("hubo2plus")
    robot = setup.robot
    robot.update(setup.q0, np.zeros(robot.nv))
    h0 = robot.h.copy()
    t = APPROACH_DURATION
    timeline.turn_enter(t)
    timeline.turn_update(t + 0.3)  # mid-turn: the commanded wheel acceleration is not zero
    once = robot.h.copy()
    timeline.add_load()
    np.testing.assert_array_equal(robot.h, once)
    assert set(robot.loads) == {"wheel"}
    # the wheel's inertia and damping act: the load is not zero
    assert np.linalg.norm(once - h0) > 0.0
