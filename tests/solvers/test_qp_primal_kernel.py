"""The compiled primal active-set steps (``wbc._kernel.qp_primal_active_set``,
:func:`wbc.solvers.qp.compiled_corrections.primal_kernel`) against the numpy ones
(:func:`wbc.solvers.qp.active_set.primal_active_set`, on either engine's solves), on random
stages (bounded boxes, Hessians of every rank) from a feasible start and on random degenerate
vertices: the same outcome and objective to 1e-10, and on strictly convex stages the same point
(1e-10) and force of the held rows (Cᵀ z, 1e-9), beyond what round-off moves a vertex of nearly
dependent rows (:func:`vertex_room`). The held sets may differ at a degenerate
vertex, and on a semi-definite stage the point along its optimal face: a zigzag's stall test
compares objectives to 1e-12 and the sign-constrained multipliers come from two NNLS
implementations. Bad input raises ``wbc.errors`` exceptions (fuzzed with hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stage_fuzz import BAD, small_stage, spoiled_call
from test_qp_degenerate_kernel import random_vertex

from wbc import _kernel
from wbc.errors import InputError, InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp.active_set import primal_active_set
from wbc.solvers.qp.certificate import STATIONARITY_TOL, set_kkt_engine
from wbc.solvers.qp.compiled_corrections import primal_kernel

#: A certified point whose stationarity is above this fraction of its tolerance is at the
#: threshold: the other implementation's rounding may leave it just above and fail that stage.
BORDERLINE = 0.5


def box_stage(seed: int):
    """A stage in n unknowns, a least-squares Hessian of random rank, m unit rows in [-b, b]
    (b > 0, so y = 0 is feasible), the unconstrained optimum far outside them."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    m = int(rng.integers(1, 13))
    A = rng.normal(size=(int(rng.integers(1, n + 3)), n))
    C = rng.normal(size=(m, n))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    b = rng.uniform(0.05, 1.0, m)
    return A.T @ A, A.T @ rng.normal(scale=10.0, size=A.shape[0]), C, -b, b, np.zeros(n)


def both(H, g, C, lo, hi, y, engine: str):
    old = set_kkt_engine(engine)
    try:
        ref = primal_active_set(H, g, C, lo, hi, y, 3 * C.shape[0] + 20)
    finally:
        set_kkt_engine(old)
    return ref, primal_kernel(H, g, C, lo, hi, y, 3 * C.shape[0] + 20)


def vertex_room(C, lo, hi, y) -> float:
    """How far round-off can move a point that the rows tight at y fix, relative to its size:
    ε / σ, σ the smallest singular value of those rows' unit normals that is not an exact
    dependence (above 1e-13). A vertex of rows nearly dependent (a sliver of 1e-11 or 1e-9
    outside their span) moves by ε ‖y‖ / σ when a bound or a normal moves by round-off, so two
    exact solvers find it that far apart (1e-9 and more on the slivers of ``random_vertex``)."""
    cy = C @ y
    tight = (np.abs(cy - hi) <= 1e-9) | (np.abs(cy - lo) <= 1e-9)
    if not tight.any():
        return 0.0
    sv = np.linalg.svd(C[tight], compute_uv=False)
    sv = sv[sv > 1e-13]
    return 4.0 * float(np.finfo(float).eps) / float(sv.min()) if sv.size else 0.0


