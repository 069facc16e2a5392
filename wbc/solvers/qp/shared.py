"""The closed form's point as the QP twin's unconstrained cascade, when the two are the same.

Without inequality rows the QP twin's cascade (level stages, Gauss stage, force stage) is the
closed form of the same levels: each level's least-squares set, then the Gauss cost
(q̈ − a)ᵀ M (q̈ − a) among it, then the minimum-norm forces that balance the base rows
(:mod:`wbc.solvers.qp.solver`). The two compute it in other coordinates (the closed form in
z = Lᵀ (q̈ − a), the shortcut of :mod:`wbc.solvers.qp.shortcut` in q̈) and both decide each
level's rank by a threshold. The closed form's point is taken as the cascade's when no rank was
decided at all, which makes the optimum unique whatever the threshold:

* every level kept all of its singular values (``truncated == 0``: the level's rows have full
  rank in the space the levels above left, so its least-squares set is one affine subspace and
  nothing depends on where a threshold lies);
* no damping, and the same strictness (``prioritized``) as the QP;
* the contacts can balance any base force (no base direction left unreachable, split residual
  ≤ ``BALANCE_TOL``): the base rows are then met by the split forces, as the QP's equalities ask.

The forces are the closed form's minimum-norm split when every contact weighs 1 and none has a
force reference; otherwise the QP's own force stage splits the closed form's base force
u_b = (M (q̈ − a))_b with its weights and references. The QP keeps the point only when it meets
every inequality row (:meth:`~wbc.solvers.qp.shortcut.UnconstrainedShortcut._unconstrained`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import cast

import numpy as np

from wbc.errors import InvalidParameterError, ShapeError
from wbc.solvers.gauss import GaussSolver
from wbc.solvers.gauss_result import GaussResult
from wbc.solvers.qp.result import StageInfo, stage_info
from wbc.stack import Stack

try:  # the finiteness of the closed form in one compiled call (the numpy sum stays the reference)
    from wbc._kernel import all_finite as _all_finite
except ImportError:  # a source tree used without building the kernel
    _all_finite = None  # type: ignore[assignment]

#: Base-row residual of the closed form's split (N, N·m) under which its forces balance the base.
BALANCE_TOL = 1e-9


def check_closed_form(g: object, nv: int, nc: int, n_levels: int) -> None:
    """Refuse a closed form that cannot be the one of the QP's rows: not a ``GaussResult``, or
    q̈, u (nv,), f (nc,) or its levels (one per QP level) of other sizes.

    Raises:
        InvalidParameterError: Not a ``GaussResult``.
        ShapeError: An array or the level count of the wrong size (names it).
    """
    if not isinstance(g, GaussResult):
        raise InvalidParameterError(
            f"closed_form must be the GaussResult of this tick's rows, got {type(g).__name__}"
        )
    for what, arr, n in (
        ("closed_form.qdd", g.qdd, nv),
        ("closed_form.u", g.u, nv),
        ("closed_form.f", g.f, nc),
    ):
        if np.shape(arr) != (n,):
            raise ShapeError(what, (n,), np.shape(arr))
    n = len(level_numbers(g))
    if n != n_levels:
        raise ShapeError("closed_form.levels", (n_levels,), (n,))


def level_numbers(g: GaussResult) -> list[tuple[int, int, float, float, int]]:
    """(rank, truncated, damping, residual_norm, null_space_dim) per level of a closed form:
    the ``levels`` diagnostics' values, read from the compiled closed form's table when it
    left one (without forming the records), else from ``g.levels``."""
    table = g.__dict__.get("_level_table")
    if table is not None:
        diags, damping = table
        return [(int(d[1]), int(d[4]), damping, d[5], int(d[6])) for d in diags.tolist()]
    return [(d.rank, d.truncated, d.damping, d.residual_norm, d.null_space_dim) for d in g.levels]


def closed_form_point(
    solver,
    robot,
    levels: Sequence[Sequence],
    weights: np.ndarray,
    Jc: np.ndarray,
    n_in: int,
    closed_form: GaussResult | None,
) -> tuple[np.ndarray, list[StageInfo], dict[str, float]] | None:
    """The unconstrained cascade's point from the closed form of the same levels: the one given
    (the Scheduler's, solved this tick) or the compiled closed form run here (the solver's
    ``_closed_form_twin``); None when it is not the cascade's point (:func:`shareable`) and the
    solver's own shortcut must solve.

    Records (closed form, whether f is its split) in ``solver._fast_closed_form`` for the result,
    which then takes u, τ and the residuals from it.
    """
    nv = robot.nv
    t0 = time.perf_counter()
    g = closed_form
    if g is None:
        twin = solver._closed_form_twin
        if twin is None or twin.rcond != solver.rcond:
            twin = solver._closed_form_twin = GaussSolver(prioritized=True, rcond=solver.rcond)
        try:
            g = twin.solve(robot, cast(Stack, None), levels)  # the rows are given: no stack
        except (FloatingPointError, np.linalg.LinAlgError, ValueError):
            return None  # the solver's own shortcut decides
    seconds = time.perf_counter() - t0 if closed_form is None else 0.0
    if not _finite(g):
        return None
    numbers = level_numbers(g)
    if not shareable(g, len(levels), numbers):
        return None
    point = shared_point(solver, g, levels, nv, weights, Jc, n_in, seconds, numbers)
    if point is not None:
        f = point[0][nv:]  # the closed form's own split unless weights or references moved it
        solver._fast_closed_form = (g, f.shape == g.f.shape and f.tobytes() == g.f.tobytes())
    return point


def _finite(g: GaussResult) -> bool:
    """Whether the closed form's q̈, u and f are finite."""
    if _all_finite is not None:
        try:
            return _all_finite([g.qdd, g.u, g.f])
        except TypeError:  # not float64 arrays: the sum below
            pass
    return math.isfinite(float(g.qdd.sum() + g.u.sum() + g.f.sum()))


