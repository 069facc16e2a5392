"""The compiled stage data of a priority level, the compiled null spaces of the cascade and its
base rows against their numpy/LAPACK references (:func:`wbc.solvers.qp.stages.level_stage`,
:func:`wbc.solvers.qp.stages.stage_null_space` and :func:`wbc.solvers.qp.rows.base_rows` on
both KKT engines).

Levels shaped like the cascade's (wide and tall, of full and deficient rank, a rank-0 level, no
rows): the same rank, the same null space (as a span), the same unconstrained optimum, H and g
to round-off of the level's conditioning; bad arguments raise ``wbc.errors`` exceptions.
"""

from __future__ import annotations

import numpy as np
import pytest
from kkt_engines import engine

from wbc import _kernel
from wbc.errors import InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp.rows import base_rows
from wbc.solvers.qp.stages import level_stage, stage_null_space

#: Agreement of the two, relative to max(1, the reference's largest entry).
AGREE = 1e-9


def _level(seed: int, m: int, p: int, rank: int) -> tuple[np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    B = np.zeros((m, p))
    if rank:
        B = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, p))
    e = rng.standard_normal(m) * 5.0
    tol = 1e-10 * max(float(np.linalg.norm(B)), 1e-300)
    return B, e, tol


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return float(np.abs(a - b).max(initial=0.0)) <= AGREE * max(1.0, float(np.abs(b).max()))


SHAPES = [(12, 44, 12), (15, 32, 9), (59, 44, 44), (59, 44, 38), (6, 10, 0), (40, 8, 8)]


@pytest.mark.parametrize("m, p, rank", SHAPES)
@pytest.mark.parametrize("seed", range(4))
def test_compiled_level_stage_is_the_reference(seed, m, p, rank):
    B, e, tol = _level(seed, m, p, rank)
    with engine("python"):
        ref = level_stage(B, e, tol)
    with engine("kernel"):
        out = level_stage(B, e, tol)
    assert out[0] == ref[0] == rank
    N, N_ref = out[1], ref[1]
    assert N.shape == N_ref.shape
    assert _close(N @ N.T, N_ref @ N_ref.T)
    if rank == 0:
        assert out[2:] == (None, None, None) == ref[2:]
        return
    np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), rtol=0, atol=1e-12)
    for a, b in zip(out[2:], ref[2:], strict=True):
        assert _close(a, b)


@pytest.mark.parametrize("m, p, rank", SHAPES + [(0, 5, 0)])
def test_compiled_null_space_is_the_reference(m, p, rank):
    B, _, tol = _level(7, m, p, rank)
    with engine("python"):
        r_ref, N_ref, lead_ref = stage_null_space(B, tol)
    with engine("kernel"):
        r, N, lead = stage_null_space(B, tol)
    assert r == r_ref == min(rank, m)
    assert N.shape == N_ref.shape
    assert _close(N @ N.T, N_ref @ N_ref.T)
    assert lead == pytest.approx(lead_ref, rel=1e-12, abs=0.0)


def test_bad_arguments_raise_wbc_errors():
    B, e, tol = _level(0, 6, 5, 3)
    with pytest.raises(ShapeError):
        _kernel.qp_level_stage(B, e[:-1], tol)
    bad = B.copy()
    bad[1, 2] = np.inf
    with pytest.raises(NonFiniteError):
        _kernel.qp_level_stage(bad, e, tol)
    with pytest.raises(NonFiniteError):
        _kernel.qp_null_space(bad, tol)
    with pytest.raises(InvalidParameterError):
        _kernel.qp_level_stage(B, e, float("nan"))
    with pytest.raises(InvalidParameterError):
        _kernel.qp_null_space(B, -1.0)


@pytest.mark.parametrize("nc", [0, 6, 12, 24])
@pytest.mark.parametrize("seed", range(3))
def test_compiled_base_rows_are_the_reference(seed, nc):
    """The base rows of the dynamics (nu = 6, nv = 20, nc contact forces): the same minimum-norm
    point and null space as LAPACK's QR, and both satisfy E x0 = −h_b, E Z = 0."""
    rng = np.random.default_rng(seed)
    nu, nv = 6, 20
    A = rng.standard_normal((nv, nv))
    M = A @ A.T + nv * np.eye(nv)
    Jc, hb = rng.standard_normal((nc, nv)), rng.standard_normal(nu)
    with engine("python"):
        x_ref, Z_ref = base_rows(M[:nu], Jc, hb)
    with engine("kernel"):
        x0, Z = base_rows(M[:nu], Jc, hb)
    E = np.hstack([M[:nu], -Jc[:, :nu].T])
    assert _close(x0, x_ref)
    assert Z.shape == Z_ref.shape == (nv + nc, nv + nc - nu)
    assert _close(Z @ Z.T, Z_ref @ Z_ref.T)
    np.testing.assert_allclose(E @ x0, -hb, rtol=0, atol=1e-12 * np.abs(E).max())
    np.testing.assert_allclose(E @ Z, 0.0, rtol=0, atol=1e-12 * np.abs(E).max())


def test_rank_deficient_base_rows_raise_on_both_engines():
    nu, nv = 6, 10
    Mb = np.zeros((nu, nv))
    Mb[:, :nu] = np.eye(nu)
    Mb[5] = 0.0  # a base row of zeros: E has rank 5
    for name in ("python", "kernel"):
        with engine(name), pytest.raises(np.linalg.LinAlgError):
            base_rows(Mb, np.zeros((0, nv)), np.ones(nu))
