"""pour: the bottle tilted 60° relative to the cup, the turn shared 70/30 between the arms, both
objects' masses in the model; the library's bounds on Hubo II+ in both simulators, a short run on
Talos and G1."""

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

from scenarios.held import angle_about
from scenarios.pour import ALPHA, BOTTLE_MASS, CUP_MASS, TILT, TILT_AXIS, build
from tasks import ECTSTask
from wbc.errors import InvalidModeError
from wbc.payload import payload_masses

TILTED = "bottle tilt from vertical (rad)"
ROTATIONS = "rotation of cup, bottle, relative (rad)"
SHARE = "right-arm share of the relative rotation"
COORDINATED = {"blended(0.7)"}


hubo_run = hubo_run_fixture(build)
test_meets_the_library_bounds = library_bounds_test(COORDINATED)


def test_relative_tilt_of_60_degrees_shared_70_30(hubo_run):
    _, result = hubo_run
    rec = result.recorder
    series = rec.series()
    cup, bottle, relative = series[ROTATIONS][-1]
    tol = COORDINATED_ORIENTATION_RAD
    assert relative == pytest.approx(TILT, abs=tol)
    assert bottle == pytest.approx(ALPHA * TILT, abs=tol)  # the right arm turns α θ
    assert cup == pytest.approx((1.0 - ALPHA) * TILT, abs=tol)  # the left (1 − α) θ, back
    assert series[TILTED][-1, 0] == pytest.approx(ALPHA * TILT, abs=tol)
    # the share holds through the tilt, not only at its end
    coordinated = phase_mask(rec, COORDINATED) & (series[ROTATIONS][:, 2] >= 0.05)
    np.testing.assert_allclose(series[SHARE][coordinated, 0], ALPHA, atol=1e-3)
    # nothing turns in the approach
    approach = ~phase_mask(rec, COORDINATED)
    assert np.abs(series[ROTATIONS][approach]).max() <= tol


def test_rim_and_mouth_stay_put_and_turn_towards_each_other(hubo_run):
    """At the end: the cup's rim and the bottle's mouth where the approach put them, the
    bottle turned by α θ about the tilt axis and the cup by −(1 − α) θ (towards the bottle)."""
    setup, _ = hubo_run
    robot = setup.robot
    ects = next(t for t in setup.stack if isinstance(t, ECTSTask))
    M_1, M_2 = (robot.frame_placement(f) for f in ects.frames)
    rim, mouth = (np.array(setup.parameters[k]) for k in ("cup_rim_goal_m", "bottle_mouth_goal_m"))
    assert np.linalg.norm(M_1.translation - rim) <= COORDINATED_POSITION_M
    assert np.linalg.norm(M_2.translation - mouth) <= COORDINATED_POSITION_M
    tol = COORDINATED_ORIENTATION_RAD
    assert angle_about(M_2.rotation, TILT_AXIS) == pytest.approx(ALPHA * TILT, abs=tol)
    assert angle_about(M_1.rotation, TILT_AXIS) == pytest.approx(-(1 - ALPHA) * TILT, abs=tol)


def test_cup_and_bottle_are_in_the_hands_bodies(hubo_run):
    setup, _ = hubo_run
    robot = setup.robot
    assert payload_masses(robot) == {"pour.cup": CUP_MASS, "pour.bottle": BOTTLE_MASS}
    for name, hand in (("pour.cup", "l_hand"), ("pour.bottle", "r_hand")):
        frame = robot.model.frames[robot.frame_id(name)]
        assert frame.parentJoint == robot.model.frames[robot.frame_id(hand)].parentJoint


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_short_run_on_other_robots(name):
    check_short_run(build, name)


def test_only_blended_07():
    assert build("hubo2plus", phase2="blended:0.7").parameters["phase2"] == "blended(0.7)"
    with pytest.raises(InvalidModeError, match=r"blended:0\.7"):
        build("hubo2plus", phase2="parallel")


def test_the_drawing_follows_the_hands(hubo_run):
    """Every drawn object has a pose in every kept frame; the cup hangs below the rim (tool 1)
    and the bottle's neck ends at the mouth (tool 2), each turned with its tool."""
    setup, result = hubo_run
    names = {o.name for o in setup.objects}
    assert all(set(poses) == names for poses in result.object_poses)
    ects = next(t for t in setup.stack if isinstance(t, ECTSTask))
    M_1, M_2 = (setup.robot.frame_placement(f) for f in ects.frames)
    drawn = setup.object_poses()
    height = setup.parameters["cup_height_m"]
    np.testing.assert_allclose(
        drawn["cup"].translation, M_1.translation - 0.5 * height * M_1.rotation[:, 2], atol=1e-12
    )
    neck = next(o for o in setup.objects if o.name == "bottle_neck")
    top = drawn["bottle_neck"].translation + 0.5 * neck.size[1] * M_2.rotation[:, 2]
    np.testing.assert_allclose(top, M_2.translation, atol=1e-12)
    np.testing.assert_allclose(drawn["bottle"].rotation, M_2.rotation, atol=1e-12)
