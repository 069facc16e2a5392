"""The ``regularized`` path's solves (:data:`wbc.solvers.qp.backends.REGULARIZED_SOLVES`): the
Goldfarb–Idnani dual active set of eiquadprog (:mod:`wbc._goldfarb_idnani`) on H + 1e-12 I,
then daqp on H + 1e-9 I, both capped.

``cases/quadprog_loop.npz`` is a stage of the Scheduler's fuzzed soak (the weighted QP's task
stage on Talos: 44 directions, a Hessian of rank 25 and eigenvalues down to −3e-18, 66 rows)
on which quadprog, given H + 1e-12 max |H_ij| I, loops without end (it has no iteration
limit). Both capped solves end on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp import backends
from wbc.solvers.qp.active_set import certified_optimum
from wbc.solvers.qp.backends import (
    REGULARIZED_ITER_LIMIT,
    REGULARIZED_SOLVES,
    daqp_regularized_solve,
    goldfarb_idnani_solve,
)

CASE = Path(__file__).with_name("cases") / "quadprog_loop.npz"
SOLVES = pytest.mark.parametrize("solve", REGULARIZED_SOLVES, ids=lambda f: f.__name__)


@pytest.fixture(scope="module")
def stage():
    data = np.load(CASE)
    return data["H"], data["g"], data["C"], data["lo"], data["hi"]


def _objective(H, g, y):
    return float(0.5 * y @ H @ y + g @ y)


def _proxsuite_cost(H, g, C, lo, hi, A=None, b=None):
    """The exact stage's optimal cost by proxsuite run to 1e-12 (an independent reference)."""
    proxsuite = pytest.importorskip("proxsuite")
    n_eq = 0 if A is None else A.shape[0]
    qp = proxsuite.proxqp.dense.QP(H.shape[0], n_eq, C.shape[0])
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-12, 0.0, 100_000
    # (its default infeasibility test fires on the soak's stage, whose start y = 0 breaks a row
    # by 2280 row units)
    qp.settings.eps_primal_inf = qp.settings.eps_dual_inf = 1e-14
    qp.init(H, g, A, b, C, lo, hi)
    qp.solve()
    return _objective(H, g, np.asarray(qp.results.x))


@SOLVES
def test_the_solve_ends_within_its_cap_and_certifies(stage, solve):
    """On the stage quadprog loops on: one call within the cap, its point certified, at the
    cost of proxsuite run on the exact stage (1.2e7, the same to 1e-13 measured)."""
    H, g, C, lo, hi = stage
    a = solve(H, g, C, lo, hi)
    assert a.ok and a.y is not None and 0 < a.iterations <= REGULARIZED_ITER_LIMIT
    pt = certified_optimum(H, g, C, lo, hi, a.y, a.z)
    assert pt is not None
    ref = _proxsuite_cost(H, g, C, lo, hi)
    assert abs(_objective(H, g, pt.y) - ref) <= 1e-9 * max(1.0, abs(ref))


@SOLVES
def test_the_cap_stops_the_solve(stage, solve, monkeypatch):
    """With a cap of 5 active-set changes the call stops there and reports no point (the
    cascade then goes on to its next path)."""
    H, g, C, lo, hi = stage
    monkeypatch.setattr(backends, "REGULARIZED_ITER_LIMIT", 5)
    a = solve(H, g, C, lo, hi)
    assert not a.ok and a.y is None and a.iterations <= 5
    assert "iteration limit" in a.status or "exit flag" in a.status


@SOLVES
def test_an_empty_stage_is_solved_by_its_bounds(solve):
    lo, hi = np.array([-1.0]), np.array([1.0])
    a = solve(np.zeros((0, 0)), np.zeros(0), np.zeros((1, 0)), lo, hi)
    assert a.ok and a.y.shape == (0,)


def _random_stage(rng, n, m, rank, n_eq):
    """A semi-definite stage (rank ``rank``) with ``m`` random rows, of which ``n_eq`` are
    equalities and some one-sided, and a box |y_i| ≤ 5 (bounded below along H's null space),
    feasible at a random point."""
    B = rng.standard_normal((rank, n))
    H = B.T @ B
    g = rng.standard_normal(n) * 3.0
    y0 = rng.uniform(-1.0, 1.0, n)
    C = rng.standard_normal((m, n))
    c0 = C @ y0
    lo = c0 - rng.uniform(0.0, 1.0, m)
    hi = c0 + rng.uniform(0.0, 1.0, m)
    lo[:n_eq] = hi[:n_eq] = c0[:n_eq]
    lo[n_eq : n_eq + m // 4] = -np.inf
    hi[m - m // 4 :] = np.inf
    C = np.vstack([C, np.eye(n)])
    return H, g, C, np.concatenate([lo, np.full(n, -5.0)]), np.concatenate([hi, np.full(n, 5.0)])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 30),
    m=st.integers(1, 40),
    n_eq=st.integers(0, 3),
    rank_frac=st.floats(0.3, 1.0),
)
def test_the_solves_reach_proxsuites_cost(seed, n, m, n_eq, rank_frac):
    """Random semi-definite stages with equality, two-sided and one-sided rows: the first of
    the path's solves whose point certifies (after the active-set correction, which also
    recomputes the multipliers) is at proxsuite's cost on the exact stage. On a positive
    definite stage that is the Goldfarb–Idnani solve's. (On H + 1e-12 I of a singular H its
    point is only as accurate as the conditioning allows: it fails to certify on 2 of 400 such
    stages, which daqp's on H + 1e-9 I then certifies.)"""
    rng = np.random.default_rng(seed)
    n_eq = min(n_eq, m, n - 1)
    rank = max(1, int(rank_frac * n))
    H, g, C, lo, hi = _random_stage(rng, n, m, rank, n_eq)
    points = []
    for solve in REGULARIZED_SOLVES:
        a = solve(H, g, C, lo, hi)
        pt = certified_optimum(H, g, C, lo, hi, a.y, a.z) if a.ok else None
        points.append(pt)
        if pt is not None:
            break
    assert points[-1] is not None
    if rank == n:
        assert points[0] is not None
    ref = _proxsuite_cost(H, g, C, lo, hi)
    assert abs(_objective(H, g, points[-1].y) - ref) <= 1e-7 * max(1.0, abs(ref))


