"""The Task base class: the PD attractor and the masked rows, written once for every task."""

from __future__ import annotations

import numpy as np
import pytest
from fdcheck import random_state

from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, PostureTask
from wbc.errors import InvalidParameterError, ShapeError
from wbc.task import PDGains, Task, TaskTerms, pd_gains, pose_gains


def _moving_state(robot, seed: int) -> None:
    q, v, _ = random_state(robot, np.random.default_rng(seed), spread=0.05)
    robot.update(q, 0.3 * v)


def _tasks(robot):
    hands = ("arm_left_7_link", "arm_right_7_link")
    frame = FrameTask(robot, hands[0], kp=[10, 20, 30, 40, 50, 60], kd=3.0, mask="position")
    com = CoMTask(robot, kp=25.0, mask="xy")
    posture = PostureTask(robot, kp=4.0)
    contact = ContactTask(robot, "l_sole", kp=30.0)
    ects = ECTSTask(robot, *hands, "blended:0.3", kp_absolute=50.0, kp_relative=[7.0] * 6)
    return frame, com, posture, contact, ects


def _feedforward(task, rng) -> None:
    """Non-zero reference velocities and accelerations where the task takes them."""
    if isinstance(task, FrameTask):
        task.set_reference(task.reference_pose, rng.standard_normal(6), rng.standard_normal(6))
    elif isinstance(task, (CoMTask, PostureTask)):
        ref = task.reference_position if isinstance(task, CoMTask) else task.reference_q
        n = task.full_dim
        task.set_reference(ref, rng.standard_normal(n), rng.standard_normal(n))
    elif isinstance(task, ECTSTask):
        a, r = task.absolute_reference, task.relative_reference
        task.set_absolute_reference(a.pose, rng.standard_normal(6), rng.standard_normal(6))
        task.set_relative_reference(r.pose, rng.standard_normal(6), rng.standard_normal(6))


def _explicit_rows(task) -> tuple[np.ndarray, np.ndarray]:
    """A and b by the PD formula, from the task's separate accessors and its reference numbers."""
    v_d, a_d = np.zeros(task.full_dim), np.zeros(task.full_dim)
    if isinstance(task, FrameTask):
        v_d, a_d = task.reference_twist, task.reference_acceleration
    elif isinstance(task, (CoMTask, PostureTask)):
        v_d, a_d = task.reference_velocity, task.reference_acceleration
    elif isinstance(task, ECTSTask):
        a, r = task.absolute_reference, task.relative_reference
        v_d = np.concatenate([a.twist, r.twist])
        a_d = np.concatenate([a.acceleration, r.acceleration])
    x_des = a_d + task.kd * (v_d - task.velocity()) + task.kp * task.error()
    keep = task.mask
    return task.jacobian()[keep], (x_des - task.drift())[keep]


@pytest.mark.parametrize("seed", [0, 1])
def test_rows_equal_the_explicit_pd_formula(talos, seed):
    rng = np.random.default_rng(100 + seed)
    tasks = _tasks(talos)
    _moving_state(talos, seed)
    for task in tasks:
        _feedforward(task, rng)
        A, b = _explicit_rows(task)
        rows = task.rows()
        np.testing.assert_allclose(rows.A, A, rtol=0, atol=1e-12, err_msg=task.name)
        np.testing.assert_allclose(rows.b, b, rtol=1e-12, atol=1e-10, err_msg=task.name)
        assert np.linalg.norm(rows.b) > 1e-3  # the state moves: b is not trivially zero
        full = task.desired_acceleration()
        np.testing.assert_allclose(full[task.mask] - task.drift()[task.mask], b, atol=1e-10)


def test_the_attractor_formula_term_by_term(talos):
    """ẍ_des = ẍ_d + K_d (ẋ_d − ẋ) + K_p e with hand-picked numbers, and zero feed-forward."""
    task = PostureTask(talos)
    task.set_gains(PDGains(np.full(talos.na, 4.0), np.full(talos.na, 0.5)))
    n = talos.na
    terms = TaskTerms(
        np.zeros((n, talos.nv)),
        np.zeros(n),
        np.full(n, 2.0),
        np.full(n, 3.0),
        np.full(n, 1.0),
        np.full(n, 7.0),
    )
    np.testing.assert_array_equal(task.attractor(terms), np.full(n, 7.0 + 0.5 * (1 - 2) + 12.0))
    still = terms._replace(reference_velocity=None, reference_acceleration=None)
    np.testing.assert_array_equal(task.attractor(still), np.full(n, -1.0 + 12.0))


