"""The closed form of a stack with extra equality rows on top, in (q̈, f).

When inequality rows are active at the QP twin's optimum, that optimum is the closed form of the
same stack with the active rows added as equalities above every level: the cascade's optimal set
is, stage by stage, the one of the problem whose active rows are held at their bounds. This
module computes that closed form directly, with no QP and no backend: the base rows of the
dynamics and the extra rows as one exact top level, then each task level in the least-squares
sense in the remaining null space, then the Gauss cost (q̈ − a)ᵀ M (q̈ − a). The variable is
x = (q̈ (nv), f (nc)), f per contact [force; torque] at the frame origin, world axes.

The compiled kernel (``wbc._kernel``) runs it by default (``engine="kernel"``); this module's
numpy code stays as the reference (``engine="python"``), and the tests compare the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError
from wbc.solvers.linalg import (
    frobenius,
    least_squares,
    orthogonal_complement,
    solve_level_qr,
    solve_level_svd,
)

try:
    from wbc import _kernel
except ImportError:  # a source tree used without building the kernel: the numpy reference
    _kernel = None  # type: ignore[assignment]

#: Engines of :func:`closed_form_with_rows`: the compiled kernel or the numpy reference.
ENGINES = ("kernel", "python")

#: Relative rank threshold of the exact top level (base rows and held rows).
TOP_RCOND = 1e-10


#: Directions of the remaining null space that move q̈ by less than this (per unit step of the
#: orthonormal basis in (q̈, f)) move the contact forces alone, as far as the levels can tell.
QDD_RCOND = 1e-9


def _qdd_directions(Z: np.ndarray, nv: int) -> np.ndarray:
    """The directions of the orthonormal basis Z ((nv + nc)×p) that move q̈, scaled so that their
    q̈ parts are orthonormal.

    The levels and the Gauss cost see only q̈. A direction that is mostly force (a q̈ part of
    1e-10 for a unit step) would otherwise look like a weak direction of a level, and a
    least-squares step of 1e10 along it, which changes q̈ by round-off only, would leave the
    forces at 1e10 N and the level's residual at the round-off of that step. With the q̈ parts
    orthonormal, a level's singular values are those of its rows on the reachable q̈, as in the
    QP's stages.
    """
    if Z.shape[1] == 0:
        return Z
    _, s, Vt = np.linalg.svd(Z[:nv], full_matrices=False)
    k = int(np.count_nonzero(s > QDD_RCOND))
    return Z @ (Vt[:k].T / s[:k])


@dataclass(frozen=True)
class ConstrainedForm:
    """The closed form with held rows.

    Attributes:
        qdd: q̈ (nv,).
        f: Contact forces (nc,) of that q̈ (one choice where they are not unique: directions
            that move the forces alone are left where the top level put them).
        top_residual: ‖[E; C_A] x − [e; b_A]‖ (0 when the held rows are consistent).
    """

    qdd: np.ndarray
    f: np.ndarray
    top_residual: float


def closed_form_with_rows(
    M: np.ndarray,
    h: np.ndarray,
    Jc: np.ndarray,
    levels: list[tuple[np.ndarray, np.ndarray]],
    held: tuple[np.ndarray, np.ndarray],
    *,
    rcond: float = 1e-9,
    damping: float = 0.0,
    nu: int = 6,
    engine: str = "kernel",
) -> ConstrainedForm:
    """Closed form of ``levels`` with the rows ``held`` = (C_A, b_A) kept as equalities on top.

    Args:
        M: Joint-space inertia (nv×nv).
        h: Nonlinear effects (nv,).
        Jc: Stacked contact Jacobian (nc×nv).
        levels: (A_k (m_k×nv), b_k) per priority level, rows already scaled by √weight (one
            entry for a weighted stack).
        held: (C_A (k×(nv + nc)), b_A (k,)) rows held at their bounds.
        rcond: Relative rank threshold of the level solves (``GaussSolver.rcond``).
        damping: Damping λ of the level solves (σ / (σ² + λ²)), as a damped closed form uses.
        nu: Leading unactuated dofs (``robot.n_unactuated``), the rows of the base equations.
        engine: ``"kernel"`` (compiled; the numpy reference when the kernel is not built) or
            ``"python"`` (the numpy reference).

    Returns:
        The solution.

    Raises:
        InvalidParameterError: An unknown engine.
    """
    if engine not in ENGINES:
        raise InvalidParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "kernel" and _kernel is not None:
        return _compiled(M, h, Jc, levels, held, rcond, damping, nu)
    return _reference(M, h, Jc, levels, held, rcond, damping, nu)


def _reference(M, h, Jc, levels, held, rcond: float, damping: float, nu: int) -> ConstrainedForm:
    """:func:`closed_form_with_rows` in numpy (same arguments): the reference."""
    nv, nc = M.shape[0], Jc.shape[0]
    E = np.hstack([M[:nu], -Jc[:, :nu].T])
    CA, bA = held
    top = np.vstack([E, CA])
    rhs = np.concatenate([-h[:nu], bA])
    sol = solve_level_qr(top, rhs, TOP_RCOND * max(frobenius(top), 1e-300))
    x, Z = sol.w, sol.null_basis
    top_res = frobenius(top @ x - rhs)
    Z = _qdd_directions(Z, nv)
    for A, b in levels:
        if A.shape[0] == 0 or Z.shape[1] == 0:
            continue
        B = A @ Z[:nv]
        e = b - A @ x[:nv]
        tol = rcond * max(frobenius(A), 1e-300)
        lev = solve_level_svd(B, e, tol, damping) if damping else solve_level_qr(B, e, tol)
        x = x + Z @ lev.w
        Z = Z @ lev.null_basis
    a = -np.linalg.solve(M, h)
    if Z.shape[1]:
        # the q̈ part of the remaining directions: its rank decides (directions that move f
        # alone do not see the Gauss cost)
        rank, Q = orthogonal_complement(Z[:nv].T, rcond)
        if rank:
            Y = Z[:nv] @ Q[:, :rank]
            MY = M @ Y
            c = least_squares(Y.T @ MY, -(MY.T @ (x[:nv] - a)), 1e-14)
            x = x + Z @ (Q[:, :rank] @ c)
    return ConstrainedForm(x[:nv].copy(), x[nv : nv + nc].copy(), top_res)


def _compiled(M, h, Jc, levels, held, rcond: float, damping: float, nu: int) -> ConstrainedForm:
    """:func:`closed_form_with_rows` in the compiled kernel (same arguments)."""
    nv = M.shape[0]
    rows = [int(A.shape[0]) for A, _ in levels]
    A = np.vstack([A for A, _ in levels]) if levels else np.zeros((0, nv))
    b = np.concatenate([b for _, b in levels]) if levels else np.zeros(0)
    CA, bA = held
    qdd, f, top = _kernel.held_rows_closed_form(
        M, h, Jc, A, b, rows, CA, bA, float(rcond), float(damping), int(nu)
    )
    return ConstrainedForm(qdd, f, float(top))


#: Most rows :func:`closed_form_meeting_rows` adds to the held ones.
MAX_ADDED_ROWS = 8


@dataclass(frozen=True)
class CompletedForm:
    """The closed form with held rows, completed until it meets every row.

    Attributes:
        form: The closed form with the held rows and the added ones.
        added: Indices (into the rows checked) of the rows added, in the order they were met.
        margins: Each added row's margin at the start point (row units, unit-norm rows).
        feasible: Whether ``form`` meets every row.
    """

    form: ConstrainedForm
    added: list[int]
    margins: list[float]
    feasible: bool


def closed_form_meeting_rows(
    solve,
    held: tuple[np.ndarray, np.ndarray],
    rows: tuple[np.ndarray, np.ndarray, np.ndarray],
    start: np.ndarray,
    tol: float,
    until=None,
    first: ConstrainedForm | None = None,
) -> CompletedForm:
    """The closed form ``solve(held)`` with the rows it breaks added, as an active-set method does.

    The closed form with the rows ``held`` drops every other row. Along a direction that the
    held rows leave free and a level weights little (a q̈ reached only by very large joint
    accelerations or contact forces), it can run far from ``start`` and break rows that
    ``start`` meets. Then the segment from ``start`` to it meets a first row at its bound: that
    row is added (held at that bound), the closed form is solved again from that point, and so
    on until it meets every row, or ``until(form)`` holds, or ``MAX_ADDED_ROWS`` were added.

    Args:
        solve: The closed form of a held set, ``solve((C_A, b_A)) -> ConstrainedForm``.
        held: (C_A (k×n), b_A (k,)) the rows held from the start, unit-norm.
        rows: (C (m×n), lower (m,), upper (m,)) the rows to meet, unit-norm; ±∞ where unbounded.
        start: A point (n,) that meets ``rows`` within ``tol`` (the QP's x).
        tol: Violation tolerated (row units).
        until: ``until(form) -> bool``: stop adding rows once it holds (None: never).
        first: ``solve(held)`` when the caller has it already.

    Returns:
        The completed form.
    """
    C, lower, upper = rows
    CA, bA = held
    form = solve((CA, bA)) if first is None else first
    added: list[int] = []
    margins: list[float] = []
    x = start
    while True:
        xc = np.concatenate([form.qdd, form.f])
        cc = C @ xc
        broken = (cc - upper > tol) | (lower - cc > tol)
        broken[added] = False
        stop = until is not None and until(form)
        if stop or not broken.any() or len(added) == MAX_ADDED_ROWS:
            return CompletedForm(form, added, margins, not broken.any())
        j, t, at_upper = _first_row_met(C, lower, upper, x, xc, broken)
        if j < 0:  # (no broken row heads to a bound from x: x itself breaks them)
            return CompletedForm(form, added, margins, False)
        cs = float(C[j] @ start)
        margins.append(upper[j] - cs if at_upper else cs - lower[j])
        added.append(j)
        x = x + t * (xc - x)
        CA = np.vstack([CA, C[j]])
        bA = np.append(bA, upper[j] if at_upper else lower[j])
        form = solve((CA, bA))


def _first_row_met(C, lower, upper, x, xc, candidates) -> tuple[int, float, bool]:
    """(row, step t in [0, 1], at its upper bound) of the first of the ``candidates`` that the
    segment x + t (xc − x) meets at a bound (ratio test)."""
    d = xc - x
    cx, cd = C @ x, C @ d
    best: tuple[int, float, bool] = (-1, np.inf, True)
    for j in (int(i) for i in np.flatnonzero(candidates)):
        if cd[j] > 0 and np.isfinite(upper[j]):
            t, up = (upper[j] - cx[j]) / cd[j], True
        elif cd[j] < 0 and np.isfinite(lower[j]):
            t, up = (lower[j] - cx[j]) / cd[j], False
        else:
            continue
        if t < best[1]:
            best = (j, float(t), up)
    return best[0], min(max(best[1], 0.0), 1.0), best[2]
