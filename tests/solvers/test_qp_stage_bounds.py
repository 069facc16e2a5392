"""The cheap tests that let a QP stage skip its SVD (the directions it sees) and its NNLS (tight
rows the feasible set pins) must never change their answer: each is checked against the full
computation on well-conditioned, ill-conditioned and rank-deficient stages; so must the one
factorization that gives a level stage its null space and its unconstrained optimum."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.solvers.linalg import null_space, null_space_and_solution, solve_level_qr
from wbc.solvers.qp.rows import (
    DEPENDENT_TOL,
    STAGE_RANGE_TOL,
    _sees_all,
    base_rows,
    positively_dependent,
    stage_range,
)


def _svd_range(H, g, C, lo, hi):
    """The SVD reference of ``stage_range``: rank, and the basis (None when full)."""
    bounded = np.isfinite(lo) | np.isfinite(hi)
    S = np.vstack([H, g[None, :], C[bounded]])
    _, sv, Vt = np.linalg.svd(S, full_matrices=False)
    r = int(np.count_nonzero(sv > STAGE_RANGE_TOL * max(1.0, float(sv[0]))))
    return sv, (None if r >= H.shape[0] else Vt[:r].T)


def _stage(rng, p: int, m: int, decades: float, deficient: int, scale: float):
    """H = Bᵀ B with singular values over ``decades``, ``deficient`` directions that neither H,
    g nor the rows see, m unit rows (half of them unbounded)."""
    Q, _ = np.linalg.qr(rng.normal(size=(p, p)))
    k = p - deficient
    s = np.logspace(0, -decades, k) * scale
    B = rng.normal(size=(k, k)) @ np.diag(s) @ Q[:, :k].T
    H = B.T @ B
    g = Q[:, :k] @ rng.normal(size=k) * 1e-3
    C = rng.normal(size=(m, k)) @ Q[:, :k].T
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo = np.where(np.arange(m) % 2 == 0, -1.0, -np.inf)
    hi = np.where(np.arange(m) % 2 == 0, 1.0, np.inf)
    return H, g, C, lo, hi


@pytest.mark.parametrize("seed", range(40))
def test_stage_range_agrees_with_the_svd(seed):
    """Same answer as the SVD alone (full, or the same span) on stages from well-conditioned to
    rank deficient; the Cholesky bound never claims a direction the SVD would leave out."""
    rng = np.random.default_rng(seed)
    p = int(rng.integers(2, 45))
    m = int(rng.integers(0, 70))
    decades = float(rng.choice([0.0, 2.0, 6.0, 9.0, 12.0, 16.0]))
    deficient = int(rng.choice([0, 0, 1, 3])) if p > 3 else 0
    H, g, C, lo, hi = _stage(rng, p, m, decades, deficient, float(rng.choice([1e-3, 1.0, 1e3])))
    sv, ref = _svd_range(H, g, C, lo, hi)
    bounded = np.isfinite(lo) | np.isfinite(hi)
    if _sees_all(H, g, C[bounded]):
        assert sv[-1] > STAGE_RANGE_TOL * max(1.0, sv[0]) and sv.size == p
    R = stage_range(H, g, C, lo, hi)
    if ref is None:
        assert R is None
    else:
        assert R is not None and R.shape == ref.shape
        assert np.linalg.norm(R @ (R.T @ ref) - ref) <= 1e-8


def test_the_cholesky_bound_answers_well_conditioned_stages():
    """On well-conditioned stages the SVD is skipped (the bound shows every direction seen)."""
    rng = np.random.default_rng(7)
    shown = 0
    for _ in range(20):
        H, g, C, lo, hi = _stage(rng, 30, 40, 3.0, 0, 1.0)
        bounded = np.isfinite(lo) | np.isfinite(hi)
        shown += _sees_all(H, g, C[bounded])
    assert shown == 20
    # a stage with an unseen direction is never shown
    H, g, C, lo, hi = _stage(rng, 30, 40, 3.0, 1, 1.0)
    assert not _sees_all(H, g, C)


def _unit(S):
    return S / np.linalg.norm(S, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", range(30))
def test_trial_directions_do_not_change_the_pinned_rows(seed):
    """With or without trial directions (good, bad, random) the same rows are pinned; a
    witness, when one is given back, moves every row off its bound by more than twice the
    threshold per unit step."""
    rng = np.random.default_rng(seed)
    p = int(rng.integers(1, 8))
    k = int(rng.integers(2, 9))
    S = rng.normal(size=(k, p))
    if seed % 3 == 0:  # an opposite pair, nearly
        S[1] = -S[0] + 1e-7 * rng.normal(size=p)
    if seed % 3 == 1:  # all in one half-space
        d = rng.normal(size=p)
        S = S + 2.0 * d
    S = _unit(S)
    ref = positively_dependent(S)
    for trials in ((), (rng.normal(size=p),), (np.zeros(p), S.sum(axis=0))):
        witness: list[np.ndarray] = []
        got = positively_dependent(S, trials, witness)
        assert got.tolist() == ref.tolist()
        for w in witness:
            assert float((S @ w).min()) > 2.0 * DEPENDENT_TOL * np.linalg.norm(w)
        if witness:
            again = positively_dependent(S, (witness[0],), [])
            assert again.tolist() == ref.tolist()


@pytest.mark.parametrize("seed", range(12))
def test_one_factorization_gives_the_null_space_and_the_level_solution(seed):
    """``null_space_and_solution`` returns what ``null_space`` and ``solve_level_qr`` return,
    bit for bit: tall levels of full and deficient column rank, wide ones, rank 0."""
    rng = np.random.default_rng(seed)
    m, p = [(59, 44), (20, 12), (8, 30), (12, 12)][seed % 4]
    k = [p, min(m, p) - 3, 0][seed % 3] if seed % 6 else min(m, p)
    B = rng.normal(size=(m, k)) @ rng.normal(size=(k, p)) if k else np.zeros((m, p))
    e = rng.normal(size=m)
    tol = 1e-9 * max(np.linalg.norm(B), 1e-300)
    rank, N, lead, w = null_space_and_solution(B, e, tol)
    rank0, N0, lead0 = null_space(B, tol)
    assert (rank, lead) == (rank0, lead0) and np.array_equal(N, N0)
    if rank == 0:
        assert w is None
    else:
        assert w is not None and np.array_equal(w, solve_level_qr(B, e, tol).w)


@pytest.mark.parametrize("nv, nc", [(38, 12), (31, 12), (35, 6), (12, 0)])
def test_base_rows_are_the_minimum_norm_solution_and_an_orthonormal_null_basis(nv, nc):
    """E x0 = −h_b with x0 of minimum norm (orthogonal to the null space), Z orthonormal and
    spanning null(E), E = [M_b, −(J_cᵀ)_b]."""
    rng = np.random.default_rng(nv + nc)
    M = rng.normal(size=(nv, nv))
    M = M @ M.T + nv * np.eye(nv)
    Jc = rng.normal(size=(nc, nv))
    h = rng.normal(size=6)
    x0, Z = base_rows(M[:6], Jc, h)
    E = np.hstack([M[:6], -Jc[:, :6].T])
    assert Z.shape == (nv + nc, nv + nc - 6)
    assert np.abs(E @ x0 + h).max() <= 1e-12 * max(1.0, np.abs(h).max())
    assert np.abs(Z.T @ Z - np.eye(Z.shape[1])).max() <= 1e-13
    assert np.abs(E @ Z).max() <= 1e-12 * np.abs(E).max()
    assert np.abs(Z.T @ x0).max() <= 1e-12 * max(1.0, np.linalg.norm(x0))


@pytest.mark.parametrize("factor", [0.5, 0.99, 1.01, 1.5, 2.5, 4.0, 1e3])
def test_stage_range_at_the_threshold(factor):
    """A stage whose smallest singular value sits at ``factor`` × the threshold: the bound
    never answers for the SVD where the two could disagree (below twice the threshold)."""
    rng = np.random.default_rng(int(factor * 100))
    p = 12
    U, _ = np.linalg.qr(rng.normal(size=(p, p)))
    s = np.logspace(0, -3, p)
    s[-1] = factor * STAGE_RANGE_TOL * np.sqrt(p)  # ‖S‖_F ≈ √p-ish: the bound's own scale
    H = U @ np.diag(s) @ U.T
    g = np.zeros(p)
    C = np.zeros((0, p))
    lo = hi = np.zeros(0)
    sv, ref = _svd_range(H, g, C, lo, hi)
    if _sees_all(H, g, C):
        assert sv[-1] > 2.0 * STAGE_RANGE_TOL * max(1.0, sv[0]) * 0.999
    R = stage_range(H, g, C, lo, hi)
    assert (R is None) == (ref is None)


def _tight_cascade(rng, opposite: bool):
    """A feasible cascade whose point x sits on some of its unit rows' bounds (two of them
    opposite, nearly, when ``opposite``)."""
    from wbc.solvers.qp.rows import Cascade

    n, p, m = 9, 6, 10
    Z, _ = np.linalg.qr(rng.normal(size=(n, p)))
    C = _unit(rng.normal(size=(m, n)))
    if opposite:
        C[1] = _unit((-C[0] + 1e-7 * rng.normal(size=n))[None, :])[0]
    x = rng.normal(size=n)
    cx = C @ x
    ln, un = cx - rng.uniform(0.1, 1.0, m), cx + rng.uniform(0.1, 1.0, m)
    tight = rng.random(m) < 0.6
    tight[:2] = True
    upper = np.arange(m) % 2 == 0
    upper[1] = opposite  # both opposite rows at their upper bound: a sliver of width 1e-7
    un = np.where(tight & upper, cx, un)
    ln = np.where(tight & ~upper, cx, ln)
    return Cascade(x=x, Z=Z, Cn=C, ln=ln, un=un, feasible=True)


def _stages(rng, n: int):
    from wbc.solvers.qp.budget import Clock
    from wbc.solvers.qp.stages import CascadeStages

    st = CascadeStages()
    st.rcond = 1e-9
    st._clock = Clock()
    st._apart_hints = {"forces": rng.normal(size=n)}  # a stale hint: trials must not matter
    return st


@pytest.mark.parametrize("seed", range(16))
def test_a_stage_that_starts_where_no_row_was_pinned_pins_none(seed):
    """A second search in the same cascade state (a stage skipped in between) is skipped, and
    answers what a fresh search answers (no row pinned, the basis kept); a search that pinned
    rows is not taken as one that pinned none."""
    rng = np.random.default_rng(seed)
    cas = _tight_cascade(rng, opposite=seed % 2 == 0)
    st = _stages(rng, cas.x.shape[0])
    st._implicit_equalities(cas, "gauss")
    Z, frozen = cas.Z, cas.frozen
    fresh = _tight_cascade(np.random.default_rng(seed), opposite=seed % 2 == 0)
    fresh.Z, fresh.frozen = Z, frozen
    ref = _stages(rng, cas.x.shape[0])._implicit_equalities(fresh, "forces")
    got = st._implicit_equalities(cas, "forces")
    assert got == ref
    if ref == 0:
        assert cas.Z is Z and fresh.Z is Z and cas.same_state(cas.unpinned)
    else:
        assert fresh.frozen is not frozen and not cas.same_state(cas.unpinned)
        assert np.array_equal(cas.Z, fresh.Z) and np.array_equal(cas.frozen, fresh.frozen)
