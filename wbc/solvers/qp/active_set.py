"""Active-set corrections: from a backend's approximate answer to a stage's exact KKT point.

The stage is solved exactly on a guessed active set (an equality-constrained QP), the set is
corrected until the certificate of :mod:`wbc.solvers.qp.certificate` passes, and if that fails
primal active-set steps (with a ratio test) are taken from the backend's feasible point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from wbc.solvers.linalg import least_squares, null_space
from wbc.solvers.qp.certificate import (
    DUAL_TOL,
    KKT_RCOND,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    KKTCertificate,
    certify,
    kkt_engine,
    kkt_point_kernel,
)

#: Rows within this margin of a bound start in the guessed active set (with a matching
#: multiplier sign up to the wider margin).
GUESS_NEAR = 1e-7
GUESS_WIDE = 1e-4


@dataclass(frozen=True)
class CertifiedPoint:
    """A stage point with its multipliers, active set and certificate.

    Attributes:
        y: The point (n,).
        z: Multipliers of every row (m,), zero off the active set.
        upper: Rows held at their upper bound.
        lower: Rows held at their lower bound.
        certificate: Its KKT residuals.
    """

    y: np.ndarray
    z: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    certificate: KKTCertificate


def solve_on_active_set(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    y: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact KKT point with the rows ``upper``/``lower`` held at their bounds, nearest ``y``.

    Null-space method: Δ = Δ_p + N w with C_A Δ_p = b_A − C_A y (least norm), N spanning
    null(C_A) and w the least-norm solution of the projected stationarity, so that directions
    the objective does not see (a semi-definite H) stay where ``y`` put them. The multipliers
    are the least-squares solution of C_Aᵀ λ = −(H y' + g).

    Returns:
        (y', z) with z (m,) zero off the active set (positive on upper rows' pushes).
    """
    if kkt_engine() == "kernel":  # the compiled twin of what follows
        return kkt_point_kernel(H, g, C, lo, hi, upper, lower, y)
    act = upper | lower
    r0 = -(H @ y + g)
    z = np.zeros(C.shape[0])
    if y.shape[0] == 0:
        return y.copy(), z
    if not act.any():
        return y + least_squares(H, r0, KKT_RCOND), z
    CA = C[act]
    r1 = np.where(upper, hi, lo)[act] - CA @ y
    dp = least_squares(CA, r1, KKT_RCOND)
    _, N, _ = null_space(CA, KKT_RCOND * max(float(np.abs(CA).max()), 1e-300))
    if N.shape[1]:
        w = least_squares(N.T @ H @ N, N.T @ (r0 - H @ dp), KKT_RCOND)
        delta = dp + N @ w
    else:
        delta = dp
    yp = y + delta
    z[act] = least_squares(CA.T, -(H @ yp + g), KKT_RCOND)
    return yp, z


def signed_multipliers(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    y: np.ndarray,
) -> np.ndarray:
    """Multipliers of the held rows with the sign of their side, by non-negative least squares.

    At a degenerate vertex (more held rows than the stage has directions) the multipliers are
    not unique and the least-norm ones may have a wrong sign while valid ones exist; NNLS
    (``scipy.optimize.nnls``) on the sign-flipped rows finds valid ones when they exist, and
    the stationarity residual says when they do not.
    """
    z = np.zeros(C.shape[0])
    act = upper | lower
    if not act.any() or y.shape[0] == 0:
        return z
    sign = np.where(upper, 1.0, -1.0)[act]
    A = (sign[:, None] * C[act]).T
    try:
        w, _ = nnls(A, -(H @ y + g), maxiter=50 * A.shape[1])
    except RuntimeError:
        return z
    z[act] = sign * w
    return z


