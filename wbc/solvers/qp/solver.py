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
sees every bound relaxed by BOUND_SLACK (2e-9, unit-norm rows; a row its start point already
takes further keeps that value as its bound), and rows that cannot change in a stage are dropped
from it (both keep round-off from producing feasible sets without interior, which trip the
backends' infeasibility tests).

**Certified stages.** A backend's status is never taken on trust. Its point and multipliers go to
:func:`wbc.solvers.qp.certificate.correct_active_set`: the active set is guessed from the margins
and multipliers, the stage is solved exactly on it (an equality-constrained QP), and the set is
corrected until the KKT certificate passes (primal feasibility, stationarity, dual feasibility,
complementarity, and no objective decrease left on the active face). A backend that stops early on
an ill-conditioned stage — a flat valley where its own residuals look small — returns a point with
a few rows missing from or extra in its active set; accepted on its status, such a point
reports "solved" at costs up to 22 % above the optimum. The certified point is exact to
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
``"unconstrained"``. While a limit binds (a row strictly active, positive multiplier, at the last
tick's point, same contacts), the next tick goes straight to the constrained cascade,
warm-started from that point; when no row binds strictly at its point the unconstrained
cascade's point goes out if it meets every row, so the answer is the one trying it first gives.

**Statuses, retry and fallback** (never NaN, never silent). Each stage tries its paths in order
(``StageInfo.path`` says which one produced the answer) and accepts the first certified point:

* ``unconstrained`` (with ``kkt_first=True``): the stage's unconstrained optimum (the closed
  form's level kernel), when it meets every row; no backend call;
* ``kkt_first`` (with ``kkt_first=True``): the previous tick's active set, no backend call;
* ``regularized`` (with ``kkt_first=True``, when the previous tick's set failed): one
  Goldfarb–Idnani dual active-set solve (eiquadprog) on H + εI, then daqp's where that point
  does not certify, both with an iteration cap, each point corrected until certified;
* ``backend``: the main backend, warm-started;
* ``rescue``: the rescue backends (``rescue``, default ``daqp`` then ``goldfarb-idnani``)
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
the fallback point of :mod:`wbc.solvers.qp.fallback` (``"closed_form"``). The time budget
(``time_budget``, default 2 ms, :mod:`wbc.solvers.qp.budget`) is checked before every path and
backend call, and by every stage before it starts: once spent, the stages done so far stand (or,
before the first level is certified, the fallback point of :mod:`wbc.solvers.qp.fallback`: one
merged weighted QP, or the closed form with the rows it breaks held, τ clipped as a last resort)
with ``status="budget"``. ``relaxed``, ``partial``, ``budget``
and ``closed_form`` are fallbacks (``QPResult.fallback``).

This module holds the public entry of the QP twin (set-up and the tick's solve); the stages,
paths, active-set corrections, the unconstrained shortcut and the result are mixins in their own
modules of :mod:`wbc.solvers.qp`. (It runs past 400 lines because this docstring is the
reference of the cascade's behaviour; the code is under 350.)
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError, check_gain, check_positive
from wbc.level_rows import one_level
from wbc.solvers.gauss import GaussResult, contact_jacobian
from wbc.solvers.limits import (
    ContactForceBounds,
    ContactInfo,
    Inequalities,
    LimitBuilder,
    LimitConfig,
    contact_infos,
)
from wbc.solvers.qp.backends import make_backend, rescue_backend
from wbc.solvers.qp.budget import Clock, check_budget
from wbc.solvers.qp.outcome import ResultBuilder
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
    worse,
)
from wbc.solvers.qp.rows import Cascade, base_rows, force_references, plain_infos_of, violation
from wbc.solvers.qp.shared import check_closed_form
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


@dataclass
class _Tick:
    """What one tick's solve is about: its rows, contacts, inequality rows and weights."""

    rows: Sequence[Sequence[TaskRows]]
    levels: Sequence[Sequence[TaskRows]]
    contact_rows: list[TaskRows]
    Jc: np.ndarray
    ineq: Inequalities
    weights: np.ndarray
    key: tuple
    t_start: float = 0.0


class QPSolver(UnconstrainedShortcut, CascadeStages, StagePaths, ResultBuilder):
    """Weighted QP twin of ``GaussSolver(prioritized=False)`` (module docstring).

    Args:
        limits: Which inequality constraints to enforce (:class:`wbc.solvers.limits.LimitConfig`);
            default: torque limits only.
        solver: ``"proxsuite"`` (dense, default), ``"goldfarb-idnani"`` (alias
            ``"eiquadprog"``) or any ``qpsolvers`` name (``"osqp"``, ``"daqp"``,
            ``"quadprog"``, ``"proxqp"``, ...).
        eps: Backend accuracy (proxsuite ``eps_abs`` on unit-norm rows and normalized costs).
        max_iter: Backend iteration budget of a first attempt.
        rcond: Relative singular-value threshold of the null-space updates (same meaning as
            ``GaussSolver.rcond``).
        warm_start: Warm-start every stage from the previous tick's solution and duals.
        feas_tol: Largest accepted row violation of a stage's point (unit-norm rows).
        active_tol: A row is reported active when its margin ≤ active_tol × ‖C_i‖.
        kkt_first: Before calling the backend, try the stage's unconstrained optimum (when it
            meets every row), then the KKT point of the previous tick's active set, and when
            that set fails, one regularized solve (Goldfarb–Idnani on H + εI, then daqp where
            that point does not certify: the ``regularized`` path); when one's certificate
            passes, the main backend is not called. Exact (a certified KKT point is the
            stage's optimum) and much cheaper: the backend then runs only on the stages a
            binding limit touches, when their active set changes. It puts a stage at another
            point of its optimal set than the backend's (a vertex); a tick where a later stage
            then fails to certify is solved once more cold (:meth:`_constrained`). On by
            default: on the binding benchmark cases its level costs are the default cascade's
            to 4e-9 (relative) or better, both within their certificates' resolution, with
            0.01–0.15 backend calls per tick instead of 1.7–3.8. ``False`` gives the backend
            cascade.
        unconstrained_first: Before the cascade, solve it without the inequality rows (the
            closed-form stages, LAPACK directly, no backend) and keep that point when it meets
            every row: the lexicographic optimum of a problem whose unconstrained optimum is
            feasible is that optimum, so this is exact (module docstring). The backend then runs
            only on ticks where a limit binds.
        rescue: Backend(s) of the retry: a qpsolvers name or a sequence of names tried in turn
            (active-set solvers suit: they land on degenerate vertices); ``"auto"`` takes
            ``"daqp"`` (where installed) then ``"goldfarb-idnani"`` (the compiled, capped
            Goldfarb–Idnani dual active set; never ``solver`` itself); None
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
        kkt_first: bool = True,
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
        self.eps = check_positive("eps", eps)
        self.rcond = check_gain("rcond", rcond)
        if self.rcond >= 1.0:
            raise InvalidParameterError(f"rcond must be in [0, 1), got {rcond}")
        self.feas_tol = check_positive("feas_tol", feas_tol)
        self.active_tol = check_positive("active_tol", active_tol)
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise InvalidParameterError(f"max_iter must be a positive integer, got {max_iter!r}")
        self.warm_start = bool(warm_start)
        self.kkt_first = bool(kkt_first)
        self.unconstrained_first = bool(unconstrained_first)
        self._masks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._cut_stages: set[str] = set()
        self._apart_hints: dict[str, np.ndarray] = {}
        self.solver = solver
        self.backend = make_backend(solver, self.eps, max_iter, solver_options)
        self.rescue = rescue_backend(rescue, self.backend.name, self.eps, max_iter)
        self._builder = LimitBuilder(self.limits)
        self._x_prev: np.ndarray | None = None
        self._x_key: tuple | None = None
        self._force_ref: np.ndarray | None = None
        self._force_ref_names: list[str] = []
        self._duals: dict[str, np.ndarray] = {}
        self._contacts_key: tuple | None = None
        self._stack_skip = 0
        self._contacts: list[ContactInfo] = []
        self._contacts_tick_key: tuple = ()  # (name, dim) per contact of ``_contacts``
        self._contact_tasks: list = []  # the stack's contact tasks at the last tick
        #: Contacts key of the last tick when a limit bound on it (its unconstrained attempt is
        #: then skipped on the next tick of the same contacts), else None.
        self._bound_key: tuple | None = None
        #: Whether a row was strictly active in a stage of this tick's constrained cascade.
        self._strict_rows = False

    def _call(self, backend, key, H, g, C, lo, hi, y0, z0, retry):
        """One backend call (``StagePaths._call``), its end noted on the clock (a call that
        ran past the deadline is counted in ``overrun_calls``)."""
        attempt = super()._call(backend, key, H, g, C, lo, hi, y0, z0, retry)
        self._clock.finished_call()
        return attempt

    def _contacts_of(self, infos, stack: Stack, contact_rows) -> list[ContactInfo]:
        """``infos(stack, contact_rows)``, reused while the contacts and specs are unchanged."""
        # the specs themselves (not their ids) are kept in the key: an unchanged spec compares
        # by identity, a replaced one by value
        tasks = stack.contacts
        key = (
            infos,
            id(stack),
            stack.version,
            tuple([(r.name, r.dim) for r in contact_rows]),
            tuple([getattr(t, "spec", None) for t in tasks]),
        )
        if key != self._contacts_key:
            self._contacts = infos(stack, contact_rows)
            self._contacts_key = key
            self._contacts_tick_key = tuple([(c.name, c.dim) for c in self._contacts])
        self._contact_tasks = tasks
        return self._contacts

    def reset(self) -> None:
        """Forget the warm start (previous solution, duals, cached backend problems)."""
        self._x_prev = None
        self._x_key = None
        self._x_hint = None
        self._bound_key = None
        self._duals.clear()
        self._masks.clear()
        self._cut_stages.clear()
        self._apart_hints.clear()
        self.backend.reset()

    # ------------------------------------------------------------------ public
    def solve(
        self,
        robot,
        stack: Stack,
        rows: Sequence[Sequence[TaskRows]] | None = None,
        *,
        contact_bounds: Mapping[str, ContactForceBounds] | None = None,
        closed_form: GaussResult | None = None,
    ) -> QPResult:
        """Solve one tick.

        Args:
            robot: Robot, already updated to the current state.
            stack: The task stack.
            rows: Rows already collected by ``stack.rows()`` this tick (collected here if None).
            contact_bounds: Per-contact normal-force bounds and force-choice scales by contact
                task name (the Scheduler's contact ramps).
            closed_form: The closed form of the same rows solved this tick, prioritized as
                this QP and undamped (the Scheduler's): its point is the unconstrained cascade's
                when no rank was decided (:mod:`wbc.solvers.qp.shared`), and is then not
                solved again. It must be this tick's; one that is not a ``GaussResult`` or has
                other sizes raises ``InvalidParameterError`` / ``ShapeError``, a non-finite one
                is not used.

        Returns:
            The typed result; never NaN (see the module docstring for fallbacks).
        """
        t_start = time.perf_counter()
        tick = self._tick(robot, stack, stack.rows() if rows is None else rows, contact_bounds)
        tick.t_start = t_start
        # the budget covers the cascade (the rows above are built once per tick either way)
        self._clock = Clock(self.time_budget)
        self._fast_point = None
        self._given_closed_form = closed_form
        if closed_form is not None:
            check_closed_form(closed_form, robot.nv, tick.Jc.shape[0], len(tick.levels))
        if not self.unconstrained_first:
            return self._constrained(robot, stack, tick, 0.0)
        if self._bound_key != tick.key:
            t_fast = time.perf_counter()
            fast = self._unconstrained(
                robot, tick.levels, robot.nv, tick.weights, tick.Jc, tick.ineq, closed_form
            )
            if fast is not None:
                return self._unconstrained_result(robot, tick, fast, t_fast)
            res = self._constrained(robot, stack, tick, time.perf_counter() - t_fast)
        else:
            res = self._bound_again(robot, stack, tick, closed_form)
        # the next tick skips the unconstrained attempt while a limit binds (strictly: a row
        # with a positive multiplier in a stage; not after a fallback other than the budget's)
        self._bound_key = tick.key if self._binds(res) else None
        return res

    def _binds(self, res: QPResult) -> bool:
        """Whether a row bound strictly (positive multiplier) in a stage of the cascade that
        gave ``res``, a certified point; after a budget cut, whether a row is at its bound."""
        if res.status == BUDGET:
            # the cut stages decide nothing: a row at its bound at the point that went out (the
            # levels cut moved toward the closed form until one blocked) says the unconstrained
            # cascade breaks a row, and trying it costs the next tick's budget
            return bool(res.active)
        return self._strict_rows and bool(res.active) and not res.fallback

    def _restrict(self, cas: Cascade, Z: np.ndarray, strict: np.ndarray | None) -> int:
        """``CascadeStages._restrict``, noting whether a row was strictly active."""
        if strict is not None and bool(strict.any()):
            self._strict_rows = True
        return super()._restrict(cas, Z, strict)

    def _bound_again(self, robot, stack: Stack, tick: _Tick, closed_form) -> QPResult:
        """A tick after one where a limit bound: the constrained cascade first, warm-started from
        that tick's point. When no row binds strictly at its point (no positive multiplier, or
        it fell back), the limit may have let go: the unconstrained cascade's point then goes
        out when it meets every row, as on a tick that tried it first (its ``timings`` then
        hold the cascade's time as ``"constrained"``)."""
        self._fast_source = self._fast_closed_form = self._fast_margins = None
        t0 = time.perf_counter()
        res = self._constrained(robot, stack, tick, 0.0)
        if self._binds(res) or self._clock.expired():
            return res  # (out of time: the certified answer stands, no shortcut step starts)
        t_fast = time.perf_counter()
        fast = self._unconstrained(
            robot, tick.levels, robot.nv, tick.weights, tick.Jc, tick.ineq, closed_form
        )
        if fast is None:
            return res
        out = self._unconstrained_result(robot, tick, fast, t_fast)
        out.timings["build"] -= t_fast - t0
        out.timings["constrained"] = t_fast - t0
        return out

    def _tick(self, robot, stack: Stack, rows, contact_bounds) -> _Tick:
        """The tick's rows, contacts, inequality rows and force-choice weights."""
        levels = rows if self.prioritized else [one_level(rows, robot.nv)]
        contact_rows = [r for level in rows for r in level if r.is_contact]
        Jc = contact_jacobian(contact_rows, robot.nv)
        bounds = dict(contact_bounds) if contact_bounds else {}
        needs_infos = self.limits.friction_on or bool(bounds)
        infos = contact_infos if needs_infos else plain_infos_of
        contacts = self._contacts_of(infos, stack, contact_rows)
        unknown = set(bounds) - {c.name for c in contacts} if bounds else None
        if unknown:
            raise InvalidParameterError(
                f"contact bounds for {sorted(unknown)}, which are not contacts of the stack "
                f"(contacts: {[c.name for c in contacts]})"
            )
        ineq = self._builder.build(robot, contacts, Jc, bounds)
        weights = np.ones(Jc.shape[0])
        for c in contacts if bounds else ():
            b = bounds.get(c.name)
            if b is not None:
                weights[c.offset : c.offset + c.dim] = b.weight
        if any([getattr(t, "force_reference", None) is not None for t in self._contact_tasks]):
            self._force_ref, self._force_ref_names = force_references(stack, contacts, Jc.shape[0])
        else:  # no contact task has a force reference (what force_references would find)
            self._force_ref, self._force_ref_names = None, []
        key = (robot.nv + Jc.shape[0], self._contacts_tick_key)
        return _Tick(rows, levels, contact_rows, Jc, ineq, weights, key)

    def _unconstrained_result(self, robot, tick: _Tick, fast, t_fast: float) -> QPResult:
        """The result of a tick whose unconstrained cascade met every row."""
        x, stages, timings, cx = fast
        n = x.shape[0]
        cas = Cascade(
            x=x,
            Z=np.zeros((n, 0)),
            Cn=np.zeros((0, n)),
            ln=np.asarray(tick.ineq.lower),
            un=np.asarray(tick.ineq.upper),
            feasible=True,
        )
        cas.stages = stages
        cas.timings["build"] = t_fast - tick.t_start
        cas.timings.update(timings)
        self._x_prev, self._x_key = x.copy(), tick.key
        self._bound_key = None
        # nothing is active at x*: its multipliers are zero and its active set empty, which is
        # what the next backend solve should start from
        self._duals.clear()
        self._masks.clear()
        self._cut_stages.clear()
        return self._result(
            robot, tick.rows, tick.contact_rows, tick.Jc, tick.ineq, cas, x, tick.t_start, cx
        )

    def _constrained(self, robot, stack: Stack, tick: _Tick, t_tried: float) -> QPResult:
        """The constrained cascade, run once more cold when a stage failed after a warm one.

        A stage solved on the ``unconstrained`` or ``kkt_first`` path, or by a backend
        warm-started from the last tick, is exact, but it may sit at another point of its
        optimal set than a cold backend's, and a later stage then starts from there: on a few
        closed-loop ticks no path of that stage certifies from that start (``"partial"``; or
        ``"closed_form"`` when the first level fails). The tick is then solved once more with
        no warm start and every stage on the backend paths (the cascade of
        ``kkt_first=False, warm_start=False``), within the same time budget, and the re-run
        goes out unless it did worse (``"solved_after_retry"`` at best: the tick needed a
        second cascade).
        """
        self._strict_rows = False
        res = self._cascade(robot, stack, tick, t_tried, SOLVED)
        if res.status not in (PARTIAL, CLOSED_FORM) or self._clock.expired():
            return res
        if not (self.kkt_first or self.warm_start):
            return res  # already cold: the same cascade again would do the same
        settings = (self.kkt_first, self.warm_start)
        self.kkt_first = self.warm_start = False
        try:
            again = self._cascade(robot, stack, tick, t_tried, SOLVED_AFTER_RETRY)
        finally:
            self.kkt_first, self.warm_start = settings
        # the re-run goes out unless it did worse
        return res if worse(again.status, res.status) != res.status else again

    def _cascade(self, robot, stack: Stack, tick: _Tick, t_tried: float, status: str) -> QPResult:
        """One constrained cascade: the level stages, the Gauss stage, the force stage.
        ``status``: the best status it can report."""
        rows, ineq, t_start, nv = tick.rows, tick.ineq, tick.t_start, robot.nv
        Cn, ln, un = ineq.normalized()
        # base rows of the dynamics: E x = e, E = [M_b, −(J_cᵀ)_b] (full row rank since M ≻ 0)
        nu = robot.n_unactuated
        x0, Z0 = base_rows(robot.M[:nu], tick.Jc, robot.h[:nu])
        cas = Cascade(x=x0, Z=Z0, Cn=Cn, ln=ln, un=un, feasible=False, status=status)
        cas.feasible = violation(Cn @ x0, ln, un) <= self.feas_tol
        x_warm = self._x_prev if (self.warm_start and tick.key == self._x_key) else None
        cas.timings["build"] = time.perf_counter() - t_start - t_tried
        if self.unconstrained_first:
            cas.timings["unconstrained"] = t_tried
        for k, level in enumerate(tick.levels):
            name = "tasks" if not self.prioritized else f"level {k}"
            self._task_stage(cas, name, level, nv, x_warm)
            first = next(
                (st for st in cas.stages if st.status != "skipped" and st.name != "elastic"), None
            )
            if first is not None and first.status == "failed":
                # not even the first level could be solved: nothing of the stack would be
                # honoured, so the closed form goes out instead (flagged), kept in the limits
                return self._closed_form(robot, stack, rows, ineq, cas, t_start, key=tick.key)
            if cas.status == BUDGET and not any(st.certificate for st in cas.stages):
                # out of time before the first level was certified: the closed form, kept in
                # the limits (the cut level may take the regularized path next tick)
                self._mark_cut_stages(cas)
                return self._closed_form(
                    robot, stack, rows, ineq, cas, t_start, BUDGET, key=tick.key
                )
        self._gauss_stage(cas, robot, nv, x_warm)
        self._force_stage(cas, nv, tick.weights, x_warm)
        if not cas.feasible and ineq.n_rows and self._elastic(cas) is None:
            # no stage could run (no freedom left) and the elastic check failed
            return self._closed_form(robot, stack, rows, ineq, cas, t_start, key=tick.key)
        fast = self._fast_point
        if cas.status == BUDGET and fast is None:  # the unconstrained attempt did not run
            fast = self._fallback_start(robot, stack, rows, tick.Jc)
        if cas.status == BUDGET and fast is not None:
            # the levels the budget cut: toward this tick's closed form, inside every row
            cas.x = toward_point(cas, fast)
        if cas.status == BUDGET:
            self._mark_cut_stages(cas)
        x = cas.x
        if not np.all(np.isfinite(x)):
            return self._closed_form(robot, stack, rows, ineq, cas, t_start, key=tick.key)
        self._x_prev, self._x_key = x.copy(), tick.key
        return self._result(robot, rows, tick.contact_rows, tick.Jc, ineq, cas, x, t_start)

    def _mark_cut_stages(self, cas: Cascade) -> None:
        """Note the stages the budget cut (``_cut_stages``): the ``regularized`` path stays open
        to each on its next tick even without a previous active set.

        A stage cut from its first binding tick on never has a set of its own: without one the
        ``regularized`` path is closed to it (a first tick takes the backend's vertex) and it
        goes to the main backend, whose proximal iterations the budget then cuts again (on the
        middle level of ``talos-torque-bound``: 1 ms of a 2 ms budget, tick after tick). A set
        from an earlier tick is kept: its corrections are tried first, as on any tick."""
        for st in cas.stages:
            if st.status == BUDGET and st.name != "elastic":
                self._cut_stages.add(st.name)


class HQPSolver(QPSolver):
    """Hierarchical QP twin of ``GaussSolver(prioritized=True)``: one stage per stack level.

    Same arguments as :class:`QPSolver`. Each level minimizes its own (weighted) residual while the
    optimal residuals of every level above are kept exactly (null-space cascade, module docstring),
    then the Gauss cost, then the force choice.
    """

    name = "hqp"
    prioritized = True


#: Margin (unit-norm rows) under which a row is at its bound for :func:`toward_point`.
TIGHT = 1e-9


def toward_point(cas: Cascade, target: np.ndarray) -> np.ndarray:
    """The point of a cascade the budget cut, moved toward ``target`` (this tick's closed form,
    which solves every level but ignores the limits) along the directions the certified
    stages left free (the span of ``cas.Z``), as far as every row allows (a ratio test from
    the feasible point): the levels the budget cut are then served as far as the limits let
    them, not left where the last certified stage put them (which lets a posture drift for as
    long as the budget keeps cutting it), while the certified levels' optima (the move lies in
    their null space), the base rows and every inequality row are kept.

    Args:
        cas: The cut cascade (its point ``x`` meets every row, ``Z`` spans what is left free).
        target: A point (q̈, f) of the same contacts.

    Returns:
        x + α d, d = Z w with w the part of Zᵀ (target − x) that leaves the rows at their
        bound at x where they are (least squares), and the largest α ∈ [0, 1] that keeps
        every other row.
    """
    Z = cas.Z
    if Z.shape[1] == 0 or target.shape != cas.x.shape or not np.all(np.isfinite(target)):
        return cas.x
    cx = cas.Cn @ cas.x
    w = Z.T @ (target - cas.x)
    tight = (cx - cas.ln <= TIGHT) | (cas.un - cx <= TIGHT)
    if tight.any():
        A = cas.Cn[tight] @ Z
        w = w - np.linalg.pinv(A, rcond=1e-10) @ (A @ w)
    d = Z @ w
    cd = cas.Cn @ d
    cd[tight] = 0.0  # (round-off of the projection: those rows stay at their bound)
    alpha = 1.0
    up, dn = cd > 0.0, cd < 0.0
    if up.any():
        alpha = min(alpha, float(np.min((cas.un[up] - cx[up]) / cd[up])))
    if dn.any():
        alpha = min(alpha, float(np.min((cas.ln[dn] - cx[dn]) / cd[dn])))
    return cas.x + max(alpha, 0.0) * d
