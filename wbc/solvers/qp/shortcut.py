"""The unconstrained shortcut of the QP twin: the cascade without its inequality rows, in closed
form, kept when it meets every row (exact: see :mod:`wbc.solvers.qp.solver`).

Its point is the compiled closed form's when that decided no rank (:mod:`wbc.solvers.qp.shared`;
the one the Scheduler already solved this tick, or one run here); otherwise this module solves
the cascade in q̈ itself (LAPACK, the rank thresholds of the constrained stages)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import cast

import numpy as np
from scipy.linalg import lapack

from wbc.solvers.gauss import STACK_RETRY_TICKS, GaussResult, GaussSolver, stack_rows
from wbc.solvers.limits import Inequalities
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.linalg import (
    orthogonal_complement,
    solve_level_qr,
    solve_levels_stacked,
    stacked_prefix,
)
from wbc.solvers.qp.budget import Clock
from wbc.solvers.qp.result import StageInfo, stage_info
from wbc.solvers.qp.rows import base_rows, spd_solve
from wbc.solvers.qp.shared import closed_form_point
from wbc.task import TaskRows

try:  # the limit check in one compiled pass (smallest_margin's numpy expression is the reference)
    from wbc._kernel import bound_excess as _bound_excess
except ImportError:  # a source tree used without building the kernel
    _bound_excess = None  # type: ignore[assignment]

_TINY = float(np.finfo(float).tiny)


class UnconstrainedShortcut:
    """Part of :class:`wbc.solvers.qp.solver.QPSolver`: the cascade without inequality rows."""

    rcond: float
    prioritized: bool
    _stack_skip: int
    _force_ref: np.ndarray | None
    _clock: Clock
    #: This tick's unconstrained point when it broke a row (the budget fallback starts there).
    _fast_point: np.ndarray | None = None
    #: Take the closed form's point as the unconstrained cascade's when they are the same
    #: (:mod:`wbc.solvers.qp.shared`); False: always the LAPACK shortcut of this module.
    share_closed_form: bool = True
    _closed_form_twin: GaussSolver | None = None
    #: Where the last accepted unconstrained point came from: ``"closed_form"``,
    #: ``"shortcut"``, or None (the constrained cascade ran).
    _fast_source: str | None = None
    #: (closed form, whether f is its split) of the last accepted closed-form point, or None.
    _fast_closed_form: tuple[GaussResult, bool] | None = None
    #: (C x, None, None, smallest margin) of the last accepted point, or None (the per-row
    #: margins are formed by the result when it needs them).
    _fast_margins: tuple[np.ndarray, np.ndarray | None, np.ndarray | None, float] | None = None

    def _unconstrained(
        self,
        robot,
        levels: Sequence[Sequence[TaskRows]],
        nv: int,
        weights: np.ndarray,
        Jc: np.ndarray,
        ineq: Inequalities,
        closed_form: GaussResult | None = None,
    ) -> tuple[np.ndarray, list[StageInfo], dict[str, float], np.ndarray] | None:
        """The cascade without inequality rows; its point when that meets every row, else None.

        Each stage is the unconstrained one of :meth:`_task_stage`, :meth:`_gauss_stage` and
        :meth:`_force_stage`, in closed form. If x* satisfies l ≤ C x* ≤ u it is the constrained
        cascade's answer too: each stage's constrained optimal set is its unconstrained one
        intersected with the limits, x* lies in all of them and no row is at a bound.

        Args:
            robot: Robot at the current state.
            levels: Rows per stage (one level for the weighted QP).
            nv: Number of joint-space velocities.
            weights: Force-choice weights (nc,).
            Jc: Stacked contact Jacobian (nc×nv).
            ineq: The inequality rows of the tick.
            closed_form: This tick's closed form of the same levels (checked by the caller,
                :func:`wbc.solvers.qp.shared.check_closed_form`), or None (then run here, with
                ``share_closed_form``; :mod:`wbc.solvers.qp.shared`).

        Returns:
            (x*, stage diagnostics, stage timings, C x*), or None when x* breaks a row (kept in
            ``_fast_point``), is not finite, a factorization failed or the budget ran out.
        """
        n_in = ineq.n_rows
        self._fast_source = None
        self._fast_closed_form = None
        self._fast_margins = None
        try:
            fast = None
            if self.share_closed_form:
                fast = closed_form_point(self, robot, levels, weights, Jc, n_in, closed_form)
            source = "closed_form" if fast is not None else "shortcut"
            if fast is None and not self._shortcut_out_of_time():
                fast = self._unconstrained_joint_space(robot, levels, nv, weights, Jc, n_in)
            if fast is None and not self._shortcut_out_of_time():
                nu = robot.n_unactuated
                x0, Z0 = base_rows(robot.M[:nu], Jc, robot.h[:nu])
                fast = self._unconstrained_full(robot, levels, nv, weights, x0, Z0, n_in)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError):
            return None
        if fast is None or not math.isfinite(float(fast[0].sum())):  # None: out of time
            return None
        x = self._fast_point = fast[0]
        cx = ineq.times(x)
        if n_in:
            self._fast_margins = _margins_if_met(ineq, cx)  # the result's margins, not again
            if self._fast_margins is None:
                return None
        self._fast_source = source
        return x, fast[1], fast[2], cx

    def _shortcut_out_of_time(self) -> bool:
        """Whether the time budget is spent before the next step of the shortcut (counted in
        the clock's ``skipped_steps``)."""
        if not self._clock.expired():
            return False
        self._clock.skipped_steps += 1
        return True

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

        When (J_cᵀ)_b (nu×nc, nu = ``robot.n_unactuated``) has full row rank, every q̈
        satisfies the base rows with some f, so the q̈-part of each stage's optimal set is the
        optimal set of the same stage over q̈ alone, and f is then the weighted minimum-norm
        solution of (J_cᵀ)_b f = M_b q̈ + h_b (the force stage; minimum distance to the force
        references when contacts have some). Same optimum as :meth:`_unconstrained_full` on
        smaller matrices (nv columns instead of nv + nc − nu); the directions of f the base rows
        leave free (nc − nu of them) are counted in the stages' ``n``. None when (J_cᵀ)_b is
        rank deficient.
        """
        t_split = time.perf_counter()
        # the force split's factorization first: it also decides whether this path applies
        nu = robot.n_unactuated
        split = self._force_split(Jc, weights, nu)
        if split is None:
            return None
        t_split = time.perf_counter() - t_split
        extra = Jc.shape[0] - nu
        qdd, N, stages, timings = self._joint_space_levels(levels, nv, n_in, extra)
        gauss = self._joint_space_gauss(robot, qdd, N, n_in, extra)
        if gauss is None:
            return None
        qdd, Md, stage, dt = gauss
        stages.append(stage)
        timings["gauss"] = dt
        # the force stage: f = W^-½ g, g the minimum-norm solution of (J_cᵀ)_b W^-½ g = u_b
        t0 = time.perf_counter()
        ref = getattr(self, "_force_ref", None)
        u_b = Md[:nu] if ref is None else Md[:nu] - Jc[:, :nu].T @ ref
        f = _split_forces(split, u_b)
        if f is None:
            return None
        x = np.concatenate([qdd, f if ref is None else f + ref])
        dt = time.perf_counter() - t0 + t_split
        status = "unconstrained" if extra else "skipped"
        cost = float(f @ (weights * f))
        stages.append(stage_info("forces", extra, n_in, status, 0, 0, dt, extra, cost))
        timings["forces"] = dt
        return x, stages, timings

    def _force_split(self, Jc: np.ndarray, weights: np.ndarray, nu: int = 6):
        """QR of ((J_cᵀ)_b W^-½)ᵀ (nc×nu, nu the unactuated dofs) as (qr, tau, √w or None for
        W = I), or None when (J_cᵀ)_b is not of full row rank (``rcond``) or has fewer than nu
        columns."""
        if Jc.shape[0] < nu:
            return None
        unit = bool((weights == 1.0).all())  # no contact ramp: W = I
        sw = np.sqrt(weights)
        Gt = Jc[:, :nu] if unit else Jc[:, :nu] / sw[:, None]
        qr, tau, _, info = lapack.dgeqrf(Gt)  # the wrapper works on a Fortran copy
        if info != 0:
            return None
        if min(map(abs, qr.diagonal().tolist())) <= self.rcond * max(_norm(Gt), 1e-300):
            return None
        return qr, tau, None if unit else sw

    def _joint_space_levels(self, levels, nv: int, n_in: int, extra: int):
        """The level stages over q̈ alone: (q̈, null basis or None for all of it, stages,
        timings)."""
        stages: list[StageInfo] = []
        timings: dict[str, float] = {}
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
                tol = self.rcond * max(_norm(A), _TINY)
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
            stages.append(stage_info(name, p + extra, n_in, status, 0, 0, dt, rank, res))
            timings[name] = dt
        return qdd, N, stages, timings

    @staticmethod
    def _joint_space_gauss(robot, qdd: np.ndarray, N, n_in: int, extra: int):
        """The Gauss stage over q̈ + range(N): (q̈, M (q̈ − a), stage, seconds), or None when the
        projected mass matrix is not positive definite."""
        t0 = time.perf_counter()
        nv = qdd.shape[0]
        p = nv if N is None else N.shape[1]
        status = "skipped"
        if p:
            if N is None:
                qdd = robot.a_free.copy()
            else:
                MN = robot.M @ N
                c = spd_solve(N.T @ MN, MN.T @ (robot.a_free - qdd))
                if c is None:
                    return None
                qdd = qdd + N @ c
            status = "unconstrained"
        d = qdd - robot.a_free
        Md = robot.mass_times(d)  # M (q̈ − a) = M q̈ + h
        dt = time.perf_counter() - t0
        stage = stage_info("gauss", p + extra, n_in, status, 0, 0, dt, p, float(d @ Md))
        return qdd, Md, stage, dt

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
                stage_info(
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
            stages.append(stage_info(name, p, n_in, status, 0, 0, dt, rank, res))
            timings[name] = dt
        x, Z, stage = self._full_gauss(robot, x, Z, nv, n_in)
        stages.append(stage)
        timings["gauss"] = stage.seconds
        # the force choice: minimize Σ w_i ‖f_i − f_ref,i‖² over f = x_f + Z_f y
        t0 = time.perf_counter()
        p = Z.shape[1]
        status = "skipped"
        ref = getattr(self, "_force_ref", None)
        if p and weights.size:
            sw = np.sqrt(weights)
            Bf = sw[:, None] * Z[nv:]
            tol = self.rcond * max(_norm(Bf), tiny)
            sol = solve_level_qr(Bf, -sw * (x[nv:] if ref is None else x[nv:] - ref), tol)
            if sol.rank:
                x = x + Z @ sol.w
            status = "unconstrained"
        f = x[nv:] if ref is None else x[nv:] - ref
        dt = time.perf_counter() - t0
        stages.append(stage_info("forces", p, n_in, status, 0, 0, dt, p, float(f @ (weights * f))))
        timings["forces"] = dt
        return x, stages, timings

    def _full_gauss(self, robot, x: np.ndarray, Z: np.ndarray, nv: int, n_in: int):
        """The Gauss stage on x + range(Z): minimize (q̈ − a)ᵀ M (q̈ − a) over q̈ = x_q + Z_q y.

        Returns:
            (x, the remaining basis, the stage's diagnostics).
        """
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
                c = spd_solve(H, MY.T @ (robot.a_free - x[:nv]))
                if c is None:
                    raise np.linalg.LinAlgError("Gauss stage: M not positive definite")
                x = x + Z @ (Q[:, :rank] @ c)
                Z = Z @ Q[:, rank:]
                status = "unconstrained"
        d = x[:nv] - robot.a_free
        dt = time.perf_counter() - t0
        cost = float(d @ robot.M @ d)
        return x, Z, stage_info("gauss", p, n_in, status, 0, 0, dt, rank, cost)


def _split_forces(split, u_b: np.ndarray) -> np.ndarray | None:
    """f = W^-½ g, g the minimum-norm solution of (J_cᵀ)_b W^-½ g = u_b, from the factorization
    of :meth:`UnconstrainedShortcut._force_split` (None when LAPACK fails)."""
    qr, tau, sw = split
    nu = qr.shape[1]
    c, info = lapack.dtrtrs(qr[:nu], u_b, lower=0, trans=1)
    if info != 0:
        return None
    Q1, _, info = lapack.dorgqr(qr, tau)  # nc×nu: the thin Q of the reflectors
    if info != 0:
        return None
    return Q1 @ c if sw is None else (Q1 @ c) / sw


def _margins_if_met(ineq: Inequalities, cx: np.ndarray):
    """(C x, None, None, smallest margin) when C x meets every row, else None (a broken row or a
    NaN: the constrained cascade runs). The per-row margins are left to the result, which forms
    them only when some row is near a bound."""
    smallest = smallest_margin(cx, ineq.lower, ineq.upper)
    return (cx, None, None, smallest) if smallest >= 0.0 else None


def smallest_margin(cx: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """min(C x − l, u − C x) over the rows (NaN when C x has a NaN): the compiled one-pass
    ``bound_excess`` when the arrays suit it (float64, contiguous), else numpy (the reference)."""
    if _bound_excess is not None:
        try:
            return -float(_bound_excess(cx, lower, upper))
        except TypeError:  # another dtype or layout: the numpy expression
            pass
    return min(float((cx - lower).min()), float((upper - cx).min()))
