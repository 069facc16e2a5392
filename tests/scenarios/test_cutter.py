"""The cutter scene: no side slip at the blade's contact, on the table, on the line."""

from __future__ import annotations

import numpy as np
import pytest
from checks import FEET_DRIFT_M, check_scene, phase_mask

import robots
from scenarios.cutter import build
from wbc.app.runner import run_setup
from wbc.errors import InvalidModeError

SLIP = "lateral slip velocity (m/s)"
HEIGHT = "contact height above table (m)"


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus", geometry=False)


@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
def test_approach_never_slips_and_lands_on_the_table(hubo, sim):
    result = run_setup(build("hubo2plus", robot=hubo), solver="both", sim=sim, duration=1.0)
    rec, s = result.recorder, result.summary
    series = rec.series()
    assert np.abs(series[SLIP]).max() <= 1e-6
    assert abs(series[HEIGHT][-1, 0]) <= 1e-3  # landed (the last tick is 1 ms before the end)
    assert series[HEIGHT][0, 0] == pytest.approx(0.04, abs=1e-4)  # from 4 cm above the table
    assert s["series"][SLIP]["max_abs"][0] == pytest.approx(np.abs(series[SLIP]).max())
    assert s["feet_max_drift_m"] <= FEET_DRIFT_M
    assert s["agreement"]["max_rel_qdd_diff_inactive"] <= 1e-6


@pytest.mark.xfail(
    strict=True,
    reason="on Hubo II+ the right arm cannot keep the blade upright past about 55° of the "
    "line's 90° turn: torque limits become active and the path error reaches millimetres",
)
@pytest.mark.parametrize("sim", ["kinematic"])
def test_cutter_on_hubo(hubo, sim):
    result = run_setup(build("hubo2plus", robot=hubo), solver="both", sim=sim)
    check_scene(result, {"serial:left"})
    rec = result.recorder
    series = rec.series()
    assert np.abs(series[SLIP]).max() <= 1e-6  # every tick, approach included
    cut = phase_mask(rec, {"serial:left"})
    assert np.abs(series[HEIGHT][cut]).max() <= 1e-6
    assert np.nanmax(rec.task_errors()["line"][cut][:, 0]) <= 5e-4


def test_cutter_mode_is_serial_left():
    with pytest.raises(InvalidModeError, match="serial:left"):
        build("hubo2plus", phase2="parallel")


def test_listed_with_description_and_modes():
    import scenarios

    listing = scenarios.describe()
    assert "non-holonomic" in listing["cutter"]
    assert listing["cutter"].endswith("modes: orthogonal → serial(left)")
    assert "modes: orthogonal → parallel" in listing["scissors"]
