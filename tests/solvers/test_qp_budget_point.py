"""The point a budget-cut cascade sends: moved toward the tick's closed form inside the free
directions and every row (:func:`wbc.solvers.qp.solver.toward_point`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from wbc.solvers.qp.solver import TIGHT, toward_point


def _cut_cascade(seed: int, tight_rows: int):
    """A feasible point x of 12 unknowns, a free basis Z (5 orthonormal columns), 20 unit rows
    (``tight_rows`` of them at their upper bound at x), and a target far outside the rows."""
    rng = np.random.default_rng(seed)
    n, p, m = 12, 5, 20
    Z, _ = np.linalg.qr(rng.standard_normal((n, p)))
    C = rng.standard_normal((m, n))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    x = rng.standard_normal(n)
    cx = C @ x
    lo, hi = cx - rng.uniform(0.1, 1.0, m), cx + rng.uniform(0.1, 1.0, m)
    hi[:tight_rows] = cx[:tight_rows]
    target = x + 10.0 * rng.standard_normal(n)
    return SimpleNamespace(x=x, Z=Z, Cn=C, ln=lo, un=hi), target


@pytest.mark.parametrize("tight_rows", [0, 2, 4])
@pytest.mark.parametrize("seed", range(8))
def test_the_move_keeps_rows_and_stays_in_the_free_directions(seed, tight_rows):
    cas, target = _cut_cascade(seed, tight_rows)
    x = toward_point(cas, target)
    step = x - cas.x
    # in the span of Z: what the certified stages fixed is kept
    assert np.linalg.norm(step - cas.Z @ (cas.Z.T @ step)) <= 1e-12 * max(1.0, np.linalg.norm(step))
    cx = cas.Cn @ x
    assert np.all(cx >= cas.ln - 1e-12) and np.all(cx <= cas.un + 1e-12)
    # the rows at their bound stay there (the move slides along them)
    assert np.all(np.abs(cx[:tight_rows] - cas.un[:tight_rows]) <= TIGHT)
    # it gets closer to the target (the ratio test stops it at a row, not before)
    assert np.linalg.norm(x - target) < np.linalg.norm(cas.x - target)
    assert np.any(np.abs(cx - cas.un) <= 1e-9) or np.any(np.abs(cx - cas.ln) <= 1e-9)


def test_a_target_inside_the_rows_is_reached_in_the_free_directions():
    cas, _ = _cut_cascade(0, 0)
    u = np.ones(cas.x.shape[0])
    outside = u - cas.Z @ (cas.Z.T @ u)  # a part outside the span, which must not be followed
    target = cas.x + cas.Z @ np.full(cas.Z.shape[1], 1e-3) + outside
    x = toward_point(cas, target)
    want = cas.x + cas.Z @ np.full(cas.Z.shape[1], 1e-3)
    assert np.allclose(x, want, atol=1e-12)


def test_nothing_free_or_a_bad_target_leaves_the_point():
    cas, target = _cut_cascade(1, 0)
    assert toward_point(SimpleNamespace(**{**vars(cas), "Z": cas.Z[:, :0]}), target) is cas.x
    assert toward_point(cas, np.full_like(target, np.nan)) is cas.x
    assert toward_point(cas, target[:-1]) is cas.x
