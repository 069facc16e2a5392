"""The scissors scenario end to end: every phase-2 variant in both simulators, three robots.

Bounds: the paper's figures (1.89 mm, 0.001 rad) for the worst task, feet drift ≤ 0.1 mm, no fall,
closed form and HQP agree on every tick where no limit is active, torques continuous across the
mode switch.
"""

from __future__ import annotations

import pytest
from checks import check_scene

import robots
from scenarios.scissors import build, phase2_mode
from wbc.app.runner import run_setup
from wbc.errors import InvalidModeError

PAPER_POSITION_M = 1.89e-3
PAPER_ORIENTATION_RAD = 1e-3


def check_run(summary: dict) -> None:
    tasks = summary["tasks"].values()
    worst_pos = max(
        t["max_position_error_m"] for t in tasks if t["max_position_error_m"] is not None
    )
    worst_ori = max(
        t["max_orientation_error_rad"] for t in tasks if t["max_orientation_error_rad"] is not None
    )
    assert worst_pos <= PAPER_POSITION_M, summary["tasks"]
    assert worst_ori <= PAPER_ORIENTATION_RAD, summary["tasks"]
    assert summary["feet_max_drift_m"] <= 1e-4
    assert summary["fell"] is False
    ag = summary["agreement"]
    assert ag["ticks_compared"] == summary["ticks"]
    assert ag["max_rel_qdd_diff_inactive"] <= 1e-6
    tq = summary["torque"]
    assert tq["max_jump_at_switch_Nm"] <= 2.0 * tq["max_jump_elsewhere_Nm"]


@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
@pytest.mark.parametrize("phase2", ["parallel", "blended:0.3", "serial:left", "serial:right"])
def test_hubo_every_variant_both_sims(hubo, phase2, sim):
    setup = build("hubo2plus", phase2, robot=hubo)
    result = run_setup(setup, solver="both", sim=sim)
    s = result.summary
    assert s["ticks"] == 2000 and s["dt"] == 1e-3
    assert s["parameters"]["phase2"] == phase2_mode(phase2).name
    check_run(s)
    # the library's bounds in the coordinated phase (0.1 mm, 1e-4 rad, feet 1 µm, no larger
    # torque step at the switch than elsewhere; parallel: 12 µm, 1.2e-5 rad, 0.44 µm measured)
    check_scene(result, {phase2_mode(phase2).name})


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_other_robots(name):
    robot = robots.load(name, geometry=False)
    result = run_setup(build(name, "parallel", robot=robot), solver="both", sim="rigid")
    check_run(result.summary)
    assert result.summary["parameters"]["scale"] > 1.0  # geometry scaled up from Hubo's


def test_phase2_must_be_cooperative():
    with pytest.raises(InvalidModeError, match="serial:left"):
        phase2_mode("orthogonal")
    with pytest.raises(InvalidModeError, match="forms"):
        phase2_mode("paralel")


def test_the_timeline_entered_again_switches_the_mode_again():
    """Running the timeline a second time from t = 0 (a benchmark's repeats) switches the
    mode again at the start of phase 2: its callbacks keep no state that skips the switch."""
    from scenarios.scissors import build

    setup = build("hubo2plus", "parallel")
    (ects,) = [t for t in setup.stack if hasattr(t, "update_time")]
    reach, opening = setup.phases
    for _ in range(2):
        reach.enter(0.0)
        assert ects.mode.name == "orthogonal"
        opening.enter(opening.start)
        assert ects.mode.name == "parallel"
