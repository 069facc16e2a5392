"""The compiled active-set corrections and tightening against their numpy references, and the
checked boundary of the compiled entry points.

Stages shaped like the Talos cascade's (n 20–60 directions, m 40–120 unit-norm rows, least-squares
Hessians of deficient rank, some rows binding at the optimum, dependent rows meeting at a
degenerate vertex, starts far outside the feasible set) are solved from the same start by
:func:`wbc.solvers.qp.active_set.certified_optimum` on both KKT engines: the active sets are the
same and the points and multipliers agree to 1e-10 relative. The compiled NNLS gives scipy's
multipliers to 1e-12. Bad shapes, NaN and bad parameters raise :mod:`wbc.errors` exceptions
(fuzzed with hypothesis).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from kkt_engines import engine, rel
from scipy.optimize import nnls
from stage_fuzz import BAD, small_stage, spoiled

from wbc import _kernel
from wbc.errors import InputError, InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp.active_set import _guessed_set_corrections, certified_optimum
from wbc.solvers.qp.certificate import KKT_RCOND
from wbc.solvers.qp.equality import CertifiedPoint, solve_on_active_set
from wbc.solvers.qp.refine import tighten, tighten_reference

#: Agreement of the engines (relative to max(1, the quantity's largest entry)).
AGREE = 1e-10


def talos_like_stage(seed: int, degenerate: bool = False):
    """A stage as the cascade builds them: H = AᵀA of deficient rank, g = Aᵀc (c far from
    reachable, so that rows bind), unit-norm rows with bounds around the origin (some one-sided),
    optionally rows that are combinations of others (a degenerate vertex where they meet)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 61))
    m = int(rng.integers(40, 121))
    r = int(rng.integers(n // 2, n + 1))
    A = rng.standard_normal((r, n)) * np.logspace(0, -3, r)[:, None]
    H = A.T @ A
    g = A.T @ (rng.standard_normal(r) * 20.0)
    C = rng.standard_normal((m, n))
    if degenerate:
        # rows meeting at one vertex: combinations of the first few, with bounds that put them
        # all at their bound at the point where the first ones are
        k = int(rng.integers(2, 5))
        y0 = rng.standard_normal(n) * 0.1
        for i in range(k, min(2 * k + 2, m)):
            C[i] = rng.random(k) @ C[:k]
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo = -rng.uniform(0.05, 1.0, m)
    hi = rng.uniform(0.05, 1.0, m)
    if degenerate:
        cy = C @ y0
        lo[: 2 * k + 2] = cy[: 2 * k + 2] - rng.uniform(0.05, 1.0, min(2 * k + 2, m))
        hi[: 2 * k + 2] = cy[: 2 * k + 2]
    lo[rng.random(m) < 0.2] = -np.inf
    hi[rng.random(m) < 0.1] = np.inf
    return H, g, C, lo, hi


def start_point(seed: int, H, g, C, lo, hi, how: str):
    """A start as the paths give them: the origin (feasible), a perturbed optimum with its
    multipliers (a backend's answer), or a point far outside the bounds (an infeasible guess)."""
    rng = np.random.default_rng(10_000 + seed)
    n, m = H.shape[0], C.shape[0]
    if how == "origin":
        return np.zeros(n), None
    if how == "far":
        return rng.standard_normal(n) * 10.0, rng.standard_normal(m)
    with engine("python"):
        ref = certified_optimum(H, g, C, lo, hi, np.zeros(n), None)
    assert ref is not None
    return ref.y + rng.standard_normal(n) * 1e-6, ref.z + rng.standard_normal(m) * 1e-8


def both(H, g, C, lo, hi, y, z) -> tuple[CertifiedPoint | None, CertifiedPoint | None]:
    with engine("python"):
        ref = certified_optimum(H, g, C, lo, hi, y, z)
    with engine("kernel"):
        out = certified_optimum(H, g, C, lo, hi, y, z)
    return ref, out


def assert_same(ref: CertifiedPoint | None, out: CertifiedPoint | None) -> None:
    assert (ref is None) == (out is None)
    if ref is None or out is None:
        return
    assert np.array_equal(out.upper, ref.upper) and np.array_equal(out.lower, ref.lower)
    assert rel(out.y, ref.y) <= AGREE
    assert rel(out.z, ref.z) <= AGREE
    assert out.certificate.passed == ref.certificate.passed
    assert out.certificate.corrections == ref.certificate.corrections
    assert out.certificate.active == ref.certificate.active


@pytest.mark.parametrize("how", ["origin", "backend", "far"])
@pytest.mark.parametrize("seed", range(12))
def test_certified_optimum_matches_the_reference(seed, how):
    H, g, C, lo, hi = talos_like_stage(seed)
    y, z = start_point(seed, H, g, C, lo, hi, how)
    ref, out = both(H, g, C, lo, hi, y, z)
    if how != "far":  # from far outside, no guessed set may certify (and no fallback applies)
        assert ref is not None and ref.certificate.passed
        assert (ref.upper | ref.lower).any(), "the stage must have binding rows"
    assert_same(ref, out)


@pytest.mark.parametrize("seed", range(12))
def test_degenerate_vertices_match_the_reference(seed):
    H, g, C, lo, hi = talos_like_stage(100 + seed, degenerate=True)
    for how in ("origin", "far"):
        y, z = start_point(seed, H, g, C, lo, hi, how)
        ref, out = both(H, g, C, lo, hi, y, z)
        assert_same(ref, out)


@pytest.mark.parametrize("seed", range(12))
def test_compiled_loop_is_the_numpy_loop_on_the_compiled_solves(seed):
    """Same solves and certificate (the kernel engine) under both loops: the same sets, the same
    number of corrections, the same points to round-off."""
    H, g, C, lo, hi = talos_like_stage(200 + seed, degenerate=seed % 2 == 1)
    y, z = start_point(seed, H, g, C, lo, hi, "far")
    with engine("kernel"):
        ref = _guessed_set_corrections(H, g, C, lo, hi, y, z, 40)
        if ref is not None:
            ref = tighten_reference(H, g, C, lo, hi, ref)
        out = _kernel.qp_correct_active_set(H, g, C, lo, hi, y, z, 40, np.inf, True)
    assert (ref is None) == (out is None)
    if ref is None or out is None:
        return
    yk, zk, side, _, corrections = out
    assert np.array_equal(side > 0, ref.upper) and np.array_equal(side < 0, ref.lower)
    assert corrections == ref.certificate.corrections
    assert rel(yk, ref.y) <= AGREE and rel(zk, ref.z) <= AGREE


def previous_set(seed: int, H, g, C, lo, hi, change: str):
    """A start set as the previous tick leaves it: the optimum's own active set, one held row
    freed, or one more row held (a free row at its nearer bound)."""
    with engine("kernel"):  # (its fallbacks certify degenerate vertices numpy's may not)
        opt = certified_optimum(H, g, C, lo, hi, np.zeros(H.shape[0]), None)
    assert opt is not None
    upper, lower = opt.upper.copy(), opt.lower.copy()
    rng = np.random.default_rng(20_000 + seed)
    held, free = np.flatnonzero(upper | lower), np.flatnonzero(~(upper | lower))
    if change == "freed" and held.size:
        upper[held[rng.integers(held.size)]] = lower[held[rng.integers(held.size)]] = False
    if change == "added" and free.size:
        i = free[rng.integers(free.size)]
        near_hi = np.isfinite(hi[i]) and (not np.isfinite(lo[i]) or rng.random() < 0.5)
        (upper if near_hi else lower)[i] = True
    return upper, lower


@pytest.mark.parametrize("change", ["same", "freed", "added"])
@pytest.mark.parametrize("seed", range(10))
def test_start_set_matches_the_reference(seed, change):
    """From the previous tick's active set (exact, one row short, one row extra) and a start
    point off the optimum: both engines reach the same set, point and multipliers; and both
    give what the corrections give from that set's KKT point (the start they replace)."""
    H, g, C, lo, hi = talos_like_stage(400 + seed)
    start = previous_set(seed, H, g, C, lo, hi, change)
    y0 = np.random.default_rng(seed).standard_normal(H.shape[0]) * 0.1
    with engine("python"):
        ref = certified_optimum(H, g, C, lo, hi, y0, None, start=start)
    with engine("kernel"):
        out = certified_optimum(H, g, C, lo, hi, y0, None, start=start)
    assert_same(ref, out)
    with engine("python"):
        yp, zp = solve_on_active_set(H, g, C, lo, hi, start[0], start[1], y0)
        two = certified_optimum(H, g, C, lo, hi, yp, zp)
    assert_same(two, ref)


def test_start_set_is_checked():
    H, g, C, lo, hi = small_stage(4, 6)
    y = np.zeros(4)
    with pytest.raises(ShapeError, match="side"):
        _kernel.qp_correct_active_set(
            H, g, C, lo, hi, y, None, 5, np.inf, True, np.zeros(5, np.int8)
        )
    with pytest.raises(InvalidParameterError, match="side must hold"):
        bad = np.zeros(6, np.int8)
        bad[2] = 3
        _kernel.qp_correct_active_set(H, g, C, lo, hi, y, None, 5, np.inf, True, bad)


@pytest.mark.parametrize("seed", range(20))
def test_tighten_matches_the_reference(seed):
    """The tightening alone, from a point certified on a set with an extra held row (the
    tolerance lets it pass) or an exact one: same set and point as numpy's."""
    H, g, C, lo, hi = talos_like_stage(300 + seed)
    with engine("python"):
        pt = certified_optimum(H, g, C, lo, hi, np.zeros(H.shape[0]), None)
        if pt is None:  # the numpy fallbacks (not compiled) can fail where the kernel's pass
            pytest.skip("no numpy-certified point to tighten on this stage")
        ref = tighten(H, g, C, lo, hi, pt)
    with engine("kernel"):
        out = tighten(H, g, C, lo, hi, pt)
    assert_same(ref, out)


@pytest.mark.parametrize("seed", range(40))
def test_nnls_gives_scipys_multipliers(seed):
    """Tall, wide and rank-deficient (dependent columns: a degenerate vertex's held rows)."""
    rng = np.random.default_rng(400 + seed)
    n = int(rng.integers(5, 60))
    k = int(rng.integers(1, 40))
    A = rng.standard_normal((n, k))
    if seed % 3 == 0 and k > 3:
        A[:, -2:] = A[:, :2] @ rng.random((2, 2))  # dependent columns
    b = rng.standard_normal(n) * 3.0
    x_ref, _ = nnls(A, b, maxiter=50 * k)
    x = _kernel.nnls(A, b, 50 * k)
    assert x is not None
    assert float(np.abs(x - x_ref).max()) <= 1e-12 * max(1.0, float(np.abs(x_ref).max()))


def test_deadline_in_the_past_still_runs_the_first_solve():
    """As the numpy loop: the deadline is checked before each correction after the first."""
    H, g, C, lo, hi = talos_like_stage(7)
    y = np.zeros(H.shape[0])
    with engine("kernel"):
        ref = certified_optimum(H, g, C, lo, hi, y, None)
    assert ref is not None
    first = _kernel.qp_correct_active_set(H, g, C, lo, hi, y, None, 40, -1.0, False)
    if ref.certificate.corrections == 0:
        assert first is not None and first[4] == 0
    else:
        assert first is None  # the first set failed and no correction may start


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 8),
    m=st.integers(0, 8),
    which=st.sampled_from(["H", "g", "C", "lo", "hi", "y", "z"]),
    bad=BAD,
)
def test_bad_input_raises_wbc_errors(n, m, which, bad):
    H, g, C, lo, hi = small_stage(n, m)
    args = {"H": H, "g": g, "C": C, "lo": lo, "hi": hi, "y": np.zeros(n), "z": np.zeros(m)}
    args = spoiled(args, which, bad)
    if args is None:
        return
    # ±inf is a bound; a non-finite z only takes the backend's multipliers out of the guess
    valid = (bad == "inf" and which in ("lo", "hi")) or (bad != "shape" and which == "z")
    call = (args["H"], args["g"], args["C"], args["lo"], args["hi"], args["y"], args["z"])
    if valid:
        _kernel.qp_correct_active_set(*call, 10, np.inf, True)
        return
    with pytest.raises((ShapeError, NonFiniteError)) as info:
        _kernel.qp_correct_active_set(*call, 10, np.inf, True)
    assert isinstance(info.value, InputError)
    with pytest.raises((ShapeError, NonFiniteError)):
        _kernel.qp_tighten(*call, np.zeros(m, dtype=np.int8), 0, np.inf)


