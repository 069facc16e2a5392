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


#: The scene's bounds: side slip (m/s) on every tick, contact height (m) and path (m) in the cut.
SLIP_M_S = 1e-6
TABLE_M = 1e-6
PATH_M = 5e-4


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus", geometry=False)


@pytest.fixture(scope="module", params=["kinematic", "rigid"])
def hubo_run(request, hubo):
    """(setup, result) of the whole cutter run on Hubo II+ (closed form and HQP compared), per
    simulator."""
    setup = build("hubo2plus", robot=hubo)
    return setup, run_setup(setup, solver="both", sim=request.param)


def test_approach_never_slips_and_lands_on_the_table(hubo_run):
    rec, s = hubo_run[1].recorder, hubo_run[1].summary
    series = rec.series()
    approach = ~phase_mask(rec, {"serial(left)"})
    assert np.abs(series[SLIP][approach]).max() <= SLIP_M_S  # a vertical drop
    last = np.flatnonzero(approach)[-1]  # 1 ms before the end of the approach
    assert abs(series[HEIGHT][last, 0]) <= 1e-3  # landed
    assert series[HEIGHT][0, 0] == pytest.approx(0.04, abs=1e-4)  # from 4 cm above the table
    assert s["series"][SLIP]["max_abs"][0] == pytest.approx(np.abs(series[SLIP]).max())
    assert s["feet_max_drift_m"] <= FEET_DRIFT_M


def test_cutter_scores_the_quarter_circle_on_hubo(hubo_run):
    """The whole quarter circle within the library's bounds and the scene's own: the side slip
    within 1e-6 m/s on every tick (the velocity-level row with its sampled correction: 6e-8
    measured), the contact on the table within 1e-6 m (5e-7 measured), the blade on its line
    within 0.5 mm (12 µm measured)."""
    result = hubo_run[1]
    check_scene(result, {"serial(left)"})
    rec = result.recorder
    series = rec.series()
    cut = phase_mask(rec, {"serial(left)"})
    assert np.abs(series[SLIP]).max() <= SLIP_M_S
    assert np.abs(series[HEIGHT][cut]).max() <= TABLE_M
    assert np.nanmax(rec.task_errors()["line"][cut][:, 0]) <= PATH_M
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


def test_the_drawing_scores_the_line_behind_the_blade(hubo_run):
    """The animation's objects: every one posed on every kept tick; the cutter's wheel on the
    contact point; the scored pieces hidden inside the table until the blade has rolled past
    them, then just above the sheet, all of them at the end and about half at mid-cut."""
    from scenarios import cutter

    setup, result = hubo_run
    names = {o.name for o in setup.objects}
    assert {"table", "sheet", "cutter.wheel", "cutter.handle", "line"} <= names
    assert all(set(p) == names for p in result.object_poses)
    pieces = [f"scored_{k}" for k in range(cutter.SCORED_PIECES)]
    table_z = setup.parameters["table_height_m"]

    def shown(poses) -> int:
        z = np.array([poses[name].translation[2] for name in pieces])
        assert np.all(np.isclose(z, cutter.SCORED_LIFT) | np.isclose(z, -cutter.SCORED_HIDDEN))
        return int(np.sum(z > 0.0))

    frame_dt = result.keep_every * result.summary["dt"]
    mid = round((cutter.APPROACH_DURATION + 0.5 * cutter.CUT_DURATION) / frame_dt)
    assert shown(result.object_poses[0]) == 0
    assert shown(result.object_poses[mid]) in range(12, 19)  # minimum jerk: half way at mid-time
    assert shown(result.object_poses[-1]) == cutter.SCORED_PIECES
    last = result.object_poses[-1]
    wheel = last["cutter.wheel"].translation
    assert wheel[2] - table_z == pytest.approx(cutter.WHEEL_RADIUS, abs=1e-5)  # rolls on the table