def agree(ref, out, H, g, C, engine: str, room: float = 0.0) -> None:
    """Same outcome (on the compiled solves, unless the one certified point sits at its
    stationarity tolerance) and objective (1e-10); on a strictly convex stage
    the same point (1e-10) and force of the held rows (1e-9). A semi-definite stage's optimal
    set is a face, and two certified runs may end at different points of it. On the numpy
    solves, whose rank decisions on a semi-definite stage are not the compiled ones, the
    outcome may differ (:func:`test_outcomes_on_the_numpy_solves_rarely_differ`)."""
    if engine == "kernel" and (ref is None) != (out is None):
        # the same arithmetic rounded differently (the compiled loop's fused products) may
        # flip a certificate that sits at its tolerance: only such a point may stand alone
        cert = (ref if ref is not None else out).certificate
        assert cert.stationarity > BORDERLINE * STATIONARITY_TOL, cert
    if ref is None or out is None:
        return
    assert ref.certificate.passed and out.certificate.passed
    f = [float(0.5 * p.y @ H @ p.y + g @ p.y) for p in (ref, out)]
    # the points may lie ε ‖y‖ / σ apart on a sliver vertex: the objective by its slope times that
    slope = float(np.linalg.norm(H @ ref.y + g)) * room * max(1.0, float(np.abs(ref.y).max()))
    assert abs(f[0] - f[1]) <= 1e-10 * max(1.0, abs(f[0])) + slope
    lam = np.linalg.eigvalsh(H)
    if lam[0] <= 1e-8 * max(lam[-1], 1e-300):
        return
    scale = max(1.0, float(np.abs(ref.y).max()))
    assert np.abs(ref.y - out.y).max() <= (1e-10 + room) * scale
    fs = max(1.0, float(np.abs(g).max()), float(np.abs(H @ ref.y).max()))
    # the two points' distance moves the force by H (y₁ - y₂)
    room_f = room * scale * float(np.linalg.norm(H, 2))
    assert np.abs(C.T @ (ref.z - out.z)).max() <= 1e-9 * fs + room_f


@pytest.mark.parametrize("engine", ["kernel", "python"])
@pytest.mark.parametrize("seed", range(80))
def test_kernel_matches_the_reference_on_random_boxes(seed, engine):
    H, g, C, lo, hi, y = box_stage(seed)
    ref, out = both(H, g, C, lo, hi, y, engine)
    agree(ref, out, H, g, C, engine)


@pytest.mark.parametrize("engine", ["kernel", "python"])
@pytest.mark.parametrize("seed", range(40))
def test_kernel_matches_the_reference_from_degenerate_vertices(seed, engine):
    H, g, C, lo, hi, y = random_vertex(seed)
    y = np.linalg.lstsq(C[: C.shape[0] - y.size], hi[: C.shape[0] - y.size], rcond=None)[0]
    if (C @ y > hi + 1e-12).any() or (C @ y < lo - 1e-12).any():
        return  # the vertex's rows are inconsistent after rounding: no feasible start
    ref, out = both(H, g, C, lo, hi, y, engine)
    room = 0.0 if ref is None else vertex_room(C, lo, hi, ref.y)
    agree(ref, out, H, g, C, engine, room)


def test_outcomes_on_the_numpy_solves_rarely_differ():
    """Against the numpy solves, certified or not differs on at most 2 of the 80 boxes."""
    differ = 0
    for seed in range(80):
        ref, out = both(*box_stage(seed), "python")
        differ += (ref is None) != (out is None)
    assert differ <= 2, differ


def test_most_random_boxes_certify():
    """The comparison is not between two failures."""
    done = sum(both(*box_stage(seed), "kernel")[1] is not None for seed in range(80))
    assert done >= 60, done


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(1, 8),
    m=st.integers(0, 8),
    which=st.sampled_from(["H", "g", "C", "lo", "hi", "y"]),
    bad=BAD,
)
def test_bad_input_raises_wbc_errors(n, m, which, bad):
    spoilt = spoiled_call(n, m, which, bad)
    if spoilt is None:
        return
    call, must_raise = spoilt
    if not must_raise:
        _kernel.qp_primal_active_set(*call, 10, np.inf)
        return
    with pytest.raises((ShapeError, NonFiniteError)) as info:
        _kernel.qp_primal_active_set(*call, 10, np.inf)
    assert isinstance(info.value, InputError)


def test_bad_parameters_raise_invalid_parameter_error():
    H, g, C, lo, hi = small_stage(4, 3)
    y = np.zeros(4)
    with pytest.raises(InvalidParameterError, match="max_steps"):
        _kernel.qp_primal_active_set(H, g, C, lo, hi, y, -1, np.inf)
    with pytest.raises(InvalidParameterError, match="remaining"):
        _kernel.qp_primal_active_set(H, g, C, lo, hi, y, 10, np.nan)
