"""What a hostile user can do to the Scheduler, and what it must answer.

Free fall in the closed form (the base rows of the dynamics first), a contact change that would
empty the stack, tasks built on another robot, absurd but finite states, user tasks that raise or
return the wrong shape, bad stacks and masks, time going backwards. Every command is checked
against pinocchio's ABA with the torques and contact forces it sends.
"""

from __future__ import annotations

import numpy as np
import pytest
from forward_check import aba_error

import robots
import wbc
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, Mode, PostureTask
from wbc.errors import (
    InvalidParameterError,
    RobotMismatchError,
    ShapeError,
    StackError,
    StateBoundError,
    TaskError,
)
from wbc.robot import MAX_SPEED
from wbc.task import Task

G = np.array([0.0, 0.0, -9.81])


def _rest(robot):
    return robot.q_standing.copy(), np.zeros(robot.nv)


def _issue_stack(robot):
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    middle = [CoMTask(robot, mask="xy"), ECTSTask(robot, "l_hand", "r_hand", Mode.blended(0.5))]
    return wbc.Stack([feet, middle, [PostureTask(robot)]])


# ---------------------------------------------------------------------- free fall
@pytest.mark.parametrize("solvers", [("gauss",), ("gauss", "hqp")])
def test_free_fall_command_is_what_the_robot_can_do(hubo, solvers):
    q, v = _rest(hubo)
    v[6:] = 0.3
    stack = _issue_stack(hubo)
    sched = wbc.Scheduler(hubo, stack, solvers=solvers)
    sched.step(q, v, 0.0)
    sched.remove_contact("l_sole")
    sched.remove_contact("r_sole")
    cmd = sched.step(q, v, 0.01)
    assert not stack.contacts and cmd.forces == {}
    assert cmd.warnings == []
    assert cmd.results["gauss"].split_residual <= 1e-9
    np.testing.assert_allclose(hubo.Jcom @ cmd.qdd + hubo.com_drift, G, atol=1e-9)
    assert aba_error(hubo, q, v, cmd, stack) <= 1e-9
    if cmd.agreement is not None:
        assert cmd.agreement.verdict == "agree", str(cmd.agreement)


# ---------------------------------------------------------------------- stuck scheduler
def test_removing_the_last_task_is_refused_when_asked(hubo):
    q, v = _rest(hubo)
    stack = wbc.Stack([[ContactTask(hubo, "l_sole")]])
    sched = wbc.Scheduler(hubo, stack, solvers=("gauss",))
    sched.step(q, v, 0.0)
    with pytest.raises(StackError, match="'l_sole' would leave the stack empty"):
        sched.remove_contact("l_sole")
    assert not sched.transitions
    for k in range(1, 4):  # the scheduler goes on
        assert sched.step(q, v, 0.01 * k).warnings == []
    sched.remove_contact("l_sole", replace_with=FrameTask(hubo, "l_sole", name="l_foot"))
    sched.step(q, v, 0.05)
    assert [t.name for t in stack] == ["l_foot"]


def test_removals_already_asked_for_count(hubo):
    stack = wbc.Stack([[ContactTask(hubo, "l_sole"), ContactTask(hubo, "r_sole")]])
    sched = wbc.Scheduler(hubo, stack, solvers=("gauss",))
    sched.remove_contact("l_sole", transition=0.1)
    with pytest.raises(StackError, match="would leave the stack empty"):
        sched.remove_contact("r_sole")
    assert list(sched.transitions) == ["l_sole"]


def test_a_change_that_can_no_longer_apply_is_dropped_with_a_warning(hubo):
    q, v = _rest(hubo)
    stack = wbc.Stack([[ContactTask(hubo, "l_sole"), ContactTask(hubo, "r_sole")], [CoMTask(hubo)]])
    sched = wbc.Scheduler(hubo, stack, solvers=("gauss",))
    sched.step(q, v, 0.0)
    sched.remove_contact("l_sole")
    stack.remove("l_sole")  # by hand, behind the scheduler's back
    cmd = sched.step(q, v, 0.01)
    assert any("contact change of 'l_sole' dropped" in w for w in cmd.warnings)
    assert not sched.transitions
    assert sched.step(q, v, 0.02).warnings == []


