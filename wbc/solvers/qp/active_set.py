"""Active-set corrections: from a backend's approximate answer to a stage's exact KKT point.

The stage is solved exactly on a guessed active set (an equality-constrained QP,
:mod:`wbc.solvers.qp.equality`), the set is corrected until the certificate of
:mod:`wbc.solvers.qp.certificate` passes, and if that fails at a feasible point, a degenerate
vertex there is resolved (:mod:`wbc.solvers.qp.degenerate`) or primal active-set steps (with a
ratio test) are taken from it.

The primal steps have a compiled twin (:func:`wbc.solvers.qp.compiled_corrections.primal_kernel`,
same steps and decisions), which the cascade calls with the compiled engine
(:func:`wbc.solvers.qp.certificate.kkt_engine`); :func:`primal_active_set` stays the numpy
reference. Their sign-constrained multipliers and rank decisions differ by round-off.
"""

from __future__ import annotations

import math
import time

import numpy as np

from wbc.solvers.qp.certificate import (
    DUAL_TOL,
    KKT_RCOND,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    certify,
    kkt_engine,
)
from wbc.solvers.qp.compiled_corrections import (
    certified_kernel,
    corrections_and_feasible,
    primal_kernel,
)
from wbc.solvers.qp.degenerate import resolve_degenerate_vertex
from wbc.solvers.qp.equality import CertifiedPoint, signed_multipliers, solve_on_active_set
from wbc.solvers.qp.flat import descend_flat_face
from wbc.solvers.qp.refine import tighten

__all__ = [
    "CertifiedPoint",
    "certified_optimum",
    "certified_optimum_reference",
    "correct_active_set",
    "guess_active_set",
    "primal_active_set",
    "signed_multipliers",
    "solve_on_active_set",
]

#: Rows within this margin of a bound start in the guessed active set (with a matching
#: multiplier sign up to the wider margin).
GUESS_NEAR = 1e-7
GUESS_WIDE = 1e-4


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
    start: tuple[np.ndarray, np.ndarray] | None = None,
    fallbacks: bool = True,
) -> CertifiedPoint | None:
    """The exact KKT point reached from a backend's (y, z) by active-set corrections.

    Starting from :func:`guess_active_set`, each step solves the stage on the current active
    set exactly (:func:`solve_on_active_set`) and certifies it. While the certificate fails, the
    most violated row joins the set (on its violated side) or, the point being feasible, the
    row whose multiplier has the worst sign leaves it; ties within 1e-12 (round-off) go to the
    lowest row index (Bland's rule), so the path is deterministic. A backend that stopped early
    on an ill-conditioned stage (a flat valley where its residuals look small) leaves a few rows
    missing or extra: the corrections repair that, and the certificate, not the backend's
    status, decides. When these
    corrections fail at a feasible point on a degenerate vertex (dependent rows near their
    bound), :func:`wbc.solvers.qp.degenerate.resolve_degenerate_vertex` tries the
    well-conditioned subsets of those rows in a fixed order; then primal active-set steps; and
    last the backend's own point, when its certificate passes as it is. These fallbacks start
    from the start point when it is feasible, else from the feasible point of least objective
    the corrections solved (on a flat face of a singular stage the corrections can cycle
    between two sets a row apart, each point within round-off of the optimum: the primal steps
    from there end it).

    Args:
        H, g, C, lo, hi: The stage (module docstring).
        y: The backend's point (n,).
        z: The backend's multipliers (m,), or None.
        max_corrections: Bound on the set changes.
        deadline: ``time.perf_counter()`` value after which no further correction starts (the
            time budget of the tick).
        start: (upper, lower) masks of a set (the previous tick's active set), or None. With
            one, y is the start of that set's KKT point, and the corrections run from that
            point and its multipliers (z is not used); when they fail, so do the fallbacks
            below.
        fallbacks: Whether the fallbacks run when the corrections fail (False: None then).

    Returns:
        The certified point, or None (non-finite input, or no certificate within the bound).
    """
    if not np.all(np.isfinite(y)):
        return None
    args = (H, g, C, lo, hi, y, z, max_corrections, deadline)
    if kkt_engine() == "kernel":  # the compiled twin of the guessed-set corrections
        out, feasible = corrections_and_feasible(*args, False, start)
    else:
        out, feasible = _corrections(*args, start)
    if out is not None or not fallbacks:
        return out
    y, z = _fallback_start(H, g, C, lo, hi, y, z, start, feasible)
    return _after_corrections(H, g, C, lo, hi, y, z, deadline) if np.all(np.isfinite(y)) else None


