"""The compiled first paths of a cascade stage (one kernel call) against the numpy ones, on the
stages of binding closed loops and on stages built to need each branch.

On every stage of ``talos-torque-bound`` (weighted QP and HQP) and ``hubo2plus-friction-bound``
(HQP), the compiled call and the numpy steps run from the same stage: the same bounds and
constant rows to the bit, the same seen directions (the same span), the same path, and the same
certified point to round-off of the stage's conditioning. Built stages cover the branches the
loops rarely take: a stage that sees no direction (``skipped``), one whose directions a
reduction drops, one that starts infeasible, and the time budget spent before the first path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from kkt_engines import engine

from wbc.app.bench_cases import CASES
from wbc.app.bench_loop import ClosedLoop
from wbc.solvers.qp.budget import Clock
from wbc.solvers.qp.first_paths import first_paths_kernel
from wbc.solvers.qp.paths import StagePaths, _Trace
from wbc.solvers.qp.rows import Cascade, drop_constant_rows, stage_bounds, stage_range

#: Points of the two, relative to max(1, ‖y‖∞) (round-off times the stages' conditioning).
SAME_POINT = 1e-8


def _span(R: np.ndarray | None, p: int) -> np.ndarray:
    return np.eye(p) if R is None else R @ R.T


def _lifted(y: np.ndarray, R: np.ndarray | None) -> np.ndarray:
    return y if R is None else R @ y


_COMPILED = StagePaths._first_paths


def _compare(self, cas, key, H, g, CZ, cx, y0, trace, seen):
    """Both first paths on one stage; returns the compiled one's (the cascade goes on)."""
    ref_trace = _Trace(free=trace.free)
    ref = self._first_paths_reference(cas, key, H, g, CZ, cx, y0, ref_trace)
    out = _COMPILED(self, cas, key, H, g, CZ, cx, y0, trace)
    assert (ref is None) == (out is None)
    if ref is None or out is None:
        seen["skipped"] += 1
        return out
    Hr, gr, CZr, lo_r, hi_r, y0r, R_r, acc_r, later_r = ref
    _, _, _, lo, hi, _, R, acc, _ = out
    np.testing.assert_array_equal(lo, lo_r)
    np.testing.assert_array_equal(hi, hi_r)
    assert (R is None) == (R_r is None)
    p = H.shape[0]
    np.testing.assert_allclose(_span(R, p), _span(R_r, p), rtol=0, atol=1e-9)
    # the numpy first paths: the unconstrained optimum (when not tried on the whole basis) and
    # the previous set, on the reduced stage
    for path in later_r[:2] if acc_r is None else ():
        if path not in ("unconstrained", "kkt_first"):
            break
        acc_r = self._path(path, cas, key, Hr, gr, CZr, lo_r, hi_r, y0r, ref_trace)
        if acc_r is not None:
            ref_trace.path = path
            break
    assert (acc is None) == (acc_r is None)
    if acc is not None and acc_r is not None:
        assert trace.path == ref_trace.path
        seen[trace.path] += 1
        a, b = _lifted(acc.y, R), _lifted(acc_r.y, R_r)
        assert np.abs(a - b).max() <= SAME_POINT * max(1.0, np.abs(b).max())
        assert acc.cert.passed
    else:
        seen["open"] += 1
    return out


@pytest.mark.parametrize(
    "case, config, ticks",
    [("talos-torque-bound", "qp", 40), ("talos-torque-bound", "hqp", 30),
     ("hubo2plus-friction-bound", "hqp", 30)],
)  # fmt: skip
def test_compiled_first_paths_are_the_numpy_ones_on_binding_loops(case, config, ticks, monkeypatch):
    seen = {"unconstrained": 0, "kkt_first": 0, "skipped": 0, "open": 0}

    def both(self, cas, key, H, g, CZ, cx, y0, trace):
        return _compare(self, cas, key, H, g, CZ, cx, y0, trace, seen)

    bench = CASES[case]()
    bench.options = dict(bench.options, qp_options={"time_budget": None})
    loop = ClosedLoop(bench, config)
    with engine("kernel"):
        monkeypatch.setattr(StagePaths, "_first_paths", both)
        loop.run(ticks)
    # the loops bind: most stages are certified on the previous tick's set
    assert seen["kkt_first"] >= ticks // 2, seen


class _Stages(StagePaths):
    """The stage paths alone, with a clock and no backend call expected."""

    def __init__(self, seconds: float = math.inf):
        self.kkt_first, self.rcond, self.feas_tol = True, 1e-10, 1e-9
        self._clock = Clock(seconds)
        self._masks, self._duals = {}, {}


