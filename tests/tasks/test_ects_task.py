"""ECTSTask on Talos: rows, finite differences, convergence in every mode, switching and ramps.

Closed loops integrate the controller's own q̈ at 1 kHz (trapezoidal velocity, ``pin.integrate``)
with the stack [feet contacts] > [CoM, ECTS] > [posture] and the prioritized Gauss solver.
The tool points put both end effectors 10 cm out of the hand frames and turn frame 2 so that
the relative rotation is 0.5 rad (Talos's hand frames are 2.8 rad apart, near the π where the
absolute orientation is undefined).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import ECTS_MODE_IDS as IDS
from fdcheck import ECTS_MODES as MODES

import wbc
from tasks import CoMTask, ContactTask, ECTSTask, Mode, PostureTask
from tasks import ects_variables as ev
from tasks.ects_task import ECTS_MASKS
from wbc.errors import (
    InputError,
    InvalidModeError,
    InvalidParameterError,
    ShapeError,
    UnknownFrameError,
)

DT = 1e-3


@pytest.fixture
def robot(talos):
    """Talos (a fresh copy per test)."""
    return talos


@pytest.fixture
def tools(robot):
    robot.update(robot.q_standing, np.zeros(robot.nv))
    R1 = robot.frame_placement("l_hand").rotation
    R2 = robot.frame_placement("r_hand").rotation
    tool_2 = pin.SE3(R2.T @ R1 @ pin.exp3(np.array([0.0, 0.0, 0.5])), np.array([0.0, 0.0, -0.1]))
    return {"tool_1": np.array([0.0, 0.0, -0.1]), "tool_2": tool_2}


def standing(robot) -> tuple[np.ndarray, np.ndarray]:
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    return q, v


def make_task(robot, tools, mode, **kwargs) -> ECTSTask:
    return ECTSTask(robot, "l_hand", "r_hand", mode, **tools, **kwargs)


def make_stack(robot, task) -> wbc.Stack:
    return wbc.Stack(
        [
            [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")],
            [CoMTask(robot), task],
            [PostureTask(robot)],
        ]
    )


def step(robot, q, v, qdd) -> tuple[np.ndarray, np.ndarray]:
    v_new = v + qdd * DT
    return pin.integrate(robot.model, q, 0.5 * (v + v_new) * DT), v_new


def part_norms(task) -> np.ndarray:
    e = task.errors()
    return np.array(
        [
            e.absolute_position_norm,
            e.absolute_orientation_norm,
            e.relative_position_norm,
            e.relative_orientation_norm,
        ]
    )


def minimum_jerk(tau: float, duration: float) -> tuple[float, float, float]:
    """Quintic s(τ) and its first two time derivatives (1/s, 1/s²)."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    sd = 30 * tau**2 * (1 - tau) ** 2 / duration
    sdd = 60 * tau * (1 - 3 * tau + 2 * tau**2) / duration**2
    return s, sd, sdd


def random_state(robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.q_standing, 0.1 * rng.normal(size=robot.nv))
    return q, 0.5 * rng.normal(size=robot.nv)


# ---------------------------------------------------------------------- construction
def test_construction_validates_input(robot, tools):
    standing(robot)
    with pytest.raises(InputError, match="two different end-effector frames"):
        ECTSTask(robot, "l_hand", "l_hand", Mode.parallel())
    with pytest.raises(UnknownFrameError, match="known frames"):
        ECTSTask(robot, "l_hand", "no_such_hand", Mode.parallel())
    with pytest.raises(InvalidModeError, match="valid ECTS modes"):
        ECTSTask(robot, "l_hand", "r_hand", "blended:1.4")
    with pytest.raises(InvalidModeError, match=r"tasks\.Mode"):
        ECTSTask(robot, "l_hand", "r_hand", (0.4, 0.0))
    with pytest.raises(InvalidModeError, match="unknown ECTS mode 'diagonal'"):
        ECTSTask(robot, "l_hand", "r_hand", "diagonal")
    with pytest.raises(InvalidParameterError, match="kp"):
        ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), kp_relative=-1.0)
    with pytest.raises(InvalidParameterError, match="absolute orientation kd must be finite"):
        ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), kd_absolute_orientation=np.nan)
    with pytest.raises(InvalidParameterError, match="weight"):
        ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), weight=-2.0)
    with pytest.raises(ShapeError, match=r"tool_1 of task 'bad' has shape \(2,\)"):
        ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), tool_1=[0.0, 0.1], name="bad")
    with pytest.raises(InputError, match="SE\\(3\\)"):
        ECTSTask(robot, "l_hand", "r_hand", "parallel", tool_2=pin.SE3(2 * np.eye(3), np.zeros(3)))
    assert not robot.has_frame("bad.tool_1")
    task = ECTSTask(robot, "l_hand", "r_hand", "serial:right")
    assert task.mode == Mode.serial("right")
    assert task.frames == ("l_hand", "r_hand")


