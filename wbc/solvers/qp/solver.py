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
interior, which trip the backends' infeasibility tests). Each accepted point is *polished*: the
KKT system of its active set is solved exactly and kept when it verifies the KKT conditions
(stationarity, bounds, multiplier signs); a verified KKT point is the stage's optimum whatever the
backend's status said. That is what makes the QP agree with the closed form to round-off (1e-13)
rather than to the backend's tolerance (eps = 1e-9 on an ill-conditioned level can leave 1e-6).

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

**Statuses, retry and fallback** (never NaN, never silent):

* A stage whose backend point verifies (polished, or reported solved and within ``feas_tol``) is
  accepted; an accepted point that does not polish is handed to the rescue backend (an
  active-set solver, which lands on the vertex) and its answer kept if that one polishes.
* Otherwise (max iterations, a dual-infeasibility report — false by construction, every stage is
  bounded below —, a primal-infeasibility report from a stage that starts feasible, a non-finite
  point) the stage is **retried**, in this order: the KKT conditions at the feasible start point
  y = 0 (the stages above often leave no room: then it is the answer); the rescue backend
  (``rescue``, default ``daqp`` or ``quadprog`` when installed) or, without one, a fresh cold
  solve of the main backend with tightened infeasibility tests. The result is then flagged
  ``"solved_after_retry"``.
* If the stage still fails while no feasible point is known yet (the first stage), an **elastic
  stage** decides whether the limits can be met at all: minimize ‖s‖² subject to
  l ≤ C x + s ≤ u (unit-norm rows). If s* = 0 the report was false and the stage is solved again
  from that feasible point. Otherwise the limits are truly infeasible: each violated row is
  relaxed to exactly the least-squares violation s*, the cascade goes on with the relaxed bounds,
  and the result is flagged ``status="relaxed"``, ``fallback=True`` with the relaxed rows listed.
* If a later stage still fails, its improvement is skipped: the best solution of the stages above
  (feasible) is kept, ``status="partial"``, ``fallback=True``.
* Should the first level (or the elastic stage) fail anyway, the closed-form solution is returned
  with ``status="closed_form"``, ``fallback=True`` (its limits are not enforced; the Scheduler's
  report says so).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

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
from wbc.solvers.linalg import solve_level_qr, solve_levels_stacked, stacked_prefix
from wbc.solvers.qp.backends import Attempt, ChainBackend, make_backend
from wbc.solvers.qp.elastic import conflicting_rows
from wbc.stack import Stack
from wbc.task import TaskRows

#: Result statuses.
SOLVED = "solved"
SOLVED_AFTER_RETRY = "solved_after_retry"
RELAXED = "relaxed"
PARTIAL = "partial"
CLOSED_FORM = "closed_form"

#: Rows within this margin (unit-norm rows) of a bound are taken as active when polishing;
#: the wider margin is the second guess (and bounds the multiplier-based guess).
POLISH_ACTIVE = 1e-6
POLISH_WIDE = 1e-4

#: A row is taken as strictly active when the stage's objective gradient at its solution is
#: above STRICT_GRAD × max(1, ‖g‖∞) (the limits do push back) and the row's multiplier is
#: above STRICT_DUAL × the largest multiplier. Conservative on purpose: fixing a row that is not
#: strictly active would restrict the later stages, not fixing one only costs numerics.
STRICT_GRAD = 1e-8
STRICT_DUAL = 1e-3

#: Stationarity tolerance (× max(1, ‖g‖∞)) of a backend's own KKT pair (see ``_kkt_pair``).
PAIR_STAT = 1e-7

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

    @property
    def any_active(self) -> bool:
        """Whether any inequality row is at a bound."""
        return bool(self.active)


