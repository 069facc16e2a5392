"""What the QP's non-binding tick keeps or defers: lazy result fields, the closed form's level
numbers, and the limit builder's per-layout state (bounds templates, rotation views).

References: the same quantities computed directly (the task residuals A q̈ − b, the closed form's
``levels`` records, a fresh :class:`LimitBuilder` at the same state).
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
from test_qp_shared import moving_stack

from wbc import GaussSolver, LimitConfig, QPSolver
from wbc.solvers.limits import ContactForceBounds, LimitBuilder, contact_infos
from wbc.solvers.qp.shared import level_numbers

LIMITS = LimitConfig(torque=True, friction=0.3)


def shared_result(robot):
    stack = moving_stack(robot, levels=False)
    rows = stack.rows()
    g = GaussSolver(prioritized=False).solve(robot, stack, rows)
    res = QPSolver(LIMITS).solve(robot, stack, rows, closed_form=g)
    assert res.info.get("unconstrained") == "closed_form"
    return stack, rows, g, res


def test_residuals_of_a_shared_point_are_computed_when_read(talos):
    """The residuals of a point taken from the closed form are left to the first read, and
    then are A q̈ − b per task and the level's weighted norm."""
    _, rows, _, res = shared_result(talos)
    assert "residuals" not in vars(res) and "level_residuals" not in vars(res)
    sq = 0.0
    for r in rows[0]:
        expected = r.A @ res.qdd - r.b
        np.testing.assert_allclose(res.residuals[r.name], expected, rtol=1e-10, atol=1e-10)
        sq += r.weight * float(expected @ expected)
    assert np.isclose(res.level_residuals[0], np.sqrt(sq), rtol=1e-10)
    assert "residuals" in vars(res)


def test_lazy_result_copies_and_pickles_with_values(talos):
    """A copy or a pickle of the result holds the values, equal to the original's."""
    _, _, _, res = shared_result(talos)
    for other in (pickle.loads(pickle.dumps(res)), copy.copy(res)):
        assert "_lazy" not in vars(other)
        assert set(other.residuals) == set(res.residuals)
        for name, value in res.residuals.items():
            np.testing.assert_array_equal(other.residuals[name], value)
        assert other.level_residuals == res.level_residuals


def test_level_numbers_are_the_levels_records(talos):
    """The numbers read from the compiled closed form's table are its ``levels`` records'."""
    stack = moving_stack(talos, levels=False)
    for prioritized in (False, True):
        g = GaussSolver(prioritized=prioritized).solve(talos, stack)
        numbers = level_numbers(g)
        records = [
            (d.rank, d.truncated, d.damping, d.residual_norm, d.null_space_dim) for d in g.levels
        ]
        assert numbers == records
        python = GaussSolver(prioritized=prioritized, engine="python").solve(talos, stack)
        assert [n[:3] for n in level_numbers(python)] == [n[:3] for n in numbers]


def test_builder_follows_the_state_and_the_ramps(talos):
    """One builder over ticks at other states, with a ramp on one tick only, gives the rows
    and bounds of a fresh builder at each tick: the cached rotations follow the robot, and a
    ramp's bounds do not stay in the layout's templates."""
    stack = moving_stack(talos, levels=False)
    builder = LimitBuilder(LIMITS)
    rng = np.random.default_rng(3)
    q0 = talos.q_standing.copy()
    ramp = {"l_sole": ContactForceBounds(f_max=50.0, scale=0.5)}
    for k in range(4):
        q = q0.copy()
        q[7:] += 0.05 * rng.standard_normal(talos.nv - 6)
        talos.update(q, np.zeros(talos.nv))
        rows = stack.rows()
        contact_rows = [r for level in rows for r in level if r.is_contact]
        Jc = np.concatenate([r.A for r in contact_rows])
        contacts = contact_infos(stack, contact_rows)
        bounds = ramp if k == 1 else None
        ineq = builder.build(talos, contacts, Jc, bounds)
        fresh = LimitBuilder(LIMITS).build(talos, contacts, Jc, bounds)
        np.testing.assert_array_equal(ineq.C, fresh.C)
        np.testing.assert_array_equal(ineq.lower, fresh.lower)
        np.testing.assert_array_equal(ineq.upper, fresh.upper)
        assert ineq.names == fresh.names
