"""The scissors scene's drawn objects: at rest until grasped, then held by the tools and opened
by the phase-2 relative rotation; the targets stay put."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import scenarios
from scenarios import scissors
from wbc.app.runner import run_setup


@pytest.fixture(scope="module")
def run():
    setup = scenarios.get("scissors")("hubo2plus")
    return setup, run_setup(setup, solver="gauss", keep_every=50)


def blade_angle(poses: dict[str, pin.SE3]) -> float:
    """Angle (rad) about world z from the left blade's long axis to the right blade's."""
    a = poses["blade_left"].rotation[:, 0]
    b = poses["blade_right"].rotation[:, 0]
    return float(np.arctan2(np.cross(a, b)[2], a @ b))


def test_every_object_has_a_pose_in_every_frame(run):
    setup, result = run
    names = {o.name for o in setup.objects}
    assert {"blade_left", "blade_right", "pivot", "pivot_target"} <= names
    assert len(result.object_poses) == len(result.qs)
    assert all(set(p) == names for p in result.object_poses)


def test_scissors_rest_at_the_goal_then_follow_the_tools(run):
    setup, result = run
    pivot = np.array(setup.parameters["pivot_m"])
    first, last = result.object_poses[0], result.object_poses[-1]
    assert first["pivot"].isApprox(pin.SE3(np.eye(3), pivot))  # not yet grasped: at rest
    ects = next(t for t in setup.stack if t.name == "ects")
    tool = setup.robot.frame_placement(ects.frames[0])  # the state after the run
    assert last["pivot"].isApprox(tool, 1e-9)  # held by tool 1
    for name in ("pivot_target", "handle_target_left", "handle_target_right"):
        assert first[name].isApprox(last[name])


def test_the_blades_open_by_the_relative_rotation(run):
    _, result = run
    closed = blade_angle(result.object_poses[0])
    opened = blade_angle(result.object_poses[-1])
    assert abs(opened - closed) == pytest.approx(scissors.THETA, abs=1e-3)


def test_the_blades_cross_at_the_pivot(run):
    setup, _ = run
    pivot = np.array(setup.parameters["pivot_m"])
    poses = setup.object_poses()
    for name in ("blade_left", "blade_right"):
        M = poses[name]
        size = next(o.size for o in setup.objects if o.name == name)
        # the pivot lies on the blade's long axis, inside its length
        local = M.actInv(pivot)
        assert abs(local[1]) < 1e-3 and abs(local[0]) < size[0] / 2