def shareable(g: GaussResult, n_levels: int, numbers: list | None = None) -> bool:
    """Whether the closed form's result is the unconstrained cascade's point (module docstring).

    Args:
        g: The closed form's result on the QP's levels.
        n_levels: Number of levels of the QP's cascade (one for the weighted QP).
        numbers: :func:`level_numbers` of ``g`` when already read.
    """
    if numbers is None:
        numbers = level_numbers(g)
    if len(numbers) != n_levels or g.info.get("base_constraint_rows", 0) != 0:
        return False
    nu = g.u.shape[0] - g.tau.shape[0]
    if not g.split_residual <= BALANCE_TOL * max(1.0, float(np.abs(g.u[:nu]).max())):
        return False
    return all(truncated == 0 and damping == 0.0 for _, truncated, damping, _, _ in numbers)


def shared_point(
    solver,
    g: GaussResult,
    levels: Sequence[Sequence],
    nv: int,
    weights: np.ndarray,
    Jc: np.ndarray,
    n_in: int,
    seconds: float,
    numbers: list | None = None,
) -> tuple[np.ndarray, list[StageInfo], dict[str, float]] | None:
    """(x*, stage diagnostics, stage timings) of the unconstrained cascade from the closed form.

    Args:
        solver: The QP (its ``prioritized``, force split and force references).
        g: The closed form's result (:func:`shareable`).
        levels: The QP's levels (one for the weighted QP).
        nv: Number of joint-space velocities.
        weights: Force-choice weights (nc,).
        Jc: Stacked contact Jacobian (nc×nv).
        n_in: Number of inequality rows.
        seconds: Wall time of the closed form (s), spread over its level stages.
        numbers: :func:`level_numbers` of ``g`` when already read.

    Returns:
        The point and its stages as the shortcut reports them, or None when the forces cannot be
        split (the QP's own shortcut then runs).
    """
    nu = g.u.shape[0] - g.tau.shape[0]  # the unactuated dofs
    extra = Jc.shape[0] - nu
    stages: list[StageInfo] = []
    timings: dict[str, float] = {}
    dt = seconds / max(len(levels), 1)
    p = nv
    for k, (rank, _, _, residual_norm, null_space_dim) in enumerate(
        level_numbers(g) if numbers is None else numbers
    ):
        name = "tasks" if not solver.prioritized else f"level {k}"
        status = "unconstrained" if rank else "skipped"
        stages.append(stage_info(name, p + extra, n_in, status, 0, 0, dt, rank, residual_norm))
        timings[name] = dt
        p = null_space_dim
    gauss_status = "unconstrained" if p else "skipped"
    stages.append(stage_info("gauss", p + extra, n_in, gauss_status, 0, 0, 0.0, p, g.gauss_cost))
    timings["gauss"] = 0.0
    t0 = time.perf_counter()
    f = _forces(solver, g, weights, Jc, nu)
    if f is None:
        return None
    x = np.concatenate([g.qdd, f])
    fw = f if solver._force_ref is None else f - solver._force_ref
    dt_f = time.perf_counter() - t0
    status = "unconstrained" if extra else "skipped"
    cost = float(fw @ (weights * fw))
    stages.append(stage_info("forces", extra, n_in, status, 0, 0, dt_f, extra, cost))
    timings["forces"] = dt_f
    return x, stages, timings


def _forces(solver, g: GaussResult, weights: np.ndarray, Jc: np.ndarray, nu: int):
    """The force stage's f: the closed form's split, or the QP's own split of its base force."""
    ref = solver._force_ref
    if ref is None and bool((weights == 1.0).all()):
        return g.f
    from wbc.solvers.qp.shortcut import _split_forces

    split = solver._force_split(Jc, weights, nu)
    if split is None:
        return None
    u_b = g.u[:nu] if ref is None else g.u[:nu] - Jc[:, :nu].T @ ref
    f = _split_forces(split, u_b)
    if f is None:
        return None
    return f if ref is None else f + ref
