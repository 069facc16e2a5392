"""The fallbacks of a stage's corrections start from a feasible point.

When no guessed set certifies, a degenerate vertex is resolved or primal active-set steps are
taken, both from a feasible point. They used to start from the start point (a backend's answer,
or the previous tick's set's KKT point) and did not run at all when it broke a row. On a stage
with a singular Hessian the corrections can cycle between two sets a row apart, each of whose
points is feasible and within round-off of the optimum, while the start breaks rows by far more
(on Talos with the HQP, the previous set's KKT point moved a free row 40 past its bound along a
flat direction). The fallbacks now start from the feasible point of least objective that the
corrections solved. The optimum they reach is checked against proxsuite run directly on the
stage, at a tight tolerance, not through the cascade.
"""

from __future__ import annotations

import numpy as np
import proxsuite
import pytest
from kkt_engines import engine
from test_qp_corrections_kernel import start_point, talos_like_stage

from wbc import _kernel
from wbc.solvers.qp.active_set import _after_corrections, _corrections, certified_optimum
from wbc.solvers.qp.certificate import PRIMAL_TOL
from wbc.solvers.qp.compiled_corrections import corrections_and_feasible

#: Seeds of talos_like_stage scanned, and how many of them (started far outside the bounds)
#: need the feasible start: the corrections fail, a feasible point was solved, and the
#: fallbacks from the start point certify nothing (as measured: 20 of 300; the bound leaves two
#: of margin for another platform's round-off).
SEEDS = range(300)
NEED_IT = 18

#: Objectives of the certified point and of proxsuite's, relative to max(1, |f|).
SAME_COST = 1e-6


def objective(H, g, y) -> float:
    return float(0.5 * y @ (H @ y) + g @ y)


def violation(C, lo, hi, y) -> float:
    cy = C @ y
    return float(max(0.0, np.max(lo - cy), np.max(cy - hi)))


def proxsuite_optimum(H, g, C, lo, hi) -> float:
    """The stage's optimal cost from proxsuite's dense solver alone (tight tolerance)."""
    n, m = H.shape[0], C.shape[0]
    qp = proxsuite.proxqp.dense.QP(n, 0, m)
    qp.settings.eps_abs = 1e-11
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 200_000
    qp.settings.eps_dual_inf = 1e-14
    qp.init(H, g, None, None, C, lo, hi)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.PROXQP_SOLVED
    return objective(H, g, qp.results.x)


def cases():
    """The seeds whose far start needs the feasible start of the fallbacks."""
    out = []
    for seed in SEEDS:
        H, g, C, lo, hi = talos_like_stage(seed, degenerate=seed % 3 == 0)
        y, z = start_point(seed, H, g, C, lo, hi, "far")
        with engine("kernel"):
            pt, feasible = corrections_and_feasible(H, g, C, lo, hi, y, z, 40, np.inf, True)
            if pt is not None or feasible is None:
                continue
            if _after_corrections(H, g, C, lo, hi, y, z, np.inf) is not None:
                continue
        out.append((seed, (H, g, C, lo, hi), (y, z), feasible))
    return out


@pytest.fixture(scope="module")
def needing():
    return cases()


def test_enough_stages_need_the_feasible_start(needing):
    assert len(needing) >= NEED_IT


def test_the_feasible_point_meets_every_row_and_the_start_does_not(needing):
    for _, (H, g, C, lo, hi), (y, z), feasible in needing:
        assert violation(C, lo, hi, y) > 1e3 * PRIMAL_TOL
        assert violation(C, lo, hi, feasible) <= PRIMAL_TOL
        # the numpy corrections keep a feasible point of their own (round-off may pick another)
        with engine("python"):
            pt, ref = _corrections(H, g, C, lo, hi, y, z, 40)
        if pt is None and ref is not None:
            assert violation(C, lo, hi, ref) <= PRIMAL_TOL


@pytest.mark.parametrize("kind", ["kernel", "python"])
def test_the_fallbacks_from_it_reach_the_optimum(needing, kind):
    """Both engines certify the stage from the far start, at proxsuite's optimal cost."""
    certified = 0
    for _, (H, g, C, lo, hi), (y, z), _f in needing:
        with engine(kind):
            pt = certified_optimum(H, g, C, lo, hi, y, z)
        if pt is None:
            continue
        certified += 1
        assert pt.certificate.passed
        f, f_ref = objective(H, g, pt.y), proxsuite_optimum(H, g, C, lo, hi)
        assert abs(f - f_ref) <= SAME_COST * max(1.0, abs(f_ref))
    assert certified == len(needing)


def test_the_binding_returns_the_feasible_point_only_on_failure(needing):
    _, (H, g, C, lo, hi), (y, z), feasible = needing[0]
    assert _kernel.qp_correct_active_set(H, g, C, lo, hi, y, z, 40, np.inf, True) is None
    failed = _kernel.qp_correct_active_set(H, g, C, lo, hi, y, z, 40, np.inf, True, None, True)
    assert isinstance(failed, tuple) and len(failed) == 2
    assert failed[0] is None
    np.testing.assert_array_equal(failed[1], feasible)
    # from the stage's optimum the corrections certify at once: (the point, None)
    with engine("kernel"):
        opt = certified_optimum(H, g, C, lo, hi, y, z)
    ok = _kernel.qp_correct_active_set(H, g, C, lo, hi, opt.y, opt.z, 40, np.inf, True, None, True)
    assert ok[0] is not None and ok[1] is None
    plain = _kernel.qp_correct_active_set(H, g, C, lo, hi, opt.y, opt.z, 40, np.inf, True)
    np.testing.assert_array_equal(plain[0], ok[0][0])
