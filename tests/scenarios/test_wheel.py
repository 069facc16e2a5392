"""The wheel-turn scene: the tilted wheel turns 45° with the hands, its inertia loads them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from checks import check_scene, phase_mask, worst_errors

import robots
from scenarios.lower_body import standing
from scenarios.wheel import (
    DAMPING,
    DIAMETER,
    INERTIA,
    TILT,
    TURN_ANGLE,
    WheelGeometry,
    build,
    build_with_timeline,
)
from wbc.app.runner import run_setup
from wbc.errors import InvalidModeError

ANGLE = "wheel angle and reference (rad)"
RELATIVE = "relative pose error (m, rad)"
TORQUE = "wheel torque (N·m)"


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus", geometry=False)


@pytest.fixture(scope="module", params=["kinematic", "rigid"])
def hubo_run(request, hubo):
    return run_setup(build("hubo2plus", robot=hubo), solver="both", sim=request.param)


def test_wheel_turn_meets_the_scene_bounds(hubo_run):
    check_scene(hubo_run, {"parallel"})


def test_the_wheel_turns_45_degrees_and_the_relative_pose_holds(hubo_run):
    rec = hubo_run.recorder
    turn = phase_mask(rec, {"parallel"})
    series = rec.series()
    angle, ref = series[ANGLE][turn, 0], series[ANGLE][turn, 1]
    # the last tick is 1 ms before the end of the minimum-jerk turn: within 1e-6 rad of 45°
    assert ref[-1] == pytest.approx(TURN_ANGLE, abs=1e-6)
    assert np.abs(angle - ref).max() <= 1e-4
    assert np.abs(series[RELATIVE][turn]).max() <= 1e-4


def test_the_wheel_torque_is_its_inertia_and_damping(hubo_run):
    """τ_w = I θ̈ + d θ̇ from the angle's finite differences (the run keeps every tick)."""
    rec = hubo_run.recorder
    turn = phase_mask(rec, {"parallel"})
    series = rec.series()
    theta, tau = series[ANGLE][turn, 0], series[TORQUE][turn, 0]
    dt = 1e-3
    rate = np.gradient(theta, dt)
    acc = np.gradient(rate, dt)
    expected = INERTIA * acc + DAMPING * rate
    inner = slice(5, -5)  # central differences away from the phase's ends
    peak = float(np.abs(expected).max())
    assert peak > 0.5  # a real load: ~1 N·m of damping at the turn's peak rate
    assert np.abs(tau[inner] - expected[inner]).max() <= 1e-2 * peak
    assert abs(tau[0]) <= 1e-3  # no step when the hands close on the wheel
    assert hubo_run.summary["series"][TORQUE]["max_abs"][0] == pytest.approx(np.abs(tau).max())


def test_the_controller_carries_the_wheel_in_its_torques(hubo):
    """One tick of the turn with and without the wheel: the same q̈, torques that differ by
    the load."""
    from wbc.scheduler import Scheduler

    cmds = []
    for inertia, damping in ((INERTIA, DAMPING), (0.0, 0.0)):
        setup, timeline = build_with_timeline("hubo2plus", robot=hubo)
        timeline.wheel.inertia, timeline.wheel.damping = inertia, damping
        sched = Scheduler(hubo, setup.stack, solvers=("gauss",))
        q, v = setup.q0.copy(), np.zeros(hubo.nv)
        hubo.update(q, v)
        setup.phases[0].apply(0.0, enter=True)
        turn = setup.phases[1]

        def prepare(turn=turn) -> None:
            turn.apply(1.0, enter=True)
            turn.apply(1.25, enter=False)  # the turn accelerates the wheel

        cmds.append(sched.step(q, v, 1.25, prepare=prepare))
        if inertia:
            assert abs(timeline.torque) > 0.1
    loaded, free = cmds
    np.testing.assert_allclose(loaded.qdd, free.qdd, atol=1e-8)
    assert np.abs(loaded.tau - free.tau).max() > 1e-3


