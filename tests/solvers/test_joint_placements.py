"""Joint placements read in place from pinocchio's data, the copying fallback, and the split
of the self-collision stage's cost (distances, rows) and its distance count."""

from __future__ import annotations

import numpy as np
import pytest
from fdcheck import random_state

import robots
from wbc.solvers.limits import collision_rows
from wbc.solvers.limits import joint_placements as jp

#: (margin m, influence m, k_p 1/s², k_d 1/s, a_b m/s²): LimitConfig's defaults, and a wide
#: influence so that every pair gets a row.
PARAMS = [(0.02, 0.1, 100.0, 20.0, 10.0), (0.0, 100.0, 1.0, 1.0, 10.0)]


def _expected(data) -> np.ndarray:
    """Each joint's rotation (column-major) and position, straight from pinocchio's SE3s."""
    return np.array(
        [np.concatenate([M.rotation.reshape(-1, order="F"), M.translation]) for M in data.oMi]
    )


@pytest.fixture(scope="module")
def talos():
    robot = robots.load("talos", geometry=False)
    scm = robots.attach_self_collision(robot)
    return robot, scm


def test_the_view_follows_every_update_without_a_copy(talos):
    robot, _ = talos
    reader = jp.JointPlacements(np.arange(robot.model.njoints))
    rng = np.random.default_rng(4)
    first = None
    for _ in range(3):
        q, v, _ = random_state(robot, rng, spread=1.0)
        robot.update(q, v)
        rows = reader.rows(robot.data)
        assert reader.in_place
        first = rows if first is None else first
        assert rows is first  # one view, read again at every state
        np.testing.assert_array_equal(rows, _expected(robot.data))
    assert not rows.flags.writeable


def test_the_copy_fallback_reads_the_requested_joints(talos, monkeypatch):
    robot, scm = talos
    monkeypatch.setattr(jp, "_in_place_view", lambda data: None)
    joints = np.unique(scm.parent_joints)
    reader = jp.JointPlacements(joints)
    q, v, _ = random_state(robot, np.random.default_rng(5), spread=1.0)
    robot.update(q, v)
    rows = reader.rows(robot.data)
    assert not reader.in_place
    np.testing.assert_array_equal(rows[joints], _expected(robot.data)[joints])
    others = np.setdiff1d(np.arange(robot.model.njoints), joints)
    assert not rows[others].any()


@pytest.mark.parametrize("params", PARAMS)
def test_kernel_rows_are_the_same_read_in_place_or_copied(talos, monkeypatch, params):
    robot, scm = talos
    q, v, _ = random_state(robot, np.random.default_rng(6), spread=1.2)
    robot.update(q, v)
    scm.placements = jp.JointPlacements(np.unique(scm.parent_joints))
    in_place = collision_rows(robot, scm, *params)
    assert scm.placements.in_place
    monkeypatch.setattr(jp, "_in_place_view", lambda data: None)
    scm.placements = jp.JointPlacements(np.unique(scm.parent_joints))
    copied = collision_rows(robot, scm, *params)
    assert not scm.placements.in_place
    assert in_place.labels == copied.labels and in_place.labels
    for what in ("J", "lower", "drift", "distance", "rate"):
        np.testing.assert_array_equal(getattr(in_place, what), getattr(copied, what))


@pytest.mark.parametrize("engine", ["kernel", "python"])
def test_the_cost_splits_into_distances_and_rows(talos, engine):
    robot, scm = talos
    if engine == "python":
        from wbc.solvers.limits import SelfCollisionModel

        pairs = [tuple(label.split("|")) for label in scm.labels]
        scm = SelfCollisionModel(robot.model, scm.geometry, pairs=pairs, engine="python")
    q, v, _ = random_state(robot, np.random.default_rng(7), spread=1.0)
    robot.update(q, v)
    rows = collision_rows(robot, scm, *PARAMS[1])
    assert rows.distance_seconds > 0.0 and rows.rows_seconds > 0.0
    assert rows.distance_seconds + rows.rows_seconds == pytest.approx(rows.seconds, rel=1e-9)
    # capsules: every candidate pair's distance is computed, none through coal
    assert rows.pair_distances == rows.candidates == scm.n_pairs and rows.queries == 0
