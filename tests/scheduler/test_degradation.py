"""Graceful degradation inside the loop: singular states, infeasible limits, NaN rows.

Measured quantities: the Scheduler's τ (finite, within the torque limits when the QP reports a
solve), the closed form's rank / σ diagnostics, the QP's fallback flags, the ECTS absolute
orientation near a relative rotation of π (finite rows, continuous error), and that
``Scheduler.step`` holds instead of raising unless ``strict=True``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from forward_check import aba_error

import wbc
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, Mode, PostureTask
from tasks import ects_task as ects_module
from wbc.errors import SolverError
from wbc.task import Task

#: Row margin (N·m) on a torque bound the QP reports as met.
TAU_TOL = 1e-6

ARM_JOINTS = {
    "talos": [f"arm_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 8)],
    "hubo2plus": [f"{s}{j}" for s in "LR" for j in ("SP", "SR", "SY", "EP", "WY", "WP")],
}


@pytest.fixture(params=["talos", "hubo"])
def robot(request):
    """Talos and Hubo II+ in turn (fresh copies)."""
    return request.getfixturevalue(request.param)


def _set(robot, q: np.ndarray, joint: str, value: float) -> None:
    q[robot.model.joints[robot.model.getJointId(joint)].idx_q] = value


def _stretched(robot) -> np.ndarray:
    """Standing legs, every arm joint at 0: both arms straight (elbow singularity)."""
    q = robot.q_standing.copy()
    for j in ARM_JOINTS[robot.name]:
        _set(robot, q, j, 0.0)
    return q


def _assert_within_limits(robot, cmd) -> None:
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
    assert all(np.all(np.isfinite(f)) for f in cmd.forces.values())
    if not cmd.agreement.qp_fallback:
        assert np.all(cmd.tau <= robot.tau_max + TAU_TOL)
        assert np.all(cmd.tau >= robot.tau_min - TAU_TOL)


def _diagnostics_finite(res) -> None:
    for d in res.levels:
        assert 0 <= d.rank <= d.rows
        assert math.isfinite(d.sigma_min) and math.isfinite(d.sigma_min_all)
        assert math.isfinite(d.residual_norm)


def test_stretched_arms_reaching_out_of_reach_give_bounded_torques(robot):
    q = _stretched(robot)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    hands = []
    for frame in ("l_hand", "r_hand"):
        task = FrameTask(robot, frame, kp=400.0, mask="position")
        goal = robot.frame_placement(frame).copy()
        goal.translation += [0.0, 0.0, -0.3]  # along the straight arm, 0.3 m out of reach
        task.set_reference(goal)
        hands.append(task)
    stack = wbc.Stack([feet, [CoMTask(robot), *hands], [PostureTask(robot)]])
    sched = wbc.Scheduler(robot, stack, ("gauss", "hqp"), torque_limits=True, friction=0.6)
    for k in range(20):  # a few ticks of closed loop pushing into the singularity
        cmd = sched.step(q, v, k * 1e-3)
        _assert_within_limits(robot, cmd)
        gauss = cmd.results["gauss"]
        assert np.all(np.isfinite(gauss.tau))
        _diagnostics_finite(gauss)
        v = v + cmd.qdd * 1e-3
        q = pin.integrate(robot.model, q, v * 1e-3)
    assert cmd.agreement.verdict in ("agree", "explained")


def test_coincident_hands_for_the_relative_task(robot):
    """Tool points of both hands at the same point (their mid-point): p_r = 0, R_r = I."""
    q = robot.q_standing.copy()
    robot.update(q, np.zeros(robot.nv))
    Ml, Mr = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
    mid = 0.5 * (Ml.translation + Mr.translation)
    tools = [pin.SE3(M.rotation.T, M.rotation.T @ (mid - M.translation)) for M in (Ml, Mr)]
    ects = ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        Mode.parallel(),
        tool_1=tools[0],
        tool_2=tools[1],
        kp_absolute=400.0,
        kp_relative=400.0,
        exact_orientation=True,
        name="coincident",
    )
    np.testing.assert_allclose(ects.relative_pose().translation, 0.0, atol=1e-12)
    np.testing.assert_allclose(ects.relative_pose().rotation, np.eye(3), atol=1e-12)
    target = ects.relative_reference.pose
    target.translation += [0.0, 0.02, 0.0]  # pull the coincident points apart
    ects.set_relative_reference(target)
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    stack = wbc.Stack([feet, [CoMTask(robot), ects], [PostureTask(robot)]])
    sched = wbc.Scheduler(robot, stack, ("gauss", "hqp"), torque_limits=True, friction=0.6)
    cmd = sched.step(q, np.zeros(robot.nv), 0.0)
    _assert_within_limits(robot, cmd)
    _diagnostics_finite(cmd.results["gauss"])
    assert cmd.agreement.verdict in ("agree", "explained")
    assert ects.orientation_fallback is None


def test_redundant_rows_are_truncated_and_reported(talos):
    """ECTS (12 rows) and both hands' 6D tasks in one level: 24 rows of rank 12."""
    q = talos.q_standing.copy()
    talos.update(q, np.zeros(talos.nv))
    ects = ECTSTask(talos, "l_hand", "r_hand", Mode.parallel(), name="redundant")
    level = [ects, FrameTask(talos, "l_hand"), FrameTask(talos, "r_hand")]
    feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
    stack = wbc.Stack([feet, level, [PostureTask(talos)]])
    res = wbc.GaussSolver().solve(talos, stack)
    d = res.levels[1]
    assert (d.rows, d.rank) == (24, 12) and d.truncated == 12
    assert d.sigma_min > 1e-3 and d.sigma_min_all < 1e-9
    assert np.all(np.isfinite(res.tau))