def test_gains_per_part_and_orientation_overrides(robot):
    standing(robot)
    task = ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        Mode.parallel(),
        kp_absolute=100.0,
        kp_relative=[1, 2, 3, 4, 5, 6],
        kp_absolute_orientation=25.0,
        kd_relative_orientation=7.0,
    )
    np.testing.assert_array_equal(task.kp, [100] * 3 + [25] * 3 + [1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(
        task.kd, [20] * 3 + [10] * 3 + list(2 * np.sqrt([1, 2, 3])) + [7] * 3
    )


def test_tool_frames_are_rigid_offsets_and_reused(robot, tools):
    standing(robot)
    task = make_task(robot, tools, Mode.parallel(), name="tooling")
    assert task.frames == ("tooling.tool_1", "tooling.tool_2")
    H1, H2 = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
    T1 = robot.frame_placement(task.frames[0])
    T2 = robot.frame_placement(task.frames[1])
    assert T1.isApprox(H1 * pin.SE3(np.eye(3), tools["tool_1"]), 1e-12)
    assert T2.isApprox(H2 * tools["tool_2"], 1e-12)
    angle = np.linalg.norm(pin.log3(T1.rotation.T @ T2.rotation))
    assert angle == pytest.approx(0.5, abs=1e-9)
    n_frames = robot.model.nframes
    again = make_task(robot, tools, Mode.orthogonal(), name="tooling")
    assert robot.model.nframes == n_frames and again.frame_indices == task.frame_indices
    with pytest.raises(InputError, match="another name"):
        ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), tool_1=[0.0, 0.0, 0.2], name="tooling")
    ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), tool_2=[0.0, 0.0, 0.1], name="half")
    with pytest.raises(InputError, match="another name"):  # checked before any frame is added
        ECTSTask(
            robot,
            "l_hand",
            "r_hand",
            Mode.parallel(),
            tool_1=[0.0, 0.0, 0.1],
            tool_2=[0.0, 0.0, 0.2],
            name="half",
        )
    assert not robot.has_frame("half.tool_1")


def test_masks_by_name_list_and_booleans(robot, tools):
    q, v = random_state(robot, 1)
    robot.update(q, v)
    full = make_task(robot, tools, Mode.parallel())
    A = full.jacobian()
    rel_o = make_task(robot, tools, Mode.parallel(), mask="relative_orientation")
    assert rel_o.dim == 3
    np.testing.assert_array_equal(rel_o.rows().A, A[9:12])
    both = make_task(robot, tools, Mode.parallel(), mask=["absolute_position", "relative"])
    assert both.dim == 9
    np.testing.assert_array_equal(both.rows().A, A[np.r_[0:3, 6:12]])
    bools = make_task(robot, tools, Mode.parallel(), mask=[True] * 3 + [False] * 9)
    np.testing.assert_array_equal(bools.rows().A, A[:3])
    assert set(ECTS_MASKS) >= {"absolute", "relative", "relative_orientation", "position"}
    with pytest.raises(InvalidParameterError, match="valid masks"):
        make_task(robot, tools, Mode.parallel(), mask="elbows")
    with pytest.raises(ShapeError, match=r"mask has shape \(6,\), expected \(12,\)"):
        make_task(robot, tools, Mode.parallel(), mask=[True] * 6)
    with pytest.raises(InvalidParameterError, match="keeps no row"):
        make_task(robot, tools, Mode.parallel(), mask=[False] * 12)
    e = rel_o.errors()
    assert e.absolute_position_norm == 0.0 and e.position_norm == 0.0
    assert e.relative_orientation_norm == pytest.approx(np.linalg.norm(e.relative_orientation))
    with pytest.raises(InvalidParameterError, match="parts"):
        e.norm("elbow")


