"""Which constraints conflict when a QP stage is infeasible: the elastic (slack) solve.

Given a stage's data (objective H, g; equalities A x = b, kept hard; inequalities
l ≤ C x ≤ u with a label per row), :func:`conflicting_rows` solves the L1 elastic program

    minimize Σᵢ (s⁻ᵢ + s⁺ᵢ)  subject to  A x = b,  l − s⁻ ≤ Ĉ x ≤ u + s⁺,  s⁻, s⁺ ≥ 0,

on unit-norm rows Ĉ (a slack is then a distance in x, comparable between rows of different
units). The L1 cost makes the slack sparse: the rows that need slack are few and are the ones to
relax. The rows whose multiplier is non-zero at the optimum form an infeasibility certificate
(Farkas): together with the equalities, they cannot all hold — the rows that need slack and the
rows that hold them back. A second, optional solve minimizes the stage objective ½ xᵀ H x + gᵀ x
over the points of least violation (bounds widened by the slack found), the point a caller can
keep.

The linear program goes to scipy's HiGHS (``scipy.optimize.linprog``), the second solve to
proxsuite through qpsolvers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from wbc.errors import InvalidParameterError, ShapeError, SolverError
from wbc.solvers.qp.proxsuite_build import import_qpsolvers

#: Slack (unit-norm rows) and multiplier magnitudes above these count as non-zero.
SLACK_TOL = 1e-7
DUAL_TOL = 1e-7


@dataclass(frozen=True)
class ElasticReport:
    """What the elastic solve found.

    Attributes:
        feasible: Whether every row can hold (total slack ≤ ``SLACK_TOL``).
        slacked: Labels of the rows that need slack, largest slack first.
        slack: Slack per slacked label (unit-norm rows: a distance in x), > 0.
        conflicting: Labels of the rows in the infeasibility certificate (non-zero multiplier),
            the slacked rows included; empty when feasible.
        total_slack: Σ slack.
        x: A point of least violation (the stage objective's minimizer among them when H is
            given).
    """

    feasible: bool
    slacked: tuple[str, ...]
    slack: dict[str, float]
    conflicting: tuple[str, ...]
    total_slack: float
    x: np.ndarray

    def __str__(self) -> str:
        if self.feasible:
            return "feasible: no row needs slack"
        parts = ", ".join(f"{n} ({self.slack[n]:.3g})" for n in self.slacked)
        return f"infeasible: slack on {parts}; conflicting rows: {', '.join(self.conflicting)}"


def _check(C, lower, upper, labels, A_eq, b_eq) -> tuple[np.ndarray, ...]:
    C = np.atleast_2d(np.asarray(C, dtype=float))
    m, n = C.shape
    lower = np.asarray(lower, dtype=float).reshape(-1)
    upper = np.asarray(upper, dtype=float).reshape(-1)
    if lower.shape != (m,) or upper.shape != (m,):
        raise ShapeError("inequality bounds", (m,), (lower.shape, upper.shape))
    if len(labels) != m:
        raise InvalidParameterError(f"{len(labels)} row labels for {m} inequality rows")
    if np.isnan(C).any() or np.isnan(lower).any() or np.isnan(upper).any():
        raise InvalidParameterError("inequality rows or bounds contain NaN")
    if A_eq is None:
        A_eq, b_eq = np.zeros((0, n)), np.zeros(0)
    A_eq = np.atleast_2d(np.asarray(A_eq, dtype=float)).reshape(-1, n)
    b_eq = np.asarray(b_eq, dtype=float).reshape(-1)
    if b_eq.shape != (A_eq.shape[0],):
        raise ShapeError("equality right-hand side", (A_eq.shape[0],), b_eq.shape)
    return C, lower, upper, A_eq, b_eq


def conflicting_rows(
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    labels: Sequence[str],
    A_eq: np.ndarray | None = None,
    b_eq: np.ndarray | None = None,
    H: np.ndarray | None = None,
    g: np.ndarray | None = None,
) -> ElasticReport:
    """The rows of ``l ≤ C x ≤ u`` that need slack for the stage to be feasible, and why.

    Args:
        C: Inequality rows (m×n).
        lower: Lower bounds (m,), −∞ where none.
        upper: Upper bounds (m,), +∞ where none.
        labels: One label per row (e.g. ``"torque[leg_left_4_joint]"``).
        A_eq: Equality rows (p×n), kept hard; None for none.
        b_eq: Their right-hand side (p,).
        H: Stage Hessian (n×n, positive semi-definite), or None to skip the second solve.
        g: Stage gradient (n,), with H.

    Returns:
        The report (module docstring).

    Raises:
        InvalidParameterError: Labels not matching the rows, NaN data.
        ShapeError: Bounds or right-hand side of the wrong size.
        SolverError: The equalities alone are infeasible or the LP fails.
    """
    C, lower, upper, A_eq, b_eq = _check(C, lower, upper, labels, A_eq, b_eq)
    n = C.shape[1]
    norms = np.linalg.norm(C, axis=1)
    scale = 1.0 / np.where(norms > 0.0, norms, 1.0)
    Cn, ln, un = C * scale[:, None], lower * scale, upper * scale
    s, dual, x = _elastic_lp(Cn, ln, un, A_eq, b_eq)
    total = float(s.sum())
    feasible = total <= SLACK_TOL
    order = np.argsort(-s).tolist()
    slacked = tuple(labels[i] for i in order if s[i] > SLACK_TOL)
    conflicting = (
        () if feasible else tuple(labels[i] for i in np.flatnonzero(dual > DUAL_TOL).tolist())
    )
    if H is not None:
        x = _least_violation_optimum(H, g, Cn, ln - s, un + s, A_eq, b_eq, x)
    slack = {labels[i]: float(s[i]) for i in order if s[i] > SLACK_TOL}
    return ElasticReport(feasible, slacked, slack, conflicting, total, x[:n])


def _elastic_lp(Cn, ln, un, A_eq, b_eq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(slack per row, |multiplier| per row, x) of the L1 elastic program on unit-norm rows.

    Raises:
        SolverError: The equalities alone are infeasible or the LP fails.
    """
    m, n = Cn.shape
    lo_rows, hi_rows = np.flatnonzero(np.isfinite(ln)), np.flatnonzero(np.isfinite(un))
    k_lo, k_hi = lo_rows.size, hi_rows.size
    # variables z = (x (n), s⁻ (k_lo), s⁺ (k_hi)); −Ĉ x − s⁻ ≤ −l and Ĉ x − s⁺ ≤ u
    A_ub = np.zeros((k_lo + k_hi, n + k_lo + k_hi))
    A_ub[:k_lo, :n] = -Cn[lo_rows]
    A_ub[:k_lo, n : n + k_lo] = -np.eye(k_lo)
    A_ub[k_lo:, :n] = Cn[hi_rows]
    A_ub[k_lo:, n + k_lo :] = -np.eye(k_hi)
    b_ub = np.concatenate([-ln[lo_rows], un[hi_rows]])
    cost = np.concatenate([np.zeros(n), np.ones(k_lo + k_hi)])
    bounds = [(None, None)] * n + [(0.0, None)] * (k_lo + k_hi)
    A_e = np.hstack([A_eq, np.zeros((A_eq.shape[0], k_lo + k_hi))]) if A_eq.size else None
    res = linprog(
        cost,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_e,
        b_eq=b_eq if A_e is not None else None,
        bounds=bounds,
        method="highs",
    )
    if res.status != 0 or res.x is None:
        raise SolverError(f"elastic linear program failed: {res.message}")
    s = np.zeros(m)
    s[lo_rows] += res.x[n : n + k_lo]
    s[hi_rows] += res.x[n + k_lo :]
    dual = np.zeros(m)
    marg = np.abs(np.asarray(res.ineqlin.marginals))
    dual[lo_rows] += marg[:k_lo]
    dual[hi_rows] += marg[k_lo:]
    return s, dual, res.x[:n]


def _least_violation_optimum(H, g, Cn, ln, un, A_eq, b_eq, x_lp) -> np.ndarray:
    """argmin ½ xᵀ H x + gᵀ x over the widened bounds (x_lp when the solve fails)."""
    qpsolvers = import_qpsolvers()

    n = Cn.shape[1]
    H = np.asarray(H, dtype=float)
    g = np.zeros(H.shape[0]) if g is None else np.asarray(g, dtype=float)
    if H.shape != (n, n) or g.shape != (n,):
        raise ShapeError("stage objective", (n, n), H.shape)
    fin_lo, fin_hi = np.isfinite(ln), np.isfinite(un)
    G = np.vstack([-Cn[fin_lo], Cn[fin_hi]])
    h = np.concatenate([-ln[fin_lo], un[fin_hi]]) + 1e-9
    x = qpsolvers.solve_qp(
        H + 1e-12 * np.eye(n),
        g,
        G,
        h,
        A_eq if A_eq.size else None,
        b_eq if A_eq.size else None,
        solver="proxqp",
        eps_abs=1e-10,
        eps_rel=0.0,
    )
    return x_lp if x is None or not np.all(np.isfinite(x)) else np.asarray(x)
