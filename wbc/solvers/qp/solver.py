"""The QP twin of the closed form: weighted (:class:`QPSolver`), prioritized (:class:`HQPSolver`).

Variables x = (q̈ (nv), f (nc)); τ is eliminated, τ = (M q̈ + h − J_cᵀ f)_a (design §3). The base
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
why a regularization on f cannot shift q̈ (design §3).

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
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack
from scipy.optimize import linprog

from wbc.errors import InvalidParameterError, check_gain
from wbc.level_rows import level_rows, one_level
from wbc.solvers.gauss import (
    STACK_RETRY_TICKS,
    GaussSolver,
    contact_jacobian,
    stack_rows,
)
from wbc.solvers.limits import (
    ConstraintStatus,
    ContactForceBounds,
    ContactInfo,
    Inequalities,
    LimitBuilder,
    LimitConfig,
    contact_infos,
)
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.linalg import (
    null_space,
    orthogonal_complement,
    solve_level_qr,
    solve_levels_stacked,
    stacked_prefix,
)
from wbc.solvers.qp.backends import Attempt, ChainBackend, make_backend
from wbc.solvers.qp.budget import Clock, check_budget
from wbc.solvers.qp.certificate import (
    KKTCertificate,
    certify,
    correct_active_set,
    solve_on_active_set,
)
from wbc.stack import Stack
from wbc.task import TaskRows

#: Result statuses.
SOLVED = "solved"
SOLVED_AFTER_RETRY = "solved_after_retry"
RELAXED = "relaxed"
PARTIAL = "partial"
CLOSED_FORM = "closed_form"
BUDGET = "budget"

#: The retry paths of one stage, in order (see ``QPSolver._run``).
_PATHS = ("kkt_first", "backend", "rescue", "start", "face", "cold", "elastic")

#: Rows within this margin (unit-norm rows) of a bound are tight at a stage's start point.
TIGHT_MARGIN = 1e-6

#: A row is taken as strictly active when the stage's objective gradient at its solution is
#: above STRICT_GRAD × max(1, ‖g‖∞) (the limits do push back) and the row's multiplier is
#: above STRICT_DUAL × the largest multiplier. Conservative on purpose: fixing a row that is not
#: strictly active would restrict the later stages, not fixing one only costs numerics.
STRICT_GRAD = 1e-8
STRICT_DUAL = 1e-3

#: Rows with ‖C_i Z‖ below this (unit-norm rows) are constant in a stage.
CONSTANT_ROW = 1e-12

#: An elastic violation above this (unit-norm rows) means the limits are truly infeasible.
ELASTIC_TOL = 1e-6

_TINY = float(np.finfo(float).tiny)

#: Room given to every (unit-norm) row in each stage (see ``_stage_bounds``).
BOUND_SLACK = 2e-9


@dataclass(frozen=True)
class StageInfo:
    """What happened in one stage of the cascade.

    Attributes:
        name: ``"level k"`` (``"tasks"`` for the weighted QP), ``"gauss"``, ``"forces"`` or
            ``"elastic"``.
        n: Number of QP variables of the stage (dimension of the remaining null space).
        n_in: Number of inequality rows.
        status: Backend status of the accepted attempt (``"skipped"`` when nothing was left to
            choose, ``"failed"`` when no attempt was accepted, ``"unconstrained"`` when the
            unconstrained cascade met every limit and no backend ran).
        iterations: Backend iterations over all attempts.
        retries: Attempts after the first.
        seconds: Wall time of the stage (s).
        rank: Rank of the stage's rows in the remaining null space.
        objective: Level residual ‖A_k q̈ − b_k‖ (weighted), Gauss cost, or ‖f‖² weighted.
        fixed: Strictly active inequality rows kept as equalities from this stage on.
        path: Which path produced the accepted point: ``"kkt_first"``, ``"backend"``,
            ``"rescue"``, ``"start"``, ``"face"``, ``"cold"``, ``"elastic"``; ``"budget"`` when
            the time budget ran out first, ``"failed"`` when none certified, ``""`` when no
            backend stage ran.
        certificate: The KKT certificate of the accepted point (None when no backend stage
            ran: skipped or unconstrained).
    """

    name: str
    n: int
    n_in: int
    status: str
    iterations: int
    retries: int
    seconds: float
    rank: int
    objective: float
    fixed: int = 0
    path: str = ""
    certificate: KKTCertificate | None = None


@dataclass(frozen=True)
class QPResult:
    """Result of a QP or HQP solve.

    Attributes:
        qdd: Joint-space acceleration q̈ (nv,), rad/s² (base: m/s², rad/s² in the base frame).
        tau: Actuated joint torques (nv − 6,), N·m.
        f: Stacked contact forces (nc,), per contact [force (N); torque (N·m)] at the frame origin,
            world axes.
        forces: Contact force per contact task name.
        u: Generalized force M (q̈ − a) (nv,), comparable with ``GaussResult.u``.
        status: ``"solved"``, ``"solved_after_retry"``, ``"relaxed"``, ``"partial"`` or
            ``"closed_form"`` (module docstring).
        fallback: True for ``"relaxed"``, ``"partial"`` and ``"closed_form"``.
        iterations: Backend iterations over all stages.
        active: Inequality rows at a bound (names, sides, margins), tightest first.
        relaxed: Rows relaxed because the limits were infeasible (margins < 0 = violation).
        max_violation: Largest violation of the (original) inequality rows, row units.
        residuals: A_i q̈ − b_i per task name (unweighted).
        level_residuals: Weighted residual norm per priority level.
        gauss_cost: (q̈ − a)ᵀ M (q̈ − a).
        base_residual: ‖M_b q̈ + h_b − (J_cᵀ)_b f‖ (N, N·m).
        dynamics_residual: ‖M q̈ + h − S τ − J_cᵀ f‖.
        stages: Per-stage diagnostics.
        inequalities: The inequality rows of the tick (for checking other solutions).
        backend: Backend name.
        timings: ``{"build": s, "<stage name>": s, ..., "total": s}``; on a tick where the
            unconstrained cascade broke a limit, ``"unconstrained"`` is the time it took.
        x: The QP variable (q̈, f).
        info: Free-form extras.
        counters: ``backend_calls`` (backend calls and linear programs of the tick),
            ``late_calls`` (calls started after the time budget ran out: 0 when kept),
            ``corrections`` (active-set corrections of the certificates) and
            ``budget_ran_out`` (0/1).
    """

    qdd: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    forces: dict[str, np.ndarray]
    u: np.ndarray
    status: str
    fallback: bool
    iterations: int
    active: list[ConstraintStatus]
    relaxed: list[ConstraintStatus]
    max_violation: float
    residuals: dict[str, np.ndarray]
    level_residuals: list[float]
    gauss_cost: float
    base_residual: float
    dynamics_residual: float
    stages: list[StageInfo]
    inequalities: Inequalities
    backend: str
    timings: dict[str, float]
    x: np.ndarray
    info: dict = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)

    @property
    def any_active(self) -> bool:
        """Whether any inequality row is at a bound."""
        return bool(self.active)


@dataclass
class _Cascade:
    """Mutable state of one solve: current point, null-space basis, normalized rows."""

    x: np.ndarray
    Z: np.ndarray
    Cn: np.ndarray  # (0 × n) when the unconstrained cascade answered
    ln: np.ndarray
    un: np.ndarray
    feasible: bool
    frozen: np.ndarray | None = None
    status: str = SOLVED
    iterations: int = 0
    stages: list[StageInfo] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _Accepted:
    """A certified stage point: y, strictly active rows, (upper, lower) masks, certificate."""

    y: np.ndarray
    strict: np.ndarray
    masks: tuple[np.ndarray, np.ndarray]
    cert: KKTCertificate


@dataclass
class _Trace:
    """What the paths of one stage did: iterations, retries, the last backend status."""

    iterations: int = 0
    retries: int = 0
    status: str = ""
    path: str = ""
    z: np.ndarray | None = None
    first: Attempt | None = None

    def note(self, a: Attempt) -> None:
        """Count an attempt and keep its status (and its multipliers when it succeeded)."""
        self.iterations += a.iterations
        self.status = a.status
        self.z = a.z if (a.ok and a.z is not None) else self.z


class QPSolver:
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
        infos = contact_infos if needs_infos else _plain_infos_of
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
        key = (n, tuple((c.name, c.dim) for c in contacts))
        t_tried = 0.0  # time spent on an unconstrained cascade that broke a limit
        if self.unconstrained_first:
            t_fast = time.perf_counter()
            fast = self._unconstrained(robot, levels, nv, weights, Jc, ineq)
            t_tried = time.perf_counter() - t_fast
            if fast is not None:
                x, stages, timings, cx = fast
                cas = _Cascade(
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
        x0, Z0 = _base_rows(robot.M[:6], Jc, robot.h[:6])
        cas = _Cascade(x=x0, Z=Z0, Cn=Cn, ln=ln, un=un, feasible=False)
        cas.feasible = _violation(Cn @ x0, ln, un) <= self.feas_tol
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
    def _unconstrained(
        self,
        robot,
        levels: Sequence[Sequence[TaskRows]],
        nv: int,
        weights: np.ndarray,
        Jc: np.ndarray,
        ineq: Inequalities,
    ) -> tuple[np.ndarray, list[StageInfo], dict[str, float], np.ndarray] | None:
        """The cascade without inequality rows; its point when that meets every row, else None.

        Each stage is the unconstrained one of :meth:`_task_stage`, :meth:`_gauss_stage` and
        :meth:`_force_stage`, solved in closed form (minimum-norm least squares by pivoted QR
        through LAPACK, the same rank thresholds). If the final point x* satisfies
        l ≤ C x* ≤ u, it is the constrained cascade's answer too: each stage's constrained
        optimal set is its unconstrained one intersected with the limits, and x* lies in all
        of them; no row is at a bound, so none would be fixed.

        Args:
            robot: Robot at the current state.
            levels: Rows per stage (one level for the weighted QP).
            nv: Number of joint-space velocities.
            weights: Force-choice weights (nc,).
            Jc: Stacked contact Jacobian (nc×nv).
            ineq: The inequality rows of the tick.

        Returns:
            (x*, stage diagnostics, stage timings, C x*), or None when x* breaks a row, is not
            finite, or a factorization failed (the constrained cascade then runs).
        """
        n_in = ineq.n_rows
        try:
            fast = self._unconstrained_joint_space(robot, levels, nv, weights, Jc, n_in)
            if fast is None:
                x0, Z0 = _base_rows(robot.M[:6], Jc, robot.h[:6])
                fast = self._unconstrained_full(robot, levels, nv, weights, x0, Z0, n_in)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError):
            return None
        x = fast[0]
        if not math.isfinite(float(x.sum())) and not np.all(np.isfinite(x)):
            return None
        cx = ineq.times(x)
        if n_in and bool((cx < ineq.lower).any() or (cx > ineq.upper).any()):
            return None
        return x, fast[1], fast[2], cx

    def _unconstrained_joint_space(
        self,
        robot,
        levels: Sequence[Sequence[TaskRows]],
        nv: int,
        weights: np.ndarray,
        Jc: np.ndarray,
        n_in: int,
    ) -> tuple[np.ndarray, list[StageInfo], dict[str, float]] | None:
        """The unconstrained cascade in q̈ alone, when the contacts can balance any base force.

        When (J_cᵀ)_b (6×nc) has full row rank, every q̈ satisfies the base rows with some f,
        so the q̈-part of each stage's optimal set is the optimal set of the same stage over q̈
        alone, and f is then the weighted minimum-norm solution of (J_cᵀ)_b f = M_b q̈ + h_b (the
        force stage). Same optimum as :meth:`_unconstrained_full` on smaller matrices (nv
        columns instead of nv + nc − 6); the directions of f the base rows leave free
        (nc − 6 of them) are counted in the stages' ``n``. None when (J_cᵀ)_b is rank deficient.
        """
        nc = Jc.shape[0]
        if nc < 6:
            return None
        t_split = time.perf_counter()
        # the force split's factorization first: it also decides whether this path applies
        unit = bool((weights == 1.0).all())  # no contact ramp: W = I
        sw = np.sqrt(weights)
        Gt = Jc[:, :6] if unit else Jc[:, :6] / sw[:, None]  # ((J_cᵀ)_b W^-½)ᵀ, nc×6
        qr, tau, _, info = lapack.dgeqrf(Gt)  # the wrapper works on a Fortran copy
        if info != 0:
            return None
        if min(map(abs, qr.diagonal().tolist())) <= self.rcond * max(_norm(Gt), 1e-300):
            return None
        t_split = time.perf_counter() - t_split
        extra = nc - 6
        stages: list[StageInfo] = []
        timings: dict[str, float] = {}
        tiny = _TINY
        qdd = np.zeros(nv)
        N = None  # orthonormal basis of the remaining q̈ space (None: all of it)
        blocks = [stack_rows(cast(list, level), nv) for level in levels]
        done = 0
        if self.prioritized and len(blocks) > 1:
            first = self._stacked_levels(blocks, nv, n_in, extra)
            if first is not None:
                qdd, N, merged, merged_t = first
                stages += merged
                timings.update(merged_t)
                done = len(merged)
        for k in range(done, len(blocks)):
            t0 = time.perf_counter()
            name = "tasks" if not self.prioritized else f"level {k}"
            A, b = blocks[k]
            p = nv if N is None else N.shape[1]
            rank, status = 0, "skipped"
            res = None
            if A.shape[0] and p:
                B = A if N is None else A @ N
                tol = self.rcond * max(_norm(A), tiny)
                sol = solve_level_qr(B, b if N is None else b - A @ qdd, tol)
                rank = sol.rank
                if rank:
                    qdd = qdd + (sol.w if N is None else N @ sol.w)
                    status = "unconstrained"
                if N is None and not math.isnan(sol.residual_norm):
                    res = sol.residual_norm  # ‖A q̈ − b‖ from the factorization
                N = sol.null_basis if N is None else N @ sol.null_basis
            if res is None:
                res = _norm(A @ qdd - b)
            dt = time.perf_counter() - t0
            stages.append(StageInfo(name, p + extra, n_in, status, 0, 0, dt, rank, res))
            timings[name] = dt
        # the Gauss stage: minimize (q̈ − a)ᵀ M (q̈ − a) over q̈ + range(N)
        t0 = time.perf_counter()
        p = nv if N is None else N.shape[1]
        status = "skipped"
        if p:
            if N is None:
                qdd = robot.a_free.copy()
            else:
                MN = robot.M @ N
                c = _spd_solve(N.T @ MN, MN.T @ (robot.a_free - qdd))
                if c is None:
                    return None
                qdd = qdd + N @ c
            status = "unconstrained"
        d = qdd - robot.a_free
        Md = robot.mass_times(d)  # M (q̈ − a) = M q̈ + h
        dt = time.perf_counter() - t0
        stages.append(StageInfo("gauss", p + extra, n_in, status, 0, 0, dt, p, float(d @ Md)))
        timings["gauss"] = dt
        # the force stage: f = W^-½ g, g the minimum-norm solution of (J_cᵀ)_b W^-½ g = u_b
        t0 = time.perf_counter()
        u_b = Md[:6]
        c, info = lapack.dtrtrs(qr[:6], u_b, lower=0, trans=1)
        if info != 0:
            return None
        Q1, _, info = lapack.dorgqr(qr, tau)  # nc×6: the thin Q of the reflectors
        if info != 0:
            return None
        f = Q1 @ c if unit else (Q1 @ c) / sw
        x = np.concatenate([qdd, f])
        dt = time.perf_counter() - t0 + t_split
        stages.append(
            StageInfo(
                "forces",
                extra,
                n_in,
                "unconstrained" if extra else "skipped",
                0,
                0,
                dt,
                extra,
                float(f @ (weights * f)),
            )
        )
        timings["forces"] = dt
        return x, stages, timings

    def _stacked_levels(self, blocks, nv: int, n_in: int, extra: int):
        """Leading levels of full row rank solved as one block (``level_solve.stacked_prefix``):
        the cascade's point and null space with one factorization. Each level's stage reports
        its own rows, rank, residual and remaining dimension. After a row-rank deficient block,
        stacking is not tried for the next ``STACK_RETRY_TICKS`` solves. Returns
        (q̈, null basis, stages, timings) or None.
        """
        if self._stack_skip > 0:
            self._stack_skip -= 1
            return None
        t0 = time.perf_counter()
        ms = [blk[0].shape[0] for blk in blocks]
        K = stacked_prefix(ms, nv)
        if not K:
            return None
        B = np.concatenate([blk[0] for blk in blocks[:K]])
        e = np.concatenate([blk[1] for blk in blocks[:K]])
        sol = solve_levels_stacked(B, e, self.rcond * max(_norm(B), _TINY))
        if sol is None:
            self._stack_skip = STACK_RETRY_TICKS
            return None
        qdd = sol.w
        res = B @ qdd - e
        dt = (time.perf_counter() - t0) / K
        stages, timings, start = [], {}, 0
        for k in range(K):
            m = ms[k]
            name = f"level {k}"
            stages.append(
                StageInfo(
                    name,
                    nv - start + extra,
                    n_in,
                    "unconstrained",
                    0,
                    0,
                    dt,
                    m,
                    _norm(res[start : start + m]),
                )
            )
            timings[name] = dt
            start += m
        return qdd, sol.null_basis, stages, timings

    def _unconstrained_full(
        self,
        robot,
        levels: Sequence[Sequence[TaskRows]],
        nv: int,
        weights: np.ndarray,
        x: np.ndarray,
        Z: np.ndarray,
        n_in: int,
    ) -> tuple[np.ndarray, list[StageInfo], dict[str, float]]:
        """The unconstrained cascade on the null-space parametrization of the base rows."""
        stages: list[StageInfo] = []
        timings: dict[str, float] = {}
        tiny = np.finfo(float).tiny
        for k, level in enumerate(levels):
            t0 = time.perf_counter()
            name = "tasks" if not self.prioritized else f"level {k}"
            A, b = stack_rows(cast(list, level), nv)
            p = Z.shape[1]
            rank, status = 0, "skipped"
            if A.shape[0] and p:
                B = A @ Z[:nv]
                tol = self.rcond * max(_norm(A), tiny)
                sol = solve_level_qr(B, b - A @ x[:nv], tol)
                rank = sol.rank
                if rank:
                    x = x + Z @ sol.w
                    status = "unconstrained"
                Z = Z @ sol.null_basis
            res = _norm(A @ x[:nv] - b)
            dt = time.perf_counter() - t0
            stages.append(StageInfo(name, p, n_in, status, 0, 0, dt, rank, res))
            timings[name] = dt
        # the Gauss stage: minimize (q̈ − a)ᵀ M (q̈ − a) over q̈ = x_q + Z_q y
        t0 = time.perf_counter()
        p = Z.shape[1]
        Zq = Z[:nv]
        rank, status = 0, "skipped"
        if p and float(np.einsum("ij,ij->i", Zq, Zq).max()) > self.rcond**2:
            # rank of Z_q as _null_space decides it: pivoted QR of Z_qᵀ, |R_ii| > rcond
            rank, Q = orthogonal_complement(Zq.T, self.rcond)
            if rank:
                Y = Zq @ Q[:, :rank]
                MY = robot.M @ Y
                H = Y.T @ MY
                c = _spd_solve(H, MY.T @ (robot.a_free - x[:nv]))
                if c is None:
                    raise np.linalg.LinAlgError("Gauss stage: M not positive definite")
                x = x + Z @ (Q[:, :rank] @ c)
                Z = Z @ Q[:, rank:]
                status = "unconstrained"
        d = x[:nv] - robot.a_free
        dt = time.perf_counter() - t0
        stages.append(StageInfo("gauss", p, n_in, status, 0, 0, dt, rank, float(d @ robot.M @ d)))
        timings["gauss"] = dt
        # the force choice: minimize Σ w_i ‖f_i‖² over f = x_f + Z_f y
        t0 = time.perf_counter()
        p = Z.shape[1]
        status = "skipped"
        if p and weights.size:
            sw = np.sqrt(weights)
            Bf = sw[:, None] * Z[nv:]
            tol = self.rcond * max(_norm(Bf), tiny)
            sol = solve_level_qr(Bf, -sw * x[nv:], tol)
            if sol.rank:
                x = x + Z @ sol.w
            status = "unconstrained"
        f = x[nv:]
        dt = time.perf_counter() - t0
        stages.append(StageInfo("forces", p, n_in, status, 0, 0, dt, p, float(f @ (weights * f))))
        timings["forces"] = dt
        return x, stages, timings

    # ------------------------------------------------------------------ stages
    def _task_stage(self, cas: _Cascade, name: str, level, nv: int, x_warm) -> float:
        t0 = time.perf_counter()
        self._implicit_equalities(cas)
        A, b = stack_rows(level, nv)
        Z = cas.Z
        p = Z.shape[1]
        r_vec = b - A @ cas.x[:nv]
        if A.shape[0] == 0 or p == 0:
            cas.stages.append(
                StageInfo(
                    name,
                    p,
                    cas.Cn.shape[0],
                    "skipped",
                    0,
                    0,
                    time.perf_counter() - t0,
                    0,
                    _norm(r_vec),
                )
            )
            cas.timings[name] = time.perf_counter() - t0
            return _norm(r_vec)
        B = A @ Z[:nv]
        tol = self.rcond * max(_norm(A), _TINY)
        rank, N, lead = null_space(B, tol)
        strict, path, cert = None, "", None
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            scale = 1.0 / (lead * lead)
            H = (B.T @ B) * scale
            g = -(B.T @ r_vec) * scale
            y, status, iters, retries, strict, path, cert = self._run(cas, name, H, g, x_warm)
            cas.x = cas.x + Z @ y
        fixed = self._restrict(cas, Z @ N, strict)
        res = float(np.linalg.norm(A @ cas.x[:nv] - b))
        cas.stages.append(
            StageInfo(
                name,
                p,
                cas.Cn.shape[0],
                status,
                iters,
                retries,
                time.perf_counter() - t0,
                rank,
                res,
                fixed,
                path,
                cert,
            )
        )
        cas.timings[name] = time.perf_counter() - t0
        return res

    def _gauss_stage(self, cas: _Cascade, robot, nv: int, x_warm) -> None:
        t0 = time.perf_counter()
        self._implicit_equalities(cas)
        Z = cas.Z
        p = Z.shape[1]
        Zq = Z[:nv]
        rank, N = 0, None
        if p:
            rank, N, _ = null_space(Zq, self.rcond)
        d = cas.x[:nv] - robot.a_free
        fixed, path, cert = 0, "", None
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            MZ = robot.M @ Zq
            H = Zq.T @ MZ
            scale = 1.0 / max(float(np.max(np.diag(H))), np.finfo(float).tiny)
            H = (H + H.T) * (0.5 * scale)
            g = (MZ.T @ d) * scale
            y, status, iters, retries, strict, path, cert = self._run(cas, "gauss", H, g, x_warm)
            cas.x = cas.x + Z @ y
            fixed = self._restrict(cas, Z @ N, strict)
        d = cas.x[:nv] - robot.a_free
        cost = float(d @ robot.M @ d)
        cas.stages.append(
            StageInfo(
                "gauss",
                p,
                cas.Cn.shape[0],
                status,
                iters,
                retries,
                time.perf_counter() - t0,
                rank,
                cost,
                fixed,
                path,
                cert,
            )
        )
        cas.timings["gauss"] = time.perf_counter() - t0

    def _force_stage(self, cas: _Cascade, nv: int, weights: np.ndarray, x_warm) -> None:
        t0 = time.perf_counter()
        self._implicit_equalities(cas)
        Z = cas.Z
        p = Z.shape[1]
        f = cas.x[nv:]
        path, cert = "", None
        if p == 0 or f.size == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            Zf = Z[nv:]
            WZ = weights[:, None] * Zf
            scale = 1.0 / float(weights.max())
            H = Zf.T @ WZ
            H = (H + H.T) * (0.5 * scale)
            g = (WZ.T @ f) * scale
            y, status, iters, retries, _, path, cert = self._run(cas, "forces", H, g, x_warm)
            cas.x = cas.x + Z @ y
        f = cas.x[nv:]
        cas.stages.append(
            StageInfo(
                "forces",
                p,
                cas.Cn.shape[0],
                status,
                iters,
                retries,
                time.perf_counter() - t0,
                p,
                float(f @ (weights * f)),
                0,
                path,
                cert,
            )
        )
        cas.timings["forces"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ one stage, with retry
    def _call(self, backend, key, H, g, C, lo, hi, y0, z0, retry) -> Attempt:
        """One backend call, counted (and counted as late when it starts past the deadline)."""
        self._clock.calls += 1
        if self._clock.expired():
            self._clock.late_calls += 1
        backend.deadline = self._clock.deadline
        return backend.solve(key, H, g, C, lo, hi, y0, z0, retry)

    def _attempt(self, key, H, g, CZ, lo, hi, y0, retry) -> Attempt:
        z0 = self._duals.get(key) if (self.warm_start and not retry) else None
        return self._call(self.backend, key, H, g, CZ, lo, hi, y0, z0, retry)

    def _certified(self, H, g, CZ, lo, hi, y, z) -> _Accepted | None:
        """The certified KKT point reached from (y, z) by active-set corrections, or None."""
        if y is None:
            return None
        pt = correct_active_set(H, g, CZ, lo, hi, y, z)
        if pt is None:
            return None
        self._clock.corrections += pt.certificate.corrections
        act = pt.upper | pt.lower
        strict = np.zeros(CZ.shape[0], dtype=bool)
        if act.any():
            scale = max(1.0, float(np.abs(g).max(initial=0.0)))
            strict[act] = _strict(pt.z[act], H @ pt.y + g, scale)
        return _Accepted(pt.y, strict, (pt.upper, pt.lower), pt.certificate)

    def _verified(self, a: Attempt, H, g, CZ, lo, hi) -> _Accepted | None:
        """The certified point of a backend attempt (whatever its status said), or None.

        A backend's point is never accepted on its status alone: the active-set correction
        must reach a point whose KKT certificate passes.
        """
        return self._certified(H, g, CZ, lo, hi, a.y, a.z)

    def _kkt_first(self, key, H, g, CZ, lo, hi, y0) -> _Accepted | None:
        """The previous tick's active set (then none), certified, before any backend call."""
        y = np.zeros(H.shape[0]) if y0 is None else y0
        prev = self._masks.get(key)
        tries = []
        if prev is not None and prev[0].shape == lo.shape:
            tries.append(prev)
        none = np.zeros(lo.shape[0], dtype=bool)
        tries.append((none, none))
        for up, low in tries:
            yp, zp = solve_on_active_set(H, g, CZ, lo, hi, up, low, y)
            if certify(H, g, CZ, lo, hi, yp, zp).passed:
                return self._certified(H, g, CZ, lo, hi, yp, zp)
        return None

    def _implicit_equalities(self, cas: _Cascade) -> int:
        """Fix rows that the feasible set itself keeps at their bound, before a stage starts.

        Rows tight at the (feasible) start point whose signed normals in the remaining space
        are opposite (cos < −1 + 1e-9; e.g. every cone row of a contact whose force the stages
        above pinned to zero, at the apex of its cone) can only stay where they are: in exact
        arithmetic they bound a face, in floating point a sliver of width 1e-9 that defeats the
        backends. They are removed from the basis (exact) and frozen for the later stages.
        """
        if not cas.feasible or cas.Z.shape[1] == 0 or cas.Cn.shape[0] == 0:
            return 0
        CZ = cas.Cn @ cas.Z
        cx = cas.Cn @ cas.x
        up = (cas.un - cx) <= TIGHT_MARGIN
        low = (cx - cas.ln) <= TIGHT_MARGIN
        if cas.frozen is not None:
            up &= ~cas.frozen
            low &= ~cas.frozen
        idx = np.concatenate([np.flatnonzero(up), np.flatnonzero(low)])
        if idx.size < 2:
            return 0
        S = np.vstack([CZ[up], -CZ[low]])
        nrm = np.linalg.norm(S, axis=1)
        keep = nrm > CONSTANT_ROW
        if keep.sum() < 2:
            return 0
        S, idx = S[keep] / nrm[keep, None], idx[keep]
        G = S @ S.T
        np.fill_diagonal(G, 0.0)
        pair = (G < -1.0 + 1e-9).any(axis=1)
        if not pair.any():
            return 0
        rows = np.zeros(cas.Cn.shape[0], dtype=bool)
        rows[idx[pair]] = True
        rank, N, _ = null_space(CZ[rows], self.rcond)
        cas.Z = cas.Z @ N
        cas.frozen = rows if cas.frozen is None else (cas.frozen | rows)
        return rank

    def _restrict(self, cas: _Cascade, Z: np.ndarray, strict: np.ndarray | None) -> int:
        """Set the basis for the next stages: Z, minus the directions that would move a row
        that was strictly active (positive multiplier) in this stage.

        A strictly active row keeps its value on the whole optimal set of the stage (the
        multiplier argument of lexicographic optimality), so fixing it is exact; it also keeps
        the later stages away from the thin faces that such rows leave behind.
        """
        if strict is None or not strict.any() or Z.shape[1] == 0:
            cas.Z = Z
            return 0
        rank, N, _ = null_space(cas.Cn[strict] @ Z, self.rcond)
        cas.Z = Z @ N
        cas.frozen = strict if cas.frozen is None else (cas.frozen | strict)
        return rank

    def _run(self, cas: _Cascade, key: str, H, g, x_warm):
        """Solve one stage in y; returns (y, status, iterations, retries, strictly active rows,
        path, certificate) and updates cas.

        The paths, in order, each certified (:mod:`wbc.solvers.qp.certificate`) before it is
        accepted: the previous tick's active set (``kkt_first``), the main backend warm-started
        (``backend``), the rescue backend from that point (``rescue``), the active-set
        correction from the feasible start y = 0 (``start``), the face of the rows the feasible
        set pins (``face``), a cold solve (``cold``) and, with no feasible point known, the
        elastic stage (``elastic``). The first two give ``solved``, the others
        ``solved_after_retry``. Before every path the time budget is checked; once it is spent
        the stage keeps its start point and the result says ``budget``.
        """
        Z = cas.Z
        CZ = cas.Cn @ Z
        cx = cas.Cn @ cas.x
        lo, hi = _stage_bounds(cas, cx)
        CZ, lo, hi = _drop_constant_rows(cas, CZ, lo, hi)
        y0 = None if x_warm is None else Z.T @ (x_warm - cas.x)
        trace = _Trace()
        acc: _Accepted | None = None
        for path in _PATHS:
            if self._clock.expired():
                cas.status = _worse(cas.status, BUDGET)
                trace.path = "budget"
                break
            acc = self._path(path, cas, key, H, g, CZ, lo, hi, y0, trace)
            if acc is not None:
                trace.path = path
                break
            if path not in ("kkt_first", "backend"):
                trace.retries += 1
        cas.iterations += trace.iterations
        if acc is not None:
            if trace.path not in ("kkt_first", "backend"):
                cas.status = _worse(cas.status, SOLVED_AFTER_RETRY)
            cas.feasible = True
            self._masks[key] = acc.masks
            if trace.z is not None:
                self._duals[key] = trace.z
            status = trace.status or trace.path
            return acc.y, status, trace.iterations, trace.retries, acc.strict, trace.path, acc.cert
        if trace.path != "budget":
            # keep the best solution of the stages above (feasible, or the elastic point);
            # an infeasible first stage is detected here (the place for a diagnosis)
            cas.status = _worse(cas.status, PARTIAL)
            trace.path = "failed"
        return np.zeros(Z.shape[1]), trace.path, trace.iterations, trace.retries, None, "", None

    def _path(self, path, cas, key, H, g, CZ, lo, hi, y0, trace) -> _Accepted | None:
        """One retry path of :meth:`_run` (None when it does not apply or does not certify)."""
        if path == "kkt_first":
            return self._kkt_first(key, H, g, CZ, lo, hi, y0) if self.kkt_first else None
        if path == "backend":
            a = self._attempt(key, H, g, CZ, lo, hi, y0, retry=False)
            trace.note(a)
            trace.first = a
            return self._verified(a, H, g, CZ, lo, hi)
        if path == "rescue":
            first = trace.first
            if self.rescue is None or first is None or first.y is None:
                return None
            if not np.all(np.isfinite(first.y)):
                return None
            b = self._call(self.rescue, key, H, g, CZ, lo, hi, first.y, None, False)
            trace.note(b)
            return self._verified(b, H, g, CZ, lo, hi)
        if path == "start":
            if not cas.feasible:
                return None
            trace.status = "kkt_at_start"
            return self._certified(H, g, CZ, lo, hi, np.zeros(CZ.shape[1]), None)
        if path == "face":
            return self._face(cas, key, H, g, CZ, lo, hi, trace)
        if path == "cold":
            if self.rescue is not None:
                a = self._call(self.rescue, key, H, g, CZ, lo, hi, None, None, False)
            else:
                a = self._attempt(key, H, g, CZ, lo, hi, None, retry=True)
            trace.note(a)
            return self._verified(a, H, g, CZ, lo, hi)
        if path == "elastic":
            return self._after_elastic(cas, key, H, g, CZ, trace)
        raise ValueError(f"unknown stage path {path!r}")

    def _face(self, cas, key, H, g, CZ, lo, hi, trace) -> _Accepted | None:
        """Rows the feasible set pins at their bound (a linear program finds them) make a sliver
        that defeats the backends: solve again within their face."""
        if not cas.feasible:
            return None
        self._clock.calls += 1  # the linear program
        eq = _pinned_rows(CZ, lo, hi)
        if eq is None:
            return None
        _, N, _ = null_space(CZ[eq], self.rcond)
        Hr, gr, CZr = N.T @ H @ N, N.T @ g, CZ @ N
        ar = self._attempt(key + " (face)", Hr, gr, CZr, lo, hi, None, retry=True)
        trace.note(ar)
        yr = self._verified(ar, Hr, gr, CZr, lo, hi)
        if yr is None and self.rescue is not None and not self._clock.expired():
            ar = self._call(self.rescue, key, Hr, gr, CZr, lo, hi, None, None, False)
            trace.note(ar)
            yr = self._verified(ar, Hr, gr, CZr, lo, hi)
        if yr is None:
            return None
        # certify the lifted point on the full stage (the face's rows are at their bounds)
        trace.status = "solved_on_face"
        return self._certified(H, g, CZ, lo, hi, N @ yr.y, None)

    def _after_elastic(self, cas, key, H, g, CZ, trace) -> _Accepted | None:
        """No feasible point known: the elastic stage decides whether the limits can be met,
        moves the start point there (relaxing truly infeasible bounds) and the stage is solved
        again from it."""
        if cas.feasible:
            return None
        y_e = self._elastic(cas)
        if y_e is None:
            return None
        # same basis Z, origin moved by Z y_e: shift the linear term accordingly
        g = g + H @ y_e
        lo, hi = _stage_bounds(cas, cas.Cn @ cas.x)
        for backend in (self.backend, self.rescue):
            if backend is None or self._clock.expired():
                continue
            z0 = np.zeros(CZ.shape[1])
            a = self._call(backend, key, H, g, CZ, lo, hi, z0, None, backend is self.backend)
            trace.note(a)
            acc = self._verified(a, H, g, CZ, lo, hi)
            if acc is not None:
                return acc
        return None

    def _elastic(self, cas: _Cascade) -> np.ndarray | None:
        """Least violation of the limits in the current null space; relax the bounds if needed.

        Minimizes ‖s‖² subject to l ≤ C (x + Z y) + s ≤ u (unit-norm rows), moves ``cas.x`` to
        x + Z y*, and when s* ≠ 0 widens each violated bound to the value reached (the limits are
        truly infeasible). Returns y*, or None when even this QP fails.
        """
        t0 = time.perf_counter()
        Z = cas.Z
        p = Z.shape[1]
        m = cas.Cn.shape[0]
        cx = cas.Cn @ cas.x
        lo, hi = cas.ln - cx, cas.un - cx
        H = np.zeros((p + m, p + m))
        H[p:, p:] = np.eye(m)
        g = np.zeros(p + m)
        CE = np.hstack([cas.Cn @ Z, np.eye(m)])
        a = self._call(self.backend, "elastic", H, g, CE, lo, hi, None, None, True)
        cas.iterations += a.iterations
        ya = a.y if (a.ok and a.y is not None and bool(np.all(np.isfinite(a.y)))) else None
        if self.rescue is not None and (
            ya is None or np.abs(ya[p:]).max(initial=0.0) > self.feas_tol
        ):
            # a small violation may be the main backend's accuracy, not an infeasibility: an
            # active-set backend settles it exactly
            b = self._call(self.rescue, "elastic", H, g, CE, lo, hi, None, None, False)
            cas.iterations += b.iterations
            yb = b.y if (b.ok and b.y is not None and bool(np.all(np.isfinite(b.y)))) else None
            if yb is not None and (ya is None or yb[p:] @ yb[p:] <= ya[p:] @ ya[p:]):
                a, ya = b, yb
        ok = ya is not None
        cost = float(ya[p:] @ ya[p:]) if ya is not None else float("nan")
        cas.stages.append(
            StageInfo(
                "elastic",
                p + m,
                m,
                a.status if ok else "failed",
                a.iterations,
                0,
                time.perf_counter() - t0,
                0,
                cost,
            )
        )
        cas.timings["elastic"] = cas.timings.get("elastic", 0.0) + time.perf_counter() - t0
        if ya is None:
            return None
        y, s = ya[:p], ya[p:]
        cas.x = cas.x + Z @ y
        worst = float(np.max(np.abs(s), initial=0.0))
        if worst > self.feas_tol:
            # widen the violated bounds to the elastic point, so the cascade stays consistent;
            # only a violation above ELASTIC_TOL counts as infeasible limits (smaller ones are
            # the backend's accuracy)
            cn = cas.Cn @ cas.x
            cas.ln = np.minimum(cas.ln, cn)
            cas.un = np.maximum(cas.un, cn)
            if worst > ELASTIC_TOL:
                cas.status = _worse(cas.status, RELAXED)
        cas.feasible = True
        return y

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
        tau, base_norm = dyn[6:], _norm(dyn[:6])
        relaxed = ineq.violations(x, self.feas_tol) if cas.status == RELAXED else []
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


