"""The solvers' part of a tick: every task's rows collected once, then each solver run on them.

A task that fails is left out for the tick and a solver that fails numerically is skipped, each
with a warning; with ``strict`` they raise instead (:meth:`wbc.scheduler.Scheduler.step`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from wbc.errors import InvalidParameterError, SolverError, TaskError, WBCError
from wbc.level_rows import LevelRows, collect_level
from wbc.scheduler.agreement import qp_fallback_warning
from wbc.scheduler.contacts import ramped_split
from wbc.solvers.gauss import GaussResult, GaussSolver
from wbc.solvers.limits import ContactForceBounds, LimitConfig
from wbc.solvers.qp.solver import HQPSolver, QPResult, QPSolver
from wbc.stack import Stack
from wbc.task import Task, TaskRows

R = TypeVar("R")


@dataclass
class TickInputs:
    """What one tick has gathered before the solvers run.

    Attributes:
        t: Time of the tick (s).
        timings: Wall time per stage so far (s).
        bounds: Contact-force bounds of the contacts in transition, by contact name.
        rows: Every task's rows, per level.
        warnings: What degraded the tick so far.
    """

    t: float
    timings: dict[str, float]
    bounds: dict[str, ContactForceBounds] = field(default_factory=dict)
    rows: list[LevelRows] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def collect_rows(robot, stack: Stack, warnings: list[str], *, strict: bool) -> list[LevelRows]:
    """Every task's rows, per level; a task that fails is left out this tick.

    A task fails when it raises (any exception but a typed :mod:`wbc.errors` one, which
    propagates: a wrong-shape Jacobian gives a ``ShapeError``) or its rows are not finite.
    It then contributes no rows this tick (its level may be left empty, which both solvers
    skip), and a warning names it. With ``strict=True`` a :class:`~wbc.errors.TaskError`
    is raised instead. Contact rows are never left out (they carry the contact forces): a
    failing contact task raises ``TaskError``.

    Args:
        robot: The robot, updated to the tick's state.
        stack: The task stack.
        warnings: The tick's warnings (appended to).
        strict: Raise ``TaskError`` for any failing task.
    """

    def failed(task: Task, exc: Exception) -> None:
        reason = f"{type(exc).__name__}: {exc}"
        if strict or task.is_contact:
            raise TaskError(task.name, reason) from exc
        warnings.append(f"task {task.name!r} left out this tick: {reason}")

    nv = robot.nv
    out = [collect_level(level, nv, failed) for level in stack.levels]
    for level in stack.levels:
        for task in level:
            flag = getattr(task, "orientation_fallback", None)
            if flag is not None:
                warnings.append(f"task {task.name!r}: absolute orientation fallback {flag!r}")
    return out


def solve_tick(
    robot,
    stack: Stack,
    gauss: GaussSolver | None,
    qp: QPSolver | None,
    tick: TickInputs,
    *,
    strict: bool,
    share: bool = True,
) -> tuple[GaussResult | None, QPResult | None]:
    """Run the closed form and the QP on the tick's rows (a failed one gives None).

    The closed form re-splits its generalized force with the ramp weights of the contacts in
    transition; the QP bounds their forces. The closed form runs first and is handed to the QP
    when it solves the QP's levels (:func:`twins`) and ``share`` is on: on a tick where no limit
    binds the QP then checks that point against its limits instead of solving the levels again.
    Each solver's wall time goes into ``tick.timings`` under its name.
    """
    gauss_res = qp_res = None
    rows, bounds, t, warnings = tick.rows, tick.bounds, tick.t, tick.warnings
    if gauss is not None:
        t0 = time.perf_counter()

        def closed_form() -> GaussResult:
            res = gauss.solve(robot, stack, rows)
            scales = {k: b.scale for k, b in bounds.items() if b.scale < 1.0}
            return ramped_split(robot, res, rows, scales) if scales else res

        gauss_res = run_solver("closed form", closed_form, t, warnings, strict=strict)
        tick.timings[gauss.name] = time.perf_counter() - t0
    if qp is not None:
        t0 = time.perf_counter()
        qp_rows: list[list[TaskRows]] = list(rows)
        shared = gauss_res if share and gauss is not None and twins(gauss, qp) else None
        qp_res = run_solver(
            qp.name,
            lambda: qp.solve(robot, stack, qp_rows, contact_bounds=bounds, closed_form=shared),
            t,
            warnings,
            strict=strict,
        )
        if qp_res is not None and qp_res.fallback:
            warnings.append(qp_fallback_warning(qp.name, qp_res))
        tick.timings[qp.name] = time.perf_counter() - t0
    return gauss_res, qp_res


def twins(gauss: GaussSolver, qp: QPSolver) -> bool:
    """Whether the closed form solves the QP's cascade without its limits: the same strictness
    and no damping (its point then serves as the QP's unconstrained one,
    :mod:`wbc.solvers.qp.shared`)."""
    return gauss.prioritized == qp.prioritized and gauss.damping == 0.0


def run_solver(
    label: str, solve: Callable[[], R], t: float, warnings: list[str], *, strict: bool
) -> R | None:
    """Run one solver; a numerical failure is a warning (``SolverError`` when strict).

    User errors (``WBCError``) propagate. Returns the result, or None when the solver failed.
    """
    try:
        return solve()
    except WBCError:
        raise
    except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
        if strict:
            raise SolverError(f"{label} failed at t = {t:.4f} s: {exc}") from exc
        warnings.append(f"{label} failed: {exc}")
        return None


def build_solvers(
    solvers,
    limits: LimitConfig,
    backend: str,
    qp_options: dict | None,
    *,
    share: bool = True,
    closed_form: type[GaussSolver] = GaussSolver,
) -> tuple[GaussSolver | None, QPSolver | None]:
    """The closed form and the QP of a ``solvers`` argument (``Scheduler``'s docstring);
    ``closed_form`` is the class a ``"gauss"`` name builds.

    Without ``share`` a QP built from a name solves its unconstrained cascade with its own
    LAPACK shortcut (``QPSolver.share_closed_form = False``), not the compiled closed form.
    """
    if isinstance(solvers, str | GaussSolver | QPSolver):
        solvers = (solvers,)
    solvers = tuple(solvers)
    if not solvers:
        raise InvalidParameterError("give at least one solver: 'gauss', 'qp' or 'hqp'")
    names = [s for s in solvers if isinstance(s, str)]
    bad = [s for s in solvers if not isinstance(s, str | GaussSolver | QPSolver)]
    unknown = [s for s in names if s not in ("gauss", "qp", "hqp")]
    if bad or unknown:
        raise InvalidParameterError(
            f"unknown solvers {bad + unknown}; use 'gauss', 'qp', 'hqp' or solver instances"
        )
    prioritized = not any(
        s == "qp" or (isinstance(s, QPSolver) and not s.prioritized) for s in solvers
    )
    gauss: GaussSolver | None = None
    qp: QPSolver | None = None
    for s in solvers:
        if s == "gauss" or isinstance(s, GaussSolver):
            if gauss is not None:
                raise InvalidParameterError("give at most one closed-form solver")
            gauss = closed_form(prioritized=prioritized) if s == "gauss" else s
        else:
            if qp is not None:
                raise InvalidParameterError("give at most one QP solver ('qp' or 'hqp')")
            if isinstance(s, QPSolver):
                qp = s
            else:
                cls = HQPSolver if s == "hqp" else QPSolver
                qp = cls(limits, solver=backend, **dict(qp_options or {}))
                qp.share_closed_form = share
    return gauss, qp