class _SpringTask(Task):
    """A user task written against the base contract: a 1-D spring on one joint."""

    def __init__(self, robot, joint: int, target: float):
        super().__init__(robot, "spring", 1.0, np.ones(1, dtype=bool))
        self.set_gains(pd_gains(9.0, None, 1, "spring"))
        self.joint, self.target = joint, target

    def jacobian(self):
        J = np.zeros((1, self.robot.nv))
        J[0, 6 + self.joint] = 1.0
        return J

    def drift(self):
        return np.zeros(1)

    def error(self):
        return np.array([self.target - self.robot.q[7 + self.joint]])


class _OwnLawTask(_SpringTask):
    """A user task that keeps a law of its own (no gains): ẍ_des = 5."""

    def desired_acceleration(self):
        return np.array([5.0])


def test_user_tasks_get_the_attractor_or_keep_their_own_law(talos):
    _moving_state(talos, 3)
    spring = _SpringTask(talos, 2, 0.4)
    q_j, v_j = talos.q[9], talos.v[8]
    rows = spring.rows()
    np.testing.assert_allclose(rows.b, [9.0 * (0.4 - q_j) - 6.0 * v_j], rtol=1e-14)
    assert rows.A[0, 8] == 1.0 and np.count_nonzero(rows.A) == 1
    assert _OwnLawTask(talos, 2, 0.4).rows().b.tolist() == [5.0]


def test_pose_gains_override_the_orientation_rows_only():
    g = pose_gains(100.0, None, 25.0, None, "task 'hand'")
    np.testing.assert_array_equal(g.kp, [100.0] * 3 + [25.0] * 3)
    np.testing.assert_array_equal(g.kd, [20.0] * 3 + [10.0] * 3)
    g = pose_gains([1, 2, 3, 4, 5, 6], 1.5, None, [7, 8, 9], "task 'hand'")
    np.testing.assert_array_equal(g.kp, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(g.kd, [1.5] * 3 + [7, 8, 9])
    with pytest.raises(InvalidParameterError, match="task 'hand' orientation kp"):
        pose_gains(1.0, None, -1.0, None, "task 'hand'")
    with pytest.raises(ShapeError, match=r"task 'hand' kd has shape \(2,\)"):
        pose_gains(1.0, [1.0, 2.0], None, None, "task 'hand'")


def test_frame_and_ects_tasks_parse_orientation_gains_the_same_way(talos):
    hands = ("arm_left_7_link", "arm_right_7_link")
    frame = FrameTask(talos, hands[0], kp=80.0, kp_orientation=20.0, kd_orientation=3.0)
    ects = ECTSTask(
        talos,
        *hands,
        "parallel",
        kp_absolute=80.0,
        kp_absolute_orientation=20.0,
        kd_absolute_orientation=3.0,
        kp_relative=80.0,
        kp_relative_orientation=20.0,
        kd_relative_orientation=3.0,
    )
    np.testing.assert_array_equal(ects.kp, np.tile(frame.kp, 2))
    np.testing.assert_array_equal(ects.kd, np.tile(frame.kd, 2))


def test_the_custom_task_page_runs_and_prints_what_it_says(capsys):
    """docs/custom-tasks.md: its Python example runs and prints the output shown below it."""
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[2] / "docs" / "custom-tasks.md"
    text = page.read_text(encoding="utf-8")
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    (shown,) = re.findall(r"```text\n(.*?)```", text, re.S)
    exec(compile(code, str(page), "exec"), {"__name__": "custom_tasks_example"})
    assert capsys.readouterr().out == shown


def test_a_task_keeps_its_own_copy_of_the_gains(talos):
    kp = np.array([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    task = FrameTask(talos, "l_hand", kp=kp, kp_orientation=5.0)
    kp[:] = -1.0  # the caller reuses its array
    np.testing.assert_array_equal(task.kp, [10.0, 20.0, 30.0, 5.0, 5.0, 5.0])