# ---------------------------------------------------------------------- rows and differences
@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_rows_are_C_times_the_stacked_jacobians(robot, tools, mode):
    q, v = random_state(robot, 2)
    robot.update(q, v)
    task = make_task(robot, tools, mode)
    i1, i2 = task.frame_indices
    J = np.vstack([robot.frame_jacobian(i1), robot.frame_jacobian(i2)])
    d = np.concatenate([robot.frame_drift(i1), robot.frame_drift(i2)])
    rows = task.rows()
    np.testing.assert_allclose(rows.A, mode.C @ J, rtol=0, atol=1e-14)
    np.testing.assert_allclose(rows.b, task.desired_acceleration() - mode.C @ d, atol=1e-12)
    np.testing.assert_allclose(task.velocity(), rows.A @ v, atol=1e-12)


@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_errors_agree_with_the_position_level_variables(robot, tools, mode):
    q, v = random_state(robot, 8)
    robot.update(q, v)
    task = make_task(robot, tools, mode)
    ref_a = pin.SE3(pin.exp3(np.array([0.2, -0.1, 0.3])), np.array([0.3, 0.1, 0.9]))
    ref_r = pin.SE3(pin.exp3(np.array([0.0, 0.4, 0.1])), np.array([0.0, -0.3, 0.05]))
    task.set_absolute_reference(ref_a)
    task.set_relative_reference(ref_r)
    Ma, Mr = task.absolute_pose(), task.relative_pose()
    E = ev.relative_error_axes(robot.frame_placement(task.frame_indices[0]).rotation, mode)
    expected = np.concatenate(
        [
            ref_a.translation - Ma.translation,
            pin.log3(ref_a.rotation @ Ma.rotation.T),
            ref_r.translation - Mr.translation,
            E @ pin.log3(ref_r.rotation @ Mr.rotation.T),
        ]
    )
    np.testing.assert_allclose(task.errors().vector(), expected, atol=1e-13)
    np.testing.assert_allclose(task.error(), expected, atol=1e-13)
    a_twist, r_twist = task.absolute_twist(), task.relative_twist()
    np.testing.assert_allclose(np.concatenate([a_twist, r_twist]), task.jacobian() @ v, atol=1e-12)


def _variables(task) -> tuple[pin.SE3, pin.SE3, np.ndarray]:
    return task.absolute_pose().copy(), task.relative_pose().copy(), task.velocity().copy()


def _fd_check(robot, task, q0, v0) -> tuple[np.ndarray, np.ndarray]:
    """Per-part relative errors of A q̇ and of the drift against central differences along
    q(t) = q₀ ⊕ t v₀ (so q̈ = 0)."""
    h, hd = 1e-6, 1e-5

    def at(t):
        robot.update(pin.integrate(robot.model, q0, t * v0), v0)
        return _variables(task)

    Map, Mrp, _ = at(h)
    Mam, Mrm, _ = at(-h)
    _, _, vel_p = at(hd)
    _, _, vel_m = at(-hd)
    robot.update(q0, v0)
    vel, drift = task.velocity().copy(), task.drift().copy()
    E = ev.relative_error_axes(robot.frame_placement(task.frame_indices[0]).rotation, task.mode)
    fd_vel = np.concatenate(
        [
            (Map.translation - Mam.translation) / (2 * h),
            pin.log3(Map.rotation @ Mam.rotation.T) / (2 * h),
            (Mrp.translation - Mrm.translation) / (2 * h),
            E @ pin.log3(Mrp.rotation @ Mrm.rotation.T) / (2 * h),
        ]
    )
    fd_drift = (vel_p - vel_m) / (2 * hd)

    def rel(a, b):
        return np.array(
            [
                np.linalg.norm(a[k : k + 3] - b[k : k + 3]) / np.linalg.norm(b[k : k + 3])
                for k in (0, 3, 6, 9)
            ]
        )

    return rel(fd_vel, vel), rel(fd_drift, drift)