def guess_active_set(
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Rows taken as active at a backend's point: near a bound, or with a matching multiplier.

    Two margins (hysteresis): a row within ``GUESS_NEAR`` of a bound is active; one within
    ``GUESS_WIDE`` only when the backend's multiplier pushes it from that bound by more than
    1e-9 of the largest multiplier. Round-off of the backend cannot move a row across both.
    """
    cy = C @ y
    m_lo, m_hi = cy - lo, hi - cy
    hi_side = m_hi <= m_lo
    upper = (m_hi <= GUESS_NEAR) & hi_side
    lower = (m_lo <= GUESS_NEAR) & ~hi_side
    if z is not None and z.shape == lo.shape and np.all(np.isfinite(z)):
        zt = 1e-9 * max(1.0, float(np.abs(z).max(initial=0.0)))
        upper |= (m_hi <= GUESS_WIDE) & hi_side & (z > zt)
        lower |= (m_lo <= GUESS_WIDE) & ~hi_side & (z < -zt)
    return upper, lower


def correct_active_set(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
    max_corrections: int = 40,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """The exact KKT point reached from a backend's (y, z) by active-set corrections.

    Starting from :func:`guess_active_set`, each step solves the stage on the current active
    set exactly (:func:`solve_on_active_set`) and certifies it. While the certificate fails, the
    most violated row joins the set (on its violated side) or, the point being feasible, the
    row whose multiplier has the worst sign leaves it; ties go to the lowest row index, so the
    path is deterministic. A backend that stopped early on an ill-conditioned stage (a flat
    valley where its residuals look small) leaves a few rows missing or extra: the corrections
    repair that, and the certificate, not the backend's status, decides.

    Args:
        H, g, C, lo, hi: The stage (module docstring).
        y: The backend's point (n,).
        z: The backend's multipliers (m,), or None.
        max_corrections: Bound on the set changes.
        deadline: ``time.perf_counter()`` value after which no further correction starts (the
            time budget of the tick).

    Returns:
        The certified point, or None (non-finite input, or no certificate within the bound).
    """
    if not np.all(np.isfinite(y)):
        return None
    out = _guessed_set_corrections(H, g, C, lo, hi, y, z, max_corrections, deadline)
    if out is None and _violation(C @ y, lo, hi) <= PRIMAL_TOL:
        out = primal_active_set(H, g, C, lo, hi, y, 3 * C.shape[0] + 20, deadline)
    return out


def _guessed_set_corrections(
    H, g, C, lo, hi, y, z, max_corrections, deadline=math.inf
) -> CertifiedPoint | None:
    """Corrections of the guessed set without step lengths (fast when the guess is close)."""
    upper, lower = guess_active_set(C, lo, hi, y, z)
    seen: set[bytes] = set()
    for k in range(max_corrections + 1):
        if k and time.perf_counter() > deadline:
            return None
        key = np.packbits(np.concatenate([upper, lower])).tobytes()
        if key in seen:
            return None  # cycling: the set came back
        seen.add(key)
        yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        cert = certify(H, g, C, lo, hi, yp, zp, k)
        if not cert.passed and np.all(np.isfinite(yp)):
            zn = signed_multipliers(H, g, C, upper, lower, yp)
            cert_n = certify(H, g, C, lo, hi, yp, zn, k)
            if cert_n.passed:
                cert, zp = cert_n, zn
        if cert.passed:
            return CertifiedPoint(yp, zp, upper.copy(), lower.copy(), cert)
        if not np.all(np.isfinite(yp)):
            return None
        cy = C @ yp
        v_hi, v_lo = cy - hi, lo - cy
        worst = np.maximum(v_hi, v_lo)
        i = int(np.argmax(worst)) if worst.size else 0
        if worst.size and worst[i] > PRIMAL_TOL:
            if v_hi[i] >= v_lo[i]:
                upper[i], lower[i] = True, False
            else:
                upper[i], lower[i] = False, True
            continue
        # feasible: drop the row whose multiplier has the worst sign (z must push the row
        # away from the bound it is held at)
        wrong = np.where(upper, -zp, 0.0) + np.where(lower, zp, 0.0)
        j = int(np.argmax(wrong)) if wrong.size else 0
        if not wrong.size or wrong[j] <= 0.0:
            return None  # stationarity or complementarity fails on a consistent set
        upper[j] = lower[j] = False
    return None


def primal_active_set(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    max_steps: int,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """Primal active-set iterations from a feasible point y, until the certificate passes.

    Each step solves the stage on the working set exactly and moves towards that point as far
    as the other rows allow (ratio test; the blocking row joins the set). At the working set's
    optimum a row whose multiplier has the wrong sign leaves it; a direction of zero curvature
    along which the objective still decreases (a semi-definite stage) is followed until a row
    blocks it. The objective never increases, so the iterations do not cycle on a
    non-degenerate stage; ties go to the lowest row index (deterministic). A full step that no
    row blocks lands on the working set's optimum, so the optimality test runs there at once
    (re-solving on an ill-conditioned semi-definite stage moves it by round-off, 1e-8 at 1e3).

    Returns:
        The certified point, or None (no certificate within ``max_steps``).
    """
    upper, lower = _near_bounds(C, lo, hi, y)
    full = False  # the last step reached the working set's optimum unblocked
    dropped = None  # rows that just left the set: they cannot block the step that follows
    stalled = 0  # steps in a row that left the objective where it was
    for k in range(max_steps):
        if time.perf_counter() > deadline:
            return None
        yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        if not np.all(np.isfinite(yp)):
            return None
        step = yp - y
        reach = 1.0
        if full or _negligible(step, y):
            # at the working set's optimum: certified, a row leaves, or a flat descent
            at = _at_working_optimum(H, g, C, lo, hi, y, zp, upper, lower, k, stalled >= 3)
            if at is None or isinstance(at, CertifiedPoint):
                return at
            if isinstance(at, int) or (isinstance(at, np.ndarray) and at.dtype == bool):
                # a row (an index) or rows (a mask) leave the set
                upper[at] = lower[at] = False
                full, dropped, stalled = False, at, 0
                continue
            step, reach = at if isinstance(at, tuple) else (at, np.inf)
        moved = _ratio_step(C, lo, hi, y, step, reach, upper, lower, dropped)
        if moved is None:
            return None
        dropped = None
        f0 = _objective(H, g, y)
        y, blocked = moved
        f1 = _objective(H, g, y)
        stalled = stalled + 1 if f0 - f1 <= 1e-12 * max(1.0, abs(f0)) else 0
        full = not blocked and reach == 1.0
        if reach != 1.0:  # a descent step off the working set's optimum
            _release_left(C, lo, hi, y, upper, lower)
    return None


def _release_left(C, lo, hi, y, upper: np.ndarray, lower: np.ndarray) -> None:
    """Free the held rows (in place) that a step left: those no longer within
    :data:`GUESS_NEAR` of the bound they were held at."""
    cy = C @ y
    upper &= (hi - cy) <= GUESS_NEAR
    lower &= (cy - lo) <= GUESS_NEAR


def _near_bounds(C, lo, hi, y) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the rows within :data:`GUESS_NEAR` of their upper bound, and of those within it
    of their lower bound only, at y."""
    cy = C @ y
    upper = (hi - cy) <= GUESS_NEAR
    return upper, ((cy - lo) <= GUESS_NEAR) & ~upper


def _negligible(step: np.ndarray, y: np.ndarray) -> bool:
    """Whether a step is round-off against the point y (1e-12 of its largest entry, or of 1)."""
    return float(np.abs(step).max(initial=0.0)) <= 1e-12 * max(
        1.0, float(np.abs(y).max(initial=0.0))
    )


def _objective(H: np.ndarray, g: np.ndarray, y: np.ndarray) -> float:
    """The stage's objective ½ yᵀ H y + gᵀ y."""
    return float(0.5 * y @ (H @ y) + g @ y)


def _at_working_optimum(H, g, C, lo, hi, y, zp, upper, lower, k, stalled=False):
    """At the optimum of the working set: the certified point, a descent step and its length
    (a degenerate set), the index of a row to leave the set (wrong multiplier sign), a
    zero-curvature descent direction, or None (stuck)."""
    m = C.shape[0]
    zn = signed_multipliers(H, g, C, upper, lower, y)
    cert = certify(H, g, C, lo, hi, y, zn, k)
    if cert.passed:
        return CertifiedPoint(y, zn, upper.copy(), lower.copy(), cert)
    held = upper | lower
    if held.sum() > _rank(C[held]):
        # a degenerate vertex (dependent held rows): dropping one row on the sign of the
        # least-squares multipliers can cycle (drop it, step, meet it again). The residual of
        # the non-negative multipliers is a descent direction that no held row blocks: follow
        # it, up to the minimum along it
        r = -(H @ y + g + C.T @ zn)
        rr = float(r @ r)
        if rr > (STATIONARITY_TOL * max(_inf(g), _inf(H @ y), 1e-12)) ** 2:
            if stalled:
                # steps along it no longer decrease the objective (a zigzag on an
                # ill-conditioned face): the held rows without a multiplier that it moves
                # inwards leave the set together, and the next step is a working-set one
                inward = np.where(upper, C @ r, -(C @ r)) < -1e-9 * math.sqrt(rr)
                release = held & (zn == 0.0) & inward
                if release.any():
                    return release
            curv = float(r @ (H @ r))
            return r, (rr / curv if curv > 1e-14 * rr else np.inf)
    wrong = np.where(upper, -zp, 0.0) + np.where(lower, zp, 0.0)
    j = int(np.argmax(wrong)) if m else 0
    scale = max(1.0, float(np.abs(zp).max(initial=0.0)))
    if m and wrong[j] > DUAL_TOL * scale:
        return j
    # stationarity fails on a consistent set: a zero-curvature descent direction
    step = -(H @ y + g + C.T @ zp)
    if float(np.abs(H @ step).max(initial=0.0)) > 1e-9 * float(np.abs(step).max(initial=1.0)):
        return None
    return step


def _ratio_step(
    C, lo, hi, y, step, reach, upper, lower, dropped=None
) -> tuple[np.ndarray, bool] | None:
    """Move y along ``step`` up to ``reach`` (a multiple of it) or until a free row blocks; the
    blocking row joins the working set (``upper``/``lower``, updated in place). The rows
    ``dropped`` (an index or a mask) that just left the set do not block (the step moves them
    off their bound up to round-off; letting them block at once cycles). Returns (the new
    point, whether a row blocked), None when the step is unbounded."""
    m = C.shape[0]
    cs = C @ step
    cy = C @ y
    free = ~(upper | lower)
    if dropped is not None:
        free[dropped] = False
    t_hi = np.where(free & (cs > 1e-14), (hi - cy) / np.where(cs > 1e-14, cs, 1.0), np.inf)
    t_lo = np.where(free & (cs < -1e-14), (lo - cy) / np.where(cs < -1e-14, cs, 1.0), np.inf)
    t = np.maximum(np.minimum(t_hi, t_lo), 0.0)
    i = int(np.argmin(t)) if m else 0
    alpha = min(reach, float(t[i])) if m else reach
    if not np.isfinite(alpha):
        return None  # unbounded along the step: the stage is not bounded below
    y = y + alpha * step
    blocked = bool(m and float(t[i]) <= reach)
    if blocked:
        if t_hi[i] <= t_lo[i]:
            upper[i] = True
        else:
            lower[i] = True
    return y, blocked


def _rank(A: np.ndarray) -> int:
    """Numerical rank of A (``KKT_RCOND``, relative to its largest singular value)."""
    if A.shape[0] == 0:
        return 0
    sv = np.linalg.svd(A, compute_uv=False)
    return int(np.count_nonzero(sv > KKT_RCOND * float(sv[0]))) if sv.size else 0


def _inf(a: np.ndarray) -> float:
    return float(np.abs(a).max(initial=0.0))


def _violation(cx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    if cx.size == 0:
        return 0.0
    return float(max(0.0, float(np.max(lo - cx)), float(np.max(cx - hi))))
