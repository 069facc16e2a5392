"""Problem and limit rows of the QP twin's stages: base rows, stage bounds, rows a stage cannot
move, rows the feasible set pins, the cascade's mutable state."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import linprog, nnls

from wbc.solvers.limits import ContactInfo
from wbc.solvers.qp.certificate import _kernel, kkt_engine
from wbc.solvers.qp.result import SOLVED, StageInfo

#: Rows within this margin (unit-norm rows) of a bound are tight at a stage's start point.
TIGHT_MARGIN = 1e-6

#: Rows with ‖C_i Z‖ below this (unit-norm rows) are constant in a stage.
CONSTANT_ROW = 1e-12

#: Room given to every (unit-norm) row in each stage (see ``_stage_bounds``).
BOUND_SLACK = 2e-9

#: Tight rows whose signed unit normals have a convex combination u (Σ u = 1) with
#: ‖Σ u_i s_i‖ / u_i under this are pinned: relaxing row i by t moves y by t u_i / ‖Σ u_j s_j‖.
#: For a pair it is the test cos < −1 + 1e-9 (‖s₁ + s₂‖ < √(2e-9), u = ½).
DEPENDENT_TOL = float(np.sqrt(2e-9))

#: Round-off of ‖Σ u_i s_i‖ for unit normals s_i and Σ u_i = 1 (a few ulp times the rows):
#: a smaller residual is taken as this, so that a row pinned by the test above carries a
#: weight u_i > RESIDUAL_ROUND_OFF / DEPENDENT_TOL (2e-10), not one at round-off level.
RESIDUAL_ROUND_OFF = 1e-14

#: Directions of a stage that its Hessian, its linear term and its bounded rows all see below
#: this (relative to max(1, the largest singular value of [H; gᵀ; C])) are left out of it.
STAGE_RANGE_TOL = 1e-10


def force_references(stack, contacts, nc: int) -> tuple[np.ndarray | None, list[str]]:
    """The contacts' force references stacked as f (nc,) (None when no contact has one) and
    the names of the contacts that have one.

    A contact task with a ``force_reference`` (a grasp's squeeze, :class:`tasks.GraspTask`)
    draws the QP's force choice to it: the force stage minimizes Σ w_i ‖f_i − f_ref,i‖² instead
    of Σ w_i ‖f_i‖², among the forces that balance the unactuated rows and meet the limits.
    """
    ref, names = np.zeros(nc), []
    for c in contacts:
        r = getattr(stack.task(c.name), "force_reference", None)
        if r is not None:
            ref[c.offset : c.offset + c.dim] = np.asarray(r, dtype=float)[: c.dim]
            names.append(c.name)
    return (ref if names else None), names


@dataclass
class Cascade:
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
    _cz: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)
    _cx: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)
    #: The state (see :meth:`state`) in which the implicit equalities were last found to pin
    #: no row (``CascadeStages._implicit_equalities``), or None.
    unpinned: tuple | None = field(default=None, repr=False, compare=False)

    def state(self) -> tuple:
        """What the rows a stage starts with depend on: (Z, x, frozen, ln, un, Cn, feasible).
        The arrays are replaced, never changed in place, so the same objects hold the same
        values."""
        return (self.Z, self.x, self.frozen, self.ln, self.un, self.Cn, self.feasible)

    def same_state(self, state: tuple | None) -> bool:
        """Whether ``state`` (from :meth:`state`) is the current one: the same array objects
        and the same ``feasible``."""
        if state is None:
            return False
        now = self.state()
        return state[6] == now[6] and all(a is b for a, b in zip(state[:6], now[:6], strict=True))

    def products(self) -> tuple[np.ndarray, np.ndarray]:
        """(C Z, C x) of the current basis and point (normalized rows), each computed once per
        basis and per point (both are replaced, never changed in place, as the stages go)."""
        if self._cz is None or self._cz[0] is not self.Z:
            self._cz = (self.Z, self.Cn @ self.Z)
        if self._cx is None or self._cx[0] is not self.x:
            self._cx = (self.x, self.Cn @ self.x)
        return self._cz[1], self._cx[1]


def base_rows(Mb: np.ndarray, Jc: np.ndarray, hb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm solution x0 of the base rows E x = −h_b, E = [M_b, −(J_cᵀ)_b] (nu×n, full row
    rank), and an orthonormal basis Z of their null space: Eᵀ = Q R, x0 = Q₁ R⁻ᵀ (−h_b), Z = Q₂.

    M_b are the first nu rows of M (nu = ``robot.n_unactuated``, M_b's row count).
    """
    if kkt_engine() == "kernel":  # the same QR in one compiled call
        out = _kernel.qp_base_rows(Mb, Jc, hb)
        if out is None:
            raise np.linalg.LinAlgError("base rows rank deficient (a zero pivot of their QR)")
        return out
    nu, nv = Mb.shape
    n = nv + Jc.shape[0]
    Et = np.empty((n, nu), order="F")
    Et[:nv] = Mb.T
    Et[nv:] = -Jc[:, :nu]
    # LAPACK directly (the calls and workspace queries of scipy.linalg.qr(mode="full") and
    # solve_triangular, without their wrappers)
    _, _, work, _ = lapack.dgeqrf(Et, lwork=-1)
    qr, tau, _, info = lapack.dgeqrf(Et, lwork=int(work[0].real), overwrite_a=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"QR of the base rows failed (geqrf info {info})")
    full = np.empty((n, n), order="F")
    full[:, :nu] = qr
    _, work, _ = lapack.dorgqr(full, tau, lwork=-1)
    Q, _, info = lapack.dorgqr(full, tau, lwork=int(work[0].real), overwrite_a=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"forming Q of the base rows failed (orgqr info {info})")
    # Rᵀ c = −h_b as a lower-triangular solve on Rᵀ (what solve_triangular does with a C-ordered R)
    c, info = lapack.dtrtrs(qr[:nu].T, -hb, lower=1, trans=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"base rows rank deficient (trtrs info {info})")
    return Q[:, :nu] @ c, Q[:, nu:]


def spd_solve(H: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """H⁻¹ rhs for a symmetric positive-definite H (Cholesky), None if H is not."""
    L, info = lapack.dpotrf(H, lower=1)
    if info != 0:
        return None
    c, info = lapack.dpotrs(L, rhs, lower=1)
    return c if info == 0 else None


def stage_bounds(cas: Cascade, cx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a stage on C Z y: every bound relaxed by BOUND_SLACK, and never tighter than
    the start point y = 0 once it is feasible.

    Every row is relaxed by BOUND_SLACK against its own bound. The stages above often leave a
    face tight, and round-off puts the start point on either side of it: without the room the
    backend gets a feasible set without interior, which trips its infeasibility tests (proxsuite
    and daqp both, seen on Talos with the feet's centres of pressure at the sole edge). Once a
    feasible point is known (every stage after the first that succeeded), a row that the start
    point y = 0 already takes beyond that relaxed bound keeps its value as its bound (y = 0 stays
    feasible): a stage takes no row further past its bound than BOUND_SLACK or where the stages
    above left it, and every row that it holds at a bound is held at the same offset from it.
    Two rows held at offsets that differ (a room measured from the start point, which the
    stages above leave a few 1e-10 apart) put a point on two nearly parallel rows (normals 1e-9
    apart in the remaining space: the two soles' friction rows) at a distance of the difference
    over that gap, a place that the later stages then inherit. A row kept where the start point
    took it leaves y = 0 on its face: proxsuite may then call the stage infeasible, and the
    corrections or the rescue backend certify its point (on a binding Talos HQP tick of
    ``tests/solvers/test_qp_stage_kernel.py``, status ``solved_after_retry`` on some runs).
    """
    lo = cas.ln - BOUND_SLACK - cx
    hi = cas.un + BOUND_SLACK - cx
    if cas.feasible:
        lo = np.minimum(lo, 0.0)
        hi = np.maximum(hi, 0.0)
    return lo, hi


def pinned_rows(CZ: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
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


def _apart(S: np.ndarray, trials=()) -> np.ndarray | None:
    """A direction d that shows no convex combination of the rows of S (k×p, unit normals)
    comes near zero, or None: S d > 0 bounds ‖Sᵀ u‖ ≥ min(S d) / ‖d‖ for every u ≥ 0,
    Σ u = 1, and a bound above twice :data:`DEPENDENT_TOL` leaves :func:`positively_dependent`
    nothing to pin.

    Tried in turn: the ``trials`` (p,), the sum of the normals, the least-norm d with S d = 1
    (when S has full row rank). None means "not shown", not "dependent".
    """
    for d in _trial_directions(S, trials):
        if _shows_apart(S, d):
            return d
    return None


def _shows_apart(S: np.ndarray, d: np.ndarray) -> bool:
    """Whether min(S d) > 2 DEPENDENT_TOL ‖d‖ (see :func:`_apart`)."""
    nd = math.sqrt(float(d @ d))
    return nd > 0.0 and float((S @ d).min()) > 2.0 * DEPENDENT_TOL * nd


def _trial_directions(S: np.ndarray, trials):
    """The directions :func:`_apart` tries, the cheaper first (a generator)."""
    yield from trials
    yield S.sum(axis=0)
    if S.shape[0] > S.shape[1]:
        return
    L, info = lapack.dpotrf(S @ S.T, lower=1)
    if info != 0:
        return
    c, info = lapack.dpotrs(L, np.ones(S.shape[0]), lower=1)
    if info == 0 and np.all(np.isfinite(c)):
        yield c @ S


def positively_dependent(S: np.ndarray, trials=(), witness: list | None = None) -> np.ndarray:
    """Rows of S (k×p, signed unit normals of tight rows) that a nearly vanishing convex
    combination of them pins, as a mask (k,).

    Non-negative least squares finds u ≥ 0, Σ u = 1, of least ‖Sᵀ u‖; the rows of its support
    with ‖Sᵀ u‖ / u_i < :data:`DEPENDENT_TOL` are pinned (module constant), and the search
    repeats on the others. A pair of opposite rows is the simplest case; a sliver of four
    friction rows of two contacts, two nearly opposite pairs whose differences are nearly
    parallel (smallest singular value 6e-10 of the largest), is another: the feasible set
    leaves each of them within 1e-9 of its bound unless y moves by 1e6.

    A cheap test comes first (:func:`_apart`): when a direction d moves every row off its bound
    by more than twice the threshold per unit step, no combination can pass it and the search
    is skipped (it would pin nothing). ``trials`` are directions (p,) tried first (a previous
    call's witness); a ``witness`` list, when given, receives the direction that showed no row
    is pinned (the closest point Sᵀu of the rows' convex hull to 0 when the search ran).
    """
    k = S.shape[0]
    pinned = np.zeros(k, dtype=bool)
    if k < 2:
        return pinned
    d = _apart(S, trials)
    if d is not None:
        if witness is not None:
            witness.append(d)
        return pinned
    for it in range(k // 2):
        rest = np.flatnonzero(~pinned)
        if rest.size < 2:
            break
        A = np.vstack([S[rest].T, np.ones((1, rest.size))])
        b = np.zeros(A.shape[0])
        b[-1] = 1.0
        try:
            u, _ = nnls(A, b, maxiter=50 * rest.size)
        except RuntimeError:
            break
        total = float(u.sum())
        if total <= 0.0:
            break
        u /= total
        # (a residual under its round-off counts as that: a weight of round-off size next to
        # an exact pair does not pin its row, whichever way the last digits fall)
        resid = max(float(np.linalg.norm(S[rest].T @ u)), RESIDUAL_ROUND_OFF)
        hit = (u > 0.0) & (resid < DEPENDENT_TOL * u)
        if hit.sum() < 2:
            v = S[rest].T @ u
            if it == 0 and witness is not None and _shows_apart(S, v):
                witness.append(v)
            break
        pinned[rest[hit]] = True
    return pinned


def stage_range(H: np.ndarray, g: np.ndarray, CZ: np.ndarray, lo, hi) -> np.ndarray | None:
    """Orthonormal basis of the directions a stage sees, or None when it sees all of them.

    A direction d with ‖H d‖, |gᵀ d| and ‖C d‖ (bounded rows) all at round-off level (singular
    values of [H; gᵀ; C] under ``STAGE_RANGE_TOL``) changes neither the stage's objective nor
    its rows: it belongs to the later stages. Left in, its round-off coefficients (1e-13 is
    typical after a few null-space products) become spurious constraints along which an
    active-set step can run off to 1e20. The stage is solved on the others (y = R w), which
    keeps y's component along the left-out directions at zero, as the least-norm choice would.

    The SVD runs only when a Cholesky bound (:func:`_sees_all`) cannot show that every singular
    value is at least twice the threshold (a well-conditioned stage, the common case).
    """
    p = H.shape[0]
    bounded = np.isfinite(lo) | np.isfinite(hi)
    Cb = CZ[bounded] if not bounded.all() else CZ
    if p and _sees_all(H, g, Cb):
        return None
    S = np.vstack([H, g[None, :], Cb])
    _, sv, Vt = np.linalg.svd(S, full_matrices=False)
    if sv.size == 0:
        return None
    r = int(np.count_nonzero(sv > STAGE_RANGE_TOL * max(1.0, float(sv[0]))))
    if r >= p:
        return None
    return Vt[:r].T.copy()


_EPS = float(np.finfo(float).eps)


def _sees_all(H: np.ndarray, g: np.ndarray, Cb: np.ndarray) -> bool:
    """Whether every singular value of S = [H; gᵀ; C_b] provably exceeds twice
    ``STAGE_RANGE_TOL`` × max(1, ‖S‖_F) (‖S‖_F ≥ σ_max(S), so the SVD would keep them all).

    Lower bounds on σ_min(S): σ_min(H) ≥ λ_min(H_s) − ‖H − Hᵀ‖_F (H_s the symmetric matrix of
    H's lower triangle; H is rows of S), then √λ_min(SᵀS). For a positive-definite G with
    computed Cholesky factor L, λ_min(G) ≥ 1/‖L⁻¹‖_F² − ‖E‖ with L Lᵀ = G + E and
    ‖E‖ ≤ (p + 1) ε trace(G) (backward error of the factorization; the Gram matrix's own
    rounding, m ε ‖S‖_F², is added for SᵀS). The
    computed inverse is trusted to a factor 2. False means "not shown".
    """
    p = H.shape[0]
    fro2 = float(np.einsum("ij,ij->", H, H)) + float(g @ g) + float(np.einsum("ij,ij->", Cb, Cb))
    need = 2.0 * STAGE_RANGE_TOL * max(1.0, math.sqrt(fro2))
    lam = _lambda_min_bound(H, (p + 1) * _EPS * float(H.trace()))
    if lam > need:  # (else lam − ‖H − Hᵀ‖_F ≤ need: the asymmetry need not be formed)
        asym = H - H.T
        if lam - math.sqrt(float(np.einsum("ij,ij->", asym, asym))) > need:
            return True
    G = H.T @ H + np.outer(g, g) + Cb.T @ Cb
    err = (p + 1) * _EPS * float(G.trace()) + (Cb.shape[0] + p + 2) * _EPS * fro2
    lam = _lambda_min_bound(G, err)
    return lam > need * need


def _lambda_min_bound(G: np.ndarray, err: float) -> float:
    """A lower bound of λ_min of the symmetric G from its Cholesky factor (−1 when G is not
    positive definite in floating point): ½ / ‖L⁻¹‖_F² − 2 err."""
    L, info = lapack.dpotrf(G, lower=1, clean=1)
    if info != 0:
        return -1.0
    Li, info = lapack.dtrtri(L, lower=1)
    if info != 0 or not np.isfinite(Li).all():
        return -1.0
    n2 = float(np.einsum("ij,ij->", Li, Li))
    return 0.5 / n2 - 2.0 * err if n2 > 0.0 else -1.0


def drop_constant_rows(cas: Cascade, CZ, lo, hi):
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


def violation(cx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    if cx.size == 0:
        return 0.0
    return float(max(0.0, np.max(lo - cx), np.max(cx - hi)))


def plain_infos_of(stack, contact_rows) -> list[ContactInfo]:
    """Contact offsets only (no spec needed: no friction row will be built)."""
    out, k = [], 0
    for r in contact_rows:
        out.append(
            ContactInfo(r.name, -1, "6d" if r.dim == 6 else "point", k, r.dim, 1.0, 0.0, 0.0)
        )
        k += r.dim
    return out
