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


@pytest.mark.parametrize("sim", ["kinematic"])
def test_cutter_scores_the_quarter_circle_on_hubo(hubo, sim):
    """The whole quarter circle within the library's bounds; the side slip, integrated at the
    velocity level, within 10 µm/s and the contact on the table within 10 µm in the cut (both
    3–9e-6 measured), the blade on its line within 0.5 mm (12 µm measured)."""
    result = run_setup(build("hubo2plus", robot=hubo), solver="both", sim=sim)
    check_scene(result, {"serial(left)"})
    rec = result.recorder
    series = rec.series()
    cut = phase_mask(rec, {"serial(left)"})
    assert np.abs(series[SLIP][~cut]).max() <= 1e-6  # the approach: a vertical drop
    assert np.abs(series[SLIP][cut]).max() <= 1e-5
    assert np.abs(series[HEIGHT][cut]).max() <= 1e-5
    assert np.nanmax(rec.task_errors()["line"][cut][:, 0]) <= 5e-4
    assert result.summary["agreement"]["ticks_limits_active"] == 0


def test_cutter_mode_is_serial_left():
    with pytest.raises(InvalidModeError, match="serial:left"):
        build("hubo2plus", phase2="parallel")


def test_listed_with_description_and_modes():
    import scenarios

    listing = scenarios.describe()
    assert "non-holonomic" in listing["cutter"]
    assert listing["cutter"].endswith("modes: orthogonal → serial(left)")
    assert "modes: orthogonal → parallel" in listing["scissors"]
