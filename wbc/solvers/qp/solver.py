"""The QP twin of the closed form: weighted (:class:`QPSolver`), prioritized (:class:`HQPSolver`).

Variables x = (q̈ (nv), f (nc)); τ is eliminated, τ = (M q̈ + h − J_cᵀ f)_a. The base
rows of the dynamics, M_b q̈ + h_b = (J_cᵀ)_b f, are equalities; the limits of
:mod:`wbc.solvers.limits` are inequalities l ≤ C x ≤ u. Contact forces are per contact
[force; torque] at the frame origin, world axes (the contact rows' convention), the same variable
as the closed form's.

**A lexicographic cascade.** The closed form solves "task rows in the least-squares sense first,
then the Gauss cost (q̈ − a)ᵀ M (q̈ − a) among the least-squares solutions", and picks the
minimum-norm f that balances the base rows. The QP twin solves the same problems in the same
order, each one as a QP restricted to the optimal set of the ones before:

1. one stage per priority level (all rows in one level for :class:`QPSolver`):
   minimize ‖A_k q̈ − b_k‖² (rows scaled by √weight);
2. the Gauss stage: minimize (q̈ − a)ᵀ M (q̈ − a); q̈ is unique after it;
3. the force stage: minimize Σ_i w_i ‖f_i‖² (w_i = 1, or 1/s² for a contact ramping with scale s).

The residual vector of a least-squares stage is unique (the cost is strictly convex in it and the
feasible set is convex), so "keep the optimal residuals of the levels above" is the affine
condition A_k q̈ = b_k + w_k* together with the limits. The cascade keeps it exactly by
parametrizing x = x_k + Z_k y, where Z_k is an orthonormal basis of the null space of the base
rows and of every finished stage (rank-revealing QR, ``rcond``) and x_k is the previous stage's
solution. Each stage is then a QP in y with inequality rows only, and y = 0 is feasible from the
second stage on. A row that was strictly active in a stage (positive multiplier) keeps its value
on the whole optimal set of that stage, so it is fixed too (removed from Z): exact, and it keeps
thin faces away from the later stages. With no inequality active every stage is the unconstrained
one and q̈ is the closed form's (GaussSolver(prioritized=False) for the weighted QP,
prioritized=True for the hierarchical one); the force choice never touches the q̈ stages, which is
why a regularization on f cannot shift q̈.

**Numerics.** Inequality rows reach the backend with unit norm, stage costs normalized. Each stage
gets BOUND_SLACK (2e-9, unit-norm rows) of room around its start point, and rows that cannot
change in a stage are dropped from it (both keep round-off from producing feasible sets without
interior, which trip the backends' infeasibility tests).

**Certified stages.** A backend's status is never taken on trust. Its point and multipliers go to
:func:`wbc.solvers.qp.certificate.correct_active_set`: the active set is guessed from the margins
and multipliers, the stage is solved exactly on it (an equality-constrained QP), and the set is
corrected until the KKT certificate passes (primal feasibility, stationarity, dual feasibility,
complementarity, and no objective decrease left on the active face). A backend that stops early on
an ill-conditioned stage — a flat valley where its own residuals look small — returns a point with
a few rows missing from or extra in its active set; accepting such a point was what made the
twin report "solved" at costs up to 22 % above the optimum. The certified point is exact to
round-off, so the QP agrees with the closed form to 1e-13 rather than to the backend's tolerance.

**Unconstrained first** (``unconstrained_first=True``, default). Before any backend call the
cascade is solved without its inequality rows, in closed form. If that point x* meets every row,
it *is* the constrained cascade's answer, exactly: each constrained stage's optimal set is then
the unconstrained one intersected with the limits (x* lies in both), stage after stage, and no
row is at a bound, so none would be fixed. No backend runs on such a tick. When the contacts
can balance any base force ((J_cᵀ)_b of full row rank) the stages are solved over q̈ alone (nv
columns instead of nv + nc − 6) and f is the weighted minimum-norm split; otherwise on the
null-space parametrization above. Pivoted QR, triangular and least-squares solves go to LAPACK
directly (``scipy.linalg.lapack``), with the same rank thresholds as the constrained stages. Only
ticks where some limit binds run the backend; on the others the stage statuses read
``"unconstrained"``.

**Statuses, retry and fallback** (never NaN, never silent). Each stage tries its paths in order
(``StageInfo.path`` says which one produced the answer) and accepts the first certified point:

* ``kkt_first`` (with ``kkt_first=True``): the previous tick's active set, no backend call;
* ``backend``: the main backend, warm-started;
* ``rescue``: the rescue backend (``rescue``, default ``daqp`` or ``quadprog`` when installed)
  from the main backend's point;
* ``start``: the active-set correction from the stage's feasible start point y = 0 (the stages
  above often leave little room);
* ``face``: the stage restricted to the face of the rows the feasible set pins at their bound
  (found by a linear program);
* ``cold``: a cold solve (rescue backend, or the main one with tightened infeasibility tests);
* ``elastic``: with no feasible point known yet (the first stage), minimize ‖s‖² subject to
  l ≤ C x + s ≤ u. If s* = 0 the stage is solved again from that point; otherwise the limits are
  truly infeasible, each violated row is relaxed to the least-squares violation and the result
  is flagged ``status="relaxed"`` with the relaxed rows listed. This is where an infeasible stage
  is detected.

The first two paths give ``"solved"``, the others ``"solved_after_retry"``. A later stage where no
path certifies keeps the stages above (``"partial"``); a first level that cannot be solved gives
the closed form with its τ clipped to the torque limits (``"closed_form"``). The time budget
(``time_budget``, default 2 ms, :mod:`wbc.solvers.qp.budget`) is checked before every path and
backend call: once spent, the stages done so far stand (or, before the first level is certified,
the clipped closed form goes out) with ``status="budget"``. ``relaxed``, ``partial``, ``budget``
and ``closed_form`` are fallbacks (``QPResult.fallback``).

**Why one module.** It holds one job, the public entry of the QP twin (set-up, the tick's solve
and its result); the stages, paths, active-set corrections and the unconstrained shortcut are
already mixins in their own modules of :mod:`wbc.solvers.qp`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from wbc.errors import InvalidParameterError, check_gain
from wbc.level_rows import level_rows, one_level
from wbc.solvers.gauss import GaussSolver, contact_jacobian
from wbc.solvers.limits import (
    ContactForceBounds,
    ContactInfo,
    LimitBuilder,
    LimitConfig,
    contact_infos,
)
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.qp.backends import ChainBackend, make_backend
from wbc.solvers.qp.budget import Clock, check_budget
from wbc.solvers.qp.elastic import conflicting_rows
from wbc.solvers.qp.paths import StagePaths
from wbc.solvers.qp.result import (
    BUDGET,
    CLOSED_FORM,
    PARTIAL,
    RELAXED,
    SOLVED,
    SOLVED_AFTER_RETRY,
    QPResult,
    StageInfo,
)
from wbc.solvers.qp.rows import Cascade, base_rows, plain_infos_of, violation
from wbc.solvers.qp.shortcut import UnconstrainedShortcut
from wbc.solvers.qp.stages import CascadeStages
from wbc.stack import Stack
from wbc.task import TaskRows

__all__ = [
    "BUDGET",
    "CLOSED_FORM",
    "PARTIAL",
    "RELAXED",
    "SOLVED",
    "SOLVED_AFTER_RETRY",
    "HQPSolver",
    "QPResult",
    "QPSolver",
    "StageInfo",
]


class QPSolver(UnconstrainedShortcut, CascadeStages, StagePaths):
    """Weighted QP twin of ``GaussSolver(prioritized=False)`` (module docstring).

    Args:
        limits: Which inequality constraints to enforce (:class:`wbc.solvers.limits.LimitConfig`);
            default: torque limits only.
        solver: ``"proxsuite"`` (dense, default) or any ``qpsolvers`` name (``"osqp"``,
            ``"daqp"``, ``"quadprog"``, ``"proxqp"``, ...).
        eps: Backend accuracy (proxsuite ``eps_abs`` on unit-norm rows and normalized costs).
        max_iter: Backend iteration budget of a first attempt.
        rcond: Relative singular-value threshold of the null-space updates (same meaning as
            ``GaussSolver.rcond``).
        warm_start: Warm-start every stage from the previous tick's solution and duals.
        feas_tol: Largest accepted row violation of a stage's point (unit-norm rows).
        active_tol: A row is reported active when its margin ≤ active_tol × ‖C_i‖.
        kkt_first: Before calling the backend, try the KKT point of the previous tick's active
            set (then of no active row); when it verifies, the backend is not called. Exact
            (a verified KKT point is the optimum) and much faster, but then the backend only
            runs when the active set changes; off by default so that the twin exercises it.
        unconstrained_first: Before the cascade, solve it without the inequality rows (the
            closed-form stages, LAPACK directly, no backend) and keep that point when it meets
            every row: the lexicographic optimum of a problem whose unconstrained optimum is
            feasible is that optimum, so this is exact (module docstring). The backend then runs
            only on ticks where a limit binds.
        rescue: Backend(s) of the retry: a qpsolvers name or a sequence of names tried in turn
            (active-set solvers suit: they land on degenerate vertices); ``"auto"`` takes
            ``"daqp"`` then ``"quadprog"`` where installed (never ``solver`` itself); None
            retries with the main backend.
        solver_options: Extra backend settings (proxsuite ``Settings`` attributes or
            ``qpsolvers`` keyword arguments).
        time_budget: Time allowed to the constrained cascade of one tick (s; None for no
            budget; ``"default"``: 2 ms, or ``$WBC_QP_TIME_BUDGET`` when set). When it runs out
            the best certified point so far goes out with status ``"budget"``.

    Raises:
        InvalidParameterError: Unknown solver or option, non-positive tolerances.
    """

    name = "qp"
    prioritized = False

    def __init__(
        self,
        limits: LimitConfig | None = None,
        *,
        solver: str = "proxsuite",
        eps: float = 1e-9,
        max_iter: int = 1000,
        rcond: float = 1e-9,
        warm_start: bool = True,
        feas_tol: float = 1e-8,
        active_tol: float = 1e-6,
        kkt_first: bool = False,
        unconstrained_first: bool = True,
        rescue: str | tuple[str, ...] | None = "auto",
        solver_options: dict | None = None,
        time_budget: float | str | None = "default",
    ):
        self.limits = limits if limits is not None else LimitConfig()
        self.time_budget = check_budget(time_budget)
        self._clock = Clock(self.time_budget)
        if not isinstance(self.limits, LimitConfig):
            raise InvalidParameterError(f"limits must be a LimitConfig, got {limits!r}")
        self.eps = _positive("eps", eps)
        self.rcond = check_gain("rcond", rcond)
        if self.rcond >= 1.0:
            raise InvalidParameterError(f"rcond must be in [0, 1), got {rcond}")
        self.feas_tol = _positive("feas_tol", feas_tol)
        self.active_tol = _positive("active_tol", active_tol)
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise InvalidParameterError(f"max_iter must be a positive integer, got {max_iter!r}")
        self.warm_start = bool(warm_start)
        self.kkt_first = bool(kkt_first)
        self.unconstrained_first = bool(unconstrained_first)
        self._masks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.solver = solver
        self.backend = make_backend(solver, self.eps, max_iter, solver_options)
        self.rescue = _rescue_backend(rescue, self.backend.name, self.eps, max_iter)
        self._builder = LimitBuilder(self.limits)
        self._x_prev: np.ndarray | None = None
        self._x_key: tuple | None = None
        self._force_ref: np.ndarray | None = None
        self._force_ref_names: list[str] = []
        self._duals: dict[str, np.ndarray] = {}
        self._contacts_key: tuple | None = None
        self._stack_skip = 0
        self._contacts: list[ContactInfo] = []

    def _contacts_of(self, infos, stack: Stack, contact_rows) -> list[ContactInfo]:
        """``infos(stack, contact_rows)``, reused while the contacts and specs are unchanged."""
        # the specs themselves (not their ids) are kept in the key: an unchanged spec compares
        # by identity, a replaced one by value
        key = (
            infos,
            id(stack),
            stack.version,
            tuple((r.name, r.dim) for r in contact_rows),
            tuple(getattr(t, "spec", None) for t in stack.contacts),
        )
        if key != self._contacts_key:
            self._contacts = infos(stack, contact_rows)
            self._contacts_key = key
        return self._contacts

    def reset(self) -> None:
        """Forget the warm start (previous solution, duals, cached backend problems)."""
        self._x_prev = None
        self._x_key = None
        self._duals.clear()
        self._masks.clear()
        self.backend.reset()

    # ------------------------------------------------------------------ public
    def solve(
        self,
        robot,
        stack: Stack,
        rows: Sequence[Sequence[TaskRows]] | None = None,
        *,
        contact_bounds: Mapping[str, ContactForceBounds] | None = None,
    ) -> QPResult:
        """Solve one tick.

        Args:
            robot: Robot, already updated to the current state.
            stack: The task stack.
            rows: Rows already collected by ``stack.rows()`` this tick (collected here if None).
            contact_bounds: Per-contact normal-force bounds and force-choice scales by contact
                task name (the Scheduler's contact ramps).

        Returns:
            The typed result; never NaN (see the module docstring for fallbacks).
        """
        t_start = time.perf_counter()
        if rows is None:
            rows = stack.rows()
        levels = rows if self.prioritized else [one_level(rows, robot.nv)]
        contact_rows = [r for level in rows for r in level if r.is_contact]
        nv = robot.nv
        Jc = contact_jacobian(contact_rows, nv)
        nc = Jc.shape[0]
        n = nv + nc
        bounds = dict(contact_bounds or {})
        needs_infos = self.limits.friction_on or bool(bounds)
        infos = contact_infos if needs_infos else plain_infos_of
        contacts = self._contacts_of(infos, stack, contact_rows)
        unknown = set(bounds) - {c.name for c in contacts}
        if unknown:
            raise InvalidParameterError(
                f"contact bounds for {sorted(unknown)}, which are not contacts of the stack "
                f"(contacts: {[c.name for c in contacts]})"
            )
        ineq = self._builder.build(robot, contacts, Jc, bounds)
        # the budget covers the cascade (the rows above are built once per tick either way)
        self._clock = Clock(self.time_budget)
        weights = np.ones(nc)
        for c in contacts:
            b = bounds.get(c.name)
            if b is not None:
                weights[c.offset : c.offset + c.dim] = b.weight
        self._force_ref, self._force_ref_names = force_references(stack, contacts, nc)
        key = (n, tuple((c.name, c.dim) for c in contacts))
        t_tried = 0.0  # time spent on an unconstrained cascade that broke a limit
        if self.unconstrained_first:
            t_fast = time.perf_counter()
            fast = self._unconstrained(robot, levels, nv, weights, Jc, ineq)
            t_tried = time.perf_counter() - t_fast
            if fast is not None:
                x, stages, timings, cx = fast
                cas = Cascade(
                    x=x,
                    Z=np.zeros((n, 0)),
                    Cn=np.zeros((0, n)),
                    ln=np.asarray(ineq.lower),
                    un=np.asarray(ineq.upper),
                    feasible=True,
                )
                cas.stages = stages
                cas.timings["build"] = t_fast - t_start
                cas.timings.update(timings)
                self._x_prev, self._x_key = x.copy(), key
                # nothing is active at x*: its multipliers are zero and its active set empty,
                # which is what the next backend solve should start from
                self._duals.clear()
                self._masks.clear()
                return self._result(robot, rows, contact_rows, Jc, ineq, cas, x, t_start, cx)
        Cn, ln, un = ineq.normalized()
        # base rows of the dynamics: E x = e, E = [M_b, −(J_cᵀ)_b] (full row rank since M ≻ 0)
        nu = robot.n_unactuated
        x0, Z0 = base_rows(robot.M[:nu], Jc, robot.h[:nu])
        cas = Cascade(x=x0, Z=Z0, Cn=Cn, ln=ln, un=un, feasible=False)
        cas.feasible = violation(Cn @ x0, ln, un) <= self.feas_tol
        x_warm = self._x_prev if (self.warm_start and key == self._x_key) else None
        cas.timings["build"] = time.perf_counter() - t_start - t_tried
        if self.unconstrained_first:
            cas.timings["unconstrained"] = t_tried

        for k, level in enumerate(levels):
            name = "tasks" if not self.prioritized else f"level {k}"
            self._task_stage(cas, name, level, nv, x_warm)
            first = next(
                (st for st in cas.stages if st.status != "skipped" and st.name != "elastic"), None
            )
            if first is not None and first.status == "failed":
                # not even the first level could be solved: nothing of the stack would be
                # honoured, so the closed form goes out instead (flagged)
                return self._closed_form(robot, stack, rows, ineq, cas, t_start)
            if cas.status == BUDGET and not any(st.certificate for st in cas.stages):
                # out of time before the first level was certified: the closed form, clipped to
                # the limits
                return self._closed_form(robot, stack, rows, ineq, cas, t_start, BUDGET)
        self._gauss_stage(cas, robot, nv, x_warm)
        self._force_stage(cas, nv, weights, x_warm)
        if not cas.feasible and ineq.n_rows and self._elastic(cas) is None:
            # no stage could run (no freedom left) and the elastic check failed
            return self._closed_form(robot, stack, rows, ineq, cas, t_start)

        x = cas.x
        if not np.all(np.isfinite(x)):
            return self._closed_form(robot, stack, rows, ineq, cas, t_start)
        self._x_prev, self._x_key = x.copy(), key
        return self._result(robot, rows, contact_rows, Jc, ineq, cas, x, t_start)

    # ------------------------------------------------------------------ unconstrained first

    # ------------------------------------------------------------------ stages

    # ------------------------------------------------------------------ one stage, with retry

    # ------------------------------------------------------------------ results
    def _result(self, robot, rows, contact_rows, Jc, ineq, cas, x, t_start, cx=None) -> QPResult:
        nv = robot.nv
        qdd, f = x[:nv].copy(), x[nv:].copy()
        forces, k = {}, 0
        for r in contact_rows:
            forces[r.name] = f[k : k + r.dim]
            k += r.dim
        u = robot.mass_times(qdd) + robot.h  # M (q̈ − a), a = −M⁻¹h
        d = qdd - robot.a_free
        # M q̈ + h − J_cᵀ f: its actuated rows are τ, its base rows what the contacts leave over
        # (so the dynamics residual ‖M q̈ + h − S τ − J_cᵀ f‖ is the base residual)
        dyn = u - Jc.T @ f
        nu = robot.n_unactuated
        tau, base_norm = dyn[nu:], _norm(dyn[:nu])
        relaxed = ineq.violations(x, self.feas_tol) if cas.status == RELAXED else []
        info: dict = {}
        if self._force_ref is not None:
            info["force_references"] = list(self._force_ref_names)
        if cas.status == RELAXED:  # infeasible limits: name the rows that conflict
            E = np.hstack([robot.M[:nu], -Jc[:, :nu].T])
            report = conflicting_rows(ineq.C, ineq.lower, ineq.upper, ineq.names, E, -robot.h[:nu])
            info = {"conflict": report, "conflicting_rows": list(report.conflicting)}
        residuals: dict[str, np.ndarray] = {}
        level_sq: list[float] = []
        for level in rows:
            level = level_rows(level, nv)
            res = level.A @ qdd - level.b
            k, sq = 0, 0.0
            for r in level:
                dk = r.b.shape[0]
                rk = res[k : k + dk]
                residuals[r.name] = rk
                sq += r.weight * float(rk @ rk)
                k += dk
            level_sq.append(sq)
        level_res = (
            [math.sqrt(sq) for sq in level_sq] if self.prioritized else [math.sqrt(sum(level_sq))]
        )
        # margins once: the largest violation, and the active rows only when some row is near
        # a bound (same values as ineq.max_violation / ineq.active)
        max_violation, active = 0.0, []
        if ineq.n_rows:
            if cx is None:
                cx = ineq.times(x)
            m_lo, m_hi = cx - ineq.lower, ineq.upper - cx
            smallest = min(float(m_lo.min()), float(m_hi.min()))
            max_violation = max(0.0, -smallest)
            # the exact per-row test only when some margin is under tol × (a bound of ‖C[i]‖)
            if smallest <= self.active_tol * ineq.row_norm_bound():
                thr = self.active_tol * ineq.row_norm
                if bool((m_lo <= thr).any() or (m_hi <= thr).any()):
                    active = ineq.active(x, self.active_tol)
        cas.timings["total"] = time.perf_counter() - t_start
        return QPResult(
            qdd=qdd,
            tau=tau,
            f=f,
            forces=forces,
            u=u,
            status=cas.status,
            fallback=cas.status in (RELAXED, PARTIAL, CLOSED_FORM, BUDGET),
            iterations=cas.iterations,
            active=active,
            relaxed=relaxed,
            max_violation=max_violation,
            residuals=residuals,
            level_residuals=level_res,
            gauss_cost=float(d @ u),
            base_residual=base_norm,
            dynamics_residual=base_norm,
            stages=cas.stages,
            inequalities=ineq,
            backend=self.backend.name,
            timings=dict(cas.timings),
            x=x.copy(),
            counters=self._clock.counters(),
            info=info,
        )

    def _closed_form(self, robot, stack, rows, ineq, cas, t_start, status=CLOSED_FORM) -> QPResult:
        """The closed form, flagged (``status`` ``"closed_form"`` or ``"budget"``).

        Its τ is clipped to the torque limits when they are enforced (the limits it was given
        are never exceeded by the command), which then leaves a base residual the result
        reports.
        """
        g = GaussSolver(prioritized=self.prioritized, rcond=self.rcond).solve(robot, stack, rows)
        x = np.concatenate([g.qdd, g.f])
        nv = robot.nv
        contact_rows = [r for level in rows for r in level if r.is_contact]
        Jc = contact_jacobian(contact_rows, nv)
        cas.status = status
        self.reset()
        res = self._result(robot, rows, contact_rows, Jc, ineq, cas, x, t_start)
        if self.limits.torque:
            res = replace(res, tau=np.clip(res.tau, robot.tau_min, robot.tau_max))
        return res


class HQPSolver(QPSolver):
    """Hierarchical QP twin of ``GaussSolver(prioritized=True)``: one stage per stack level.

    Same arguments as :class:`QPSolver`. Each level minimizes its own (weighted) residual while the
    optimal residuals of every level above are kept exactly (null-space cascade, module docstring),
    then the Gauss cost, then the force choice.
    """

    name = "hqp"
    prioritized = True


def _positive(what: str, value) -> float:
    v = check_gain(what, value)
    if v <= 0.0:
        raise InvalidParameterError(f"{what} must be > 0, got {value!r}")
    return v


def _rescue_backend(rescue, primary: str, eps: float, max_iter: int):
    """The retry backend: None, a name, a sequence of names (tried in turn), or "auto"."""
    if rescue is None:
        return None
    if rescue == "auto":
        import qpsolvers

        rescue = [n for n in ("daqp", "quadprog") if n in qpsolvers.available_solvers]
    names = [rescue] if isinstance(rescue, str) else list(rescue)
    names = [n for n in names if n != primary]
    if not names:
        return None
    backends = [make_backend(n, eps, max_iter, None) for n in names]
    return backends[0] if len(backends) == 1 else ChainBackend(backends)


def force_references(stack, contacts, nc: int) -> tuple[np.ndarray | None, list[str]]:
    """The contacts' force references stacked as f (nc,) (None when no contact has one) and
    the names of the contacts that have one.

    A contact task with a ``force_reference`` (a grasp's squeeze, :class:`tasks.GraspTask`)
    draws the QP's force choice to it: the force stage minimizes Σ w_i ‖f_i − f_ref,i‖² instead
    of Σ w_i ‖f_i‖², among the forces that balance the unactuated rows and meet the limits.
    """
    ref, names = np.zeros(nc), []
    for c in contacts:
        r = getattr(stack.task(c.name), "force_reference", None)
        if r is not None:
            ref[c.offset : c.offset + c.dim] = np.asarray(r, dtype=float)[: c.dim]
            names.append(c.name)
    return (ref if names else None), names