def test_infeasible_limits_return_the_flagged_fallback(talos):
    """Every joint at its upper limit moving out at full speed pins each q̈ (joint-limit rows),
    which |τ| ≤ 1 N·m cannot produce: the Scheduler sends the QP's relaxed solution, flagged."""
    q = talos.q_standing.copy()
    q[7:] = talos.model.upperPositionLimit[7:]
    v = np.zeros(talos.nv)
    v[6:] = talos.model.velocityLimit[6:]
    lo, hi = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        talos.set_torque_limits(-np.ones(talos.na), np.ones(talos.na))
        feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
        stack = wbc.Stack([feet, [CoMTask(talos)], [PostureTask(talos)]])
        sched = wbc.Scheduler(talos, stack, ("gauss", "hqp"), torque_limits=True, joint_limits=True)
        cmd = sched.step(q, v, 0.0)
    finally:
        talos.set_torque_limits(lo, hi)
    qp = cmd.results["hqp"]
    assert qp.fallback and qp.status == "relaxed" and qp.relaxed
    assert cmd.agreement.verdict == "fallback" and cmd.agreement.qp_fallback
    assert cmd.agreement.reasons[0] == "QP status 'relaxed'"
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
    assert cmd.source == "hqp"


# ---------------------------------------------------------------------- ECTS near a rotation of π
def _pi_setup(robot, name: str):
    """An ECTS task whose relative rotation is Exp((π + Δ) m), Δ set by the right wrist joint."""
    wrist = {"talos": "arm_right_7_joint", "hubo2plus": "RWP"}[robot.name]
    q0 = robot.q_standing.copy()
    robot.update(q0, np.zeros(robot.nv))
    Rl = robot.frame_placement("l_hand").rotation.copy()
    Rr = robot.frame_placement("r_hand").rotation.copy()
    idx = robot.model.joints[robot.model.getJointId(wrist)].idx_q
    q1 = q0.copy()
    q1[idx] += 1e-6
    robot.update(q1, np.zeros(robot.nv))
    a = pin.log3(Rr.T @ robot.frame_placement("r_hand").rotation) / 1e-6  # wrist axis, hand axes
    a /= np.linalg.norm(a)
    m = Rl.T @ Rr @ a  # the same axis in l_hand axes
    Q = Rr.T @ Rl @ pin.exp3(math.pi * m)

    def q_at(delta: float) -> np.ndarray:
        q = q0.copy()
        q[idx] += delta
        return q

    robot.update(q_at(-0.2), np.zeros(robot.nv))
    task = ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        Mode.parallel(),
        tool_2=pin.SE3(Q, np.zeros(3)),
        kp_absolute=400.0,
        kp_relative=400.0,
        exact_orientation=True,
        name=name,
    )
    return task, q_at, m


def test_exact_orientation_through_a_relative_rotation_of_pi(robot):
    """Sweep the relative angle from π − 0.2 to π + 0.2 rad: finite rows, continuous R_a."""
    task, q_at, _ = _pi_setup(robot, "pi_sweep")
    errors, flags = [], []
    for delta in np.linspace(-0.2, 0.2, 401):  # 1 mrad per step, π itself included
        robot.update(q_at(delta), np.zeros(robot.nv))
        rows = task.rows()
        assert np.all(np.isfinite(rows.A)) and np.all(np.isfinite(rows.b))
        assert np.abs(rows.b).max() < 1e4
        errors.append(task.error()[3:6].copy())
        flags.append(task.orientation_fallback)
    theta = math.pi + np.linspace(-0.2, 0.2, 401)
    steps = np.linalg.norm(np.diff(errors, axis=0), axis=1)
    # R_a = R₁ Exp(½ φ) turns by ½ mrad per step; the principal slerp would jump by π/2.
    assert steps.max() < 2e-3
    near = np.abs(theta - math.pi) < ects_module.PI_MARGIN
    assert all(f is not None for f, n in zip(flags, near, strict=True) if n)
    assert flags[0] is None and flags[-1] == "branch"


