"""The compiled certified optimum of a stage (one kernel call) against the same steps taken one
call at a time in Python (:func:`wbc.solvers.qp.active_set.certified_optimum_reference` on the
compiled solves).

Both run the same corrections, fallbacks and tightening on the same workspace, so where no
flat-face descent moves the point the two give the same bits. Where one does, the descent's
direction comes from a null-space basis and an eigen-decomposition (Eigen's against LAPACK's):
its blocking row and step agree to round-off, and along a flat valley a round-off change of the
step moves the end point along the valley. There both points certify, and their objectives agree
to round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from kkt_engines import engine
from test_qp_corrections_kernel import previous_set, start_point, talos_like_stage
from test_qp_flat import S_WRONG, exact_optimum, valley

import wbc.solvers.qp.flat as flat
from wbc.solvers.qp.active_set import certified_optimum, certified_optimum_reference
from wbc.solvers.qp.compiled_corrections import certified_kernel
from wbc.solvers.qp.equality import CertifiedPoint

#: Objectives of two certified points of one stage, relative to max(1, |f|).
SAME_COST = 1e-12

#: How many of the 36 starts from points and of the 24 starts from sets below certify (as
#: measured, on both).
CERTIFIED_FROM_POINTS = 23
CERTIFIED_FROM_SETS = 17


def objective(H, g, y) -> float:
    return float(0.5 * y @ (H @ y) + g @ y)


def reference_with_descents(H, g, C, lo, hi, y, z, start=None):
    """The Python composition and the number of descent steps it took."""
    steps = [0]
    descent = flat._descent_point

    def counted(*args):
        out = descent(*args)
        steps[0] += out is not None
        return out

    flat._descent_point = counted
    try:
        with engine("kernel"):
            ref = certified_optimum_reference(H, g, C, lo, hi, y, z, start=start)
    finally:
        flat._descent_point = descent
    return ref, steps[0]


def assert_as_reference(H, g, C, lo, hi, y, z, start=None) -> CertifiedPoint | None:
    ref, steps = reference_with_descents(H, g, C, lo, hi, y, z, start)
    out = certified_kernel(H, g, C, lo, hi, y, z, 40, math.inf, start)
    assert (ref is None) == (out is None)
    if ref is None or out is None:
        return None
    assert out.certificate.passed
    if steps == 0:
        np.testing.assert_array_equal(out.y, ref.y)
        np.testing.assert_array_equal(out.z, ref.z)
        np.testing.assert_array_equal(out.upper, ref.upper)
        np.testing.assert_array_equal(out.lower, ref.lower)
        assert out.certificate.corrections == ref.certificate.corrections
    else:
        f_ref, f_out = objective(H, g, ref.y), objective(H, g, out.y)
        assert abs(f_out - f_ref) <= SAME_COST * max(1.0, abs(f_ref))
    return out


def test_compiled_certified_optimum_is_the_reference():
    """From the origin, near the optimum (a backend's answer) and far outside the bounds, on
    stages with and without a degenerate vertex: the same outcome as the reference; most of
    them certify (some from far or at a degenerate vertex do not, on both)."""
    certified = 0
    for seed in range(12):
        for how in ("origin", "backend", "far"):
            # (a degenerate vertex only where the start is not the numpy engine's optimum)
            H, g, C, lo, hi = talos_like_stage(seed, degenerate=seed % 3 == 0 and how != "backend")
            y, z = start_point(seed, H, g, C, lo, hi, how)
            certified += assert_as_reference(H, g, C, lo, hi, y, z) is not None
    assert certified >= CERTIFIED_FROM_POINTS


def test_compiled_certified_optimum_from_a_start_set_is_the_reference():
    """From the previous tick's set (exact, one row freed, one row added) and a start off the
    optimum: the same outcome as the reference; most of them certify."""
    certified = 0
    for seed in range(8):
        H, g, C, lo, hi = talos_like_stage(400 + seed)
        y0 = np.random.default_rng(seed).standard_normal(H.shape[0]) * 0.1
        for change in ("same", "freed", "added"):
            start = previous_set(seed, H, g, C, lo, hi, change)
            certified += assert_as_reference(H, g, C, lo, hi, y0, None, start) is not None
    assert certified >= CERTIFIED_FROM_SETS


@pytest.mark.parametrize("from_vertex", [True, False])
def test_the_compiled_descent_runs_down_the_valley(from_vertex):
    """The vertex at the valley's mouth certifies; the compiled call leaves it (and the origin)
    for the valley's end, as the reference does (a descent, the same point to round-off)."""
    s = S_WRONG
    H, g, C, lo, hi = valley(s)
    y0 = np.array([float(-g[0]), 0.0]) if from_vertex else np.zeros(2)
    ref, steps = reference_with_descents(H, g, C, lo, hi, y0, None)
    assert steps >= 1 and ref is not None
    out = certified_kernel(H, g, C, lo, hi, y0, None, 40, math.inf)
    assert out is not None and out.certificate.passed
    np.testing.assert_allclose(out.y, ref.y, rtol=0, atol=1e-9)
    assert abs(objective(H, g, out.y) - exact_optimum(s)) <= 1e-12 * 0.5 * float(g @ g)


def test_certified_optimum_dispatches_to_the_compiled_call():
    """The public function is the compiled call under the kernel engine, the composition under
    the numpy one."""
    H, g, C, lo, hi = talos_like_stage(3)
    y = np.zeros(H.shape[0])
    with engine("kernel"):
        a = certified_optimum(H, g, C, lo, hi, y, None)
    b = certified_kernel(H, g, C, lo, hi, y, None, 40, math.inf)
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.y, b.y)
    with engine("python"):
        c = certified_optimum(H, g, C, lo, hi, y, None)
        d = certified_optimum_reference(H, g, C, lo, hi, y, None)
    assert c is not None and d is not None
    np.testing.assert_array_equal(c.y, d.y)


def test_a_non_finite_start_gives_none_not_an_exception():
    H, g, C, lo, hi = talos_like_stage(1)
    y = np.full(H.shape[0], np.nan)
    with engine("kernel"):
        assert certified_optimum(H, g, C, lo, hi, y, None) is None
