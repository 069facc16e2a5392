"""The closed form with held rows, completed until it meets every row
(``wbc.solvers.constrained_form.closed_form_meeting_rows``), against an independent reference:
quadprog on the same problem with the rows as inequalities."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog

from wbc.solvers.constrained_form import closed_form_meeting_rows, closed_form_with_rows

NV, NC = 14, 12


def _problem(seed: int):
    """A level over q̈ of full column rank and held rows that, with the base rows, fix the forces:
    the closed form of any held set is unique. Four inequality rows on x, two of which the
    closed form with the held rows alone breaks."""
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((NV, NV))
    M = X @ X.T + NV * np.eye(NV)
    h, Jc = rng.standard_normal(NV), rng.standard_normal((NC, NV))
    A, b = rng.standard_normal((NV + 3, NV)), rng.standard_normal(NV + 3)
    CA = np.hstack([np.zeros((NC - 6, NV)), rng.standard_normal((NC - 6, NC))])
    CA /= np.linalg.norm(CA, axis=1, keepdims=True)
    held = (CA, rng.standard_normal(NC - 6))
    cf = closed_form_with_rows(M, h, Jc, [(A, b)], held, engine="python")
    x = np.concatenate([cf.qdd, cf.f])
    C = rng.standard_normal((4, NV + NC))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    upper = C @ x + np.array([-0.3, -0.2, 5.0, 5.0])  # the first two broken by the closed form
    lower = np.full(4, -np.inf)
    return M, h, Jc, [(A, b)], held, (C, lower, upper)


def _quadprog(M, h, Jc, levels, held, rows) -> np.ndarray:
    """The optimum of the level over the base rows, the held rows and the inequality rows."""
    (A, b), (CA, bA), (C, _, upper) = levels[0], held, rows
    E = np.vstack([np.hstack([M[:6], -Jc[:, :6].T]), CA])
    e = np.concatenate([-h[:6], bA])
    U, s, Vt = np.linalg.svd(E)
    x0 = Vt[: len(s)].T @ ((U.T @ e) / s)
    Z = Vt[len(s) :].T  # x = x0 + Z y, q̈ part of full rank
    B = A @ Z[:NV]
    r = b - A @ x0[:NV]
    y = quadprog.solve_qp(B.T @ B, B.T @ r, -(C @ Z).T, -(upper - C @ x0), 0)[0]
    return x0 + Z @ y


@pytest.mark.parametrize("seed", range(4))
def test_completed_closed_form_is_the_inequality_constrained_optimum(seed):
    M, h, Jc, levels, held, rows = _problem(seed)
    x_ref = _quadprog(M, h, Jc, levels, held, rows)
    C, _, upper = rows
    assert np.max(C @ x_ref - upper) <= 1e-9

    def solve(hr):
        return closed_form_with_rows(M, h, Jc, levels, hr, engine="python")

    plain = solve(held)
    assert np.max(C @ np.concatenate([plain.qdd, plain.f]) - upper) > 0.1  # it breaks rows
    done = closed_form_meeting_rows(solve, held, rows, x_ref, 1e-8)
    x = np.concatenate([done.form.qdd, done.form.f])
    assert done.feasible and 1 <= len(done.added) <= 2
    assert set(done.added) <= {0, 1}  # only rows that bind
    assert np.max(C @ x - upper) <= 1e-9
    assert np.linalg.norm(x - x_ref) <= 1e-9 * max(1.0, np.linalg.norm(x_ref))
    assert all(abs(m) <= 1e-9 for m in done.margins)  # each met at the reference's point


def test_nothing_is_added_when_the_closed_form_meets_every_row():
    M, h, Jc, levels, held, (C, lower, upper) = _problem(7)
    loose = (C, lower, upper + 10.0)

    def solve(hr):
        return closed_form_with_rows(M, h, Jc, levels, hr, engine="python")

    plain = solve(held)
    x = np.concatenate([plain.qdd, plain.f])
    done = closed_form_meeting_rows(solve, held, loose, x, 1e-8)
    assert done.feasible and done.added == [] and done.margins == []
    assert np.array_equal(done.form.qdd, plain.qdd)


def test_until_stops_adding_rows():
    M, h, Jc, levels, held, rows = _problem(1)

    def solve(hr):
        return closed_form_with_rows(M, h, Jc, levels, hr, engine="python")

    start = _quadprog(M, h, Jc, levels, held, rows)
    done = closed_form_meeting_rows(solve, held, rows, start, 1e-8, lambda form: True)
    assert done.added == [] and not done.feasible  # the plain closed form, which breaks rows
    full = closed_form_meeting_rows(solve, held, rows, start, 1e-8)
    assert full.added and full.feasible
