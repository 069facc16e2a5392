"""Degenerate vertices of a stage: the resolution on well-conditioned row subsets certifies, and
round-off of the start point cannot change what it returns."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from wbc.solvers.qp.active_set import correct_active_set
from wbc.solvers.qp.certificate import PRIMAL_TOL
from wbc.solvers.qp.degenerate import resolve_degenerate_vertex, with_margin


def sliver_cone(seed: int, eps: float):
    """A stage in 4 unknowns whose optimum is the apex y = 0 of a cone of six unit rows that
    lie in a 3-dimensional subspace up to ``eps`` along the fourth axis (friction rows after
    the stages above took most of the force's freedom), plus a box |y_i| ≤ 1 (inactive).
    H = I and g = −p with p a positive combination of the cone's rows, so the projection of p
    on the cone is its apex and every cone row is active with non-unique multipliers."""
    rng = np.random.default_rng(seed)
    a = np.zeros((6, 4))
    a[:, :3] = rng.normal(size=(6, 3))
    a[:, 3] = eps * rng.normal(size=6)
    cone = a / np.linalg.norm(a, axis=1)[:, None]
    C = np.vstack([cone, np.eye(4)])
    lo = np.concatenate([np.full(6, -np.inf), -np.ones(4)])
    hi = np.concatenate([np.zeros(6), np.ones(4)])
    p = rng.uniform(0.5, 1.5, 6) @ cone
    return np.eye(4), -p, C, lo, hi


def reference(H, g, C, lo, hi) -> np.ndarray:
    """The stage's optimum by quadprog (an independent dual active-set solver)."""
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    G = np.vstack([-C[fin_lo], C[fin_hi]])
    h = np.concatenate([-lo[fin_lo], hi[fin_hi]])
    return qpsolvers.solve_qp(H, g, G, h, solver="quadprog")


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("eps", [0.0, 1e-11, 1e-9])
def test_a_degenerate_vertex_is_certified_at_the_reference_optimum(seed, eps):
    H, g, C, lo, hi = sliver_cone(seed, eps)
    pt = resolve_degenerate_vertex(H, g, C, lo, hi, np.zeros(4))
    assert pt is not None and pt.certificate.passed
    assert float(np.max(C @ pt.y - hi)) <= PRIMAL_TOL
    # the optimum as quadprog finds it: the same objective (values ~1, round-off 1e-16; margin
    # 1e4). Along the fourth axis the rows hold y only to eps × y (1e-18 at eps = 1e-9), so
    # points 1e-9 apart there are equally optimal: the point is compared in the other three
    ref = reference(H, g, C, lo, hi)
    f = 0.5 * pt.y @ H @ pt.y + g @ pt.y
    f_ref = 0.5 * ref @ H @ ref + g @ ref
    assert abs(f - f_ref) <= 1e-12
    assert np.abs(pt.y - ref)[:3].max() <= 1e-12
    assert np.abs(pt.y - ref)[3] <= 1e-12 + 10.0 * eps
    # only cone rows are held (the box is inactive)
    held = np.flatnonzero(pt.upper | pt.lower)
    assert held.size and set(held.tolist()) <= set(range(6))


@pytest.mark.parametrize("seed", range(6))
def test_round_off_of_the_start_point_changes_nothing(seed):
    """Start points 1e-15 apart (the backend's last digits in two processes) give the same held
    rows and the same point to 1e-15."""
    H, g, C, lo, hi = sliver_cone(seed, 1e-11)
    rng = np.random.default_rng(seed)
    outs = []
    for _ in range(5):
        y0 = 1e-15 * rng.normal(size=4)
        pt = resolve_degenerate_vertex(H, g, C, lo, hi, y0)
        assert pt is not None
        outs.append(pt)
    for pt in outs[1:]:
        assert np.array_equal(pt.upper, outs[0].upper) and np.array_equal(pt.lower, outs[0].lower)
        assert np.abs(pt.y - outs[0].y).max() <= 1e-15
    assert with_margin(outs[0].certificate)


def test_the_correction_certifies_the_degenerate_vertex_from_the_backend_side():
    """``correct_active_set`` from a point at the vertex with no multipliers certifies it."""
    H, g, C, lo, hi = sliver_cone(3, 1e-11)
    pt = correct_active_set(H, g, C, lo, hi, np.zeros(4), None)
    assert pt is not None and pt.certificate.passed
    assert np.abs(pt.y).max() <= 1e-9


def test_independent_rows_are_not_a_degenerate_vertex():
    """Rows near their bound that are independent: the corrections' business, not this one's."""
    H, g = np.eye(3), -np.ones(3)
    C, lo, hi = np.eye(3), np.full(3, -np.inf), np.zeros(3)
    assert resolve_degenerate_vertex(H, g, C, lo, hi, np.zeros(3)) is None


def test_a_round_off_row_near_its_bound_keeps_the_backends_optimum():
    """A row whose coefficients in the stage are round-off (norm 4e-12, just above what counts
    as constant) within 3e-9 of its bound: holding it would move y by 1e3; the backend's
    unconstrained optimum, which leaves it free, is certified and kept."""
    p = np.array([0.3, -0.2, 0.1])
    H, g = np.eye(3), -p
    C = np.vstack([[4e-12, 0.0, 0.0], np.eye(3)])
    lo = np.array([-20.0, -1.0, -1.0, -1.0])
    hi = np.array([4e-12 * p[0] + 3e-9, 1.0, 1.0, 1.0])
    pt = correct_active_set(H, g, C, lo, hi, p.copy(), np.zeros(4))
    assert pt is not None and pt.certificate.passed
    assert np.abs(pt.y - p).max() <= 1e-12