# ---------------------------------------------------------------------- another robot
def test_tasks_on_another_robot_instance_are_rejected(hubo):
    other = robots.load("hubo2plus", geometry=False)
    stack = wbc.Stack([[ContactTask(other, "l_sole")], [CoMTask(other, name="com_a")]])
    with pytest.raises(RobotMismatchError, match=r"'l_sole'.*another Robot instance"):
        wbc.Scheduler(hubo, stack, solvers=("gauss",))
    with pytest.raises(RobotMismatchError, match="task 'com_b'"):
        wbc.Stack([[ContactTask(hubo, "l_sole")], [CoMTask(other, name="com_b")]])
    mine = wbc.Stack([[ContactTask(hubo, "l_sole")], [CoMTask(hubo)]])
    with pytest.raises(RobotMismatchError, match="task 'posture'"):
        mine.add(PostureTask(other), 1)
    assert [t.name for t in mine] == ["l_sole", "com"]
    sched = wbc.Scheduler(hubo, mine, solvers=("gauss",))
    with pytest.raises(RobotMismatchError, match="'r_sole'"):
        sched.add_contact(ContactTask(other, "r_sole"))
    with pytest.raises(RobotMismatchError, match="'l_foot'"):
        sched.remove_contact("l_sole", replace_with=FrameTask(other, "l_sole", name="l_foot"))
    assert not sched.transitions


def test_tasks_of_another_model_are_rejected(hubo, talos):
    stack = wbc.Stack([[ContactTask(hubo, "l_sole")], [PostureTask(hubo)]])
    with pytest.raises(RobotMismatchError, match=r"'l_sole'.*another robot model"):
        wbc.Scheduler(talos, stack, solvers=("gauss",))


# ---------------------------------------------------------------------- absurd states
@pytest.mark.parametrize("speed", [1e6, 1e160])
def test_absurd_speeds_are_refused_at_the_boundary(hubo, speed):
    q, _ = _rest(hubo)
    sched = wbc.Scheduler(hubo, _issue_stack(hubo), solvers=("gauss", "hqp"))
    with pytest.raises(StateBoundError, match=r"v\[0\] = .* \|v_i\| <= 1000"):
        sched.step(q, np.full(hubo.nv, speed), 0.0)
    with pytest.raises(StateBoundError, match=r"q\[7\]"):
        hubo.check_state(np.where(np.arange(hubo.nq) == 7, 1e5, q), np.zeros(hubo.nv))


@pytest.mark.parametrize("solvers", [("gauss",), ("gauss", "hqp"), ("gauss", "qp")])
def test_command_at_the_speed_bound_respects_the_torque_limits(hubo, solvers):
    q, _ = _rest(hubo)
    v = np.full(hubo.nv, MAX_SPEED)
    stack = _issue_stack(hubo)
    sched = wbc.Scheduler(hubo, stack, solvers=solvers)
    cmd = sched.step(q, v, 0.0)
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
    assert np.all(cmd.tau <= hubo.tau_max) and np.all(cmd.tau >= hubo.tau_min)
    raw = cmd.results[cmd.source].tau
    over = bool(np.any(raw > hubo.tau_max + 1e-6) or np.any(raw < hubo.tau_min - 1e-6))
    assert over == any("torques clipped to the limits" in w for w in cmd.warnings)
    assert over == (cmd.source == "gauss")  # a QP meets the limits itself here
    assert aba_error(hubo, q, v, cmd, stack) <= 1e-6


def test_closed_form_torques_are_clipped_and_the_command_stays_consistent(talos):
    """A closed form alone does not know the limits: what goes out is clipped, and q̈, f are
    what the clipped τ gives with the feet held."""
    q, v = _rest(talos)
    hand = FrameTask(talos, "l_hand", kp=400.0)
    goal = talos.frame_placement("l_hand").copy()
    goal.translation += [0.3, 0.2, 0.3]
    hand.set_reference(goal)
    feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
    stack = wbc.Stack([feet, [hand], [PostureTask(talos)]])
    lo, hi = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        talos.set_torque_limits(0.05 * lo, 0.05 * hi)
        cmd = wbc.Scheduler(talos, stack, solvers=("gauss",)).step(q, v, 0.0)
        raw = cmd.results["gauss"].tau
        assert np.any(raw > talos.tau_max) or np.any(raw < talos.tau_min)
        assert np.all(cmd.tau <= talos.tau_max) and np.all(cmd.tau >= talos.tau_min)
        np.testing.assert_array_equal(cmd.tau, np.clip(raw, talos.tau_min, talos.tau_max))
    finally:
        talos.set_torque_limits(lo, hi)
    assert any("torques clipped" in w and "recomputed" in w for w in cmd.warnings)
    assert aba_error(talos, q, v, cmd, stack) <= 1e-9
    for name in ("l_sole", "r_sole"):  # the feet held: their rows are met
        row = next(r for level in stack.rows() for r in level if r.name == name)
        assert np.linalg.norm(row.residual(cmd.qdd)) <= 1e-6


# ---------------------------------------------------------------------- user tasks
class _UserTask(Task):
    """A custom task whose Jacobian and right-hand side come from callables."""

    def __init__(self, robot, name, jacobian, rhs, dim=3):
        super().__init__(robot, name, 1.0, np.ones(dim, dtype=bool))
        self._jacobian, self._rhs = jacobian, rhs

    def jacobian(self):
        return self._jacobian(self.robot)

    def drift(self):
        return np.zeros(self.full_dim)

    def desired_acceleration(self):
        return self._rhs(self.robot)

    def error(self):
        return np.zeros(self.full_dim)