def test_exact_orientation_at_pi_in_a_scheduler_tick(robot):
    task, q_at, _ = _pi_setup(robot, "pi_tick")
    q = q_at(0.0)  # exactly a half turn
    robot.update(q, np.zeros(robot.nv))
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    stack = wbc.Stack([feet, [CoMTask(robot), task], [PostureTask(robot)]])
    sched = wbc.Scheduler(robot, stack, ("gauss", "hqp"), torque_limits=True, friction=0.6)
    cmd = sched.step(q, np.zeros(robot.nv), 0.0)
    _assert_within_limits(robot, cmd)
    assert task.orientation_fallback == "near_pi"
    assert any("orientation fallback" in w for w in cmd.warnings)


# ---------------------------------------------------------------------- the Scheduler never raises
class _BrokenTask(Task):
    """A task whose rows turn non-finite (a stand-in for any numerical failure)."""

    def __init__(self, robot):
        super().__init__(robot, "broken", 1.0, np.ones(3, dtype=bool))

    def jacobian(self):
        return np.full((3, self.robot.nv), np.nan)

    def drift(self):
        return np.zeros(3)

    def desired_acceleration(self):
        return np.zeros(3)

    def error(self):
        return np.zeros(3)


def _broken_stack(robot):
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    return wbc.Stack([feet, [CoMTask(robot), _BrokenTask(robot)], [PostureTask(robot)]])


def test_a_non_finite_task_is_left_out_not_raised(talos):
    q, v = talos.q_standing.copy(), np.zeros(talos.nv)
    sched = wbc.Scheduler(talos, _broken_stack(talos), ("gauss", "hqp"), friction=0.6)
    cmd = sched.step(q, v, 0.0)
    assert np.all(np.isfinite(cmd.tau)) and cmd.source == "hqp"
    assert any("'broken' left out" in w for w in cmd.warnings)
    assert cmd.agreement.verdict in ("agree", "explained")
    strict = wbc.Scheduler(talos, _broken_stack(talos), ("gauss", "hqp"), strict=True)
    with pytest.raises(SolverError, match="broken"):
        strict.step(q, v, 0.0)


def test_no_finite_solver_holds_the_last_command(talos, monkeypatch):
    q, v = talos.q_standing.copy(), np.zeros(talos.nv)
    feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
    stack = wbc.Stack([feet, [CoMTask(talos)], [PostureTask(talos)]])
    sched = wbc.Scheduler(talos, stack, "gauss")
    first = sched.step(q, v, 0.0)

    def fail(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(sched.gauss, "solve", fail)
    held = sched.step(q, v, 1e-3)
    assert held.source == "hold"
    np.testing.assert_allclose(held.tau, np.clip(first.tau, talos.tau_min, talos.tau_max))
    # q̈ and forces are what the held τ produces with the feet held (here: standing still)
    assert aba_error(talos, q, v, held, stack) <= 1e-9
    assert np.linalg.norm(held.qdd) <= 1e-6
    assert any("holding" in w for w in held.warnings)
    sched.strict = True
    with pytest.raises(SolverError, match="closed form failed"):
        sched.step(q, v, 2e-3)


def test_the_limit_check_agrees_with_numpy_entry_by_entry():
    """The guard's compiled check (``_within``) says what the numpy expression says, NaN
    included (a NaN torque is never within its limits)."""
    from wbc.scheduler.guard import _within

    rng = np.random.default_rng(5)
    for _ in range(300):
        n = int(rng.integers(0, 6))
        lo, hi = -rng.uniform(0, 2, n), rng.uniform(0, 2, n)
        tau = rng.uniform(-2.5, 2.5, n)
        if n and rng.random() < 0.2:
            tau[rng.integers(n)] = rng.choice([np.nan, np.inf, -np.inf])
        if n and rng.random() < 0.2:
            tau[rng.integers(n)] = hi[0] if rng.random() < 0.5 else lo[-1]  # on a bound
        expected = bool(np.all(np.isfinite(tau)) and np.all((tau <= hi) & (tau >= lo)))
        assert _within(tau, lo, hi) == expected, (tau, lo, hi)
