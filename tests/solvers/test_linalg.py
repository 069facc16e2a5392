"""Level kernels: pivoted QR and SVD give the pseudo-inverse solution and the null space."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.solvers.linalg import (
    _tall_normal,
    solve_level_qr,
    solve_level_svd,
    solve_level_tall,
    solve_levels_stacked,
    stacked_prefix,
)

#: Largest |r_rr| / σ_r of the pivoted-QR estimate accepted on the random low-rank products below.
#: Pivoted QR only guarantees an exponential bound (|r_rr| ≤ σ_r √(4ʳ + 6r − 1) / 3), reached by
#: adversarial (Kahan) matrices; on Gaussian products it is rank-revealing in practice: 8,000
#: draws of this test's distribution gave at most 4.6, so 10 keeps a margin of two.
QR_ESTIMATE_MAX_RATIO = 10.0


def _check_sigma_estimate(B: np.ndarray, rank: int, estimate: float, tall: bool) -> None:
    """The reported σ_min against the rank-th singular value of B (``tall``: the normal-equations
    kernel answered, else pivoted QR)."""
    m, _ = B.shape
    s = np.linalg.svd(B, compute_uv=False)[rank - 1]
    if tall:  # pocon estimate of ‖(BᵀB)⁻¹‖₁, within √p of the 2-norm
        p = B.shape[1]
        assert s / np.sqrt(p) <= estimate * (1 + 1e-9) and estimate <= s * np.sqrt(p) * (1 + 1e-9)
        return
    # Pivoted QR of Bᵀ (m columns): σ_r ≤ √(m − r + 1) |r_rr| always, since |r_rr| is the
    # largest column norm of the trailing block; the other side is the practical bound above.
    assert s <= np.sqrt(m - rank + 1) * estimate * (1 + 1e-9)
    assert estimate <= QR_ESTIMATE_MAX_RATIO * s


@settings(max_examples=60, deadline=None)
@given(
    m=st.integers(1, 40),
    p=st.integers(1, 40),
    rank_drop=st.integers(0, 5),
    seed=st.integers(0, 2**31 - 1),
)
def test_kernels_match_pseudo_inverse(m, p, rank_drop, seed):
    rng = np.random.default_rng(seed)
    rank = max(1, min(m, p) - rank_drop)
    B = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, p))
    e = rng.normal(size=m)
    expected = np.linalg.pinv(B, rcond=1e-10) @ e
    tol = 1e-9 * np.linalg.norm(B)
    estimate = solve_level_qr(B, e, tol)
    assert estimate.rank == rank
    tall = m > p and rank == p and _tall_normal(B, e, tol) is not None
    _check_sigma_estimate(B, rank, estimate.sigma_min, tall)
    for sol in (solve_level_qr(B, e, tol, exact_sigma=True), solve_level_svd(B, e, tol)):
        assert sol.rank == rank
        np.testing.assert_allclose(sol.w, expected, rtol=1e-7, atol=1e-9 * np.linalg.norm(expected))
        N = sol.null_basis
        assert N.shape == (p, p - rank)
        np.testing.assert_allclose(N.T @ N, np.eye(p - rank), atol=1e-10)
        assert np.linalg.norm(B @ N) <= 1e-9 * max(1.0, np.linalg.norm(B))
        s = np.linalg.svd(B, compute_uv=False)
        assert sol.sigma_min == pytest.approx(s[rank - 1], rel=1e-6)


def test_zero_matrix_has_rank_zero():
    B = np.zeros((3, 5))
    for sol in (solve_level_qr(B, np.ones(3), 1e-12), solve_level_svd(B, np.ones(3), 1e-12)):
        assert sol.rank == 0 and sol.null_basis.shape == (5, 5)
        np.testing.assert_array_equal(sol.w, 0.0)


@pytest.mark.parametrize(("m", "p", "damping"), [(4, 6, 0.5), (6, 4, 0.1), (5, 5, 2.0)])
def test_damping_gives_the_tikhonov_solution(m, p, damping):
    """w = argmin ‖B w − e‖² + λ² ‖w‖² = (BᵀB + λ² I)⁻¹ Bᵀ e, here from a stacked least squares."""
    rng = np.random.default_rng(m * 10 + p)
    B, e = rng.normal(size=(m, p)), rng.normal(size=m)
    stacked = np.vstack([B, damping * np.eye(p)])
    expected = scipy.linalg.lstsq(stacked, np.concatenate([e, np.zeros(p)]))[0]
    damped = solve_level_svd(B, e, 1e-12, damping=damping)
    np.testing.assert_allclose(damped.w, expected, rtol=1e-12, atol=1e-14)
    plain = solve_level_svd(B, e, 1e-12)
    assert np.linalg.norm(damped.w - plain.w) > 1e-3  # the damping changes the answer


@settings(max_examples=40, deadline=None)
@given(m=st.integers(1, 30), extra=st.integers(0, 30), seed=st.integers(0, 2**31 - 1))
def test_tall_normal_equations_match_qr(m, extra, seed):
    """A well-conditioned tall level: Cholesky of BᵀB gives the QR solution and residual."""
    rng = np.random.default_rng(seed)
    p = m
    B = rng.normal(size=(m + extra, p)) + 3.0 * np.eye(m + extra, p)
    e = rng.normal(size=m + extra)
    fast = solve_level_tall(B, e, 1e-12)
    exact = solve_level_tall(B, e, 1e-12, exact_sigma=True)  # the pivoted-QR kernel
    np.testing.assert_allclose(fast.w, exact.w, rtol=1e-8, atol=1e-10)
    assert fast.residual_norm == pytest.approx(np.linalg.norm(B @ exact.w - e), abs=1e-9)
    s = np.linalg.svd(B, compute_uv=False)
    # the pocon estimate of σ_min is within √p of the true value
    assert s[-1] / np.sqrt(p) <= fast.sigma_min * (1 + 1e-9)
    assert fast.sigma_min <= s[-1] * np.sqrt(p) * (1 + 1e-9)


def test_ill_conditioned_tall_level_goes_to_qr():
    """Past κ(BᵀB) = 1e8 the normal equations would lose digits: the QR kernel answers."""
    rng = np.random.default_rng(3)
    U, _ = np.linalg.qr(rng.normal(size=(12, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    B = U @ np.diag(np.logspace(0, -6, 6)) @ V.T  # κ(B) = 1e6, κ(BᵀB) = 1e12
    x = rng.normal(size=6)
    e = B @ x
    assert _tall_normal(B, e, 1e-14) is None
    sol = solve_level_tall(B, e, 1e-14)
    np.testing.assert_allclose(sol.w, x, rtol=1e-8)
    assert sol.rank == 6
    _check_sigma_estimate(B, 6, sol.sigma_min, tall=False)  # B's σ₆ is 1e-6 by construction
    exact = solve_level_tall(B, e, 1e-14, exact_sigma=True)
    assert exact.sigma_min == pytest.approx(1e-6, rel=1e-8)


def test_rank_deficient_tall_level_is_left_to_the_general_kernel():
    rng = np.random.default_rng(4)
    B = rng.normal(size=(10, 3)) @ rng.normal(size=(3, 5))
    assert solve_level_tall(B, rng.normal(size=10), 1e-9 * np.linalg.norm(B)) is None
    sol = solve_level_qr(B, rng.normal(size=10), 1e-9 * np.linalg.norm(B))
    assert sol.rank == 3


def test_stacked_prefix_counts_levels_that_fit():
    assert stacked_prefix([12, 15, 32], 38) == 2
    assert stacked_prefix([12, 18, 25], 31) == 2
    assert stacked_prefix([6, 6, 6], 38) == 3
    assert stacked_prefix([40, 2], 38) == 0  # the first level alone is already too tall
    assert stacked_prefix([12], 38) == 0  # one level: nothing to stack
    assert stacked_prefix([12, 0, 3], 38) == 0  # an empty level stops the block


@settings(max_examples=40, deadline=None)
@given(m1=st.integers(1, 8), m2=st.integers(1, 8), p=st.integers(17, 24), seed=st.integers(0, 99))
def test_stacked_levels_equal_the_cascade(m1, m2, p, seed):
    """Two levels of full row rank together: the cascade's point and null space."""
    rng = np.random.default_rng(seed)
    B1, B2 = rng.normal(size=(m1, p)), rng.normal(size=(m2, p))
    e1, e2 = rng.normal(size=m1), rng.normal(size=m2)
    one = solve_level_qr(B1, e1, 1e-12)
    two = solve_level_qr(B2 @ one.null_basis, e2 - B2 @ one.w, 1e-12)
    w = one.w + one.null_basis @ two.w
    N = one.null_basis @ two.null_basis
    both = solve_levels_stacked(np.vstack([B1, B2]), np.concatenate([e1, e2]), 1e-12)
    np.testing.assert_allclose(both.w, w, rtol=1e-9, atol=1e-10)
    P = both.null_basis @ both.null_basis.T  # same null space: same projector
    np.testing.assert_allclose(P, N @ N.T, atol=1e-10)


def test_row_rank_deficient_stack_is_refused():
    rng = np.random.default_rng(5)
    B1 = rng.normal(size=(4, 10))
    B2 = np.vstack([B1[:2], rng.normal(size=(1, 10))])  # repeats two rows of the level above
    B = np.vstack([B1, B2])
    assert solve_levels_stacked(B, rng.normal(size=7), 1e-9 * np.linalg.norm(B)) is None


@pytest.mark.parametrize("r, m", [(3, 5), (5, 3), (38, 59), (1, 1), (0, 4)])
def test_the_upper_part_of_a_packed_factor_is_numpys_triu(r, m):
    """``_upper`` (a mask kept per shape) gives ``np.triu`` of the factor's leading rows, bit
    for bit, on Fortran-ordered factors as LAPACK returns them; its mask stays read-only."""
    from wbc.solvers.linalg import _upper, _upper_mask

    a = np.asfortranarray(np.random.default_rng(r * 100 + m).normal(size=(r + 2, m + 1)))
    assert np.array_equal(_upper(a, r, m), np.triu(a[:r, :m]))
    assert np.array_equal(_upper(a, r, m), np.triu(a[:r, :m]))  # from the kept mask
    assert not _upper_mask(r, m).flags.writeable