def test_bad_parameters_raise_invalid_parameter_error():
    H, g, C, lo, hi = small_stage(4, 3)
    y = np.zeros(4)
    with pytest.raises(InvalidParameterError, match="max_corrections"):
        _kernel.qp_correct_active_set(H, g, C, lo, hi, y, None, -1, np.inf, True)
    with pytest.raises(InvalidParameterError, match="remaining"):
        _kernel.qp_correct_active_set(H, g, C, lo, hi, y, None, 5, np.nan, True)
    with pytest.raises(InvalidParameterError, match="side"):
        side = np.array([0, 2, 0], dtype=np.int8)
        _kernel.qp_tighten(H, g, C, lo, hi, y, np.zeros(3), side, 0, np.inf)
    with pytest.raises(InvalidParameterError, match="maxiter"):
        _kernel.nnls(np.eye(3), np.ones(3), 0)
    with pytest.raises(ShapeError):
        _kernel.nnls(np.eye(3), np.ones(4), 10)


@pytest.mark.parametrize("seed", range(8))
def test_the_kept_factorization_of_the_held_rows_is_theirs(seed):
    """The kernel keeps the held rows' factorization, the face and its projected Hessian from
    one KKT solve to the next on the same rows: whatever was solved between (the same rows with
    another H, g, start or rank threshold; other rows), a solve gives the bits it gives on a
    fresh factorization."""
    H, g, C, lo, hi = talos_like_stage(600 + seed)
    upper, lower = previous_set(seed, H, g, C, lo, hi, "same")
    side = upper.astype(np.int8) - (lower & ~upper)
    rng = np.random.default_rng(700 + seed)
    y0 = rng.standard_normal(H.shape[0]) * 0.1
    other = np.zeros_like(side)
    other[rng.permutation(C.shape[0])[: max(1, int(np.count_nonzero(side)) // 2)]] = 1
    _kernel.qp_kkt_point(H, g, C, lo, hi, other, y0)  # other rows: a fresh factorization next
    ref = _kernel.qp_kkt_point(H, g, C, lo, hi, side, y0, KKT_RCOND)
    B = rng.standard_normal(H.shape)
    between = [
        (H + 0.1 * B @ B.T, g, side, y0, KKT_RCOND),  # the same rows, another H: P is not kept
        (H, 2.0 * g, side, 2.0 * y0, KKT_RCOND),
        (H, g, side, y0, 1e-6),  # another rank threshold: the factorization is not kept
        (H, g, other, y0, KKT_RCOND),
    ]

    def solve(Hs, gs, ss, ys, rcond=KKT_RCOND):
        return _kernel.qp_kkt_point(Hs, gs, C, lo, hi, ss, ys, rcond)

    for b in between:
        solve(H, g, other, y0)
        fresh = solve(*b)
        solve(H, g, side, y0)  # b right after the reference's rows, then the reference again
        for kept, own in ((solve(*b), fresh), (solve(H, g, side, y0), ref)):
            assert np.array_equal(kept[0], own[0], equal_nan=True)
            assert np.array_equal(kept[1], own[1], equal_nan=True)


def _kernel_point(H, g, C, lo, hi, y, start):
    """The kernel's corrected point from the set ``start`` (None when none certifies)."""
    side = start[0].astype(np.int8) - (start[1] & ~start[0])
    return _kernel.qp_correct_active_set(H, g, C, lo, hi, y, None, 50, np.inf, True, side)


def _same_bits(a, b) -> None:
    """Two kernel outputs (y, z, side, residuals, corrections) are the same bits."""
    for x, y in zip(a[:3], b[:3], strict=True):
        assert np.array_equal(x, y)
    assert a[3:] == b[3:]


@pytest.mark.parametrize("seed", range(8))
def test_a_kept_factorization_is_the_rows_own(seed):
    """The kernel keeps the held rows' factorization (and the face's projected Hessian) from one
    solve to the next when the rows are the same: a stage solved right after another with the
    same rows but another H, g or bound, or after an unrelated stage, gives the same bits as
    solved after itself."""
    H, g, C, lo, hi = talos_like_stage(600 + seed)
    start = previous_set(seed, H, g, C, lo, hi, "same")
    y0 = np.random.default_rng(seed).standard_normal(H.shape[0]) * 0.1
    ref = _kernel_point(H, g, C, lo, hi, y0, start)
    assert ref is not None
    _same_bits(ref, _kernel_point(H, g, C, lo, hi, y0, start))  # right after itself
    rng = np.random.default_rng(700 + seed)
    B = rng.standard_normal(H.shape)
    others = [
        (H + 0.1 * B @ B.T, g, lo, hi),  # the same rows, another H: P must not be kept
        (H, 2.0 * g, lo, hi),
        (H, g, lo - 0.01, hi + 0.01),
    ]
    for Ho, go, loo, hio in others:
        _kernel_point(Ho, go, C, loo, hio, y0, start)
        _same_bits(ref, _kernel_point(H, g, C, lo, hi, y0, start))
    H2, g2, C2, lo2, hi2 = talos_like_stage(900 + seed)  # an unrelated stage between
    _kernel.qp_correct_active_set(
        H2, g2, C2, lo2, hi2, np.zeros(H2.shape[0]), None, 50, np.inf, True, None
    )
    _same_bits(ref, _kernel_point(H, g, C, lo, hi, y0, start))