def _stage(seed: int, p: int = 8, m: int = 12, seen: int | None = None):
    """A least-squares stage (H = BᵀB of rank `seen` when given) with rows around the origin."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((seen if seen is not None else p, p))
    H, g = B.T @ B, B.T @ rng.standard_normal(B.shape[0]) * 3.0
    C = rng.standard_normal((m, p))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    ln, un = -rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    return H, g, C, ln, un


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("feasible", [True, False])
def test_built_stages_take_the_same_first_paths(seed, feasible):
    H, g, C, ln, un = _stage(seed, seen=5 if seed % 2 else None)
    p = H.shape[0]
    x = np.zeros(p) if feasible else C[0] * 2.0  # infeasible: row 0 far past its bound
    cas = Cascade(x=x, Z=np.eye(p), Cn=C, ln=ln, un=un, feasible=feasible)
    cx = C @ x
    lo, hi = stage_bounds(cas, cx)
    CZ, lo, hi = drop_constant_rows(cas, C, lo, hi)
    R = stage_range(H, g, CZ, lo, hi) if feasible else None
    out = first_paths_kernel(H, g, C, cx, ln, un, feasible, None, None, None, None, True)
    np.testing.assert_array_equal(out.lo, lo)
    np.testing.assert_array_equal(out.hi, hi)
    assert (out.R is None) == (R is None)
    if R is not None and out.R is not None:
        assert out.R.shape == R.shape
        np.testing.assert_allclose(out.R @ out.R.T, R @ R.T, rtol=0, atol=1e-9)
        assert out.H is not None and out.g is not None
        np.testing.assert_allclose(out.H, out.R.T @ H @ out.R, rtol=0, atol=1e-12)
    stages = _Stages()
    ref = stages._first_paths_reference(cas, "s", H, g, C, cx, None, _Trace())
    assert ref is not None
    acc_r = None
    Hr, gr, CZr, lo_r, hi_r, y0r, _, _, _ = ref
    with engine("kernel"):
        acc_r = stages._path("unconstrained", cas, "s", Hr, gr, CZr, lo_r, hi_r, y0r, _Trace())
    assert (out.path == "unconstrained") == (acc_r is not None)
    if acc_r is not None and out.point is not None:
        ref_y, got = _lifted(acc_r.y, ref[6]), _lifted(out.point.y, out.R)
        np.testing.assert_allclose(got, ref_y, rtol=0, atol=1e-9 * max(1, np.abs(ref_y).max()))


def test_a_stage_that_sees_nothing_is_skipped():
    p, m = 4, 6
    H, g = np.zeros((p, p)), np.zeros(p)
    rng = np.random.default_rng(1)
    C = rng.standard_normal((m, p)) * 1e-14  # constant rows: opened, and nothing seen
    out = first_paths_kernel(
        H, g, C, np.zeros(m), -np.ones(m), np.ones(m), True, None, None, None, None, True
    )
    assert out.path == "skipped"
    assert np.all(np.isinf(out.lo)) and np.all(np.isinf(out.hi))


def test_frozen_rows_are_opened_and_zeroed():
    H, g, C, ln, un = _stage(2)
    frozen = np.zeros(C.shape[0], dtype=bool)
    frozen[[1, 4]] = True
    out = first_paths_kernel(
        H, g, C, np.zeros(C.shape[0]), ln, un, True, frozen, None, None, None, False
    )
    assert out.path == "open" and out.point is None
    assert np.all(out.CZ[frozen] == 0.0) and np.all(np.isinf(out.lo[frozen]))
    np.testing.assert_array_equal(out.CZ[~frozen], C[~frozen])


def test_the_previous_set_is_certified_from_the_warm_start():
    """A binding stage: the unconstrained optimum breaks a row, the optimum's own set given as
    the previous one is certified (``kkt_first``), at the numpy path's point."""
    H, g, C, ln, un = _stage(5)
    g = g * 50.0  # far outside the rows: some bind
    p, m = H.shape[0], C.shape[0]
    stages = _Stages()
    cas = Cascade(x=np.zeros(p), Z=np.eye(p), Cn=C, ln=ln, un=un, feasible=True)
    lo, hi = stage_bounds(cas, np.zeros(m))
    with engine("kernel"):
        opt = stages._certified(H, g, C, lo, hi, np.zeros(p), None)
    assert opt is not None and (opt.masks[0] | opt.masks[1]).any()
    y0 = opt.y + 1e-3
    out = first_paths_kernel(H, g, C, np.zeros(m), ln, un, True, None, y0, None, opt.masks, True)
    assert out.path == "kkt_first" and out.point is not None and out.strict is not None
    np.testing.assert_allclose(out.point.y, opt.y, rtol=0, atol=1e-9 * max(1, abs(opt.y).max()))
    np.testing.assert_array_equal(out.strict, opt.strict)


def test_a_spent_budget_runs_no_path_after_the_first():
    H, g, C, ln, un = _stage(5)
    g = g * 50.0
    m = C.shape[0]
    up = np.zeros(m, dtype=bool)
    up[0] = True
    out = first_paths_kernel(
        H, g, C, np.zeros(m), ln, un, True, None, None, None, (up, ~up & False), True,
        deadline=0.0,
    )  # fmt: skip
    assert out.path == "open" and out.point is None


def test_bad_arguments_raise_wbc_errors():
    from wbc.errors import NonFiniteError, ShapeError

    H, g, C, ln, un = _stage(0)
    m = C.shape[0]
    cx = np.zeros(m)
    with pytest.raises(ShapeError):
        first_paths_kernel(H, g[:-1], C, cx, ln, un, True, None, None, None, None, True)
    with pytest.raises(ShapeError):
        first_paths_kernel(H, g, C, cx[:-1], ln, un, True, None, None, None, None, True)
    bad = H.copy()
    bad[0, 0] = np.nan
    with pytest.raises(NonFiniteError):
        first_paths_kernel(bad, g, C, cx, ln, un, True, None, None, None, None, True)
    with pytest.raises(NonFiniteError):
        first_paths_kernel(H, g, C, cx, np.full(m, np.nan), un, True, None, None, None, None, True)
