"""The box-carry scene: a box in the dynamics, grasped, lifted and carried in parallel mode."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from checks import check_scene, phase_mask
from conftest import fresh_robot

import scenarios
from scenarios import box_carry
from scenarios.box_carry import CARRY, LIFT, SIM_INTERNAL, SQUEEZE, build
from wbc.app.runner import run_setup
from wbc.errors import InvalidModeError

INTERNAL = "internal force (N)"
SLIP = "grasp slip (m)"


def _carry_bounds(name: str, sim: str) -> dict:
    """Run box-carry on a robot (both solvers) and check the library's and the scene's bounds;
    returns the summary."""
    setup = build(name, robot=fresh_robot(name))
    box0 = setup.robot.frame_placement("box").copy()
    result = run_setup(setup, solver="both", sim=sim)
    check_scene(result, {"parallel"})
    series = result.recorder.series()
    held = _held(result)
    # the QP's force choice holds the squeeze at its set value once the table has let go (the
    # friction limits leave room: 10 N of weight per hand needs 10 N of friction, μ = 1 × 20 N)
    np.testing.assert_allclose(series[INTERNAL][held, 0], SQUEEZE, atol=1e-6)
    # ... inside the grasps' friction limits: each hand's force within its cone (the faces'
    # normals turn by the orientation tracking error only, 1e-4 rad, over the carry)
    for grasp in (t for t in setup.stack if t.name in ("grasp_left", "grasp_right")):
        f = series[f"{grasp.name} wrench (N, N·m)"][held, :3]
        normal = f @ grasp.normal
        tangential = np.linalg.norm(f - normal[:, None] * grasp.normal, axis=1)
        assert normal.min() > 0.0 and np.all(tangential <= grasp.mu * normal), grasp.name
    # the hands stay on the box: the grasp points and the faces' points within 0.1 mm
    assert np.abs(series[SLIP][held]).max() <= 1e-4
    # the box went up and forward by the commanded 10 cm each (within 1 mm of tracking)
    moved = setup.robot.frame_placement("box").translation - box0.translation
    np.testing.assert_allclose(moved, [CARRY, 0.0, LIFT], atol=1e-3)
    # the grasp wrenches carry the box's weight (2 kg) between them at rest at the end
    wrenches = series["grasp_left wrench (N, N·m)"][-1] + series["grasp_right wrench (N, N·m)"][-1]
    assert wrenches[2] == pytest.approx(-box_carry.BOX_MASS * 9.81, rel=0.02)
    # the drawn box ends on its drawn goal (the animation's last frame)
    last = result.object_poses[-1]
    np.testing.assert_allclose(last["box"].translation, last["box_target"].translation, atol=1e-3)
    return result.summary


@pytest.mark.slow  # ≈ 1 min per simulator: 3000 ticks with the closed form and the HQP
@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
def test_box_carry_on_hubo(sim):
    summary = _carry_bounds("hubo2plus", sim)
    if sim == "rigid":  # the feet (not the grasps, which pull down on the hands) stay loaded
        _table_lets_go_carrying_nothing(summary)


def _table_lets_go_carrying_nothing(summary: dict) -> None:
    """The feet stay loaded; the table lets go of the box carrying (numerically) nothing: on the
    two ticks between the end of its ramp and its removal from the rigid simulator its force is
    within 1 mN of zero, of either sign (the fraction counts the simulated steps, one fewer than
    the ticks; Hubo II+: −7.7e-5 N measured)."""
    contact = summary["contact"]
    assert contact["min_normal_force_N"] >= -1e-3
    assert contact["time_in_contact_fraction"] >= 1.0 - 2.5 / (summary["ticks"] - 1)


@pytest.mark.slow  # ≈ 1 min per simulator: 3000 ticks with the closed form and the HQP
@pytest.mark.parametrize("sim", ["kinematic", "rigid"])
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_box_carry_on_talos_and_g1(name, sim):
    summary = _carry_bounds(name, sim)
    if sim == "rigid":
        _table_lets_go_carrying_nothing(summary)
    # the arms stay inside their joint limits: no tick with an active limit outside the
    # coordinated phase (there, the closed form's minimum-norm grasp forces leave the cones)
    agreement = summary["agreement"]
    ticks_held = summary["ticks"] - round(box_carry.APPROACH_DURATION / summary["dt"])
    assert agreement["ticks_limits_active"] <= ticks_held


def _held(result, after: float = 0.0) -> np.ndarray:
    """Ticks of the coordinated phase from ``after`` s past the end of the grasp's ramp (the
    simulated series lag one tick: the step before is still on the ramp)."""
    rec = result.recorder
    t = np.array([s.t for s in rec.samples])
    start = box_carry.APPROACH_DURATION + box_carry.GRASP_RAMP + after
    return phase_mask(rec, {"parallel"}) & (t >= start)


def _mujoco_carry(name: str, duration: float | None = None):
    """box-carry in MuJoCo with the HQP: the hands on the box, the squeeze at its set value,
    the box moved by the commanded lift and carry; returns the result."""
    pytest.importorskip("mujoco")
    setup = build(name, robot=fresh_robot(name))
    box0 = setup.robot.frame_placement("box").translation.copy()
    result = run_setup(setup, solver="hqp", sim="mujoco", duration=duration)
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
    return result


@pytest.mark.slow  # ≈ 3 min on a loaded machine: 3000 ticks of the HQP and MuJoCo physics
def test_box_carry_in_mujoco():
    _mujoco_carry("hubo2plus")


@pytest.mark.slow  # ≈ 1–3 min: 3000 ticks of the HQP and MuJoCo physics
def test_g1_carries_the_box_in_mujoco():
    _mujoco_carry("g1")


def test_talos_carries_the_box_in_mujoco():
    """Talos in MuJoCo, the box a free body held by the two grasp welds, up to the end of the
    lift and carry (2.7 s, ≈ 1 min): no slip beyond 1 mm, the squeeze within 10 % of 20 N."""
    end = box_carry.APPROACH_DURATION + box_carry.GRASP_RAMP + box_carry.CARRY_DURATION
    result = _mujoco_carry("talos", duration=end)
    assert result.summary["ticks"] == round(end / result.summary["dt"])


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


def test_talos_posture_reference_is_near_the_grasp_inside_the_limits():
    """Talos's posture reference puts its grasp points within 1 cm of the box's faces, the
    grippers turned to within 0.02 rad of the grasp orientation, and every arm joint at least
    10 % of its range from its limits (the run starts from the standing posture, which the
    reference replaces for the arms only)."""
    setup = build("talos", robot=fresh_robot("talos"))
    robot = setup.robot
    posture = next(t for t in setup.stack if t.name == "posture")
    ects = next(t for t in setup.stack if t.name == "ects")
    q = posture.reference_q
    robot.update(q, np.zeros(robot.nv))
    for tool, face in zip(ects.frames, ("box_left", "box_right"), strict=True):
        M, F = robot.frame_placement(tool), robot.frame_placement(face)
        assert np.linalg.norm(M.translation - F.translation) <= 0.01
        # at the goal the tool frame is aligned with the box (with the world)
        R_box = robot.frame_placement("box").rotation
        assert np.linalg.norm(pin.log3(M.rotation @ R_box.T)) <= 0.02
    model = robot.model
    for j in range(1, model.njoints):
        if model.names[j].startswith("arm_"):
            i = model.joints[j].idx_q
            lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
            assert min(q[i] - lo, hi - q[i]) >= 0.1 * (hi - lo), model.names[j]


def test_the_drawing_shows_the_box_its_table_and_its_goal():
    """The animation's objects: the box where the model has it, on its table, and the goal a
    lift and a carry away (translucent)."""
    setup = build("hubo2plus", robot=fresh_robot("hubo2plus"))
    robot = setup.robot
    robot.update(setup.q0, np.zeros(robot.nv))
    objects = {o.name: o for o in setup.objects}
    assert set(objects) == {"box", "table", "box_target"}
    assert objects["box_target"].opacity < 1.0
    assert objects["box"].size == objects["box_target"].size == box_carry.BOX_SIZE
    poses = setup.object_poses()
    box = robot.frame_placement("box")
    np.testing.assert_allclose(poses["box"].homogeneous, box.homogeneous, atol=1e-12)
    np.testing.assert_allclose(
        poses["box_target"].translation - box.translation, [CARRY, 0.0, LIFT], atol=1e-12
    )
    table_top = poses["table"].translation[2] + 0.5 * box_carry.TABLE_SIZE[2]
    bottom = box.translation[2] - 0.5 * box_carry.BOX_SIZE[2]
    assert bottom == pytest.approx(table_top, abs=1e-9)  # the box rests on the table