def test_a_controller_ignoring_the_wheel_loses_it_in_the_rigid_simulation(hubo):
    """The rigid simulator's wheel is real: without the controller's share of the load the
    hands lag the wheel by far more than the bound."""
    setup, timeline = build_with_timeline("hubo2plus", robot=hubo)
    timeline.add_load = lambda: None  # type: ignore[method-assign]
    result = run_setup(setup, solver="gauss", sim="rigid")
    _pos, ori = worst_errors(result.recorder, phase_mask(result.recorder, {"parallel"}))
    assert ori > 1e-2


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_the_tilted_wheel_is_reachable(name):
    """Every robot reaches its grips in the approach and turns the wheel, the torques without a
    step at the mode switch larger than the largest elsewhere (Hubo II+: ``check_scene``)."""
    robot = robots.load(name, geometry=False)
    result = run_setup(build(name, robot=robot), solver="gauss", sim="kinematic")
    s = result.summary
    assert s["fell"] is False
    rec = result.recorder
    turn = phase_mask(rec, {"parallel"})
    series = rec.series()
    assert np.abs(series[ANGLE][turn, 0] - series[ANGLE][turn, 1]).max() <= 1e-3
    assert np.abs(series[RELATIVE][turn]).max() <= 1e-3
    # the reach ends at the switch with zero jerk: no torque step there larger than elsewhere
    # (Talos: 0.03 N·m at the switch, 0.30 elsewhere; the minimum-jerk reach gave 0.318 / 0.315)
    tq = s["torque"]
    assert tq["max_jump_at_switch_Nm"] <= tq["max_jump_elsewhere_Nm"], tq


def test_geometry_is_a_tilted_wheel_of_the_stated_size(hubo):
    _, s = standing(hubo)
    g = WheelGeometry.of(hubo, s)
    assert np.linalg.norm(g.grips[0] - g.grips[1]) == pytest.approx(DIAMETER)
    assert np.degrees(np.arccos(g.axis[2])) == pytest.approx(np.degrees(TILT))
    assert g.axis[0] < 0.0  # tilted towards the robot
    for grip in g.grips:  # on the rim: in the wheel's plane
        assert abs(g.axis @ (grip - g.centre)) <= 1e-12
    for hand, grip, tool in zip(("l_hand", "r_hand"), g.grips, g.tools, strict=True):
        # at its grip with its standing orientation, each tool frame is the wheel frame
        at_grip = pin.SE3(hubo.frame_placement(hand).rotation, grip) * tool
        np.testing.assert_allclose(at_grip.translation, g.centre, atol=1e-12)
        np.testing.assert_allclose(at_grip.rotation, g.frame.rotation, atol=1e-12)


def test_only_parallel_is_accepted():
    with pytest.raises(InvalidModeError, match="parallel"):
        build("hubo2plus", phase2="serial:left")


def test_listed_with_description_and_modes():
    import scenarios

    listing = scenarios.describe()
    assert "steering wheel" in listing["wheel-turn"]
    assert listing["wheel-turn"].endswith("modes: orthogonal → parallel")


def test_the_drawn_wheel_turns_with_the_hands(hubo_run, hubo):
    """At the end the drawn rim passes through both hands' grips, turned 45° from rest."""
    poses = hubo_run.object_poses[-1]
    W = poses["wheel.rim"]
    hubo.update(hubo_run.qs[-1], np.zeros(hubo.nv))
    radius = 0.5 * DIAMETER
    for hand in ("l_hand", "r_hand"):
        local = W.actInv(hubo.frame_placement(hand).translation)
        assert abs(local[2]) <= 1e-4  # in the wheel's plane
        assert np.linalg.norm(local[:2]) == pytest.approx(radius, abs=1e-4)  # on the rim
    rest = hubo_run.object_poses[0]["wheel.rim"]
    turned = pin.log3(W.rotation @ rest.rotation.T)
    np.testing.assert_allclose(turned, TURN_ANGLE * rest.rotation[:, 2], atol=1e-4)


def test_wheel_turn_in_mujoco(hubo):
    """MuJoCo (soft unilateral contacts) with the wheel loading the hands: within the paper's
    bounds (1.89 mm, 1e-3 rad) and standing."""
    pytest.importorskip("mujoco")
    result = run_setup(build("hubo2plus", robot=hubo), solver="gauss", sim="mujoco")
    assert result.summary["fell"] is False
    pos, ori = worst_errors(result.recorder, phase_mask(result.recorder, {"parallel"}))
    assert pos <= 1.89e-3 and ori <= 1e-3


@pytest.mark.parametrize("name", ["hubo2plus", "talos", "g1"])
def test_the_rim_is_clear_of_the_torso(name):
    """The rim's nearest point to the robot is at least 10 cm ahead of the torso frame."""
    robot = robots.load(name, geometry=False)
    _, s = standing(robot)
    g = WheelGeometry.of(robot, s)
    near = g.centre - 0.5 * DIAMETER * g.frame.rotation[:, 0]  # x of W points away, upwards
    assert near[0] - robot.frame_placement("torso").translation[0] >= 0.1


def test_a_rerun_starts_with_the_wheel_free(hubo):
    setup, timeline = build_with_timeline("hubo2plus", robot=hubo)
    run_setup(setup, solver="gauss", sim="rigid", duration=1.2)
    assert timeline.wheel.held
    again = run_setup(setup, solver="gauss", sim="rigid", duration=0.5)
    assert not timeline.wheel.held
    assert np.abs(again.recorder.series()[TORQUE]).max() == 0.0