def _fallback_start(H, g, C, lo, hi, y, z, start, feasible):
    """(y, z) the fallbacks start from: the KKT point of the set ``start`` from y, or (y, z)
    itself without one; when that point breaks a row, the corrections' ``feasible`` point
    (with no multipliers) where they solved one."""
    if start is not None:
        y, z = solve_on_active_set(H, g, C, lo, hi, start[0], start[1], y)
    if feasible is not None and np.all(np.isfinite(y)) and _violation(C @ y, lo, hi) > PRIMAL_TOL:
        return feasible, None
    return y, z


def certified_optimum(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
    max_corrections: int = 40,
    deadline: float = math.inf,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    fallbacks: bool = True,
) -> CertifiedPoint | None:
    """:func:`correct_active_set`, then :func:`wbc.solvers.qp.refine.tighten` of its point, then
    :func:`wbc.solvers.qp.flat.descend_flat_face` (a point left on a flat direction of its face
    with a slope is taken down it, and corrected again): the stage's exact optimum reached from
    a backend's (y, z).

    With the compiled engine (:func:`wbc.solvers.qp.certificate.kkt_engine`) all of it is one
    call of the kernel (:func:`wbc.solvers.qp.compiled_corrections.certified_kernel`): the
    guessed-set corrections, the degenerate-vertex resolution and the primal active-set steps
    when the guessed sets fail, the tightening and the descent;
    :func:`certified_optimum_reference` takes the same steps one call at a time.

    Args:
        H, g, C, lo, hi, y, z, max_corrections, deadline, start: As for
            :func:`correct_active_set`.
        fallbacks: Whether the fallbacks run when the guessed-set corrections fail (False:
            the corrections alone, for a caller whose next path costs less).

    Returns:
        The tightened certified point, or None (non-finite input, or no certificate).
    """
    if not np.all(np.isfinite(y)):
        return None
    args = (H, g, C, lo, hi, y, z, max_corrections, deadline, start, fallbacks)
    if kkt_engine() == "kernel":  # the whole of the reference below in one compiled call
        return certified_kernel(*args)
    return certified_optimum_reference(*args)


def certified_optimum_reference(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
    max_corrections: int = 40,
    deadline: float = math.inf,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    fallbacks: bool = True,
) -> CertifiedPoint | None:
    """:func:`certified_optimum` step by step in Python (its solves, corrections and
    certificates by :func:`wbc.solvers.qp.certificate.kkt_engine`): the reference of the
    compiled call."""
    out = _tightened(H, g, C, lo, hi, y, z, max_corrections, deadline, start, fallbacks)
    if out is None:
        return None

    def restart(yn: np.ndarray) -> CertifiedPoint | None:
        return _tightened(H, g, C, lo, hi, yn, None, max_corrections, deadline)

    return descend_flat_face(H, g, C, lo, hi, out, restart, deadline)


def _tightened(
    H, g, C, lo, hi, y, z, max_corrections, deadline, start=None, fallbacks=True
) -> CertifiedPoint | None:
    """:func:`correct_active_set`, then :func:`wbc.solvers.qp.refine.tighten` (in one kernel
    call with the compiled engine); without ``fallbacks``, None when the guessed-set
    corrections fail."""
    if not np.all(np.isfinite(y)):
        return None
    if kkt_engine() == "kernel":
        out, feasible = corrections_and_feasible(
            H, g, C, lo, hi, y, z, max_corrections, deadline, True, start
        )
        if out is not None or not fallbacks:
            return out
        y, z = _fallback_start(H, g, C, lo, hi, y, z, start, feasible)
        if not np.all(np.isfinite(y)):
            return None  # the start set's KKT point is not finite: nothing to fall back from
        out = _after_corrections(H, g, C, lo, hi, y, z, deadline)
    else:
        out = correct_active_set(H, g, C, lo, hi, y, z, max_corrections, deadline, start, fallbacks)
    return None if out is None else tighten(H, g, C, lo, hi, out, deadline)


def _after_corrections(H, g, C, lo, hi, y, z, deadline) -> CertifiedPoint | None:
    """The fallbacks of :func:`correct_active_set` when no guessed set certifies: a degenerate
    vertex resolved, primal active-set steps (both from a feasible y), the backend's own
    point."""
    out = None
    if _violation(C @ y, lo, hi) <= PRIMAL_TOL:
        out = resolve_degenerate_vertex(H, g, C, lo, hi, y, deadline)
        if out is None:
            steps = primal_kernel if kkt_engine() == "kernel" else primal_active_set
            out = steps(H, g, C, lo, hi, y, 3 * C.shape[0] + 20, deadline)
    if out is None:
        out = _as_given(H, g, C, lo, hi, y, z)
    return out