@dataclass
class _Cascade:
    """Mutable state of one solve: current point, null-space basis, normalized rows."""

    x: np.ndarray
    Z: np.ndarray
    Cn: np.ndarray | None  # None when the unconstrained cascade answered
    ln: np.ndarray
    un: np.ndarray
    feasible: bool
    frozen: np.ndarray | None = None
    status: str = SOLVED
    iterations: int = 0
    stages: list[StageInfo] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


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
        polish: Refine each stage's point by solving the KKT system of its active set exactly
            and keep it when it verifies the KKT conditions (module docstring).
        kkt_first: Before calling the backend, try the KKT point of the previous tick's active
            set (then of no active row); when it verifies, the backend is not called. Exact
            (a verified KKT point is the optimum) and much faster, but then the backend only
            runs when the active set changes; off by default so that the twin exercises it.
        unconstrained_first: Before the cascade, solve it without the inequality rows (the
            closed-form stages, LAPACK directly, no backend) and keep that point when it meets
            every row: the lexicographic optimum of a problem whose unconstrained optimum is
            feasible is that optimum, so this is exact (module docstring). The backend then runs
            only on ticks where a limit binds. Needs ``polish`` (it is a KKT verification too).
        rescue: Backend(s) of the retry: a qpsolvers name or a sequence of names tried in turn
            (active-set solvers suit: they land on degenerate vertices); ``"auto"`` takes
            ``"daqp"`` then ``"quadprog"`` where installed (never ``solver`` itself); None
            retries with the main backend.
        solver_options: Extra backend settings (proxsuite ``Settings`` attributes or
            ``qpsolvers`` keyword arguments).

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
        polish: bool = True,
        kkt_first: bool = False,
        unconstrained_first: bool = True,
        rescue: str | tuple[str, ...] | None = "auto",
        solver_options: dict | None = None,
    ):
        self.limits = limits if limits is not None else LimitConfig()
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
        self.polish = bool(polish)
        self.kkt_first = bool(kkt_first) and self.polish
        self.unconstrained_first = bool(unconstrained_first) and self.polish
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
        rows: list[list[TaskRows]] | None = None,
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
                    x=x, Z=np.zeros((n, 0)), Cn=None, ln=ineq.lower, un=ineq.upper, feasible=True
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
        levels: list[list[TaskRows]],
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
        levels: list[list[TaskRows]],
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
        sw = None if unit else np.sqrt(weights)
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
        blocks = [stack_rows(level, nv) for level in levels]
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
        levels: list[list[TaskRows]],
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
            A, b = stack_rows(level, nv)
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
            rank, Q = _pivoted_q(Zq.T, self.rcond)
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
        rank, N, lead = _null_space(B, tol)
        strict = None
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            scale = 1.0 / (lead * lead)
            H = (B.T @ B) * scale
            g = -(B.T @ r_vec) * scale
            y, status, iters, retries, strict = self._run(cas, name, H, g, x_warm)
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
            rank, N, _ = _null_space(Zq, self.rcond)
        d = cas.x[:nv] - robot.a_free
        fixed = 0
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            MZ = robot.M @ Zq
            H = Zq.T @ MZ
            scale = 1.0 / max(float(np.max(np.diag(H))), np.finfo(float).tiny)
            H = (H + H.T) * (0.5 * scale)
            g = (MZ.T @ d) * scale
            y, status, iters, retries, strict = self._run(cas, "gauss", H, g, x_warm)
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
            )
        )
        cas.timings["gauss"] = time.perf_counter() - t0

    def _force_stage(self, cas: _Cascade, nv: int, weights: np.ndarray, x_warm) -> None:
        t0 = time.perf_counter()
        self._implicit_equalities(cas)
        Z = cas.Z
        p = Z.shape[1]
        f = cas.x[nv:]
        if p == 0 or f.size == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            Zf = Z[nv:]
            WZ = weights[:, None] * Zf
            scale = 1.0 / float(weights.max())
            H = Zf.T @ WZ
            H = (H + H.T) * (0.5 * scale)
            g = (WZ.T @ f) * scale
            y, status, iters, retries, _ = self._run(cas, "forces", H, g, x_warm)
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
            )
        )
        cas.timings["forces"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ one stage, with retry
    def _attempt(self, key, H, g, CZ, lo, hi, y0, retry) -> Attempt:
        z0 = self._duals.get(key) if (self.warm_start and not retry) else None
        return self.backend.solve(key, H, g, CZ, lo, hi, y0, z0, retry)

    def _feasible(self, y, CZ, lo, hi) -> bool:
        return bool(np.all(np.isfinite(y))) and _violation(CZ @ y, lo, hi) <= self.feas_tol

    def _polish(self, H, g, CZ, lo, hi, y, z=None) -> tuple | None:
        """Exact KKT point on the active set of ``y``: (point, strictly active rows, (upper,
        lower) active masks), or None.

        The active set is guessed from the backend's multipliers ``z`` (rows within
        ``POLISH_WIDE`` of a bound whose multiplier has the sign of that bound), then, if that
        does not verify, from the margins alone (rows within ``POLISH_ACTIVE``, then
        ``POLISH_WIDE``, of a bound). The rows taken as active are equalities of the KKT system
        [[H, C_Aᵀ], [C_A, 0]] [y; λ] = [−g; b_A], solved for the least-norm correction of ``y``
        in the least-squares sense (a singular H or redundant rows are fine). The point is
        accepted only if it verifies the KKT conditions of the stage: stationarity, every row
        within the bounds, multipliers of the right sign. A verified KKT point of a convex QP is
        optimal whatever the backend's status said.
        """
        if not np.all(np.isfinite(y)):
            return None
        cy = CZ @ y
        m_lo, m_hi = cy - lo, hi - cy
        hi_side = m_hi <= m_lo

        def near(tol):
            return (m_hi <= tol) & hi_side, (m_lo <= tol) & ~hi_side

        guesses = []
        if z is not None and z.shape == lo.shape and np.all(np.isfinite(z)):
            zt = 1e-9 * max(1.0, float(np.abs(z).max(initial=0.0)))
            up, low = near(POLISH_WIDE)
            guesses.append((up & (z > zt), low & (z < -zt)))
        guesses.append(near(POLISH_ACTIVE))
        guesses.append(near(POLISH_WIDE))
        for up, low in guesses:
            out = self._kkt(H, g, CZ, lo, hi, up, low, y)
            if out is not None:
                return out
        return None

    def _kkt(self, H, g, CZ, lo, hi, up, low, y):
        """KKT point nearest ``y`` with the rows ``up``/``low`` at their bounds (see _polish).

        Solved for the correction Δ = yp − y of least norm, so that directions the stage's
        objective does not see (a semi-definite H) stay where the backend put them.
        """
        act = up | low
        k = int(act.sum())
        r0 = -(H @ y + g)
        if k:
            # null-space method: Δ = Δ_p + N w with C_A Δ_p = r1 (least norm), N spanning
            # null(C_A), w the least-norm solution of the projected stationarity; so Δ is the
            # least-norm correction and the multipliers are not traded against it
            CA = CZ[act]
            r1 = np.where(up, hi, lo)[act] - CA @ y
            dp = _lstsq(CA, r1, 1e-10)
            _, N, _ = _null_space(CA, 1e-10 * max(float(np.abs(CA).max()), 1e-300))
            if N.shape[1]:
                w = _lstsq(N.T @ H @ N, N.T @ (r0 - H @ dp), 1e-10)
                delta = dp + N @ w
            else:
                delta = dp
            lam = _lstsq(CA.T, r0 - H @ delta, 1e-10)
        else:
            delta = _lstsq(H, r0, 1e-10)
            lam = np.zeros(0)
        yp = y + delta
        scale = max(1.0, float(np.abs(g).max(initial=0.0)))
        grad = H @ yp + g
        stat = grad + (CZ[act].T @ lam if k else 0.0)
        if not np.all(np.isfinite(yp)) or float(np.abs(stat).max(initial=0.0)) > 1e-9 * scale:
            return None
        if _violation(CZ @ yp, lo, hi) > self.feas_tol:
            return None
        strict = np.zeros(CZ.shape[0], dtype=bool)
        if k:
            tol_d = 1e-7 * max(1.0, float(np.abs(lam).max()))
            lam_up, lam_lo = lam[up[act]], lam[low[act]]
            if (lam_up < -tol_d).any() or (lam_lo > tol_d).any():
                return None
            strict[np.flatnonzero(act)] = _strict(lam, grad, scale)
        return yp, strict, (up, low)

    def _verified(self, a: Attempt, H, g, CZ, lo, hi):
        """(point, strictly active rows, active masks) of an attempt, polished when possible
        (rows and masks None when not); None when the point cannot be trusted.

        Only a polished (KKT-verified) point reports strictly active rows: a backend's raw
        multipliers are not trusted for that.
        """
        if a.y is None:
            return None
        if self.polish:
            for check in (self._polish, self._kkt_pair):
                out = check(H, g, CZ, lo, hi, a.y, a.z)
                if out is not None:
                    return out
        if a.ok and self._feasible(a.y, CZ, lo, hi):
            return a.y, None, None
        return None

    def _kkt_pair(self, H, g, CZ, lo, hi, y, z):
        """The backend's own (y, z) when it verifies the KKT conditions to PAIR_STAT.

        Second check after the polish: at a degenerate vertex (more rows at their bounds than
        variables to move, tiny curvatures) the least-norm correction can wander, while an
        active-set backend's own pair is an ε-optimal KKT point.
        """
        if (
            z is None
            or z.shape != lo.shape
            or not (np.all(np.isfinite(y)) and np.all(np.isfinite(z)))
        ):
            return None
        scale = max(1.0, float(np.abs(g).max(initial=0.0)))
        grad = H @ y + g
        if float(np.abs(grad + CZ.T @ z).max(initial=0.0)) > PAIR_STAT * scale:
            return None
        cy = CZ @ y
        if _violation(cy, lo, hi) > self.feas_tol:
            return None
        zt = 1e-9 * max(1.0, float(np.abs(z).max(initial=0.0)))
        up, low = z > zt, z < -zt
        if ((hi - cy)[up] > POLISH_ACTIVE).any() or ((cy - lo)[low] > POLISH_ACTIVE).any():
            return None  # a multiplier on a row away from its bound: not complementary
        act = up | low
        strict = np.zeros(lo.shape[0], dtype=bool)
        if act.any():
            strict[act] = _strict(z[act], grad, scale)
        return y, strict, (up, low)

    def _kkt_first(self, key, H, g, CZ, lo, hi, y0):
        """Try the previous tick's active set (then none) before calling the backend."""
        y = np.zeros(H.shape[0]) if y0 is None else y0
        tries = []
        prev = self._masks.get(key)
        if prev is not None and prev[0].shape == lo.shape:
            tries.append(prev)
        none = np.zeros(lo.shape[0], dtype=bool)
        tries.append((none, none))
        for up, low in tries:
            out = self._kkt(H, g, CZ, lo, hi, up, low, y)
            if out is not None:
                return out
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
        up = (cas.un - cx) <= POLISH_ACTIVE
        low = (cx - cas.ln) <= POLISH_ACTIVE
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
        rank, N, _ = _null_space(CZ[rows], self.rcond)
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
        rank, N, _ = _null_space(cas.Cn[strict] @ Z, self.rcond)
        cas.Z = Z @ N
        cas.frozen = strict if cas.frozen is None else (cas.frozen | strict)
        return rank

    def _run(self, cas: _Cascade, key: str, H, g, x_warm):
        """Solve one stage in y; returns (y, status, iterations, retries, strictly active rows)
        and updates cas."""
        Z = cas.Z
        CZ = cas.Cn @ Z
        cx = cas.Cn @ cas.x
        lo, hi = _stage_bounds(cas, cx)
        CZ, lo, hi = _drop_constant_rows(cas, CZ, lo, hi)
        y0 = None
        if x_warm is not None:
            y0 = Z.T @ (x_warm - cas.x)
        iters, retries = 0, 0
        y = self._kkt_first(key, H, g, CZ, lo, hi, y0) if self.kkt_first else None
        if y is not None:
            a = Attempt(y[0], None, "kkt_first", 0, True)
        else:
            a = self._attempt(key, H, g, CZ, lo, hi, y0, retry=False)
            iters += a.iterations
            y = self._verified(a, H, g, CZ, lo, hi)
            if y is not None and y[2] is None and self.polish and self.rescue is not None:
                # accepted but not KKT-verified (an inexact point near a degenerate face): an
                # active-set backend lands on the vertex, and that one polishes
                b = self.rescue.solve(key, H, g, CZ, lo, hi, a.y, None, False)
                yb = self._verified(b, H, g, CZ, lo, hi)
                if yb is not None and yb[2] is not None:
                    y, a = yb, b
                    iters += b.iterations
        if y is None and cas.feasible and self.polish:
            # y = 0 is feasible: when the stages above left (almost) no room, it is the answer,
            # and the KKT conditions on its active set say so
            retries += 1
            y = self._polish(H, g, CZ, lo, hi, np.zeros(Z.shape[1]))
            if y is not None:
                a = Attempt(y[0], None, "kkt_at_start", 0, True)
                cas.status = _worse(cas.status, SOLVED_AFTER_RETRY)
        if y is None and cas.feasible:
            # rows the feasible set pins at their bound (found by a linear program) make a
            # sliver that defeats the backends: solve again within their face
            eq = _pinned_rows(CZ, lo, hi)
            if eq is not None:
                retries += 1
                _, N, _ = _null_space(CZ[eq], self.rcond)
                Hr, gr = N.T @ H @ N, N.T @ g
                CZr = CZ @ N
                ar = self._attempt(key + " (face)", Hr, gr, CZr, lo, hi, None, retry=True)
                iters += ar.iterations
                yr = self._verified(ar, Hr, gr, CZr, lo, hi)
                if yr is None and self.rescue is not None:
                    ar = self.rescue.solve(key, Hr, gr, CZr, lo, hi, None, None, False)
                    iters += ar.iterations
                    yr = self._verified(ar, Hr, gr, CZr, lo, hi)
                if yr is not None:
                    strict = eq if yr[1] is None else (eq | yr[1])
                    y = (N @ yr[0], strict, None)
                    a = Attempt(y[0], None, "solved_on_face", ar.iterations, True)
                    cas.status = _worse(cas.status, SOLVED_AFTER_RETRY)
        if y is None:
            retries += 1
            if self.rescue is not None:
                a = self.rescue.solve(key, H, g, CZ, lo, hi, None, None, False)
            else:
                a = self._attempt(key, H, g, CZ, lo, hi, None, retry=True)
            iters += a.iterations
            y = self._verified(a, H, g, CZ, lo, hi)
            if y is not None:
                cas.status = _worse(cas.status, SOLVED_AFTER_RETRY)
        if y is None and not cas.feasible:
            # no feasible point known: are the limits feasible at all?
            y_e = self._elastic(cas)
            if y_e is not None:
                # same basis Z, origin moved by Z y_e: shift the linear term accordingly
                g = g + H @ y_e
                cx = cas.Cn @ cas.x
                lo, hi = _stage_bounds(cas, cx)
                retries += 1
                a = self._attempt(key, H, g, CZ, lo, hi, np.zeros(Z.shape[1]), retry=True)
                iters += a.iterations
                y = self._verified(a, H, g, CZ, lo, hi)
                if y is None and self.rescue is not None:
                    a = self.rescue.solve(key, H, g, CZ, lo, hi, None, None, False)
                    iters += a.iterations
                    y = self._verified(a, H, g, CZ, lo, hi)
        cas.iterations += iters
        if y is not None:
            cas.feasible = True
            if y[2] is not None:
                self._masks[key] = y[2]
            if a.z is not None and a.ok:
                self._duals[key] = a.z
            return y[0], a.status, iters, retries, y[1]
        # keep the best solution of the stages above (feasible, or the elastic point)
        cas.status = _worse(cas.status, PARTIAL)
        return np.zeros(Z.shape[1]), "failed", iters, retries, None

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
        a = self.backend.solve("elastic", H, g, CE, lo, hi, None, None, retry=True)
        cas.iterations += a.iterations
        ok = a.ok and a.y is not None and bool(np.all(np.isfinite(a.y)))
        if self.rescue is not None and (not ok or np.abs(a.y[p:]).max(initial=0.0) > self.feas_tol):
            # a small violation may be the main backend's accuracy, not an infeasibility: an
            # active-set backend settles it exactly
            b = self.rescue.solve("elastic", H, g, CE, lo, hi, None, None, False)
            cas.iterations += b.iterations
            good = b.ok and b.y is not None and bool(np.all(np.isfinite(b.y)))
            if good and (not ok or b.y[p:] @ b.y[p:] <= a.y[p:] @ a.y[p:]):
                a, ok = b, True
        cost = float(a.y[p:] @ a.y[p:]) if ok else float("nan")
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
        if not ok:
            return None
        y, s = a.y[:p], a.y[p:]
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
        info = {}
        if cas.status == RELAXED:  # infeasible limits: name the rows that conflict
            E = np.hstack([robot.M[:6], -Jc[:, :6].T])
            report = conflicting_rows(ineq.C, ineq.lower, ineq.upper, ineq.names, E, -robot.h[:6])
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
            fallback=cas.status in (RELAXED, PARTIAL, CLOSED_FORM),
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
            info=info,
        )

    def _closed_form(self, robot, stack, rows, ineq, cas, t_start) -> QPResult:
        g = GaussSolver(prioritized=self.prioritized, rcond=self.rcond).solve(robot, stack, rows)
        x = np.concatenate([g.qdd, g.f])
        nv = robot.nv
        contact_rows = [r for level in rows for r in level if r.is_contact]
        Jc = contact_jacobian(contact_rows, nv)
        cas.status = CLOSED_FORM
        self.reset()
        res = self._result(robot, rows, contact_rows, Jc, ineq, cas, x, t_start)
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


