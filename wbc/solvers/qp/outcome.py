"""The typed result of one tick of the QP twin: τ, forces, residuals, margins, fallbacks."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from wbc.level_rows import level_rows, one_level
from wbc.solvers.gauss import GaussResult, GaussSolver, contact_jacobian
from wbc.solvers.limits import ConstraintStatus, Inequalities, LimitConfig
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.qp.backends import Backend
from wbc.solvers.qp.budget import Clock
from wbc.solvers.qp.elastic import conflicting_rows
from wbc.solvers.qp.fallback import KeptPoint, keep_rows, merged_qp
from wbc.solvers.qp.result import BUDGET, CLOSED_FORM, PARTIAL, RELAXED, QPResult, lazy_qp_result
from wbc.solvers.qp.rows import Cascade
from wbc.solvers.qp.shortcut import smallest_margin


class ResultBuilder:
    """Part of :class:`wbc.solvers.qp.solver.QPSolver`: the tick's :class:`QPResult`."""

    prioritized: bool
    rcond: float
    feas_tol: float
    active_tol: float
    limits: LimitConfig
    backend: Backend
    _force_ref: np.ndarray | None
    _force_ref_names: list[str]
    _clock: Clock
    #: (key, point) of the last fallback tick: its active rows guess the next fallback's.
    _x_hint: tuple | None = None
    #: This tick's unconstrained point when it broke a row (the fallback starts from it).
    _fast_point: np.ndarray | None = None
    #: The closed form given to this tick's ``solve`` (a fallback may start from it), or None.
    _given_closed_form: GaussResult | None = None
    #: The one-call fallback QP's last point in its variables (its next call's warm start).
    _fallback_warm: np.ndarray | None = None
    #: Forget the warm start (``QPSolver.reset``).
    reset: Callable[[], None]

    def _result(
        self, robot, rows, contact_rows, Jc, ineq, cas: Cascade, x, t_start, cx=None
    ) -> QPResult:
        """The result of the point x = (q̈, f) the cascade ``cas`` reached (``cx`` = C x)."""
        nv = robot.nv
        qdd, f = x[:nv].copy(), x[nv:].copy()
        forces, k = {}, 0
        for r in contact_rows:
            forces[r.name] = f[k : k + r.dim]
            k += r.dim
        source = getattr(self, "_fast_source", None)
        if cas.status in (RELAXED, PARTIAL, CLOSED_FORM, BUDGET):
            source = None
        shared = getattr(self, "_fast_closed_form", None) if source == "closed_form" else None
        fields: dict = {}
        lazy: dict = {}
        if shared is not None:
            u, tau, base_norm, gauss_cost = _shared_dynamics(shared, Jc, f)
            lazy = _shared_residuals(shared[0])  # the closed form's, read when asked for
        else:
            u, tau, base_norm, gauss_cost = _dynamics(robot, Jc, qdd, f)
            residuals, level_res = self._level_residuals(rows, qdd, nv)
            fields = {"residuals": residuals, "level_residuals": level_res}
        relaxed = ineq.violations(x, self.feas_tol) if cas.status == RELAXED else []
        info = self._info(robot, Jc, ineq, cas.status, source)
        max_violation, active = self._margins(ineq, x, cx)
        if cas.status == BUDGET:  # the stages certified so far stand (the fallback overrides)
            info["fallback"] = {"point": "certified", "max_violation": max_violation}
        cas.timings["total"] = time.perf_counter() - t_start
        fields.update(
            {
                "qdd": qdd,
                "tau": tau,
                "f": f,
                "forces": forces,
                "u": u,
                "status": cas.status,
                "fallback": cas.status in (RELAXED, PARTIAL, CLOSED_FORM, BUDGET),
                "iterations": cas.iterations,
                "active": active,
                "relaxed": relaxed,
                "max_violation": max_violation,
                "gauss_cost": gauss_cost,
                "base_residual": base_norm,
                "dynamics_residual": base_norm,
                "stages": cas.stages,
                "inequalities": ineq,
                "backend": self.backend.name,
                "timings": dict(cas.timings),
                "x": x.copy(),
                "counters": self._clock.counters(),
                "info": info,
            }
        )
        return lazy_qp_result(fields, lazy)

    def _info(self, robot, Jc: np.ndarray, ineq: Inequalities, status: str, source) -> dict:
        """The result's ``info``: where an unconstrained point came from, the force references
        followed, or (limits relaxed) the rows that conflict."""
        info: dict = {}
        if source is not None:
            info["unconstrained"] = source
        if self._force_ref is not None:
            info["force_references"] = list(self._force_ref_names)
        if status == RELAXED:  # infeasible limits: name the rows that conflict
            nu = robot.n_unactuated
            E = np.hstack([robot.M[:nu], -Jc[:, :nu].T])
            report = conflicting_rows(ineq.C, ineq.lower, ineq.upper, ineq.names, E, -robot.h[:nu])
            info = {"conflict": report, "conflicting_rows": list(report.conflicting)}
        return info

    def _level_residuals(self, rows, qdd: np.ndarray, nv: int):
        """Per-task residual vectors A q̈ − b, and the weighted residual norm of each level (one
        value for the weighted QP)."""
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
        if self.prioritized:
            return residuals, [math.sqrt(sq) for sq in level_sq]
        return residuals, [math.sqrt(sum(level_sq))]

    def _margins(self, ineq: Inequalities, x: np.ndarray, cx) -> tuple[float, list]:
        """The largest row violation and the active rows (the same values as
        ``ineq.max_violation`` / ``ineq.active``), the per-row test only when some row is near
        a bound."""
        max_violation = 0.0
        active: list[ConstraintStatus] = []
        if not ineq.n_rows:
            return max_violation, active
        known = getattr(self, "_fast_margins", None)
        if cx is not None and known is not None and known[0] is cx:
            smallest = known[3]  # the shortcut's own test of this point
        else:
            if cx is None:
                cx = ineq.times(x)
            smallest = smallest_margin(cx, ineq.lower, ineq.upper)
        max_violation = max(0.0, -smallest)
        # the exact per-row test only when some margin is under tol × (a bound of ‖C[i]‖)
        if smallest <= self.active_tol * ineq.row_norm_bound():
            thr = self.active_tol * ineq.row_norm
            m_lo, m_hi = cx - ineq.lower, ineq.upper - cx
            if bool((m_lo <= thr).any() or (m_hi <= thr).any()):
                active = ineq.active(x, self.active_tol, cx)
        return max_violation, active

    def _closed_form(
        self, robot, stack, rows, ineq, cas, t_start, status=CLOSED_FORM, key=None
    ) -> QPResult:
        """The closed form kept inside the inequality rows, flagged (``status``
        ``"closed_form"`` or ``"budget"``).

        After a budget cut the warm start and the active sets of the last certified tick stay
        (the caller notes the cut stages), else the next tick would start the cut level over
        from the main backend, which the budget cuts again; otherwise they are forgotten.

        The point is this tick's closed form (the unconstrained attempt's when it ran, else
        solved here), moved inside every inequality row it breaks by the held-row passes of
        :func:`wbc.solvers.qp.fallback.keep_rows`, with the rows active at the last certified
        point (or the last fallback point) held from the first pass. When a violation remains,
        τ is clipped to the torque limits (the command never exceeds the torque limits it was
        given), which then leaves a base residual the result reports. ``max_violation`` is the
        point's own (before the clip); ``info["fallback"]`` says what was kept.
        """
        nv = robot.nv
        contact_rows = [r for level in rows for r in level if r.is_contact]
        Jc = contact_jacobian(contact_rows, nv)
        x0 = self._fallback_start(robot, stack, rows, Jc)
        levels = rows if self.prioritized else [one_level(rows, nv)]
        window = self._clock.open_fallback_window()
        kept = self._fallback_qp(robot, levels, Jc, ineq, window)
        if kept is None:
            hint = self._held_hint(ineq, key, x0.shape[0])
            kept = keep_rows(
                robot,
                levels,
                Jc,
                ineq,
                x0,
                hint,
                rcond=self.rcond,
                tol=self.feas_tol,
                deadline=window,
            )
        self._clock.fallback_passes = max(kept.passes, 0)
        self._clock.fallback_cut = kept.cut
        cas.status = status
        if status != BUDGET:  # (a budget cut keeps the warm start and sets: docstring)
            self.reset()
        self._x_hint = (key, kept.x.copy())
        res = self._result(robot, rows, contact_rows, Jc, ineq, cas, kept.x, t_start)
        clipped = bool(kept.violated.any())
        if self.limits.torque:
            res = replace(res, tau=np.clip(res.tau, robot.tau_min, robot.tau_max))
        point = "clipped" if clipped else ("held_rows" if kept.passes else "closed_form")
        if kept.passes < 0:
            point = "qp"
        res.info["fallback"] = {
            "point": point,
            "passes": kept.passes,
            "held_rows": int(kept.held.sum()),
            "violated_rows": [ineq.names[i] for i in np.flatnonzero(kept.violated)],
            "max_violation": res.max_violation,
        }
        return res

    def _fallback_qp(
        self, robot, levels, Jc: np.ndarray, ineq: Inequalities, window: float
    ) -> KeptPoint | None:
        """The one-call fallback QP (:func:`wbc.solvers.qp.fallback.merged_qp`) when no backend
        call ran past the deadline (the tick then stays within the budget plus one call) and
        the point it gives keeps every row (``passes`` = −1 marks it); else None.

        ``window`` (a ``time.perf_counter()`` value) ends the fallback's time
        (:meth:`wbc.solvers.qp.budget.Clock.open_fallback_window`): the call's iteration cap
        is cut to fit it from the measured time per iteration, so a budget tick never lasts
        the hundreds of milliseconds a full iteration cap can take on a loaded machine; when it
        does not converge, the held-row passes keep the rows in what is left of the window."""
        if not ineq.n_rows or self._clock.overrun_calls or self._clock.fallback_calls:
            return None  # (one call per tick: a cold re-run of the cascade makes no second)
        self._clock.fallback_calls += 1
        self.backend.deadline = window

        def solve(H, g, C, lo, hi):
            # warm-started from the last fallback tick's point when the problem has its shape
            # (a budget spent on one tick is usually spent on the next ones too)
            warm = getattr(self, "_fallback_warm", None)
            y0 = warm if warm is not None and warm.shape == (H.shape[0],) else None
            a = self.backend.solve("budget fallback", H, g, C, lo, hi, y0, None, y0 is None)
            if a.y is not None and np.all(np.isfinite(a.y)):
                self._fallback_warm = a.y.copy()
            return a

        try:
            out = merged_qp(robot, levels, Jc, ineq, solve)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError):
            return None
        if out is None or out[1] > self.feas_tol:
            return None
        none = np.zeros(ineq.n_rows, dtype=bool)
        return KeptPoint(out[0], none, -1, out[1], none)

    def _fallback_start(self, robot, stack, rows, Jc: np.ndarray) -> np.ndarray:
        """This tick's closed form (q̈, f): the unconstrained attempt's point when it ran (it
        broke a row), else the one the caller gave (``QPSolver.solve(closed_form=...)``), else
        the closed form solved here."""
        fast = getattr(self, "_fast_point", None)
        if fast is not None and fast.shape[0] == robot.nv + Jc.shape[0]:
            return fast
        given = getattr(self, "_given_closed_form", None)
        if given is not None and given.f.shape == (Jc.shape[0],):
            return np.concatenate([given.qdd, given.f])
        g = GaussSolver(prioritized=self.prioritized, rcond=self.rcond).solve(robot, stack, rows)
        return np.concatenate([g.qdd, g.f])

    def _held_hint(self, ineq: Inequalities, key, n: int):
        """(rows at or below their lower bound, at or above their upper bound) of the tick's
        rows at the last certified point (or the last fallback point) of the same contacts, or
        None."""
        prev = getattr(self, "_x_prev", None)
        if prev is None or getattr(self, "_x_key", None) != key:
            hint = getattr(self, "_x_hint", None)
            prev = hint[1] if hint is not None and hint[0] == key else None
        if prev is None or prev.shape[0] != n or not ineq.n_rows:
            return None
        m_lo, m_hi = ineq.margins(prev)
        thr = self.active_tol * ineq.row_norm
        return m_lo <= thr, m_hi <= thr


