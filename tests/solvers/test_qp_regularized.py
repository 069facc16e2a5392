"""The ``regularized`` path's solve (:func:`wbc.solvers.qp.backends.regularized_solve`).

``cases/quadprog_loop.npz`` is a stage of the Scheduler's fuzzed soak (the weighted QP's task
stage on Talos: 44 directions, a Hessian of rank 25 and eigenvalues down to −3e-18, 66 rows)
on which quadprog, given H + 1e-12 max |H_ij| I, loops without end (it has no iteration
limit); at 1e-10 and above it returns in about 1 ms. daqp's dual active set, with an iteration
cap, runs first on the path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbc.solvers.qp import backends
from wbc.solvers.qp.active_set import certified_optimum
from wbc.solvers.qp.backends import REGULARIZED_ITER_LIMIT, regularized_solve

CASE = Path(__file__).with_name("cases") / "quadprog_loop.npz"


@pytest.fixture(scope="module")
def stage():
    data = np.load(CASE)
    return data["H"], data["g"], data["C"], data["lo"], data["hi"]


def _objective(H, g, y):
    return float(0.5 * y @ H @ y + g @ y)


def test_the_solve_ends_within_its_cap_and_certifies(stage):
    """On the stage quadprog loops on: one daqp call within the cap, its point certified with
    no correction, at the cost of proxsuite run on the exact stage (an independent reference:
    1.2e7, the same to 1e-13 measured)."""
    proxsuite = pytest.importorskip("proxsuite")
    H, g, C, lo, hi = stage
    a = regularized_solve(H, g, C, lo, hi)
    assert a.ok and a.y is not None and 0 < a.iterations <= REGULARIZED_ITER_LIMIT
    pt = certified_optimum(H, g, C, lo, hi, a.y, a.z)
    assert pt is not None and pt.certificate.corrections == 0
    qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, C.shape[0])
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-12, 0.0, 100_000
    # (its default infeasibility test fires on this stage, whose start y = 0 breaks a row by
    # 2280 row units)
    qp.settings.eps_primal_inf = qp.settings.eps_dual_inf = 1e-14
    qp.init(H, g, None, None, C, lo, hi)
    qp.solve()
    ref = _objective(H, g, np.asarray(qp.results.x))
    assert abs(_objective(H, g, pt.y) - ref) <= 1e-9 * max(1.0, abs(ref))


def test_the_cap_is_daqps_iteration_limit(stage, monkeypatch):
    """With a cap of 5 working-set changes the call stops there and reports no point (the
    cascade then goes on to its next path)."""
    H, g, C, lo, hi = stage
    monkeypatch.setattr(backends, "REGULARIZED_ITER_LIMIT", 5)
    a = backends.regularized_solve(H, g, C, lo, hi)
    assert not a.ok and a.y is None and a.iterations <= 5
    assert "exit flag" in a.status


def test_an_empty_stage_is_solved_by_its_bounds():
    lo, hi = np.array([-1.0]), np.array([1.0])
    a = regularized_solve(np.zeros((0, 0)), np.zeros(0), np.zeros((1, 0)), lo, hi)
    assert a.ok and a.y.shape == (0,)