_ORDER = {SOLVED: 0, SOLVED_AFTER_RETRY: 1, PARTIAL: 2, RELAXED: 3, CLOSED_FORM: 4}


def _worse(a: str, b: str) -> str:
    return a if _ORDER[a] >= _ORDER[b] else b


def _null_space(B: np.ndarray, tol: float) -> tuple[int, np.ndarray, float]:
    """Rank, orthonormal null-space basis N (p×(p−rank)) and leading |R_00| of B (m×p).

    Rank-revealing QR with column pivoting of Bᵀ (cheaper than an SVD at these sizes): the
    diagonal |R_ii| above ``tol`` count as rank, the remaining columns of Q span the null space.
    (``scipy.linalg.qr`` on purpose: the constrained cascade keeps its exact factorizations, so
    its answers on degenerate stages are the ones it always gave.)
    """
    p = B.shape[1]
    if B.shape[0] == 0:
        return 0, np.eye(p), 0.0
    Q, R, _ = sla.qr(B.T, mode="full", pivoting=True, check_finite=False)
    d = np.abs(np.diag(R))
    rank = int(np.count_nonzero(d > tol))
    return rank, Q[:, rank:], float(d[0]) if d.size else 0.0


def _pivoted_q(Bt: np.ndarray, tol: float) -> tuple[int, np.ndarray]:
    """Pivoted QR of Bt (p×m) via LAPACK: rank (#|R_ii| > tol) and the full orthogonal Q (p×p)."""
    p, m = Bt.shape
    qr, _, tau, _, info = lapack.dgeqp3(np.array(Bt, order="F"))
    if info != 0:
        raise np.linalg.LinAlgError(f"pivoted QR failed (geqp3 info {info})")
    k = tau.shape[0]
    d = np.abs(np.diagonal(qr)[:k])
    rank = int(np.count_nonzero(d > tol))
    if m >= p:
        full = np.asfortranarray(qr[:, :p])
    else:
        full = np.zeros((p, p), order="F")
        full[:, :m] = qr
    Q, _, info = lapack.dorgqr(full, tau)
    if info != 0:
        raise np.linalg.LinAlgError(f"forming Q failed (orgqr info {info})")
    return rank, Q


def _lstsq(A: np.ndarray, b: np.ndarray, cond: float) -> np.ndarray:
    """``scipy.linalg.lstsq(A, b, cond, lapack_driver="gelsy")[0]`` through LAPACK directly.

    The same ``gelsy`` call (complete orthogonal factorization, rank from ``cond``) without
    the wrapper's checks and look-ups, which cost more than the solve at these sizes.
    """
    m, n = A.shape
    if m == 0 or n == 0:
        return np.zeros(n)
    b1 = np.zeros(n) if m < n else np.empty(m)
    b1[:m] = b
    work, info = lapack.dgelsy_lwork(m, n, 1, cond)
    if info != 0:
        raise ValueError(f"gelsy workspace query failed (info {info})")
    _, x, _, _, info = lapack.dgelsy(
        np.array(A, order="F"), b1, np.zeros((n, 1), dtype=np.int32), cond, int(work)
    )
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of gelsy")
    return x[:n]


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
    from scipy.optimize import linprog

    up = hi <= POLISH_ACTIVE
    low = (-lo <= POLISH_ACTIVE) & ~up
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
