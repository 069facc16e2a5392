"""How the closed form and the QP twin compare on one tick: the :class:`Agreement` record.

The verdict (:func:`assess`):

* ``"fallback"``: the QP did not certify an optimum (``relaxed``, ``partial``, ``budget``,
  ``closed_form``); nothing exact can be said.
* No inequality row active at the QP's point: the two solve the same problem, so q̈ must agree to
  ``tol`` (relative) → ``"agree"``; otherwise ``"explained"`` when the closed form breaks a limit
  or cannot split its base force onto the contacts, else ``"disagree"``.
* Rows active: the QP point is the closed form of the same stack with those rows held as
  equalities above every level. That closed form is re-solved
  (:func:`wbc.solvers.constrained_form.closed_form_with_rows`, with the closed-form solver's
  prioritization, rank threshold and damping). It drops every other row: while its q̈ differs
  from the QP's and it breaks one (by more than ``FEASIBILITY_TOL``), the row it meets first on
  its way from the QP's point is held at that bound too and it is solved again
  (:func:`wbc.solvers.constrained_form.closed_form_meeting_rows`; the rows added are named in
  the reasons). Its q̈ is compared with the QP's: a relative difference ≤ ``EXACT_TOL`` gives
  ``"explained"`` (the difference with the plain closed form is exactly what the active rows
  do; ``"agree"`` when q̈ is the plain closed form's anyway, the limit having changed only the
  forces), anything else ``"disagree"``. Only q̈ is compared: the forces are not unique where
  the contacts are redundant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.level_rows import one_level
from wbc.solvers.constrained_form import (
    MAX_ADDED_ROWS,
    closed_form_meeting_rows,
    closed_form_with_rows,
)
from wbc.solvers.gauss import GaussResult, contact_jacobian, stack_rows
from wbc.solvers.limits import ConstraintStatus
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.qp.solver import QPResult
from wbc.task import TaskRows

#: Floor of the q̈ norm in the relative difference (rad/s²): near rest the difference is absolute.
QDD_FLOOR = 1.0

#: Closed-form split residuals above this (N, N·m) explain a difference (the QP has no such slack).
SPLIT_TOL = 1e-6

#: Relative q̈ tolerance of the exact active-set comparison.
EXACT_TOL = 1e-8

#: Row violation (row units) above which the re-solved closed form breaks a row that is not held:
#: the QP's own feasibility tolerance (``wbc.solvers.qp.certificate.PRIMAL_TOL``).
FEASIBILITY_TOL = 1e-8


@dataclass(frozen=True)
class Agreement:
    """How the closed form and the QP compare on one tick.

    Attributes:
        qdd_abs: ‖q̈_qp − q̈_gauss‖ (rad/s², m/s² mixed as in q̈).
        qdd_rel: qdd_abs / max(‖q̈_gauss‖, ``QDD_FLOOR``).
        tau_abs: ‖τ_qp − τ_gauss‖ (N·m).
        force_abs: ‖f_qp − f_gauss‖ (N, N·m).
        active: QP inequality rows at a bound (names, sides, margins), tightest first.
        gauss_violations: Inequality rows the closed form's (q̈, f) violates, worst first.
        gauss_split_residual: Base generalized force the closed form cannot put on the contacts.
        qp_status: The QP's status.
        qp_fallback: Whether the QP fell back.
        verdict: ``"agree"``, ``"explained"``, ``"fallback"`` or ``"disagree"`` (module
            docstring).
        reasons: What the QP's limits did (active rows, closed-form violations, an unsplittable
            base force, a fallback); empty when nothing happened. With ``"agree"`` they name
            limits that changed only the contact forces (and so τ), not q̈.
        tol: Relative q̈ tolerance of the verdict.
        exact_rel: With rows active: relative q̈ difference between the QP and the closed form
            re-solved with those rows held as equalities, completed with the rows it broke
            (:class:`ExactComparison`; NaN when nothing is active).
        binding_collision: (pair ``"body_a|body_b"``, distance m) of the closest self-collision
            pair whose row is active at the QP's point, or None.
    """

    qdd_abs: float
    qdd_rel: float
    tau_abs: float
    force_abs: float
    active: list[ConstraintStatus]
    gauss_violations: list[ConstraintStatus]
    gauss_split_residual: float
    qp_status: str
    qp_fallback: bool
    verdict: str
    reasons: list[str]
    tol: float
    exact_rel: float = float("nan")
    binding_collision: tuple[str, float] | None = None

    @property
    def any_active(self) -> bool:
        """Whether any QP inequality row is at a bound."""
        return bool(self.active)

    def active_names(self) -> list[str]:
        """Names of the active rows."""
        return [a.name for a in self.active]

    def __str__(self) -> str:
        head = (
            f"{self.verdict}: q̈ rel diff {self.qdd_rel:.2e} (tol {self.tol:.0e}), "
            f"τ diff {self.tau_abs:.3g} N·m, QP {self.qp_status}"
        )
        return head + ("".join(f"\n  - {r}" for r in self.reasons))


def assess(
    g: GaussResult,
    q: QPResult,
    *,
    robot,
    rows: list[list[TaskRows]],
    prioritized: bool,
    rcond: float,
    damping: float,
    tol: float,
    active_tol: float,
) -> Agreement:
    """The agreement record of one tick (module docstring).

    Args:
        g: The closed form's result.
        q: The QP's result.
        robot: The robot at the tick's state.
        rows: The rows both solvers received, per level.
        prioritized: Whether the closed form is prioritized (one level per stack level).
        rcond: The closed form's rank threshold.
        damping: The closed form's damping λ.
        tol: Relative q̈ tolerance with nothing active.
        active_tol: The QP's activity tolerance (× ‖C_i‖).

    Returns:
        The record.
    """
    d, rel = _qdd_difference(g, q)
    same_f = g.f.shape == q.f.shape
    viol = _closed_form_violations(g, q, active_tol) if same_f else []
    reasons = _reasons(g, q, viol)
    binding = binding_collision(q)
    if binding is not None:
        reasons.append(f"self-collision binds: {binding[0]} at {binding[1]:.4f} m")
    verdict, exact = _verdict(
        q,
        rel,
        tol,
        reasons,
        lambda: exact_comparison(q, robot, rows, prioritized, rcond, damping, active_tol),
    )
    return _record(
        qdd_abs=d,
        qdd_rel=rel,
        tau_abs=0.0 if q.tau is g.tau else _norm(q.tau - g.tau),
        force_abs=(0.0 if q.f is g.f else _norm(q.f - g.f)) if same_f else float("nan"),
        active=q.active,
        gauss_violations=viol,
        gauss_split_residual=g.split_residual,
        qp_status=q.status,
        qp_fallback=q.fallback,
        verdict=verdict,
        reasons=reasons,
        tol=tol,
        exact_rel=exact,
        binding_collision=binding,
    )


def _record(**fields) -> Agreement:
    """An :class:`Agreement` of all its fields, built without the frozen dataclass's ``__init__``,
    which sets each of its 14 fields through ``object.__setattr__`` (half of :func:`assess`'s
    cost on a tick with nothing active). The record is the same: same fields, still frozen."""
    rec = object.__new__(Agreement)
    rec.__dict__.update(fields)
    return rec


def _qdd_difference(g: GaussResult, q: QPResult) -> tuple[float, float]:
    """(‖q̈_qp − q̈_gauss‖, relative to max(‖q̈_gauss‖, ``QDD_FLOOR``)); exactly 0 when the QP
    took the closed form's point."""
    if _same(q.qdd, g.qdd):
        return 0.0, 0.0
    d = _norm(q.qdd - g.qdd)
    return d, d / max(_norm(g.qdd), QDD_FLOOR)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two arrays hold the same bits (a QP point taken from the closed form's): cheaper
    than ``np.array_equal``; a value-equal pair of other bits (±0) takes the general path,
    whose difference is then 0 too."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _verdict(q: QPResult, rel: float, tol: float, reasons: list[str], exact_of) -> tuple:
    """(verdict, exact_rel) of the module docstring; ``exact_of()`` re-solves with rows held
    (an :class:`ExactComparison`)."""
    if q.fallback:
        return "fallback", float("nan")
    if q.active:
        ex = exact_of()
        reasons.append(_exact_reason(ex))
        if ex.rel > EXACT_TOL:
            return "disagree", ex.rel
        return ("agree" if rel <= tol else "explained"), ex.rel
    if rel <= tol:
        return "agree", float("nan")
    return ("explained" if reasons else "disagree"), float("nan")


def _exact_reason(ex: ExactComparison) -> str:
    """The reasons line of the exact comparison."""
    line = f"closed form with the active rows held: q̈ rel diff {ex.rel:.2e}"
    if ex.added:
        pairs = zip(ex.added, ex.margins, strict=True)
        rows = ", ".join(f"{n} ({m:.2e} from its bound)" for n, m in pairs)
        line += f"; with {len(ex.added)} rows it broke held at their bounds: {rows}"
    if not ex.feasible and ex.rel > EXACT_TOL:
        line += f"; it still breaks rows that are not held ({MAX_ADDED_ROWS} rows added at most)"
    return line


def _closed_form_violations(g: GaussResult, q: QPResult, active_tol: float) -> list:
    """The QP's inequality rows the closed form's (q̈, f) breaks, worst first.

    With no QP row active every margin is > tol·‖C_i‖ at the QP's x, so a closed-form point
    within tol of it breaks no row and the rows need not be evaluated again.
    """
    shared = _same(q.x[: g.qdd.shape[0]], g.qdd) and _same(q.f, g.f)
    if shared and not (q.active or q.fallback):
        return []  # the QP's own point, which meets every row
    xg = np.concatenate([g.qdd, g.f])
    if q.active or q.fallback or _norm(xg - q.x) > active_tol:
        return q.inequalities.violations(xg, active_tol)
    return []


def binding_collision(q: QPResult) -> tuple[str, float] | None:
    """(pair, distance m) of the closest self-collision pair whose row is active, or None."""
    rows = getattr(q.inequalities, "collisions", None)
    if rows is None or not len(rows.labels) or not q.active:
        return None
    prefix = "self_collision["
    active = {a.name[len(prefix) : -1] for a in q.active if a.name.startswith(prefix)}
    hits = [
        (float(d), lab) for lab, d in zip(rows.labels, rows.distance, strict=True) if lab in active
    ]
    if not hits:
        return None
    d, lab = min(hits)
    return lab, d


@dataclass(frozen=True)
class ExactComparison:
    """The QP against the closed form with its active rows held (:func:`exact_comparison`).

    Attributes:
        rel: Relative q̈ difference (relative to max(‖q̈_qp‖, ``QDD_FLOOR``)).
        held: Number of rows held from the start (the QP's active rows).
        added: Names of the rows added because the closed form broke them, in order.
        margins: Each added row's margin at the QP's point (row units).
        feasible: Whether the closed form compared meets every row (within ``FEASIBILITY_TOL``;
            not checked, True, when the plain re-solve's q̈ is the QP's).
    """

    rel: float
    held: int
    added: list[str]
    margins: list[float]
    feasible: bool


def exact_comparison(
    q: QPResult,
    robot,
    rows: list[list[TaskRows]],
    prioritized: bool,
    rcond: float,
    damping: float = 0.0,
    active_tol: float = 1e-6,
    engine: str = "kernel",
) -> ExactComparison:
    """The QP against the closed form with its active rows held, completed to meet every row.

    The rows within ``active_tol`` × ‖C_i‖ of a bound at the QP's point (the QP's active rows)
    are held at the value they have there; the closed form of the same levels is re-solved with
    them on top (:func:`~wbc.solvers.constrained_form.closed_form_with_rows`, on ``engine``).
    That closed form drops every other row; while its q̈ differs from the QP's by more than
    ``EXACT_TOL`` and it breaks one, the row it meets first on its way from the QP's point is
    held at its bound too and it is solved again
    (:func:`~wbc.solvers.constrained_form.closed_form_meeting_rows`). Only q̈ is compared: a
    closed form whose q̈ is the QP's may still break a row through its contact forces, which are
    not unique where the contacts are redundant.
    """
    blocks, Jc, held = held_problem(q, robot, rows, prioritized, active_tol)
    ineq = q.inequalities

    def solve(h: tuple[np.ndarray, np.ndarray]):
        return closed_form_with_rows(
            robot.M,
            robot.h,
            Jc,
            blocks,
            h,
            rcond=rcond,
            damping=damping,
            nu=robot.n_unactuated,
            engine=engine,
        )

    scale = max(_norm(q.qdd), QDD_FLOOR)
    n_held = int(held[1].shape[0])
    plain = solve(held)
    if _norm(plain.qdd - q.qdd) <= EXACT_TOL * scale:  # (the rows are not checked then)
        return ExactComparison(_norm(plain.qdd - q.qdd) / scale, n_held, [], [], True)
    free = np.flatnonzero(~held_rows(q, active_tol))  # the rows not held, to be met
    nrm = ineq.row_norm[free]
    unit = (ineq.C[free] / nrm[:, None], ineq.lower[free] / nrm, ineq.upper[free] / nrm)

    def matches(form) -> bool:
        return _norm(form.qdd - q.qdd) <= EXACT_TOL * scale

    done = closed_form_meeting_rows(solve, held, unit, q.x, FEASIBILITY_TOL, matches, plain)
    rel = _norm(done.form.qdd - q.qdd) / scale
    names = [_row_name(ineq, int(free[j])) for j in done.added]
    return ExactComparison(rel, n_held, names, done.margins, done.feasible)


def _row_name(ineq, i: int) -> str:
    """Name of inequality row i (its index when the rows are unnamed)."""
    return ineq.names[i] if i < len(ineq.names) else f"row {i}"


def exact_difference(
    q: QPResult,
    robot,
    rows: list[list[TaskRows]],
    prioritized: bool,
    rcond: float,
    damping: float = 0.0,
    active_tol: float = 1e-6,
    engine: str = "kernel",
) -> float:
    """Relative q̈ difference between the QP and the closed form with its active rows held
    (:func:`exact_comparison`'s ``rel``)."""
    return exact_comparison(q, robot, rows, prioritized, rcond, damping, active_tol, engine).rel


def held_rows(q: QPResult, active_tol: float = 1e-6) -> np.ndarray:
    """Mask of the QP's active rows: within ``active_tol`` × ‖C_i‖ of a bound at the QP's x."""
    ineq = q.inequalities
    cx = ineq.times(q.x)
    thr = active_tol * ineq.row_norm
    return ((ineq.upper - cx) <= thr) | ((cx - ineq.lower) <= thr)


def held_problem(
    q: QPResult, robot, rows: list[list[TaskRows]], prioritized: bool, active_tol: float = 1e-6
) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The data of :func:`exact_difference`'s re-solve: the level blocks (A_k, b_k), the contact
    Jacobian J_c and the held rows (C_A, b_A), unit-norm, each at the value the QP gives it."""
    ineq = q.inequalities
    cx = ineq.times(q.x)
    held = held_rows(q, active_tol)
    nrm = ineq.row_norm[held]
    C = ineq.C[held] / nrm[:, None]
    # each held row at the value the QP gives it: its bound up to the QP's feasibility tolerance,
    # or within the activity tolerance of it for a row whose multiplier is zero. Not the bound
    # itself: two nearly parallel active rows (a hand's and its wrist's distance to the other
    # hand) turn a 1e-9 bound violation into a q̈ difference far above ``EXACT_TOL``.
    b = cx[held] / nrm
    nv = robot.nv
    levels = rows if prioritized else [one_level(rows, nv)]
    blocks = [stack_rows(level, nv) for level in levels]
    contact_rows = [r for level in rows for r in level if r.is_contact]
    return blocks, contact_jacobian(contact_rows, nv), (C, b)


def _reasons(g: GaussResult, q: QPResult, viol: list[ConstraintStatus]) -> list[str]:
    """What the QP's limits did, in words."""
    reasons: list[str] = []
    if q.fallback:
        reasons.append(f"QP status {q.status!r}")
        if q.relaxed:
            reasons.append("limits relaxed: " + ", ".join(str(s) for s in q.relaxed[:5]))
    if q.active:
        reasons.append(
            f"{len(q.active)} inequality rows active: "
            + ", ".join(f"{a.name} ({a.side})" for a in q.active[:8])
            + (" ..." if len(q.active) > 8 else "")
        )
    if viol:
        reasons.append(
            "closed form violates: "
            + ", ".join(str(s) for s in viol[:5])
            + (" ..." if len(viol) > 5 else "")
        )
    refs = q.info.get("force_references") if isinstance(q.info, dict) else None
    if refs:
        reasons.append(
            f"the QP's forces follow the force references of {', '.join(refs)} (a grasp's "
            "squeeze, the internal force); the closed form splits its base force with minimum "
            "norm: the same q̈ with other contact forces and τ"
        )
    if g.split_residual > SPLIT_TOL:
        reasons.append(
            f"closed-form base force not splittable onto the contacts "
            f"(residual {g.split_residual:.3g}); the QP enforces the base rows"
        )
    return reasons


def qp_fallback_warning(name: str, q: QPResult) -> str:
    """The ``Command.warnings`` line of a QP that did not certify its optimum: for a fallback
    point, what it kept (``QPResult.info["fallback"]``)."""
    kept = _kept(q.info.get("fallback") if isinstance(q.info, dict) else None)
    if q.status == "budget":
        return (
            f"{name}: time budget ran out ({q.counters.get('backend_calls', 0)} backend calls); "
            f"{kept} (status 'budget')"
        )
    return f"{name}: status {q.status!r}, not a certified optimum" + (f"; {kept}" if kept else "")


def _kept(fb: dict | None) -> str:
    """What a fallback point kept, in words (empty when the result says nothing)."""
    if not fb:
        return ""
    point = fb.get("point")
    if point == "certified":
        return "the best certified point so far went out: every limit kept"
    if point == "closed_form":
        return "the closed form went out: it meets every limit"
    if point == "qp":
        return (
            "the levels merged into one weighted QP (one backend call) went out: every limit kept"
        )
    if point == "held_rows":
        return (
            f"the closed form with {fb.get('held_rows', 0)} limit rows held at their bounds "
            f"went out ({fb.get('passes', 0)} passes): every limit kept"
        )
    rows = fb.get("violated_rows", [])
    more = " ..." if len(rows) > 3 else ""
    return (
        f"the closed form went out with {fb.get('held_rows', 0)} limit rows held; not kept: "
        f"{len(rows)} rows ({', '.join(rows[:3])}{more}; largest violation "
        f"{fb.get('max_violation', float('nan')):.3g}); τ clipped to the torque limits"
    )
