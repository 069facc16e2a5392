"""What the held-object scenes share: angles, the payload-free scale, the listing, the JSON keys."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import fresh_robot
from test_docs import assert_documented, run_json

import scenarios
from scenarios.held import angle_about, rotation_angle, standing_scale
from scenarios.lower_body import standing
from wbc.payload import Payload, attach_payload


def test_angles_of_a_rotation():
    axis = np.array([0.0, 0.6, 0.8])
    R = pin.exp3(-0.7 * axis)
    assert rotation_angle(R) == pytest.approx(0.7, abs=1e-15)
    assert angle_about(R, axis) == pytest.approx(-0.7, abs=1e-15)
    assert angle_about(R, np.array([0.0, 0.8, -0.6])) == pytest.approx(0.0, abs=1e-15)


def test_the_scale_ignores_held_payloads():
    robot = fresh_robot("hubo2plus")
    _, s = standing(robot)
    heavy = Payload.cylinder("anvil", 5.0, 0.05, 0.1)
    attach_payload(robot, heavy, "l_hand", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])))
    _, loaded = standing(robot)
    assert abs(loaded - s) > 1e-3  # the CoM moved: the payload is in the model
    assert standing_scale(robot)[1] == pytest.approx(s, abs=1e-12)


@pytest.mark.parametrize(
    ("name", "words", "modes"),
    [
        ("bottle-open", ("cap", "90°", "5 cm"), "orthogonal → serial(left)"),
        ("pour", ("60°", "70/30"), "orthogonal → blended(0.7)"),
    ],
)
def test_listed_with_description_and_modes(name, words, modes):
    line = scenarios.describe()[name]
    assert all(w in line for w in words), line
    assert line.endswith(f"modes: {modes}")


@pytest.mark.parametrize("name", ["bottle-open", "pour"])
def test_every_key_of_the_json_is_documented(tmp_path, name):
    summary = run_json(tmp_path, "run", name, "--duration", "0.01", "--no-files")
    assert summary["scenario"] == name and summary["series"]
    assert_documented(summary)
