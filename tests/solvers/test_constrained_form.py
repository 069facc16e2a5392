"""The closed form with held rows (``wbc.solvers.constrained_form``): the compiled kernel
against the numpy reference on the agreement check's own problems and on random ones, an
independent reference (the KKT system of the equality-constrained least squares) where the
answer is unique, and the kernel's boundary."""

from __future__ import annotations

import numpy as np
import pytest
from test_qp_contract import bind_torques, reaching_stack, standing, torque_limits

import robots
from wbc import HQPSolver, LimitConfig, QPSolver
from wbc.errors import InvalidParameterError, NonFiniteError, ShapeError
from wbc.scheduler.agreement import held_problem
from wbc.solvers.constrained_form import closed_form_with_rows

#: Kernel against reference, relative in q̈ and f.
ENGINE_TOL = 1e-10


def _both(M, h, Jc, blocks, held, **kw):
    ker = closed_form_with_rows(M, h, Jc, blocks, held, engine="kernel", **kw)
    ref = closed_form_with_rows(M, h, Jc, blocks, held, engine="python", **kw)
    return ker, ref


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


@pytest.fixture(scope="module")
def talos():
    return robots.load("talos", geometry=False)


@pytest.mark.parametrize("prioritized", [False, True])
@pytest.mark.parametrize("seed", [0, 2, 3])
def test_kernel_is_the_reference_on_binding_ticks(talos, seed, prioritized):
    """Talos with three torque limits binding: the agreement check's re-solve (the QP's active
    rows held) gives the same q̈ and f on both engines, and both reproduce the QP's q̈."""
    standing(talos)
    stack = reaching_stack(talos, seed, prioritized)
    with torque_limits(talos, *bind_torques(talos, stack, prioritized)):
        rows = stack.rows()
        solver = HQPSolver if prioritized else QPSolver
        res = solver(LimitConfig(torque=True, friction=0.4), time_budget=None).solve(
            talos, stack, rows
        )
        assert res.active
        blocks, Jc, held = held_problem(res, talos, rows, prioritized)
        assert held[0].shape[0] >= 1
        ker, ref = _both(talos.M, talos.h, Jc, blocks, held, rcond=1e-9, nu=talos.n_unactuated)
    assert _rel(ker.qdd, ref.qdd) <= ENGINE_TOL
    assert _rel(ker.f, ref.f) <= ENGINE_TOL
    assert abs(ker.top_residual - ref.top_residual) <= 1e-10 * max(1.0, ref.top_residual)
    assert _rel(ker.qdd, res.qdd) <= 1e-8


def _random_problem(rng, nv=14, nc=12, levels=(6, 8), held=3, dependent=False):
    """A random SPD M, contact Jacobian, levels and held rows on x = (q̈, f)."""
    X = rng.standard_normal((nv, nv))
    M = X @ X.T + nv * np.eye(nv)
    h = rng.standard_normal(nv)
    Jc = rng.standard_normal((nc, nv))
    blocks = [(rng.standard_normal((m, nv)), rng.standard_normal(m)) for m in levels]
    C = rng.standard_normal((held, nv + nc))
    if dependent and held >= 2:
        C[-1] = C[0] * (1.0 + 1e-13)  # a held row that repeats another one
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    x = rng.standard_normal(nv + nc)
    return M, h, Jc, blocks, (C, C @ x)


@pytest.mark.parametrize("damping", [0.0, 1e-3])
@pytest.mark.parametrize("dependent", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_kernel_is_the_reference_on_random_problems(seed, dependent, damping):
    """One to three levels, wide and tall, rank-deficient levels, dependent held rows, none."""
    rng = np.random.default_rng(seed)
    shapes = [(4,), (20,), (3, 5), (6, 2, 30), (0, 7)][seed % 5]
    held = [0, 2, 5][seed % 3]
    M, h, Jc, blocks, rows = _random_problem(rng, levels=shapes, held=held, dependent=dependent)
    if seed % 2:  # a rank-deficient level: a row that repeats another one
        A = blocks[0][0]
        if A.shape[0] >= 2:
            A[1] = A[0]
    ker, ref = _both(M, h, Jc, blocks, rows, rcond=1e-9, damping=damping, nu=6)
    assert _rel(ker.qdd, ref.qdd) <= ENGINE_TOL
    assert _rel(ker.f, ref.f) <= 1e-9


def test_unique_answer_matches_the_kkt_system():
    """A full-rank level over q̈ and held rows that fix the forces: the answer is the unique
    solution of min ‖A q̈ − b‖² s.t. E x = e, C_A x = b_A, from its KKT system (numpy)."""
    rng = np.random.default_rng(11)
    nv, nc = 14, 12
    M, h, Jc, _, _ = _random_problem(rng, nv, nc)
    A, b = rng.standard_normal((nv + 3, nv)), rng.standard_normal(nv + 3)
    # held rows on the forces alone, 6 of them: with the 6 base rows, f is fixed by q̈
    C = np.hstack([np.zeros((nc - 6, nv)), rng.standard_normal((nc - 6, nc))])
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    bA = rng.standard_normal(nc - 6)
    E = np.hstack([M[:6], -Jc[:, :6].T])
    G = np.vstack([E, C])
    g = np.concatenate([-h[:6], bA])
    n = nv + nc
    AA = np.zeros((len(b), n))
    AA[:, :nv] = A
    K = np.block([[AA.T @ AA, G.T], [G, np.zeros((G.shape[0], G.shape[0]))]])
    sol = np.linalg.solve(K, np.concatenate([AA.T @ b, g]))
    for engine in ("kernel", "python"):
        cf = closed_form_with_rows(M, h, Jc, [(A, b)], (C, bA), engine=engine)
        assert _rel(cf.qdd, sol[:nv]) <= 1e-10
        assert _rel(cf.f, sol[nv:n]) <= 1e-10
        assert cf.top_residual <= 1e-10


def test_bad_input_is_rejected_at_the_kernel_boundary():
    from wbc import _kernel

    rng = np.random.default_rng(0)
    M, h, Jc, blocks, (C, bA) = _random_problem(rng)
    A, b = blocks[0]
    rows = [A.shape[0]]
    args = dict(rcond=1e-9, damping=0.0, nu=6)
    f = _kernel.held_rows_closed_form
    with pytest.raises(ShapeError):
        f(M[:, :-1], h, Jc, A, b, rows, C, bA, **args)
    with pytest.raises(ShapeError):
        f(M, h, Jc, A, b, rows, C[:, :-1], bA, **args)
    with pytest.raises(InvalidParameterError, match="add up"):
        f(M, h, Jc, A, b, [rows[0] + 1], C, bA, **args)
    with pytest.raises(InvalidParameterError, match="nu"):
        f(M, h, Jc, A, b, rows, C, bA, rcond=1e-9, damping=0.0, nu=-1)
    with pytest.raises(InvalidParameterError, match="damping"):
        f(M, h, Jc, A, b, rows, C, bA, rcond=1e-9, damping=-1.0, nu=6)
    bad = C.copy()
    bad[1, 2] = np.nan
    with pytest.raises(NonFiniteError):
        f(M, h, Jc, A, b, rows, bad, bA, **args)
    with pytest.raises(InvalidParameterError, match="engine"):
        closed_form_with_rows(M, h, Jc, blocks, (C, bA), engine="fortran")
