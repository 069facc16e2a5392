"""bottle-open: the bottle lifted 5 cm, its cap turned 90° relative to it, the bottle's mass in the
model; the library's bounds on Hubo II+ in both simulators, a short run on Talos and G1."""

from __future__ import annotations

import numpy as np
import pytest
from checks import (
    COORDINATED_ORIENTATION_RAD,
    COORDINATED_POSITION_M,
    check_short_run,
    hubo_run_fixture,
    library_bounds_test,
    phase_mask,
)
from conftest import fresh_robot

from scenarios.bottle_open import BOTTLE_MASS, CAP_TURN, LIFT, build
from tasks import ECTSTask
from wbc.errors import InvalidModeError
from wbc.payload import payload_masses

CAP = "cap angle relative to the bottle (rad)"
LIFTED = "bottle lift (m)"
COORDINATED = {"serial(left)"}


hubo_run = hubo_run_fixture(build)
test_meets_the_library_bounds = library_bounds_test(COORDINATED)


def test_cap_turns_90_degrees_relative_to_the_bottle_while_it_lifts_5_cm(hubo_run):
    _, result = hubo_run
    rec = result.recorder
    series = rec.series()
    approach = ~phase_mask(rec, COORDINATED)
    # the cap does not turn in the approach (the right hand only reaches it)
    assert np.abs(series[CAP][approach]).max() <= COORDINATED_ORIENTATION_RAD
    assert np.abs(series[LIFTED][approach][-1]) <= COORDINATED_POSITION_M
    # at the end (the last tick is 1 ms before the end of the minimum-jerk motion)
    assert series[CAP][-1, 0] == pytest.approx(CAP_TURN, abs=COORDINATED_ORIENTATION_RAD)
    assert series[LIFTED][-1, 0] == pytest.approx(LIFT, abs=COORDINATED_POSITION_M)
    # the turn opens the cap (counter-clockwise seen from the cap) and never overshoots
    assert series[CAP].min() >= -COORDINATED_ORIENTATION_RAD
    assert series[CAP].max() <= CAP_TURN + COORDINATED_ORIENTATION_RAD


def test_the_bottle_is_in_the_left_hands_body(hubo_run):
    setup, _ = hubo_run
    robot = setup.robot
    assert payload_masses(robot) == {"bottle-open.bottle": BOTTLE_MASS}
    frame = robot.model.frames[robot.frame_id("bottle-open.bottle")]
    hand = robot.model.frames[robot.frame_id("l_hand")]
    assert frame.parentJoint == hand.parentJoint


def test_building_twice_on_one_robot_adds_the_bottle_once():
    robot = fresh_robot("hubo2plus")
    first = build("hubo2plus", robot=robot).parameters
    mass = sum(i.mass for i in robot.model.inertias)
    assert build("hubo2plus", robot=robot).parameters == first  # the same geometry
    assert sum(i.mass for i in robot.model.inertias) == pytest.approx(mass, abs=1e-12)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_short_run_on_other_robots(name):
    assert check_short_run(build, name)["parameters"]["scale"] > 1.0


def test_only_serial_left():
    assert build("hubo2plus", phase2="serial:left").parameters["phase2"] == "serial(left)"
    with pytest.raises(InvalidModeError, match="serial:left"):
        build("hubo2plus", phase2="parallel")


def test_the_drawing_follows_the_hands(hubo_run):
    """Every drawn object has a pose in every kept frame; at the end the drawn cap sits at the
    right hand's tool point, turned with it, and the bottle at the left's."""
    setup, result = hubo_run
    names = {o.name for o in setup.objects}
    assert all(set(poses) == names for poses in result.object_poses)
    ects = next(t for t in setup.stack if isinstance(t, ECTSTask))
    M_1, M_2 = (setup.robot.frame_placement(f) for f in ects.frames)
    drawn = setup.object_poses()
    assert np.linalg.norm(drawn["cap"].translation - M_2.translation) <= COORDINATED_POSITION_M
    assert np.abs(drawn["cap"].rotation - M_2.rotation).max() <= COORDINATED_ORIENTATION_RAD
    assert drawn["bottle"].isApprox(M_1, 1e-12)
