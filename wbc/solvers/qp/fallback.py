"""The point a tick sends when the QP twin certified nothing: the closed form, kept inside the
inequality rows by holding the rows it breaks.

The QP's optimum is the closed form of the same stack with its active rows held as equalities
above every level (:mod:`wbc.solvers.constrained_form`). When the cascade has no certified point
(the time budget ran out before the first level, or no path of the first level certified), the
same construction gives a point that keeps the limits without any backend: start from the closed
form; hold the rows it breaks at the bound they break, with the rows that were active at the last
certified point (a good guess of the active set, since limits bind for many ticks in a row);
solve that closed form; add the rows the new point breaks; repeat. Each pass is one closed form
(QR of the base and held rows, then the levels), at most ``MAX_PASSES`` of them, so the cost is
bounded and the result deterministic.

Holding contact rows (friction, CoP) at their bounds takes force directions away, and a tick
where many of them break can run out of them (the held rows become inconsistent with the base
rows). The passes then start over holding only the motion rows (joint limits, self-collision:
rows on q̈ alone, which no torque clip can restore). Points are ranked by their violation of the
motion rows first, then of all rows; when a violation remains, the caller clips τ to the torque
limits as a last resort.

The passes share the fallback's time window with the one-call fallback QP
(:meth:`wbc.solvers.qp.budget.Clock.open_fallback_window`): no pass starts once it is spent,
except the first, so the fallback costs at most that window plus one closed form.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from wbc.solvers.constrained_form import closed_form_with_rows
from wbc.solvers.gauss import stack_rows
from wbc.solvers.limits import Inequalities

#: Closed-form passes with held rows, at most, with all rows and again with the motion rows.
MAX_PASSES = 12

#: Rows added to the held set per pass, the most violated first (adding every broken row at
#: once holds rows the optimum leaves inactive, and the held set soon no longer fits).
ADD_PER_PASS = 2

#: The limit kinds on q̈ alone (:attr:`wbc.solvers.limits.Inequalities.groups`).
MOTION_GROUPS = ("joint_limit", "self_collision")

#: Residual of the base and held rows (N, N·m; unit-norm rows) above which a pass's held rows are
#: taken as inconsistent and the pass is not used.
TOP_TOL = 1e-6


@dataclass(frozen=True)
class KeptPoint:
    """A fallback point and what it keeps.

    Attributes:
        x: The point (q̈, f): q̈ rad/s² (base m/s², rad/s²), f per contact [N; N·m], world axes.
        held: Rows held as equalities in the pass that gave x (bool, one per inequality row).
        passes: Closed-form passes with held rows that ran (0: the closed form met every row).
        violation: Largest violation of x over the unit-norm rows (0 when every row is kept).
        motion_violation: The same over the motion rows (joint limits, self-collision).
        violated: Rows x still breaks by more than the tolerance (bool).
        cut: Whether the time window ended the passes before they finished.
    """

    x: np.ndarray
    held: np.ndarray
    passes: int
    violation: float
    violated: np.ndarray
    motion_violation: float = 0.0
    cut: bool = False

    def better_than(self, other: KeptPoint) -> bool:
        """Smaller violation of the motion rows, or the same and a smaller one of all rows."""
        return self.violation < other.violation


@dataclass
class _Rows:
    """The tick's unit-norm rows and the data of the passes."""

    Cn: np.ndarray
    ln: np.ndarray
    un: np.ndarray
    motion: np.ndarray
    tol: float

    def point(self, x: np.ndarray, held: np.ndarray, passes: int) -> KeptPoint:
        """x ranked: its violations and the rows it breaks."""
        cx = self.Cn @ x
        excess = np.maximum(self.ln - cx, cx - self.un)
        worst = max(0.0, float(excess.max(initial=0.0)))
        moving = max(0.0, float(excess[self.motion].max(initial=0.0)))
        return KeptPoint(x, held, passes, worst, excess > self.tol, moving)

    def sides(
        self, x: np.ndarray, rows: np.ndarray, most: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(rows of ``rows`` below their lower bound at x, above their upper bound): all of
        them, or the ``most`` most violated."""
        cx = self.Cn @ x
        low, high = self.ln - cx, cx - self.un
        excess = np.where(rows, np.maximum(low, high), -np.inf)
        broken = excess > self.tol
        if most is not None and int(broken.sum()) > most:
            keep = np.argsort(-excess, kind="stable")[:most]
            broken = np.zeros_like(broken)
            broken[keep] = True
        return broken & (low > self.tol), broken & (high > self.tol)


def _motion_rows(ineq: Inequalities) -> np.ndarray:
    """The rows of the motion groups (bool)."""
    mask = np.zeros(ineq.n_rows, dtype=bool)
    for name in MOTION_GROUPS:
        sl = ineq.groups.get(name)
        if sl is not None:
            mask[sl] = True
    return mask


def keep_rows(
    robot,
    levels: Sequence[Sequence],
    Jc: np.ndarray,
    ineq: Inequalities,
    x0: np.ndarray,
    hint: tuple[np.ndarray, np.ndarray] | None,
    *,
    rcond: float,
    tol: float,
    deadline: float = math.inf,
) -> KeptPoint:
    """The closed form ``x0`` moved inside the inequality rows by held-row passes (module
    docstring).

    Args:
        robot: The robot at the tick's state (M, h, ``n_unactuated``).
        levels: The QP's levels (one for the weighted QP), rows scaled by √weight.
        Jc: Stacked contact Jacobian (nc×nv).
        ineq: The tick's inequality rows.
        x0: The closed form's point (q̈, f).
        hint: (rows at their lower bound, rows at their upper bound) at the last certified
            point, held from the first pass; or None.
        rcond: Relative rank threshold of the level solves.
        tol: Largest accepted violation (unit-norm rows).
        deadline: ``time.perf_counter()`` value after which no pass but the first starts.

    Returns:
        The best point (:meth:`KeptPoint.better_than`) among x0 and the passes; ``passes``
        counts every pass that ran, ``cut`` says whether the deadline stopped them.
    """
    m = ineq.n_rows
    if not m:
        none = np.zeros(0, dtype=bool)
        return KeptPoint(x0, none, 0, 0.0, none)
    Cn, ln, un = ineq.normalized()
    rows = _Rows(Cn, ln, un, _motion_rows(ineq), tol)
    best = rows.point(x0, np.zeros(m, dtype=bool), 0)
    if not best.violated.any():
        return best
    blocks = [stack_rows(level, robot.nv) for level in levels]
    ran, cut = 0, False
    for eligible in (np.ones(m, dtype=bool), rows.motion):
        if not (best.violated & eligible).any():
            break
        if ran and time.perf_counter() > deadline:
            cut = True
            break
        found, k, cut = _passes(robot, Jc, blocks, rows, x0, hint, eligible, rcond, deadline, ran)
        ran += k
        if found is not None and found.better_than(best):
            best = found
        if cut or not best.violated.any():
            break
    return replace(best, passes=ran, cut=cut)


def _passes(robot, Jc, blocks, rows: _Rows, x0, hint, eligible, rcond, deadline, ran):
    """Up to ``MAX_PASSES`` closed forms, each holding the ``eligible`` rows the points so far
    broke (and the hint's, from the first), none but the very first (``ran`` passes before)
    after ``deadline``; (best point or None, passes run, whether the deadline stopped them)."""
    held_lo, held_hi = rows.sides(x0, eligible, ADD_PER_PASS)
    if hint is not None and hint[0].shape == held_lo.shape:
        held_lo |= hint[0] & eligible & ~held_hi & np.isfinite(rows.ln)
        held_hi |= hint[1] & eligible & ~held_lo & np.isfinite(rows.un)
    best: KeptPoint | None = None
    for k in range(MAX_PASSES):
        if (ran or k) and time.perf_counter() > deadline:
            return best, k, True
        held = held_lo | held_hi
        value = np.where(held_lo, rows.ln, rows.un)[held]
        cf = closed_form_with_rows(
            robot.M, robot.h, Jc, blocks, (rows.Cn[held], value), rcond=rcond, nu=robot.n_unactuated
        )
        x = np.concatenate([cf.qdd, cf.f])
        if not (np.all(np.isfinite(x)) and cf.top_residual <= TOP_TOL):
            return best, k + 1, False  # the held rows do not fit together
        pt = rows.point(x, held, k + 1)
        if best is None or pt.better_than(best):
            best = pt
        low, high = rows.sides(x, eligible, ADD_PER_PASS)
        if not (low | high).any():
            break
        held_lo |= low & ~held_hi
        held_hi |= high & ~held_lo
    return best, min(k + 1, MAX_PASSES), False


#: Weight ratio between consecutive levels of the one-call fallback QP (each level's rows
#: normalized by their Frobenius norm first).
LEVEL_RATIO = 1e6

#: Weight of the normalized Gauss cost and of the force norm in the one-call fallback QP (they
#: make the QP strictly convex; small next to the last level's weight).
REGULARIZATION = 1e-12


def merged_qp(robot, levels: Sequence[Sequence], Jc: np.ndarray, ineq: Inequalities, solve):
    """The levels merged into one weighted QP with every inequality row, solved by one backend
    call: (x, its largest violation on unit-norm rows), or None when the call fails.

    Minimizes Σ_k ρ^(−k) ‖A_k q̈ − b_k‖² / ‖A_k‖² (ρ = ``LEVEL_RATIO``) plus ``REGULARIZATION``
    × ((q̈ − a)ᵀ M (q̈ − a) / max diag M + ‖f‖²) over x = x0 + Z y, the base rows' null-space
    parametrization, subject to the tick's inequality rows. Not the lexicographic optimum, but
    a point of the same priorities that keeps every row when they can be met.

    Args:
        robot: The robot at the tick's state.
        levels: The QP's levels, rows scaled by √weight.
        Jc: Stacked contact Jacobian (nc×nv).
        ineq: The tick's inequality rows.
        solve: ``solve(H, g, C, lo, hi)`` → ``Attempt`` (one backend call).
    """
    from wbc.solvers.linalg import frobenius
    from wbc.solvers.qp.rows import base_rows

    nv, nu = robot.nv, robot.n_unactuated
    x0, Z = base_rows(robot.M[:nu], Jc, robot.h[:nu])
    Zq, Zf = Z[:nv], Z[nv:]
    MZ = robot.M @ Zq
    H = REGULARIZATION * (Zq.T @ MZ / max(float(np.max(np.diag(robot.M))), 1e-300) + Zf.T @ Zf)
    g = REGULARIZATION * (
        MZ.T @ (x0[:nv] - robot.a_free) / max(float(np.max(np.diag(robot.M))), 1e-300)
        + Zf.T @ x0[nv:]
    )
    for k, level in enumerate(levels):
        A, b = stack_rows(level, nv)
        if not A.shape[0]:
            continue
        w = LEVEL_RATIO ** (-k) / max(frobenius(A) ** 2, 1e-300)
        B = A @ Zq
        H = H + w * (B.T @ B)
        g = g + w * (B.T @ (A @ x0[:nv] - b))
    Cn, ln, un = ineq.normalized()
    cx0 = Cn @ x0
    attempt = solve(0.5 * (H + H.T), g, Cn @ Z, ln - cx0, un - cx0)
    if attempt.y is None or not np.all(np.isfinite(attempt.y)):
        return None
    x = x0 + Z @ attempt.y
    cx = Cn @ x
    return x, max(0.0, float(np.max(np.maximum(ln - cx, cx - un), initial=0.0)))