@pytest.mark.parametrize("exact", [False, True], ids=["paper", "exact"])
@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_velocity_and_drift_match_finite_differences(robot, tools, mode, exact):
    task = make_task(robot, tools, mode, exact_orientation=exact)
    for seed in (3, 4):
        q0, v0 = random_state(robot, seed)
        vel_err, drift_err = _fd_check(robot, task, q0, v0)
        # linear parts and relative orientation: exact in every mode
        assert vel_err[[0, 2, 3]].max() <= 1e-6, vel_err
        # drift = d/dt (A q̇) at q̈ = 0, for every row of both forms
        assert drift_err.max() <= 1e-6, drift_err
        if exact or mode.alpha in (0.0, 1.0):
            assert vel_err[1] <= 1e-6, vel_err
        else:  # the paper's absolute angular velocity along a motion whose relative axis turns
            assert vel_err[1] > 1e-3, vel_err


def test_paper_form_is_exact_on_the_robot_when_the_relative_axis_is_fixed(robot):
    """Move the base and only the last joint of arm 2, with tool 1 turned so that R₁ᵀR₂ is a
    rotation about that joint's axis: the relative rotation keeps its axis."""
    standing(robot)
    jid = robot.model.getJointId("arm_right_7_joint")
    iv = robot.model.joints[jid].idx_v
    a_w = robot.frame_jacobian("r_hand")[3:, iv]
    R_l, R_r = robot.frame_placement("l_hand").rotation, robot.frame_placement("r_hand").rotation
    R1 = pin.exp3(-0.8 * a_w) @ R_r
    tool_1 = pin.SE3(R_l.T @ R1, np.array([0.0, 0.0, -0.1]))
    rng = np.random.default_rng(5)
    v0 = np.zeros(robot.nv)
    v0[:6] = 0.3 * rng.normal(size=6)
    v0[iv] = 1.0
    for mode in (Mode.parallel(), Mode.blended(0.3)):
        task = ECTSTask(robot, "l_hand", "r_hand", mode, tool_1=tool_1, name="fixed_axis")
        phi = pin.log3(task.relative_pose().rotation)
        assert np.linalg.norm(phi) == pytest.approx(0.8, abs=1e-9)
        vel_err, drift_err = _fd_check(robot, task, robot.q_standing.copy(), v0)
        assert vel_err.max() <= 1e-6, vel_err
        assert drift_err.max() <= 1e-6, drift_err


# ---------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("mode", MODES, ids=IDS)
def test_talos_converges_to_a_target_5cm_20deg_away_in_every_mode(robot, tools, mode):
    q, v = standing(robot)
    task = make_task(robot, tools, mode, kp_absolute=400.0, kp_relative=400.0)
    stack = make_stack(robot, task)
    solver = wbc.GaussSolver(prioritized=True)
    Ma, Mr = task.absolute_reference.pose, task.relative_reference.pose
    turn_a = pin.exp3(np.deg2rad(20.0) * np.array([0.6, 0.0, 0.8]))
    turn_r = pin.exp3(np.deg2rad(20.0) * np.array([0.0, 0.6, 0.8]))
    task.set_absolute_reference(
        pin.SE3(turn_a @ Ma.rotation, Ma.translation + np.array([0.03, 0.0, 0.04]))
    )
    task.set_relative_reference(
        pin.SE3(Mr.rotation @ turn_r, Mr.translation + np.array([0.0, 0.04, -0.03]))
    )
    start = part_norms(task)
    np.testing.assert_allclose(start, [0.05, np.deg2rad(20), 0.05, np.deg2rad(20)], rtol=1e-9)
    for _ in range(600):
        robot.update(q, v)
        q, v = step(robot, q, v, solver.solve(robot, stack).qdd)
    robot.update(q, v)
    e = task.errors()
    assert e.position_norm < 1e-4, part_norms(task)
    assert e.orientation_norm < 1e-4, part_norms(task)


