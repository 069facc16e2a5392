"""The compiled degenerate-vertex resolution (``wbc._kernel.qp_resolve_degenerate_vertex``)
against the reference (:func:`resolve_degenerate_vertex_reference`), on random degenerate
vertices of every rank and on the sliver cones of ``test_qp_degenerate``:

* on the compiled solves and certificate (``kkt_engine() == "kernel"``, the reference's logic
  in Python): the same held sets, points and forces of the held rows to 1e-10;
* on the numpy solves (``"python"``): the same held sets and certificates; the points to 1e-7
  only, because on held rows with a sliver of 1e-8 to 1e-12 (dropped on the well-conditioned
  span) that the start point leaves 1e-9 off their bounds, the compiled solve (pivoted QR) and
  the numpy one (SVD) truncate the inconsistent system differently — a difference of the
  exact solve on an active set, not of the resolution;

and bad input raising ``wbc.errors`` exceptions (fuzzed with hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stage_fuzz import BAD, small_stage, spoiled_call
from test_qp_degenerate import sliver_cone

from wbc import _kernel
from wbc.errors import InputError, InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp.certificate import set_kkt_engine
from wbc.solvers.qp.degenerate import (
    resolve_degenerate_vertex,
    resolve_degenerate_vertex_reference,
)

TOL = 1e-10


def random_vertex(seed: int):
    """A stage in n unknowns with k > rank unit rows through the point y0 (their normals in a
    subspace of dimension r < k, up to a sliver eps along the rest), a box far away, a Hessian
    of random rank, and g making y0 optimal with non-negative multipliers on a random subset of
    the rows (others zero: free to leave)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    r = int(rng.integers(1, n + 1))
    k = int(rng.integers(r + 1, 11))
    eps = [0.0, 1e-11, 1e-9, 1e-3][seed % 4]
    basis = np.linalg.qr(rng.normal(size=(n, n)))[0]
    a = rng.normal(size=(k, r)) @ basis[:, :r].T + eps * rng.normal(size=(k, n))
    rows = a / np.linalg.norm(a, axis=1, keepdims=True)
    C = np.vstack([rows, np.eye(n)])
    y0 = rng.uniform(-0.5, 0.5, n)
    hi = np.concatenate([rows @ y0, y0 + 10.0])
    lo = np.concatenate([np.full(k, -np.inf), y0 - 10.0])
    A = rng.normal(size=(int(rng.integers(1, n + 2)), n))
    H = A.T @ A
    z = np.where(rng.random(k) < 0.6, rng.uniform(0.1, 2.0, k), 0.0)
    g = -H @ y0 - rows.T @ z
    return H, g, C, lo, hi, y0 + 1e-9 * rng.normal(size=n)


def both(H, g, C, lo, hi, y, engine: str = "kernel"):
    """The reference's point (its solves by ``engine``) and the compiled resolution's."""
    old = set_kkt_engine(engine)
    try:
        ref = resolve_degenerate_vertex_reference(H, g, C, lo, hi, y)
    finally:
        set_kkt_engine("kernel")
    try:
        out = resolve_degenerate_vertex(H, g, C, lo, hi, y)
    finally:
        set_kkt_engine(old)
    return ref, out


def agree(ref, out, C, tol: float = TOL) -> None:
    """Same held set, point, certificate and force of the held rows Cᵀ z (unique: −(H y + g));
    the multipliers themselves too when the held rows are independent (at a degenerate vertex
    they are not unique, and a sliver of 1e-11 at the solves' rank threshold picks them)."""
    assert (ref is None) == (out is None)
    if ref is None:
        return
    assert np.array_equal(ref.upper, out.upper) and np.array_equal(ref.lower, out.lower)
    scale = max(1.0, float(np.abs(ref.y).max()))
    assert np.abs(ref.y - out.y).max() <= tol * scale
    zs = max(1.0, float(np.abs(ref.z).max()))
    assert np.abs(C.T @ (ref.z - out.z)).max() <= tol * zs
    held = ref.upper | ref.lower
    sv = np.linalg.svd(C[held], compute_uv=False)
    if held.any() and sv[-1] > 1e-6 * sv[0] and held.sum() <= C.shape[1]:
        assert np.abs(ref.z - out.z).max() <= tol * zs
    assert ref.certificate.passed and out.certificate.passed
    assert ref.certificate.corrections == out.certificate.corrections


@pytest.mark.parametrize("engine, tol", [("kernel", TOL), ("python", 1e-7)])
@pytest.mark.parametrize("seed", range(60))
def test_kernel_matches_the_reference_on_random_degenerate_vertices(seed, engine, tol):
    H, g, C, lo, hi, y = random_vertex(seed)
    agree(*both(H, g, C, lo, hi, y, engine), C, tol)


@pytest.mark.parametrize("engine", ["kernel", "python"])
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("eps", [0.0, 1e-11, 1e-9])
def test_kernel_matches_the_reference_on_the_sliver_cones(seed, eps, engine):
    """At the exact vertex (y = 0) the held systems are consistent: 1e-10 on the compiled
    solves, 1e-9 on the numpy ones."""
    H, g, C, lo, hi = sliver_cone(seed, eps)
    ref, out = both(H, g, C, lo, hi, np.zeros(4), engine)
    assert out is not None
    agree(ref, out, C, TOL if engine == "kernel" else 1e-9)


def test_some_random_vertices_are_resolved():
    """The random vertices are not all rejected (a comparison of two Nones proves little)."""
    resolved = sum(both(*random_vertex(seed))[1] is not None for seed in range(60))
    assert resolved >= 20, resolved


def test_an_expired_deadline_stops_after_the_first_set():
    """With the deadline gone, only the first held set (every near row) is tried."""
    H, g, C, lo, hi = sliver_cone(0, 1e-9)
    out = _kernel.qp_resolve_degenerate_vertex(H, g, C, lo, hi, np.zeros(4), -1.0)
    assert out is None or out[4] == 1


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
        _kernel.qp_resolve_degenerate_vertex(*call, np.inf)
        return
    with pytest.raises((ShapeError, NonFiniteError)) as info:
        _kernel.qp_resolve_degenerate_vertex(*call, np.inf)
    assert isinstance(info.value, InputError)
    old = set_kkt_engine("kernel")
    try:
        with pytest.raises(InputError):
            resolve_degenerate_vertex(*call)
    finally:
        set_kkt_engine(old)


def test_a_nan_deadline_raises_invalid_parameter_error():
    H, g, C, lo, hi = small_stage(4, 3)
    with pytest.raises(InvalidParameterError, match="remaining"):
        _kernel.qp_resolve_degenerate_vertex(H, g, C, lo, hi, np.zeros(4), np.nan)
