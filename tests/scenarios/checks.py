"""Thresholds every scene of the library meets on Hubo II+ (kinematic and rigid simulators), and
the fixtures and checks the scenes' test modules share."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from conftest import fresh_robot

from scenarios.scenario import ScenarioSetup
from wbc.app.runner import run_setup

#: Worst tracking error in every coordinated phase (m, rad).
COORDINATED_POSITION_M = 1e-4
COORDINATED_ORIENTATION_RAD = 1e-4
#: Largest displacement of a held foot (m).
FEET_DRIFT_M = 1e-6
#: Closed form and QP: relative q̈ difference on ticks where no limit is active.
AGREEMENT_REL_QDD = 1e-6


def phase_mask(recorder, labels: set[str]) -> np.ndarray:
    """Kept samples whose phase label is one of ``labels`` (the run keeps every tick here)."""
    assert len(recorder.samples) == recorder.ticks, "a decimated record: shorten the run"
    return np.array([s.label in labels for s in recorder.samples])


def worst_errors(recorder, mask: np.ndarray, skip: set[str] = frozenset()) -> tuple[float, float]:
    """Worst (position m, orientation rad) error of every tracked task over the masked ticks."""
    pos = ori = 0.0
    for name, err in recorder.task_errors().items():
        if name in skip:
            continue
        e = err[mask]
        if np.isfinite(e[:, 0]).any():
            pos = max(pos, float(np.nanmax(e[:, 0])))
        if np.isfinite(e[:, 1]).any():
            ori = max(ori, float(np.nanmax(e[:, 1])))
    return pos, ori


def check_scene(result, coordinated: set[str]) -> None:
    """The library's bounds: tracking in the coordinated phases, feet, agreement, torques."""
    s, rec = result.summary, result.recorder
    mask = phase_mask(rec, coordinated)
    assert mask.any(), f"no tick of the phases {coordinated}"
    pos, ori = worst_errors(rec, mask)
    assert pos <= COORDINATED_POSITION_M, s["tasks"]
    assert ori <= COORDINATED_ORIENTATION_RAD, s["tasks"]
    assert s["feet_max_drift_m"] <= FEET_DRIFT_M
    assert s["fell"] is False
    ag = s["agreement"]
    assert ag["ticks_compared"] == s["ticks"]
    assert ag["max_rel_qdd_diff_inactive"] <= AGREEMENT_REL_QDD, ag
    tq = s["torque"]
    assert tq["max_jump_at_switch_Nm"] <= tq["max_jump_elsewhere_Nm"], tq


def hubo_run_fixture(build: Callable[..., ScenarioSetup]):
    """A module-scoped fixture ``hubo_run``: (setup, result) of a scene's full run on Hubo II+,
    closed form and HQP compared, once per simulator (kinematic, rigid).

    Use as ``hubo_run = hubo_run_fixture(build)`` in a scene's test module.
    """

    @pytest.fixture(scope="module", params=["kinematic", "rigid"])
    def hubo_run(request):
        setup = build("hubo2plus", robot=fresh_robot("hubo2plus"))
        return setup, run_setup(setup, solver="both", sim=request.param)

    return hubo_run


def library_bounds_test(coordinated: set[str]):
    """The test that a scene's ``hubo_run`` meets :func:`check_scene` in its coordinated phases.

    Use as ``test_meets_the_library_bounds = library_bounds_test(COORDINATED)``.
    """

    def test_meets_the_library_bounds(hubo_run):
        check_scene(hubo_run[1], coordinated)

    return test_meets_the_library_bounds


def check_short_run(build: Callable[..., ScenarioSetup], name: str, duration: float = 0.3) -> dict:
    """Run a scene on robot ``name`` for ``duration`` s (kinematic, both solvers): it does not
    fall, the feet hold within 1 µm and the two solvers agree; returns the summary."""
    result = run_setup(
        build(name, robot=fresh_robot(name)), solver="both", sim="kinematic", duration=duration
    )
    s = result.summary
    assert s["fell"] is False
    assert s["feet_max_drift_m"] <= FEET_DRIFT_M
    assert s["agreement"]["max_rel_qdd_diff_inactive"] <= AGREEMENT_REL_QDD
    return s
