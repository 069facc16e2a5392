"""The compiled KKT point and certificate on held rows that depend on each other, against the
numpy reference.

At a degenerate vertex of a stage more rows are held than they have rank: some held rows are
combinations of others, and the targets are consistent (every held row is at its bound at one
point). The compiled solve factors such rows once and takes both minimum-norm solutions (the
step onto the held rows and their multipliers) from a small QR of the leading rows of the
pivoted factor when the rank gap is clear, and from complete orthogonal decompositions when a
direction sits near a rank threshold; both must give the reference's point and multipliers.
"""

from __future__ import annotations

import numpy as np
import pytest
from kkt_engines import engine, rel

from wbc.solvers.qp import certificate as cert_mod
from wbc.solvers.qp.equality import solve_on_active_set

#: Agreement of the two engines, relative to max(1, the quantity's largest entry).
AGREE = 1e-10


def dependent_stage(seed: int, tall: bool, sliver: float = 0.0):
    """A stage whose held rows are r independent unit rows and combinations of them (k > r,
    and k > n when ``tall``), all at their bounds at one point y*; the start y is elsewhere.
    ``sliver`` adds that much of a new direction to the last dependent row (0: exact)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 30))
    r = int(rng.integers(1, n))
    extra = int(rng.integers(n - r + 1, n + 6)) if tall else int(rng.integers(1, n - r + 1))
    base = rng.standard_normal((r, n))
    dep = rng.standard_normal((extra, r)) @ base
    if sliver:
        out = rng.standard_normal(n)
        out -= np.linalg.lstsq(base.T, out, rcond=None)[0] @ base  # off the span of base
        dep[-1] += sliver * np.linalg.norm(dep[-1]) * out / np.linalg.norm(out)
    held = np.vstack([base, dep])
    free = rng.standard_normal((int(rng.integers(0, 8)), n))
    C = np.vstack([held, free])[rng.permutation(held.shape[0] + free.shape[0])]
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    is_held = np.zeros(C.shape[0], dtype=bool)
    # the held rows are the dependent set: find them again after the permutation
    for row in held / np.linalg.norm(held, axis=1, keepdims=True):
        is_held |= np.all(np.isclose(C, row, rtol=0.0, atol=1e-15), axis=1)
    rank_h = int(rng.integers(1, n + 1))
    A = rng.standard_normal((rank_h, n))
    H, g = A.T @ A, A.T @ rng.standard_normal(rank_h)
    y_star = rng.standard_normal(n)
    cy = C @ y_star
    lo, hi = cy - rng.uniform(0.1, 1.0, C.shape[0]), cy + rng.uniform(0.1, 1.0, C.shape[0])
    upper = is_held & (rng.random(C.shape[0]) < 0.5)
    lower = is_held & ~upper
    hi[upper], lo[lower] = cy[upper], cy[lower]
    return H, g, C, lo, hi, upper, lower, rng.standard_normal(n)


def both_engines(H, g, C, lo, hi, upper, lower, y, rcond=cert_mod.KKT_RCOND):
    out = {}
    for name in ("python", "kernel"):
        with engine(name):
            yp, z = solve_on_active_set(H, g, C, lo, hi, upper, lower, y, rcond)
            out[name] = (yp, z, cert_mod.certify(H, g, C, lo, hi, yp, z))
    return out


@pytest.mark.parametrize("tall", [False, True], ids=["fewer-rows-than-unknowns", "tall"])
@pytest.mark.parametrize("seed", range(40))
def test_dependent_held_rows_match_the_reference(seed, tall):
    H, g, C, lo, hi, upper, lower, y = dependent_stage(seed, tall)
    CA = C[upper | lower]
    assert np.linalg.matrix_rank(CA) < CA.shape[0]  # the rank-deficient branch
    assert (CA.shape[0] > C.shape[1]) == tall
    out = both_engines(H, g, C, lo, hi, upper, lower, y)
    (y_ref, z_ref, c_ref), (y_k, z_k, c_k) = out["python"], out["kernel"]
    assert rel(y_k, y_ref) <= AGREE
    assert rel(z_k, z_ref) <= AGREE
    assert np.abs(CA @ y_k - np.where(upper, hi, lo)[upper | lower]).max() <= 1e-9
    assert c_k.active == c_ref.active
    for name in ("primal", "stationarity", "dual", "complementarity", "gap"):
        assert abs(getattr(c_k, name) - getattr(c_ref, name)) <= AGREE, name


@pytest.mark.parametrize("seed", range(20))
def test_a_direction_near_the_rank_threshold_matches_the_reference(seed):
    """A dependent row off the others' span by 1e-3 of its norm, at a relative rank threshold
    of 1e-6: kept, but too near the threshold for the one-QR path (its margin is 1e4), so the
    decompositions that decide their own ranks run; the same point and multipliers."""
    H, g, C, lo, hi, upper, lower, y = dependent_stage(200 + seed, bool(seed % 2), 1e-3)
    out = both_engines(H, g, C, lo, hi, upper, lower, y, rcond=1e-6)
    (y_ref, z_ref, _), (y_k, z_k, _) = out["python"], out["kernel"]
    assert rel(y_k, y_ref) <= AGREE
    assert rel(z_k, z_ref) <= AGREE