def _switching_run(robot, tools, reseed: str, ticks: int):
    """parallel → serial(left) at 0.3 s → orthogonal at 0.6 s; each phase moves one variable
    3 cm by a 0.25 s minimum-jerk trajectory from the re-seeded reference, then holds."""
    phases = [
        (0, Mode.parallel(), "relative", np.array([0.0, 0.03, 0.0])),
        (300, Mode.serial("left"), "absolute", np.array([0.02, 0.0, 0.02])),
        (600, Mode.orthogonal(), "relative", np.array([0.0, 0.0, 0.03])),
    ]
    q, v = standing(robot)
    task = make_task(robot, tools, Mode.parallel(), kp_absolute=100.0, kp_relative=100.0)
    stack = make_stack(robot, task)
    solver = wbc.GaussSolver(prioritized=True)
    taus, errors, before, after = [], [], [], []
    phase, start = -1, None
    for k in range(ticks):
        robot.update(q, v)
        if phase + 1 < len(phases) and k == phases[phase + 1][0]:
            phase += 1
            if phase > 0:
                before.append(part_norms(task))
                task.set_mode(phases[phase][1], reseed=reseed)
                after.append(part_norms(task))
            start = (
                task.absolute_reference
                if phases[phase][2] == "absolute"
                else (task.relative_reference)
            )
        k0, _, part, d = phases[phase]
        s, sd, sdd = minimum_jerk((k - k0) * DT / 0.25, 0.25)
        pose = start.pose.copy()
        pose.translation = start.pose.translation + s * d
        twist, acc = np.r_[sd * d, 0, 0, 0], np.r_[sdd * d, 0, 0, 0]
        if part == "absolute":
            task.set_absolute_reference(pose, twist, acc)
        else:
            task.set_relative_reference(pose, twist, acc)
        errors.append(part_norms(task))
        res = solver.solve(robot, stack)
        taus.append(res.tau.copy())
        q, v = step(robot, q, v, res.qdd)
    return np.array(taus), np.array(errors), np.array(before), np.array(after)


def test_switching_sequence_keeps_errors_and_torques_continuous(robot, tools):
    taus, errors, before, after = _switching_run(robot, tools, "state", 900)
    jumps = np.abs(np.diff(taus, axis=0)).max(axis=1)  # jumps[k − 1]: from tick k − 1 to k
    switch = np.array([300, 600]) - 1
    others = np.delete(jumps, switch)
    assert jumps[switch].max() <= 2.0 * others.max(), (jumps[switch], others.max())
    # no step in the task error: it restarts from zero, from a tracking error well under 0.1 mm
    assert np.all(after <= before + 1e-12), (before, after)
    assert before.max() < 1e-4 and after.max() < 1e-12
    assert errors.max() < 1e-4  # position (m) and orientation (rad) tracking, all phases


def test_naive_switch_without_reseeding_jumps(robot, tools):
    """The control experiment: keeping the reference numbers makes the switch a step."""
    taus, _, before, after = _switching_run(robot, tools, "none", 302)
    jumps = np.abs(np.diff(taus, axis=0)).max(axis=1)
    assert jumps[299] > 10.0 * np.delete(jumps, 299).max()
    assert after.max() > 0.1 and before.max() < 1e-4  # p_a jumps from mid-point to hand 1


# ---------------------------------------------------------------------- switching API
def test_state_reseed_zeroes_errors_and_maps_rates(robot, tools):
    q, v = random_state(robot, 6)
    robot.update(q, v)
    task = make_task(robot, tools, Mode.parallel())
    Ma = task.absolute_pose()
    Ma.translation += 0.05
    task.set_absolute_reference(Ma, twist=np.r_[0.1, 0, 0, 0, 0, 0.2])
    task.set_relative_reference(task.relative_pose(), twist=np.r_[0, 0.3, 0, 0.1, 0, 0])
    old_twist = np.concatenate([task.absolute_reference.twist, task.relative_reference.twist])
    task.set_mode(Mode.serial("right"))
    assert task.mode == Mode.serial("right") and task.ramp is None
    np.testing.assert_allclose(task.error(), np.zeros(12), atol=1e-14)
    new_twist = np.concatenate([task.absolute_reference.twist, task.relative_reference.twist])
    np.testing.assert_allclose(
        new_twist, Mode.serial("right").C @ Mode.parallel().T @ old_twist, atol=1e-15
    )