# ---------------------------------------------------------------------- helpers
class HQPSolver(QPSolver):
    """Hierarchical QP twin of ``GaussSolver(prioritized=True)``: one stage per stack level.

    Same arguments as :class:`QPSolver`. Each level minimizes its own (weighted) residual while the
    optimal residuals of every level above are kept exactly (null-space cascade, module docstring),
    then the Gauss cost, then the force choice.
    """

    name = "hqp"
    prioritized = True


_ORDER = {SOLVED: 0, SOLVED_AFTER_RETRY: 1, BUDGET: 2, PARTIAL: 3, RELAXED: 4, CLOSED_FORM: 5}


def _worse(a: str, b: str) -> str:
    return a if _ORDER[a] >= _ORDER[b] else b


def _base_rows(Mb: np.ndarray, Jc: np.ndarray, hb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm solution x0 of the base rows E x = −h_b, E = [M_b, −(J_cᵀ)_b] (6×n, full row
    rank), and an orthonormal basis Z of their null space: Eᵀ = Q R, x0 = Q₁ R⁻ᵀ (−h_b), Z = Q₂.
    """
    nv = Mb.shape[1]
    n = nv + Jc.shape[0]
    E = np.empty((6, n))
    E[:, :nv] = Mb
    E[:, nv:] = -Jc[:, :6].T
    Q, R = sla.qr(E.T, mode="full", check_finite=False)
    x0 = Q[:, :6] @ sla.solve_triangular(R[:6], -hb, trans="T", check_finite=False)
    return x0, Q[:, 6:]


def _spd_solve(H: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """H⁻¹ rhs for a symmetric positive-definite H (Cholesky), None if H is not."""
    L, info = lapack.dpotrf(H, lower=1)
    if info != 0:
        return None
    c, info = lapack.dpotrs(L, rhs, lower=1)
    return c if info == 0 else None


def _stage_bounds(cas: _Cascade, cx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a stage on C Z y, with room BOUND_SLACK around the start point y = 0.

    Every row is relaxed by BOUND_SLACK against its own bound; once a feasible point is known
    (every stage after the first that succeeded), y = 0 also keeps at least BOUND_SLACK of margin
    on every row. The stages above often leave a face tight, and round-off puts the start point
    on either side of it: without the room the backend gets a feasible set without interior,
    which trips its infeasibility tests (proxsuite and daqp both, seen on Talos with the feet's
    centres of pressure at the sole edge). The price is at most BOUND_SLACK of extra violation
    per stage (unit-norm rows), reported in ``QPResult.max_violation``.
    """
    lo = cas.ln - BOUND_SLACK - cx
    hi = cas.un + BOUND_SLACK - cx
    if cas.feasible:
        lo = np.minimum(lo, -BOUND_SLACK)
        hi = np.maximum(hi, BOUND_SLACK)
    return lo, hi


def _strict(lam: np.ndarray, grad: np.ndarray, scale: float) -> np.ndarray:
    """Which multipliers mark strictly active rows (see STRICT_GRAD, STRICT_DUAL)."""
    big = float(np.abs(lam).max(initial=0.0))
    if float(np.abs(grad).max(initial=0.0)) <= STRICT_GRAD * scale or big == 0.0:
        return np.zeros(lam.shape[0], dtype=bool)
    return np.abs(lam) > STRICT_DUAL * big


def _pinned_rows(CZ: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Rows tight at y = 0 that no direction can relax (implicit equalities), or None.

    One linear program: maximize Σ t_i over the tight rows subject to s_i C_i d + t_i ≤ 0,
    0 ≤ t ≤ 1, d free (s_i = +1 for a row at its upper bound, −1 at its lower one). A row that
    some direction relaxes reaches t_i = 1 (scale d up); the pinned ones stay at 0.
    """
    up = hi <= TIGHT_MARGIN
    low = (-lo <= TIGHT_MARGIN) & ~up
    idx = np.concatenate([np.flatnonzero(up), np.flatnonzero(low)])
    if idx.size < 2:
        return None
    S = np.vstack([CZ[up], -CZ[low]])
    k, p = S.shape
    A = np.hstack([S, np.eye(k)])
    c = np.concatenate([np.zeros(p), -np.ones(k)])
    bounds = [(None, None)] * p + [(0.0, 1.0)] * k
    r = linprog(c, A_ub=A, b_ub=np.zeros(k), bounds=bounds, method="highs")
    if r.status != 0:
        return None
    pinned = r.x[p:] < 0.5
    if not pinned.any():
        return None
    out = np.zeros(CZ.shape[0], dtype=bool)
    out[idx[pinned]] = True
    return out


def _drop_constant_rows(cas: _Cascade, CZ, lo, hi):
    """Remove from a stage the rows that cannot change in it (once a feasible point is known).

    Rows frozen by an earlier stage (strictly active, kept by the basis) and rows whose
    dependence on y is at round-off level (‖C_i Z‖ ≤ CONSTANT_ROW) keep their value whatever y
    is; left in, their round-off coefficients become spurious constraints. Their coefficients are
    zeroed and their bounds opened, so the dimensions (and the warm start) do not change.
    """
    if not cas.feasible or CZ.shape[0] == 0:
        return CZ, lo, hi
    const = np.einsum("ij,ij->i", CZ, CZ) <= CONSTANT_ROW**2
    if cas.frozen is not None:
        const |= cas.frozen
    if not const.any():
        return CZ, lo, hi
    CZ = CZ.copy()
    CZ[const] = 0.0
    lo = np.where(const, -np.inf, lo)
    hi = np.where(const, np.inf, hi)
    return CZ, lo, hi


def _violation(cx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    if cx.size == 0:
        return 0.0
    return float(max(0.0, np.max(lo - cx), np.max(cx - hi)))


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


def _plain_infos_of(stack, contact_rows) -> list[ContactInfo]:
    """Contact offsets only (no spec needed: no friction row will be built)."""
    out, k = [], 0
    for r in contact_rows:
        out.append(
            ContactInfo(r.name, -1, "6d" if r.dim == 6 else "point", k, r.dim, 1.0, 0.0, 0.0)
        )
        k += r.dim
    return out