def test_the_multipliers_carry_the_certificates_signs():
    """H = I, g = (−3, −3, 3), rows y₀ = 1, y₁ ≤ 1, y₂ ≥ −1, each binding: H y + g + Cᵀ z = 0
    with z positive at the upper bound and negative at the lower one (the equality's sign
    follows the same rule)."""
    H, g = np.eye(3), np.array([-3.0, -3.0, 3.0])
    C = np.eye(3)
    lo, hi = np.array([1.0, -np.inf, -1.0]), np.array([1.0, 1.0, np.inf])
    a = goldfarb_idnani_solve(H, g, C, lo, hi)
    assert a.ok
    np.testing.assert_allclose(a.y, [1.0, 1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(a.z, [2.0, 2.0, -2.0], atol=1e-12)
    # (the residual is the regularization's ε y, ε = 1e-12)
    np.testing.assert_allclose(H @ a.y + g + C.T @ a.z, 0.0, atol=2e-12)


def test_daqp_alone_is_the_second_solve():
    assert (goldfarb_idnani_solve, daqp_regularized_solve) == REGULARIZED_SOLVES


def _call(H, g, C, lo, hi, regularization=1e-12, max_iter=10):
    from wbc._goldfarb_idnani import solve

    return solve(H, g, C, lo, hi, regularization, max_iter)


def _good():
    return np.eye(2), np.zeros(2), np.ones((1, 2)), np.array([-1.0]), np.array([1.0])


@pytest.mark.parametrize(
    ("index", "bad", "match"),
    [
        (0, np.eye(3), "H"),
        (1, np.zeros(3), "H"),
        (2, np.ones((1, 3)), "C"),
        (3, np.zeros(2), "lower"),
        (4, np.zeros((1, 1)), "upper"),
    ],
)
def test_the_module_rejects_wrong_shapes(index, bad, match):
    args = list(_good())
    args[index] = bad
    with pytest.raises(ShapeError, match=match):
        _call(*args)


@pytest.mark.parametrize("index", [0, 1, 2])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_the_module_rejects_non_finite_data(index, value):
    args = list(_good())
    args[index] = args[index].copy()
    args[index].flat[0] = value
    with pytest.raises(NonFiniteError):
        _call(*args)


def test_the_module_rejects_bad_bounds_and_settings():
    H, g, C, lo, hi = _good()
    with pytest.raises(InvalidParameterError, match="not an interval"):
        _call(H, g, C, np.array([2.0]), hi)
    with pytest.raises(InvalidParameterError, match="not an interval"):
        _call(H, g, C, np.array([np.nan]), hi)
    with pytest.raises(InvalidParameterError, match="regularization"):
        _call(H, g, C, lo, hi, regularization=-1.0)
    with pytest.raises(InvalidParameterError, match="max_iter"):
        _call(H, g, C, lo, hi, max_iter=0)


def test_infinite_bounds_are_no_rows():
    """Rows bounded by ±inf on both sides constrain nothing: the unconstrained optimum."""
    H, g = np.diag([2.0, 4.0]), np.array([-2.0, -4.0])
    C = np.eye(2)
    status, y, z, _ = _call(H, g, C, np.full(2, -np.inf), np.full(2, np.inf), 0.0)
    assert status == 0 and np.allclose(y, [1.0, 1.0]) and not z.any()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 25), m=st.integers(1, 30))
def test_the_goldfarb_idnani_backend_reaches_proxsuites_cost(seed, n, m):
    """The rescue backend ``goldfarb-idnani`` (its proximal-point loop, each inner solve capped)
    on random semi-definite stages: its point certifies at proxsuite's cost."""
    rng = np.random.default_rng(seed)
    H, g, C, lo, hi = _random_stage(rng, n, m, max(1, n // 2), 0)
    backend = backends.make_backend("goldfarb-idnani", 1e-9, 1000, None)
    a = backend.solve("stage", H, g, C, lo, hi, None, None, False)
    assert a.ok, a.status
    pt = certified_optimum(H, g, C, lo, hi, a.y, a.z)
    assert pt is not None
    ref = _proxsuite_cost(H, g, C, lo, hi)
    assert abs(_objective(H, g, pt.y) - ref) <= 1e-7 * max(1.0, abs(ref))


def test_the_default_rescue_chain_ends_on_the_capped_backend():
    """``rescue="auto"``: daqp (when installed), then the capped Goldfarb–Idnani backend; no
    solver without an iteration cap."""
    chain = backends.rescue_backend("auto", "proxsuite", 1e-9, 1000)
    names = [b.name for b in getattr(chain, "backends", [chain])]
    assert names[-1] == "goldfarb-idnani" and "quadprog" not in names
    assert backends.make_backend("eiquadprog", 1e-9, 1000, None).name == "goldfarb-idnani"
    with pytest.raises(InvalidParameterError, match="no solver options"):
        backends.make_backend("goldfarb-idnani", 1e-9, 1000, {"max_iter": 5})
