"""robots.load: the example-robot-data models with consistent frames and standing postures."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from wbc.errors import UnknownRobotError

FRAMES = ("l_sole", "r_sole", "l_hand", "r_hand", "torso", "waist")


def test_standing_configuration_has_flat_soles_at_ground(any_robot):
    robot = any_robot
    robot.update(robot.q_standing, np.zeros(robot.nv))
    for frame in FRAMES:
        assert robot.has_frame(frame)
    for sole in ("l_sole", "r_sole"):
        M = robot.frame_placement(sole)
        assert abs(M.translation[2]) < 1e-9
        assert np.linalg.norm(pin.log3(M.rotation)) < 1e-9
    lo, hi = robot.model.lowerPositionLimit[7:], robot.model.upperPositionLimit[7:]
    assert np.all(robot.q_standing[7:] >= lo) and np.all(robot.q_standing[7:] <= hi)
    # The CoM projects inside the support rectangle spanned by the soles.
    left, right = (robot.frame_placement(s).translation for s in ("l_sole", "r_sole"))
    spec = robot.contacts["l_sole"]
    assert abs(robot.com[0] - 0.5 * (left[0] + right[0])) < spec.half_length
    assert right[1] < robot.com[1] < left[1]
    assert robot.tau_max.shape == (robot.na,) and np.all(robot.tau_max > 0)


def test_known_sizes():
    talos = robots.load("talos", geometry=False)
    g1 = robots.load("g1", geometry=False)
    assert (talos.nv, g1.nv) == (38, 35)
    assert set(talos.contacts) == {"l_sole", "r_sole"}


def test_unknown_robot_lists_known_ones():
    with pytest.raises(UnknownRobotError, match="talos") as info:
        robots.load("tallos")
    assert "did you mean 'talos'" in str(info.value)
    assert set(robots.names()) >= {"talos", "g1"}


def test_limbs_cover_every_joint_once(any_robot):
    idx = np.concatenate(list(any_robot.limb_indices().values()))
    assert sorted(idx.tolist()) == list(range(any_robot.na))
