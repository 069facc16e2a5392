"""The box-carry scene: a box in the dynamics, grasped, lifted and carried in parallel mode."""

from __future__ import annotations

import numpy as np
import pytest
from checks import check_scene, phase_mask

import robots
import scenarios
from scenarios import box_carry
from scenarios.box_carry import CARRY, LIFT, SIM_INTERNAL, SQUEEZE, build
from wbc.app.runner import run_setup
from wbc.errors import InvalidModeError

INTERNAL = "internal force (N)"
SLIP = "grasp slip (m)"


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus", geometry=False)


@pytest.mark.slow  # ≈ 1 min per simulator: 3000 ticks with the closed form and the HQP
@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
def test_box_carry_on_hubo(hubo, sim):
    setup = build("hubo2plus", robot=hubo)
    box0 = setup.robot.frame_placement("box").copy()
    result = run_setup(setup, solver="both", sim=sim)
    check_scene(result, {"parallel"})
    rec = result.recorder
    series = rec.series()
    t = np.array([s.t for s in rec.samples])
    held = phase_mask(rec, {"parallel"}) & (t >= box_carry.APPROACH_DURATION + box_carry.GRASP_RAMP)
    # the QP's force choice holds the squeeze at its set value once the table has let go (the
    # friction limits leave room: 10 N of weight per hand needs 14 N of normal force at μ = 1)
    np.testing.assert_allclose(series[INTERNAL][held, 0], SQUEEZE, atol=1e-6)
    # the hands stay on the box: the grasp points and the faces' points within 0.1 mm
    assert np.abs(series[SLIP][held]).max() <= 1e-4
    # the box went up and forward by the commanded 10 cm each (within 1 mm of tracking)
    moved = setup.robot.frame_placement("box").translation - box0.translation
    np.testing.assert_allclose(moved, [CARRY, 0.0, LIFT], atol=1e-3)
    if sim == "rigid":  # the feet (not the grasps, which pull down on the hands) stay loaded
        assert result.summary["contact"]["time_in_contact_fraction"] == 1.0
        assert result.summary["contact"]["min_normal_force_N"] > 0.0
    # the grasp wrenches carry the box's weight (2 kg) between them at rest at the end
    wrenches = series["grasp_left wrench (N, N·m)"][-1] + series["grasp_right wrench (N, N·m)"][-1]
    assert wrenches[2] == pytest.approx(-box_carry.BOX_MASS * 9.81, rel=0.02)


def _held(result, after: float = 0.0) -> np.ndarray:
    """Ticks of the coordinated phase from ``after`` s past the end of the grasp's ramp (the
    simulated series lag one tick: the step before is still on the ramp)."""
    rec = result.recorder
    t = np.array([s.t for s in rec.samples])
    start = box_carry.APPROACH_DURATION + box_carry.GRASP_RAMP + after
    return phase_mask(rec, {"parallel"}) & (t >= start)


@pytest.mark.slow  # ≈ 3 min on a loaded machine: 3000 ticks of the HQP and MuJoCo physics
def test_box_carry_in_mujoco():
    pytest.importorskip("mujoco")
    setup = build("hubo2plus")
    box0 = setup.robot.frame_placement("box").translation.copy()
    result = run_setup(setup, solver="hqp", sim="mujoco")
    assert result.summary["fell"] is False
    series, held = result.recorder.series(), _held(result)
    # MuJoCo's welds hold the hands on the box: grasp points and faces' points within 1 mm
    assert np.abs(series[SLIP][held]).max() <= 1e-3
    # the squeeze the welds carry follows the QP's 20 N set value within 10 %
    np.testing.assert_allclose(series[SIM_INTERNAL][_held(result, 2e-3), 0], SQUEEZE, rtol=0.1)
    # the box went up and forward by the commanded 10 cm each (within 2 mm)
    moved = setup.robot.frame_placement("box").translation - box0
    np.testing.assert_allclose(moved, [CARRY, 0.0, LIFT], atol=2e-3)
    assert result.summary["contact"]["time_in_contact_fraction"] == 1.0


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_box_carry_builds_and_starts_on_other_robots(name):
    setup = build(name)
    assert setup.robot.n_unactuated == 12
    result = run_setup(setup, solver="both", sim="kinematic", duration=0.02)
    assert result.summary["fell"] is False
    assert result.summary["agreement"]["max_rel_qdd_diff_inactive"] <= 1e-6


def test_box_carry_mode_is_parallel():
    with pytest.raises(InvalidModeError, match="parallel"):
        build("hubo2plus", phase2="serial:left")


def test_box_carry_is_listed_with_its_modes():
    listing = scenarios.describe()
    assert "2 kg box" in listing["box-carry"]
    assert listing["box-carry"].endswith("modes: orthogonal → parallel")


def test_zero_angular_momentum_option_reaches_the_scene(tmp_path):
    import json

    from wbc.app.cli import main

    out = tmp_path / "run.json"
    args = ["run", "box-carry", "--zero-angular-momentum", "--duration", "0.01", "--no-files"]
    assert main([*args, "--quiet", "--json", str(out)]) == 0
    summary = json.loads(out.read_text(encoding="utf-8"))
    assert summary["parameters"]["zero_angular_momentum"] is True
    assert summary["momentum"]["max_angular_Nms"] is not None
    # a scene without the option refuses it (exit code 2, nothing run)
    assert main(["run", "cutter", "--zero-angular-momentum", "--no-files", "--quiet"]) == 2
