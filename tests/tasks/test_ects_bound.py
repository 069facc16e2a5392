"""The ECTS rows bound once to the robot's data (``wbc._kernel.EctsRows``) and the references
kept in the task's parameter block: rebinding, copies, rejected inputs, atomic updates."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pinocchio as pin
import pytest

from scenarios.lower_body import ects_tracked
from tasks import ECTSTask, Mode
from tasks.ects_compiled import bound_rows, kernel_available
from wbc.errors import InputError, InvalidParameterError, ShapeError

pytestmark = pytest.mark.skipif(not kernel_available(), reason="the kernel is not built")


def _state(robot, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.q_standing, 0.3 * rng.normal(size=robot.nv))
    robot.update(q, 0.5 * rng.normal(size=robot.nv))


def _rows(task: ECTSTask) -> tuple[np.ndarray, np.ndarray]:
    A, b = np.full((task.dim, task.robot.nv), np.nan), np.full(task.dim, np.nan)
    task.write_rows(A, b)
    return A, b


def _python_rows(task: ECTSTask) -> tuple[np.ndarray, np.ndarray]:
    twin = copy.deepcopy(task)
    twin.robot = task.robot
    twin.engine = "python"
    return _rows(twin)


def _assert_close(x: tuple[np.ndarray, ...], y: tuple[np.ndarray, ...]) -> None:
    for a, b in zip(x, y, strict=True):
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())


def _task(robot, mode=None) -> ECTSTask:
    task = ECTSTask(robot, "l_hand", "r_hand", mode or Mode.parallel(), tool_1=[0.0, 0.0, -0.1])
    M = task.absolute_pose()
    task.set_absolute_reference(
        pin.SE3(M.rotation, M.translation + [0.02, 0.0, 0.01]), np.r_[0.1, 0, 0, 0, 0, 0.2]
    )
    return task


def test_bound_rows_follow_the_robot_data_and_equal_the_python_rows(talos):
    task = _task(talos)
    _state(talos, 1)
    bound = bound_rows(task)
    assert bound is not None and bound.rows == 12
    _assert_close(_rows(task), _python_rows(task))
    assert bound_rows(task) is bound  # bound once
    talos.add_frame("extra_point", "torso")  # rebuilds robot.data
    _state(talos, 2)
    assert bound_rows(task) is not bound
    _assert_close(_rows(task), _python_rows(task))


def test_copied_and_unpickled_tasks_bind_their_own_rows(talos):
    task = _task(talos, Mode.orthogonal())
    _state(talos, 3)
    expected = _rows(task)
    for twin in (copy.deepcopy(task), pickle.loads(pickle.dumps(task))):
        assert "_bound" not in twin.__dict__
        twin.robot = talos
        _assert_close(_rows(twin), expected)
        assert twin._refs.pose[0].base is twin._block  # its own block, not the original's


def test_bound_rows_reject_bad_shapes(talos):
    from wbc._kernel import EctsRows

    data, nv = talos.data, talos.nv
    M = data.oMf[1]
    cols = np.arange(nv, dtype=np.int64)
    good = dict(
        J=data.J, dJ=data.dJ, t1=M.translation, R1=M.rotation, cols1=cols,
        t2=M.translation, R2=M.rotation, cols2=cols, params=np.zeros(80),
        kept=np.empty(0, dtype=np.int64),
    )  # fmt: skip
    EctsRows(**good)
    for key, bad in (("dJ", np.zeros((5, nv))), ("params", np.zeros(79)), ("t2", np.zeros(4))):
        with pytest.raises(ShapeError):
            EctsRows(**{**good, key: bad})
    for key, bad in (("cols1", np.array([3, 2])), ("kept", np.array([12]))):
        with pytest.raises(InvalidParameterError):
            EctsRows(**{**good, key: np.asarray(bad, dtype=np.int64)})
    rows = EctsRows(**good)
    A, b, phi = np.zeros((12, nv)), np.zeros(12), np.zeros(3)
    assert rows.write(A, b, np.zeros(nv + 1), 0.5, 1.0, np.empty(0), phi) == 0  # v too long
    assert rows.write(A[:11], b[:11], np.zeros(nv), 0.5, 1.0, np.empty(0), phi) == 0


def test_a_refused_reference_leaves_the_reference_as_it_was(talos):
    task = _task(talos)
    before = task.absolute_reference
    M = pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([0.1, 0.2, 0.3]))
    with pytest.raises(InputError):
        task.set_absolute_reference(M, np.r_[0.0, 0, 0, 0, 0, np.nan])
    with pytest.raises(InputError):
        task.set_absolute_reference(M, None, np.zeros(5))
    after = task.absolute_reference
    assert np.array_equal(after.pose.homogeneous, before.pose.homogeneous)
    assert np.array_equal(after.twist, before.twist)
    task.set_absolute_reference(M)
    assert np.allclose(task.absolute_reference.pose.homogeneous, M.homogeneous)
    assert not task.absolute_reference.twist.any()


def test_tracked_errors_are_evaluated_once_per_state(talos, monkeypatch):
    task = _task(talos)
    calls = []
    errors = task.errors
    monkeypatch.setattr(task, "errors", lambda: calls.append(1) or errors())
    tracked = ects_tracked(task)
    a, r = tracked["ects.absolute"](), tracked["ects.relative"]()
    assert len(calls) == 1
    e = errors()
    assert a == (e.absolute_position_norm, e.absolute_orientation_norm)
    assert r == (e.relative_position_norm, e.relative_orientation_norm)
    M = task.relative_pose()
    task.set_relative_reference(pin.SE3(M.rotation, M.translation + 0.01))  # evaluated again
    tracked["ects.relative"]()
    _state(talos, 4)  # a new state: evaluated again
    tracked["ects.absolute"]()
    assert len(calls) == 3