def _as_given(H, g, C, lo, hi, y, z) -> CertifiedPoint | None:
    """The backend's own (y, z) when its certificate passes (zero multipliers when it gave
    none): the last resort when every correction failed. A row whose coefficients in the stage
    are round-off (a norm of 1e-12, just above what counts as constant) sits within a guess
    margin of its bound; holding it moves y by margin / norm (1e2 and more), while the
    backend's point, which leaves it free, is the optimum."""
    zz = np.zeros(C.shape[0]) if z is None or z.shape != lo.shape else z
    cert = certify(H, g, C, lo, hi, y, zz)
    if not cert.passed:
        return None
    return CertifiedPoint(y.copy(), zz.copy(), zz > 0.0, zz < 0.0, cert)


def _guessed_set_corrections(
    H, g, C, lo, hi, y, z, max_corrections, deadline=math.inf, start=None
) -> CertifiedPoint | None:
    """Corrections of the guessed set without step lengths (fast when the guess is close).

    With ``start`` (upper, lower masks), y is the start of that set's KKT point and the
    corrections run from that point and its multipliers (their first solve, from that point,
    refines it: a point solved from a far start carries the round-off of the far step)."""
    return _corrections(H, g, C, lo, hi, y, z, max_corrections, deadline, start)[0]


def _corrections(
    H, g, C, lo, hi, y, z, max_corrections, deadline=math.inf, start=None
) -> tuple[CertifiedPoint | None, np.ndarray | None]:
    """:func:`_guessed_set_corrections`, and when it fails, the feasible point of least
    objective its corrections solved (primal residual within PRIMAL_TOL), or None."""
    if start is not None:
        yp, zp = solve_on_active_set(H, g, C, lo, hi, start[0], start[1], y)
        if not np.all(np.isfinite(yp)):
            return None, None
        return _corrections(H, g, C, lo, hi, yp, zp, max_corrections, deadline)
    upper, lower = guess_active_set(C, lo, hi, y, z)
    seen: set[bytes] = set()
    feasible, least = None, math.inf
    for k in range(max_corrections + 1):
        if k and time.perf_counter() > deadline:
            return None, feasible
        key = np.packbits(np.concatenate([upper, lower])).tobytes()
        if key in seen:
            return None, feasible  # cycling: the set came back
        seen.add(key)
        yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        cert = certify(H, g, C, lo, hi, yp, zp, k)
        # sign-constrained multipliers change z only: they cannot mend a point that breaks a
        # row (the primal residual is y's), so the NNLS runs only on a primal-feasible point
        if not cert.passed and cert.primal <= PRIMAL_TOL and np.all(np.isfinite(yp)):
            zn = signed_multipliers(H, g, C, upper, lower, yp)
            cert_n = certify(H, g, C, lo, hi, yp, zn, k)
            if cert_n.passed:
                cert, zp = cert_n, zn
        if cert.passed:
            return CertifiedPoint(yp, zp, upper.copy(), lower.copy(), cert), None
        if not np.all(np.isfinite(yp)):
            return None, feasible
        if cert.primal <= PRIMAL_TOL:
            f = _objective(H, g, yp)
            if f < least:
                feasible, least = yp.copy(), f
        cy = C @ yp
        v_hi, v_lo = cy - hi, lo - cy
        worst = np.maximum(v_hi, v_lo)
        i = _first_max(worst) if worst.size else 0
        if worst.size and worst[i] > PRIMAL_TOL:
            if v_hi[i] >= v_lo[i]:
                upper[i], lower[i] = True, False
            else:
                upper[i], lower[i] = False, True
            continue
        # feasible: drop the row whose multiplier has the worst sign (z must push the row
        # away from the bound it is held at)
        wrong = np.where(upper, -zp, 0.0) + np.where(lower, zp, 0.0)
        j = _first_max(wrong) if wrong.size else 0
        if not wrong.size or wrong[j] <= 0.0:
            return None, feasible  # stationarity or complementarity fails on a consistent set
        upper[j] = lower[j] = False
    return None, feasible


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
    non-degenerate stage; ties within 1e-12 go to the lowest row index (deterministic). A full
    step that no row blocks lands on the working set's optimum, so the optimality test runs
    there at once (re-solving on an ill-conditioned semi-definite stage moves it by round-off,
    1e-8 at 1e3); steps that cycle on a degenerate vertex stop there (:func:`_came_back`).

    Returns:
        The certified point, or None (no certificate within ``max_steps``, or a cycle).
    """
    upper, lower = _near_bounds(C, lo, hi, y)
    full = False  # the last step reached the working set's optimum unblocked
    dropped = None  # rows that just left the set (upper, lower): not blocking there next step
    stalled = 0  # steps in a row that left the objective where it was
    seen: dict[tuple[bytes, bool], list[float]] = {}  # per set left: objective, returns
    for k in range(max_steps):
        if time.perf_counter() > deadline:
            return None
        yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        if not np.all(np.isfinite(yp)):
            return None
        step, reach = yp - y, 1.0
        if full or _negligible(step, y):
            # at the working set's optimum: certified, a row leaves, or a flat descent
            at = _at_optimum_unless_cycling(H, g, C, lo, hi, y, zp, upper, lower, k, stalled, seen)
            if at is None or isinstance(at, CertifiedPoint):
                return at
            if isinstance(at, int) or (isinstance(at, np.ndarray) and at.dtype == bool):
                # a row (an index) or rows (a mask) leave the set
                dropped = (_only(upper, at), _only(lower, at))
                upper[at] = lower[at] = False
                full, stalled = False, 0
                continue
            step, reach = at if isinstance(at, tuple) else (at, np.inf)
        moved = _ratio_step(C, lo, hi, y, step, reach, upper, lower, dropped)
        if moved is None:
            return None
        f0, dropped = _objective(H, g, y), None
        y, blocked = moved
        f1 = _objective(H, g, y)
        stalled = stalled + 1 if f0 - f1 <= 1e-12 * max(1.0, abs(f0)) else 0
        full = not blocked and reach == 1.0
        if reach != 1.0:  # a descent step off the working set's optimum
            _release_left(C, lo, hi, y, upper, lower)
    return None


def _only(held: np.ndarray, at) -> np.ndarray:
    """The mask of the rows ``at`` (an index or a mask) among the rows ``held``."""
    out = np.zeros_like(held)
    out[at] = held[at]
    return out


def _at_optimum_unless_cycling(H, g, C, lo, hi, y, zp, upper, lower, k, stalled: int, seen):
    """:func:`_at_working_optimum` (with the stalled flag: ``stalled`` steps of three or more),
    or None when the working set is left again with no descent since (:func:`_came_back`)."""
    at = _at_working_optimum(H, g, C, lo, hi, y, zp, upper, lower, k, stalled >= 3)
    if at is None or isinstance(at, CertifiedPoint):
        return at
    return None if _came_back(seen, upper, lower, stalled >= 3, _objective(H, g, y)) else at


def _came_back(
    seen: dict[tuple[bytes, bool], list[float]],
    upper: np.ndarray,
    lower: np.ndarray,
    stalled: bool,
    f: float,
) -> bool:
    """Whether the working set (with the stalled flag) is left at its optimum for the
    :data:`CYCLE_RETURNS`-th time without the objective f having decreased (beyond
    :data:`CYCLE_ROUND_OFF`): the primal steps on a degenerate vertex then cycle (a row leaves,
    the step meets it again, the objective stays where it was) and would until their bound; they
    stop instead (None). One return alone does not stop them: whether f moved by a few ε between
    two visits is round-off, and the compiled twin must take the same decision. Records f for
    the set otherwise."""
    key = (np.packbits(np.concatenate([upper, lower])).tobytes(), stalled)
    last = seen.get(key)
    if last is not None and f >= last[0] - CYCLE_ROUND_OFF * max(1.0, abs(last[0])):
        last[1] += 1.0
        return last[1] >= CYCLE_RETURNS
    seen[key] = [f, 0.0]
    return False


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
    j = _first_max(wrong) if m else 0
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
    ``dropped`` (masks of the rows that just left the set from their upper and their lower
    bound) do not block at the bound they left (the step moves them off it up to round-off;
    letting them block there at once cycles), only at their other one: on a degenerate working
    set the step can carry such a row across the whole box. Returns (the new point, whether a
    row blocked), None when the step is unbounded."""
    m = C.shape[0]
    cs = C @ step
    cy = C @ y
    free = ~(upper | lower)
    free_hi, free_lo = (free, free) if dropped is None else (free & ~dropped[0], free & ~dropped[1])
    t_hi = np.where(free_hi & (cs > 1e-14), (hi - cy) / np.where(cs > 1e-14, cs, 1.0), np.inf)
    t_lo = np.where(free_lo & (cs < -1e-14), (lo - cy) / np.where(cs < -1e-14, cs, 1.0), np.inf)
    t = np.maximum(np.minimum(t_hi, t_lo), 0.0)
    i = _first_max(-t) if m else 0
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


#: Values within this fraction of the largest (or of 1, when it is smaller) tie.
TIE = 1e-12

#: An objective that changed by less than this fraction of itself (or of 1) between two visits
#: of a working set did not decrease: a few ε, its round-off. (A slow descent down a nearly
#: flat valley gains 1e-14 of it per visit on the Talos torque-bound stack, and gets out.)
CYCLE_ROUND_OFF = 1e-15

#: Returns to a working set without descent that make a cycle.
CYCLE_RETURNS = 3


def _first_max(a: np.ndarray) -> int:
    """The smallest index whose value ties with the largest (within :data:`TIE`): round-off
    between two candidate rows of a degenerate vertex then cannot pick a different row.
    Infinite maxima tie only with themselves."""
    top = float(np.max(a))
    if not np.isfinite(top):
        return int(np.argmax(a))
    return int(np.flatnonzero(a >= top - TIE * max(1.0, abs(top)))[0])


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
