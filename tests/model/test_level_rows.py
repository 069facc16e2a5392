"""LevelRows: tasks write into one stacked pair per level; views, weights, failures."""

from __future__ import annotations

import numpy as np
import pytest

from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc.level_rows import collect_level, level_rows, one_level
from wbc.task import Task


@pytest.fixture()
def level(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    return [
        ContactTask(talos, "l_sole", weight=1e3),
        CoMTask(talos, kp=50.0, mask="xy"),
        FrameTask(talos, "r_hand", mask="position", weight=0.5),
        PostureTask(talos, weight=1e-2),
    ]


def _moving(talos, seed=0):
    rng = np.random.default_rng(seed)
    q = talos.q_standing.copy()
    q[7:] += 0.1 * rng.normal(size=talos.nv - 6)
    talos.update(q, 0.3 * rng.normal(size=talos.nv))


def test_stacked_rows_equal_each_tasks_rows(talos, level):
    _moving(talos)
    rows = collect_level(level, talos.nv)
    assert rows.A.shape == (6 + 2 + 3 + talos.na, talos.nv)
    k = 0
    for task, r in zip(level, rows, strict=True):
        alone = task.rows()
        assert (r.name, r.weight, r.is_contact) == (task.name, task.weight, task.is_contact)
        np.testing.assert_array_equal(r.A, alone.A)
        # the level's standard tasks form their frames' twist and drift from the joint
        # Jacobians (wbc.level_plan): equal to pinocchio's to round-off
        np.testing.assert_allclose(r.b, alone.b, rtol=1e-12, atol=1e-12)
        assert np.shares_memory(r.A, rows.A) and np.shares_memory(r.b, rows.b)
        np.testing.assert_array_equal(rows.A[k : k + task.dim], alone.A)
        k += task.dim


def test_weighted_rows_scale_by_root_weight(talos, level):
    _moving(talos, 1)
    rows = collect_level(level, talos.nv)
    A, b = rows.weighted()
    sw = np.concatenate([np.full(t.dim, np.sqrt(t.weight)) for t in level])
    np.testing.assert_allclose(A, rows.A * sw[:, None], rtol=1e-15)
    np.testing.assert_allclose(b, rows.b * sw, rtol=1e-15)
    assert rows.weighted()[0] is A  # computed once


def test_rows_of_an_earlier_tick_are_not_overwritten(talos, level):
    _moving(talos, 2)
    first = collect_level(level, talos.nv)
    kept = first.A.copy(), first.b.copy()
    _moving(talos, 3)
    second = collect_level(level, talos.nv)
    np.testing.assert_array_equal(first.A, kept[0])
    np.testing.assert_array_equal(first.b, kept[1])
    assert not np.array_equal(second.b, kept[1])


class _NaNTask(Task):
    def __init__(self, robot):
        super().__init__(robot, "nan", 1.0, np.ones(3, dtype=bool))

    def jacobian(self):
        return np.zeros((3, self.robot.nv))

    def drift(self):
        return np.zeros(3)

    def desired_acceleration(self):
        return np.array([0.0, np.nan, 0.0])

    def error(self):
        return np.zeros(3)


def test_a_non_finite_task_is_left_out_or_raises(talos, level):
    tasks = [level[0], _NaNTask(talos), level[1]]
    with pytest.raises(FloatingPointError, match="nan"):
        collect_level(tasks, talos.nv)
    failed = []
    rows = collect_level(tasks, talos.nv, lambda t, exc: failed.append((t.name, str(exc))))
    assert [r.name for r in rows] == [level[0].name, level[1].name]
    assert failed and failed[0][0] == "nan"
    assert rows.A.shape == (8, talos.nv) and np.isfinite(rows.A).all()
    np.testing.assert_array_equal(rows[1].A, level[1].rows().A)


def test_rows_given_one_by_one_are_stacked(talos, level):
    _moving(talos, 4)
    separate = [t.rows() for t in level]
    stacked = level_rows(separate, talos.nv)
    np.testing.assert_array_equal(stacked.A, np.vstack([r.A for r in separate]))
    assert level_rows(stacked, talos.nv) is stacked
    merged = one_level([separate[:2], separate[2:]], talos.nv)
    np.testing.assert_array_equal(merged.b, stacked.b)
    assert [r.name for r in merged] == [t.name for t in level]


def test_layout_is_built_once_and_follows_weights_and_contacts(talos, level):
    from wbc.level_rows import level_layout

    _moving(talos, 4)
    first = collect_level(level, talos.nv)
    second = collect_level(level, talos.nv)
    assert first.layout is second.layout  # one layout for every tick that has it
    sw = np.concatenate([np.full(t.dim, np.sqrt(t.weight)) for t in level])
    np.testing.assert_array_equal(first.layout.sqrt_weights, sw)
    np.testing.assert_array_equal(first.layout.contact_rows, np.arange(6))
    with pytest.raises(ValueError):
        first.layout.sqrt_weights[0] = 1.0  # shared: read-only
    level[1].set_weight(7.0)
    third = collect_level(level, talos.nv)
    assert third.layout is not first.layout
    assert third.layout.sqrt_weights[6] == pytest.approx(np.sqrt(7.0), rel=1e-15)
    # rows stacked one by one get the same layout as the collected ones
    stacked = level_rows(list(third), talos.nv)
    assert stacked.layout is third.layout
    assert level_layout(((3, 4.0, True),)).contact_rows.tolist() == [0, 1, 2]
