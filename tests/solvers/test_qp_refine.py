"""The tightening of a certified stage point to the stage's exact optimum
(:mod:`wbc.solvers.qp.refine`), against an independent solver (daqp through qpsolvers)."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from wbc.solvers.qp.active_set import correct_active_set
from wbc.solvers.qp.refine import tighten


def _stage(seed: int):
    """A strictly convex stage with unit-norm rows, its exact optimum (on daqp's active set),
    and one extra row whose bound lies 5e-10 beyond the optimum (inactive by a margin the
    certificate does not resolve)."""
    rng = np.random.default_rng(seed)
    n, m = 8, 12
    A = rng.standard_normal((n + 4, n))
    H = A.T @ A / n
    g = rng.standard_normal(n)
    C = rng.standard_normal((m, n))
    C /= np.linalg.norm(C, axis=1)[:, None]
    hi = np.abs(rng.standard_normal(m)) * 0.3
    lo = -np.full(m, np.inf)
    y = qpsolvers.solve_qp(H, g, G=C, h=hi, solver="daqp")
    # daqp's active set, its KKT system solved exactly (daqp's own point is 1e-10 accurate)
    act = C @ y >= hi - 1e-8
    k = int(act.sum())
    K = np.block([[H, C[act].T], [C[act], np.zeros((k, k))]])
    y = np.linalg.solve(K, np.concatenate([-g, hi[act]]))[:n]
    row = rng.standard_normal(n)
    row /= np.linalg.norm(row)
    C = np.vstack([C, row])
    hi = np.append(hi, row @ y + 5e-10)
    lo = np.append(lo, -np.inf)
    return H, g, C, lo, hi, y


@pytest.mark.parametrize("seed", range(6))
def test_tightened_point_is_the_optimum_whatever_the_start(seed):
    """Backend points 1e-9 apart (the backend's accuracy) may be corrected to different
    certified sets, 1e-10 apart; tightened, they agree with daqp's optimum to 1e-12."""
    H, g, C, lo, hi, y_ref = _stage(seed)
    rng = np.random.default_rng(100 + seed)
    out = []
    for _ in range(4):
        y0 = y_ref + 1e-9 * rng.standard_normal(y_ref.shape[0])
        pt = correct_active_set(H, g, C, lo, hi, y0, None)
        assert pt is not None and pt.certificate.passed
        tight = tighten(H, g, C, lo, hi, pt)
        assert tight.certificate.passed
        out.append(tight.y)
        assert np.abs(tight.y - y_ref).max() <= 1e-12 * max(1.0, np.abs(y_ref).max())
    assert max(np.abs(o - out[0]).max() for o in out) <= 1e-13


def test_held_row_with_a_pulling_multiplier_leaves_the_set():
    """The extra row held at its bound (what a guess within 1e-7 of it does) certifies, 5e-10
    off the optimum; tightening frees it and lands on the optimum."""
    H, g, C, lo, hi, y_ref = _stage(0)
    m = C.shape[0]
    y_held = y_ref.copy()
    y_held += (hi[-1] - C[-1] @ y_ref) * C[-1]  # on the extra row's bound
    pt = correct_active_set(H, g, C, lo, hi, y_held, np.zeros(m))
    assert pt is not None and pt.certificate.passed
    tight = tighten(H, g, C, lo, hi, pt)
    assert not tight.upper[-1]
    assert np.abs(tight.y - y_ref).max() <= 1e-12 * max(1.0, np.abs(y_ref).max())
