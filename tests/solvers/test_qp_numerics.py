"""Numerics of one QP stage: the face gap on flat directions, the directions a stage sees, and
the primal active set on a semi-definite stage whose re-solve moves by round-off."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.solvers.qp.active_set import primal_active_set
from wbc.solvers.qp.certificate import GAP_TOL, certify, face_gap, set_kkt_engine
from wbc.solvers.qp.rows import positively_dependent, stage_range


def test_round_off_gradient_on_a_flat_direction_passes_the_face_gap():
    """H = diag(1, 0): a gradient of 1e-13 along the flat axis (round-off of g = Aᵀc) is charged
    the flattest curvature (1e-12) and passes; 1e-9 (a real descent) still fails."""
    H = np.diag([1.0, 0.0])
    held = np.zeros(0, dtype=bool)
    C = np.zeros((0, 2))
    y = np.array([1.0, 0.0])
    small = face_gap(H, np.array([-1.0, 1e-13]), C, held, y)
    real = face_gap(H, np.array([-1.0, 1e-9]), C, held, y)
    assert small <= 1e-3 * GAP_TOL  # ½ (1e-13)² / 1e-12 = 5e-15
    assert real >= 1e3 * GAP_TOL  # ½ (1e-9)² / 1e-12 = 5e-7


def test_a_stage_is_solved_on_the_directions_it_sees():
    """Directions that H, g and the bounded rows all see at round-off level are left out; a
    direction only the linear term sees, or only a row, stays."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    seen, lp, row_only, unseen = Q[:, :2], Q[:, 2], Q[:, 3], Q[:, 4:]
    A = rng.normal(size=(2, 2)) @ seen.T
    H = A.T @ A
    g = A.T @ rng.normal(size=2) + 0.5 * lp + 1e-14 * unseen[:, 0]
    C = np.vstack([seen[:, 0] + row_only, row_only + 1e-13 * unseen[:, 1]])
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo, hi = np.full(2, -1.0), np.full(2, 1.0)
    R = stage_range(H, g, C, lo, hi)
    assert R is not None and R.shape == (6, 4)
    # R spans exactly the four seen directions: the unseen ones are orthogonal to it
    assert np.abs(R.T @ unseen).max() <= 1e-9
    for d in (seen[:, 0], seen[:, 1], lp, row_only):
        assert np.linalg.norm(R @ (R.T @ d) - d) <= 1e-9
    # an unbounded row does not count: without the bounds only H and g are seen
    R_free = stage_range(H, g, C, np.full(2, -np.inf), np.full(2, np.inf))
    assert R_free is not None and R_free.shape == (6, 3)


@pytest.mark.parametrize("seed", range(5))
def test_primal_active_set_certifies_an_ill_conditioned_semidefinite_stage(seed):
    """A least-squares stage of rank 6 in 10 variables, singular values over four decades, a
    point of norm 10-200: the iterations reach a certified point (re-solving on the working set
    moves it by round-off, which a zero-step test alone never accepted: none of these five
    certified before), and no feasible point sampled around it is better."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(10, 10)))
    s = np.logspace(0, -4, 6)
    B = U @ np.diag(s) @ V[:, :6].T
    c = rng.normal(size=6) * 1e-3
    H, g = B.T @ B, -B.T @ c
    C = rng.normal(size=(8, 10))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo, hi = np.full(8, -np.inf), rng.uniform(0.0, 1.0, 8)
    pt = primal_active_set(H, g, C, lo, hi, np.zeros(10), 3 * 8 + 20)
    assert pt is not None and pt.certificate.passed
    cert = certify(H, g, C, lo, hi, pt.y, pt.z)
    assert cert.passed and cert.primal <= 1e-8

    def f(y):
        return 0.5 * y @ H @ y + g @ y

    # feasible points around the optimum (random directions, pulled back into the limits)
    for _ in range(200):
        d = rng.normal(size=10) * 10.0 ** rng.uniform(-4, 1)
        y = pt.y + d
        over = C @ y - hi
        if over.max() > 0.0:
            continue
        assert f(y) >= f(pt.y) - 1e-9 * max(1.0, abs(f(pt.y)))


@pytest.mark.parametrize("engine", ["kernel", "python"])
def test_a_face_the_held_rows_leave_flat_is_flat_relative_to_the_stage(engine):
    """The held row e₁ leaves the face span(e₂, e₃), on which H = diag(1, 0, 1e-17) is all
    round-off: flat relative to H's largest eigenvalue (not to the face's own 1e-17). A slope
    of 1e-11 along e₃ (1e-12 of the linear term, its round-off) passes; 1e-8 (a real descent,
    ½ (1e-8)² / 1e-12 = 5e-5 of a cost of 50) still fails, and without the held row's push the
    point fails stationarity."""
    old = set_kkt_engine(engine)
    try:
        H = np.diag([1.0, 0.0, 1e-17])
        C = np.eye(3)[:1]
        lo, hi = np.array([-np.inf]), np.array([0.0])
        y, z = np.zeros(3), np.array([10.0])
        flat = certify(H, np.array([-10.0, 0.0, 1e-11]), C, lo, hi, y, z)
        real = certify(H, np.array([-10.0, 0.0, 1e-8]), C, lo, hi, y, z)
        free = certify(H, np.array([-10.0, 0.0, 1e-11]), C, lo, hi, y, np.zeros(1))
    finally:
        set_kkt_engine(old)
    assert flat.passed and flat.gap <= 0.1 * GAP_TOL  # ½ (1e-11)² / 1e-12 / 50 = 1e-12
    assert not real.passed and real.gap >= 1e3 * GAP_TOL
    assert not free.passed


def test_nearly_vanishing_convex_combinations_of_tight_rows_pin_them():
    """Two opposite rows (cos < −1 + 1e-9) are pinned, as are two nearly opposite pairs whose
    differences are nearly parallel (a convex combination of the four of norm 1e-10); a pair at
    cos = −1 + 5e-9 and independent rows are not."""
    e = np.eye(4)

    def unit(S):
        return S / np.linalg.norm(S, axis=1, keepdims=True)

    pair = unit(np.array([e[0], -e[0] + 1e-5 * e[1], e[2]]))
    assert positively_dependent(pair).tolist() == [True, True, False]
    loose = unit(np.array([e[0], -e[0] + 1e-4 * e[1], e[2]]))
    assert not positively_dependent(loose).any()
    d = e[1] + 0.1 * e[2]
    quad = unit(np.array([e[0] + d, e[3] - 14.0 * d, -e[0] + d, -e[3] - 14.0 * d + 1e-10 * e[2]]))
    assert 1.0 + quad[0] @ quad[2] > 1e-2  # no pair is opposite
    assert positively_dependent(quad).all()
    assert not positively_dependent(unit(np.array([e[0], e[1], e[2] - e[0]]))).any()