def _stack_with(robot, task):
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    return wbc.Stack([feet, [CoMTask(robot), task], [PostureTask(robot)]])


@pytest.mark.parametrize(
    ("jacobian", "rhs", "what"),
    [
        (lambda r: np.zeros((3, r.nv + 1)), lambda r: np.zeros(3), "Jacobian"),
        (lambda r: np.zeros((2, r.nv)), lambda r: np.zeros(3), "Jacobian"),
        (lambda r: np.zeros((3, r.nv)), lambda r: np.zeros(4), "desired acceleration"),
    ],
)
def test_a_wrong_shape_is_a_typed_error_naming_the_task(talos, jacobian, rhs, what):
    q, v = _rest(talos)
    stack = _stack_with(talos, _UserTask(talos, "mine", jacobian, rhs))
    sched = wbc.Scheduler(talos, stack, solvers=("gauss", "hqp"))
    with pytest.raises(ShapeError, match=f"{what} of task 'mine' has shape"):
        sched.step(q, v, 0.0)
    with pytest.raises(ShapeError, match="task 'mine'"):
        stack.rows()


def test_a_task_that_raises_is_left_out_with_a_warning(talos):
    q, v = _rest(talos)

    def divide(robot):  # a Python int division by zero: ZeroDivisionError
        return np.full(3, robot.nv / (robot.nv - robot.nv))

    stack = _stack_with(talos, _UserTask(talos, "mine", lambda r: np.zeros((3, r.nv)), divide))
    cmd = wbc.Scheduler(talos, stack, solvers=("gauss", "hqp")).step(q, v, 0.0)
    assert any("'mine' left out this tick: ZeroDivisionError" in w for w in cmd.warnings)
    assert np.all(np.isfinite(cmd.tau)) and aba_error(talos, q, v, cmd, stack) <= 1e-9
    strict = wbc.Scheduler(talos, stack, solvers=("gauss", "hqp"), strict=True)
    with pytest.raises(TaskError, match="task 'mine' failed: ZeroDivisionError"):
        strict.step(q, v, 0.0)
    with pytest.raises(TaskError, match="'mine'") as info:
        stack.rows()
    assert isinstance(info.value.__cause__, ZeroDivisionError)


# ---------------------------------------------------------------------- time
def test_time_going_backwards_is_rejected_until_reset(talos):
    q, v = _rest(talos)
    sched = wbc.Scheduler(talos, wbc.Stack([[CoMTask(talos)], [PostureTask(talos)]]), "gauss")
    sched.step(q, v, 1.0)
    sched.step(q, v, 1.0)  # the same tick again is fine
    with pytest.raises(InvalidParameterError, match="before the last tick's t = 1 s"):
        sched.step(q, v, 0.5)
    sched.reset()
    assert sched.step(q, v, 0.0).t == 0.0


def test_reset_is_refused_while_a_contact_ramps(talos):
    q, v = _rest(talos)
    feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
    sched = wbc.Scheduler(talos, wbc.Stack([feet, [PostureTask(talos)]]), "gauss")
    sched.step(q, v, 0.0)
    sched.remove_contact("l_sole", transition=0.1)
    with pytest.raises(InvalidParameterError, match="contact changes are in progress"):
        sched.reset()


def test_ramping_out_the_last_contact_keeps_the_command_consistent(hubo):
    """Gauss alone, one foot left and ramped out: at scale 0 that foot may carry no force, so
    the closed form's base force cannot be put on it; q̈ and the forces then come from forward
    dynamics with the torques sent (the ramped-out foot not held), and a warning says so."""
    q, v = _rest(hubo)
    stack = _issue_stack(hubo)
    sched = wbc.Scheduler(hubo, stack, solvers=("gauss",))
    sched.step(q, v, 0.0)
    sched.remove_contact("l_sole")
    sched.step(q, v, 0.01)
    sched.remove_contact("r_sole", transition=0.02)
    seen = []
    for k in range(2, 8):
        cmd = sched.step(q, v, 0.01 * k)
        assert aba_error(hubo, q, v, cmd, stack) <= 1e-9
        assert np.all(cmd.tau <= hubo.tau_max) and np.all(cmd.tau >= hubo.tau_min)
        seen.append(cmd.ramps.get("r_sole"))
        if cmd.ramps.get("r_sole") == 0.0:
            assert any("could not carry the base force" in w for w in cmd.warnings)
            np.testing.assert_array_equal(cmd.forces["r_sole"], 0.0)
    assert 0.0 in seen and not stack.contacts
    np.testing.assert_allclose(hubo.Jcom @ cmd.qdd + hubo.com_drift, G, atol=1e-9)