def _dynamics(robot, Jc: np.ndarray, qdd: np.ndarray, f: np.ndarray):
    """(u = M (q̈ − a), τ, ‖base residual‖, Gauss cost) of a point (q̈, f)."""
    u = robot.mass_times(qdd) + robot.h  # M (q̈ − a), a = −M⁻¹h
    d = qdd - robot.a_free
    # M q̈ + h − J_cᵀ f: its actuated rows are τ, its base rows what the contacts leave over
    # (so the dynamics residual ‖M q̈ + h − S τ − J_cᵀ f‖ is the base residual)
    dyn = u - Jc.T @ f
    nu = robot.n_unactuated
    return u, dyn[nu:], _norm(dyn[:nu]), float(d @ u)


def _shared_residuals(g) -> dict:
    """The lazy ``residuals`` and ``level_residuals`` of a point taken from the closed form
    ``g``: its own, computed when first read (the closed form's are lazy too)."""
    return {
        "residuals": lambda: g.residuals,
        "level_residuals": lambda: [d.residual_norm for d in g.levels],
    }


def _shared_dynamics(shared, Jc: np.ndarray, f: np.ndarray):
    """The same from the closed form whose q̈ the point took (``shared`` = (its result, whether
    f is its split too)): its u and Gauss cost, and its τ when the forces are its own."""
    g, same_forces = shared
    if same_forces:
        return g.u, g.tau, g.split_residual, g.gauss_cost
    dyn = g.u - Jc.T @ f
    nu = g.u.shape[0] - g.tau.shape[0]
    return g.u, dyn[nu:], _norm(dyn[:nu]), g.gauss_cost
