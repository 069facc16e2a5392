"""The prioritized closed form against an independent lexicographic reference.

The reference solves the priorities as successive equality-constrained least-squares problems
with scipy, from the task rows and pinocchio's M and h only: level k minimizes its weighted
residual ‖W_k^½ (A_k q̈ − b_k)‖ over the accelerations that keep every higher level's rows at
their optimal values A_j q̈ = A_j q̈_j* (a null-space parametrization by ``scipy.linalg.null_space``
and ``scipy.linalg.lstsq``); among what is left, Gauss's principle picks the acceleration closest
to a = −M⁻¹h in the metric M. None of the solver's kernels (Cholesky coordinates, pivoted QR,
stacked levels) is used.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla
from fdcheck import random_state, rel_err

import wbc
from tasks import CoMTask, ContactTask, FrameTask, PostureTask

#: Relative rank threshold of the reference's null spaces (the solver's default rcond).
RCOND = 1e-9


def lexicographic_reference(robot, levels) -> tuple[np.ndarray, list[float]]:
    """q̈ and the weighted residual norm per level, by successive constrained least squares.

    Args:
        robot: The robot, updated to the state of the rows.
        levels: Per level, the tasks' ``TaskRows``.
    """
    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, robot.q)
    M = np.triu(M) + np.triu(M, 1).T
    a = np.linalg.solve(M, -pin.nonLinearEffects(model, data, robot.q, robot.v))
    nv = model.nv
    x_p, N = np.zeros(nv), np.eye(nv)  # feasible set so far: {x_p + N y}
    norms = []
    for rows in levels:
        A = np.vstack([np.sqrt(r.weight) * r.A for r in rows])
        b = np.concatenate([np.sqrt(r.weight) * r.b for r in rows])
        AN = A @ N
        # Directions of A's rows left by the higher levels, counted from RCOND × ‖A‖_F on (a
        # level that repeats a higher one leaves only round-off, which must not be inverted).
        top = np.linalg.norm(AN, 2) if AN.size else 0.0
        tol = RCOND * np.linalg.norm(A)
        if top > tol:
            y = sla.lstsq(AN, b - A @ x_p, cond=tol / top)[0]
            x_p = x_p + N @ y
            N = N @ sla.null_space(AN, rcond=tol / top)
        norms.append(float(np.linalg.norm(A @ x_p - b)))
    if N.shape[1]:  # Gauss's principle on what the levels leave free
        y = np.linalg.solve(N.T @ M @ N, N.T @ M @ (a - x_p))
        x_p = x_p + N @ y
    return x_p, norms


def _hand_task(robot, frame, rng, name=None):
    """A frame task toward a random nearby pose, with random reference rates and gains."""
    task = FrameTask(robot, frame, kp=rng.uniform(10, 100), weight=rng.uniform(0.1, 10), name=name)
    goal = robot.frame_placement(frame) * pin.exp6(rng.normal(0, 0.1, 6))
    task.set_reference(goal, rng.normal(size=6), rng.normal(size=6))
    return task


def _stacks(robot, rng):
    """Feasible and conflicting stacks: contacts on top, then tasks that cannot all be met."""
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    com = CoMTask(robot, weight=rng.uniform(0.5, 2.0))
    com.set_reference(robot.com + rng.normal(0, 0.02, 3))
    hands = [_hand_task(robot, f, rng) for f in ("l_hand", "r_hand")]
    rival = _hand_task(robot, "l_hand", rng, name="l_hand_rival")  # conflicts with hands[0]
    posture = PostureTask(robot, weight=rng.uniform(0.01, 1.0))
    return {
        "three levels": [feet, [com, *hands], [posture]],
        "conflict in level 2": [feet, [com, hands[0], rival], [hands[1]], [posture]],
        "conflict across levels": [feet, [hands[0]], [rival, com], [hands[1]]],
    }


@pytest.mark.parametrize("seed", range(3))
def test_prioritized_closed_form_equals_the_lexicographic_reference(any_robot, seed):
    robot = any_robot
    rng = np.random.default_rng(900 + seed)
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    for label, levels in _stacks(robot, rng).items():
        rows = [[t.rows() for t in level] for level in levels]
        expected, norms = lexicographic_reference(robot, rows)
        for method in ("qr", "svd"):
            result = wbc.GaussSolver(method=method).solve(robot, wbc.Stack(levels))
            assert rel_err(result.qdd, expected) <= 1e-8, (label, method)
            for diag, norm in zip(result.levels, norms, strict=True):
                scale = max(1.0, norm)
                assert abs(diag.residual_norm - norm) <= 1e-7 * scale, (label, method, diag.index)
        conflicted = {"conflict in level 2": 1, "conflict across levels": 2}.get(label)
        if conflicted is not None:  # the conflict is real: that level is not met exactly
            assert norms[conflicted] > 1e-3, label


def test_the_reference_sees_priorities(talos):
    """A lower level never buys its residual with a higher level's: swapping the two
    conflicting levels changes which one is met, in the reference and in the solver alike."""
    rng = np.random.default_rng(5)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    feet = [ContactTask(talos, "l_sole"), ContactTask(talos, "r_sole")]
    first = _hand_task(talos, "l_hand", rng)
    second = _hand_task(talos, "l_hand", rng, name="other")
    for order in ([feet, [first], [second]], [feet, [second], [first]]):
        rows = [[t.rows() for t in level] for level in order]
        expected, norms = lexicographic_reference(talos, rows)
        assert norms[1] <= 1e-9 * max(1.0, float(np.linalg.norm(rows[1][0].b)))
        assert norms[2] > 1e-3
        result = wbc.GaussSolver().solve(talos, wbc.Stack(order))
        assert rel_err(result.qdd, expected) <= 1e-8