@pytest.mark.parametrize(
    "target", [Mode.orthogonal(), Mode.serial("left"), Mode.blended(0.8)], ids=lambda m: m.name
)
def test_goal_reseed_keeps_the_end_effector_goals(robot, tools, target):
    q, v = random_state(robot, 7)
    robot.update(q, v)
    task = make_task(robot, tools, Mode.parallel())
    Ma, Mr = task.absolute_pose(), task.relative_pose()
    task.set_absolute_reference(
        pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.0])) @ Ma.rotation, Ma.translation + 0.02)
    )
    task.set_relative_reference(
        pin.SE3(Mr.rotation @ pin.exp3(np.array([0.0, 0.0, 0.3])), Mr.translation - 0.01)
    )
    goals = ev.hand_poses(task.absolute_reference.pose, task.relative_reference.pose, task.mode)
    task.set_mode(target, reseed="goal")
    new = ev.hand_poses(task.absolute_reference.pose, task.relative_reference.pose, target)
    assert new[0].isApprox(goals[0], 1e-12) and new[1].isApprox(goals[1], 1e-12)


def test_set_mode_validates_its_arguments(robot, tools):
    standing(robot)
    task = make_task(robot, tools, Mode.parallel())
    with pytest.raises(InvalidParameterError, match="needs the current time"):
        task.set_mode(Mode.orthogonal(), duration=0.2)
    with pytest.raises(InvalidParameterError, match=">= 0"):
        task.set_mode(Mode.orthogonal(), duration=-0.2, t=0.0)
    with pytest.raises(InvalidParameterError, match="state, goal, none"):
        task.set_mode(Mode.orthogonal(), reseed="keep")
    with pytest.raises(InvalidParameterError, match="ramp"):
        task.set_mode(Mode.orthogonal(), duration=0.2, t=0.0, reseed="none")
    with pytest.raises(InvalidModeError, match=r"mode must be a tasks\.Mode or a mode name"):
        task.set_mode((0.5, 0.0))
    with pytest.raises(InvalidParameterError, match="finite"):
        task.update_time(float("nan"))
    scaled = np.eye(4)
    scaled[:3, :3] *= 2.0
    with pytest.raises(InputError, match="SE\\(3\\)"):
        task.set_absolute_reference(scaled)
    with pytest.raises(ShapeError, match=r"relative reference of task .* twist has shape \(3,\)"):
        task.set_relative_reference(task.relative_pose(), twist=np.zeros(3))
    assert task.mode == Mode.parallel()


@pytest.mark.parametrize(
    ("start", "target"),
    [
        (Mode.parallel(), Mode.serial("left")),
        (Mode.orthogonal(), Mode.parallel()),  # β switches at the start of the ramp
        (Mode.parallel(), Mode.orthogonal()),  # β switches at its end
    ],
    ids=["parallel-serial", "orthogonal-parallel", "parallel-orthogonal"],
)
def test_alpha_ramp_during_motion_keeps_torques_continuous(robot, tools, start, target):
    """The hands move toward a goal 3 cm away while α ramps over 0.1 s (goals kept)."""
    q, v = standing(robot)
    task = make_task(
        robot, tools, start, kp_absolute=100.0, kp_relative=100.0, exact_orientation=True
    )
    stack = make_stack(robot, task)
    solver = wbc.GaussSolver(prioritized=True)
    Ma = task.absolute_reference.pose
    task.set_absolute_reference(pin.SE3(Ma.rotation, Ma.translation + np.array([0, 0, 0.03])))
    taus, alphas = [], []
    for k in range(220):
        t = k * DT
        robot.update(q, v)
        task.update_time(t)
        if k == 100:
            task.set_mode(target, duration=0.1, t=t, reseed="goal")
        alphas.append(task.mode.alpha)
        res = solver.solve(robot, stack)
        taus.append(res.tau.copy())
        q, v = step(robot, q, v, res.qdd)
    assert task.mode == target and task.ramp is None
    assert alphas[100] == start.alpha and alphas[201] == target.alpha
    assert min(alphas[100:200]) >= min(start.alpha, target.alpha)
    jumps = np.abs(np.diff(np.array(taus), axis=0)).max(axis=1)
    assert jumps[99:201].max() <= 2.0 * jumps[50:99].max(), (
        jumps[99:201].max(),
        jumps[50:99].max(),
    )
