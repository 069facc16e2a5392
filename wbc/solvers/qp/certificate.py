"""KKT certificate of one cascade stage, and the active-set correction that earns it.

Every stage of the cascade is the convex QP

    minimize ½ yᵀ H y + gᵀ y   subject to   l ≤ C y ≤ u        (H ⪰ 0, unit-norm rows of C).

A point y with multipliers z (z_i > 0 pushes row i down from its upper bound, z_i < 0 up from
its lower bound) is optimal exactly when the four KKT conditions hold:

* primal feasibility: l ≤ C y ≤ u;
* stationarity: H y + g + Cᵀ z = 0;
* dual feasibility: z_i ≥ 0 on rows at their upper bound, z_i ≤ 0 at their lower bound;
* complementarity: z_i = 0 on rows strictly inside their bounds.

:func:`certify` measures each one from the stage's own data (relative to the data's scale) and
:class:`KKTCertificate` passes only when all four are below their tolerance. A backend's answer
is an *approximation* of that point; :func:`correct_active_set` turns it into the exact KKT point:
it guesses the active set from the backend's margins and multipliers, solves the equality-
constrained QP on that set exactly, and corrects the set (adds the most violated row, or drops
the row whose multiplier has the worst sign) until the certificate passes or a bounded number of
corrections is spent. A stage is ``solved`` only with a passing certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from wbc.solvers.linalg import least_squares, null_space

#: Row violation tolerated by the certificate (unit-norm rows, so in the rows' own units).
PRIMAL_TOL = 1e-8

#: Stationarity tolerance, relative to max(‖g‖∞, ‖H y‖∞, ‖Cᵀ z‖∞, 1e-12).
STATIONARITY_TOL = 1e-8

#: Largest multiplier of the wrong sign, relative to max(‖z‖∞, ‖g‖∞).
DUAL_TOL = 1e-9

#: Largest |z_i| × margin_i, relative to max(‖z‖∞, ‖g‖∞): margins in unit-norm row units, so
#: this is the row tolerance (PRIMAL_TOL) on the rows that carry the largest multiplier.
COMPLEMENTARITY_TOL = 1e-8

#: Largest objective decrease left on the active face, relative to max(1, |objective|).
GAP_TOL = 1e-10

#: Relative curvature under which a direction of the active face counts as flat.
FLAT_RCOND = 1e-12

#: Rows within this margin of a bound start in the guessed active set (with a matching
#: multiplier sign up to the wider margin).
GUESS_NEAR = 1e-7
GUESS_WIDE = 1e-4

#: Relative rank threshold of the equality-constrained solves.
KKT_RCOND = 1e-11


@dataclass(frozen=True)
class KKTCertificate:
    """The four KKT residuals of a stage's point, each relative to the data's scale.

    Attributes:
        primal: Largest row violation (unit-norm rows).
        stationarity: ‖H y + g + Cᵀ z‖∞ / scale.
        dual: Largest multiplier of the wrong sign / multiplier scale.
        complementarity: Largest |z_i| × margin_i / multiplier scale.
        corrections: Active-set corrections made to reach this point.
        active: Number of rows in the certified active set.
        gap: Decrease of the objective still available on the active set's face (relative to
            max(1, |objective|)); infinite when a direction of zero curvature still descends.
            The stationarity residual alone cannot see that on a semi-definite stage: a
            residual of 1e-9 along a curvature of 1e-18 is worth a decrease of order 1.
    """

    primal: float
    stationarity: float
    dual: float
    complementarity: float
    corrections: int = 0
    active: int = 0
    gap: float = 0.0

    @property
    def passed(self) -> bool:
        """Whether every residual is below its tolerance (the point is the stage's optimum)."""
        return (
            self.primal <= PRIMAL_TOL
            and self.stationarity <= STATIONARITY_TOL
            and self.dual <= DUAL_TOL
            and self.complementarity <= COMPLEMENTARITY_TOL
            and self.gap <= GAP_TOL
        )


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


def certify(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    corrections: int = 0,
) -> KKTCertificate:
    """The KKT residuals of (y, z) for the stage (H, g, C, lo, hi) (module docstring).

    Args:
        H: Stage Hessian (n×n), symmetric positive semi-definite.
        g: Linear term (n,).
        C: Inequality rows (m×n), unit norm.
        lo: Lower bounds (m,), may be −inf.
        hi: Upper bounds (m,), may be +inf.
        y: The point (n,).
        z: Multipliers (m,).
        corrections: Active-set corrections spent (reported only).

    Returns:
        The certificate; a non-finite point gets infinite residuals.
    """
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
        inf = float("inf")
        return KKTCertificate(inf, inf, inf, inf, corrections, 0)
    cy = C @ y
    m_lo, m_hi = cy - lo, hi - cy
    primal = float(max(0.0, -float(m_lo.min(initial=0.0)), -float(m_hi.min(initial=0.0))))
    Hy = H @ y
    Cz = C.T @ z
    scale = max(_inf_norm(g), _inf_norm(Hy), _inf_norm(Cz), 1e-12)
    stat = _inf_norm(Hy + g + Cz) / scale
    zs = max(_inf_norm(z), _inf_norm(g), 1e-12)
    # complementarity: a positive z needs m_hi = 0, a negative one m_lo = 0
    side = np.where(z > 0.0, m_hi, np.where(z < 0.0, m_lo, 0.0))
    # an infinite margin is a push from an infinite bound: the dual residual below counts it
    comp = np.abs(z) * np.where(np.isfinite(side), np.maximum(side, 0.0), 0.0)
    # dual feasibility: on two-sided rows the sign of z picks the side (complementarity checks
    # it), so the only wrong sign is a push from a side whose bound is infinite
    bad = np.where(z > 0.0, np.where(np.isfinite(hi), 0.0, z), np.where(np.isfinite(lo), 0.0, -z))
    dual = _inf_norm(bad) / zs
    gap = face_gap(H, g, C, z != 0.0, y)
    return KKTCertificate(
        primal,
        stat,
        dual,
        _inf_norm(comp) / zs,
        corrections,
        int(np.count_nonzero(z)),
        gap,
    )


def face_gap(H: np.ndarray, g: np.ndarray, C: np.ndarray, held: np.ndarray, y: np.ndarray) -> float:
    """Objective decrease still available at y on the face that keeps the rows ``held`` fixed.

    With N an orthonormal basis of null(C_held) and P = Nᵀ H N = V Λ Vᵀ, the gradient
    r = Nᵀ (H y + g) buys ½ Σ (v_iᵀ r)² / λ_i along the curved directions, and an unbounded
    decrease along a flat one (λ_i ≤ ``FLAT_RCOND`` max λ) where v_iᵀ r ≠ 0. Returned relative
    to max(1, |½ yᵀ H y + gᵀ y|); ``inf`` for a descending flat direction.
    """
    n = y.shape[0]
    if n == 0:
        return 0.0
    grad = H @ y + g
    if held.any():
        _, N, _ = null_space(C[held], KKT_RCOND * max(float(np.abs(C[held]).max()), 1e-300))
    else:
        N = np.eye(n)
    if N.shape[1] == 0:
        return 0.0
    P = N.T @ H @ N
    lam, V = np.linalg.eigh(0.5 * (P + P.T))
    r = V.T @ (N.T @ grad)
    top = max(float(lam.max(initial=0.0)), 1e-300)
    flat = lam <= FLAT_RCOND * top
    fval = max(1.0, abs(float(0.5 * y @ (H @ y) + g @ y)))
    gscale = max(_inf_norm(g), _inf_norm(H @ y), 1e-12)
    if flat.any() and float(np.abs(r[flat]).max()) > 1e-12 * gscale:
        return float("inf")
    curved = ~flat
    return float(0.5 * np.sum(r[curved] ** 2 / lam[curved])) / fval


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

    Returns:
        The certified point, or None (non-finite input, or no certificate within the bound).
    """
    if not np.all(np.isfinite(y)):
        return None
    out = _guessed_set_corrections(H, g, C, lo, hi, y, z, max_corrections)
    if out is None and _violation(C @ y, lo, hi) <= PRIMAL_TOL:
        out = primal_active_set(H, g, C, lo, hi, y, 3 * C.shape[0] + 20)
    return out


def _guessed_set_corrections(H, g, C, lo, hi, y, z, max_corrections) -> CertifiedPoint | None:
    """Corrections of the guessed set without step lengths (fast when the guess is close)."""
    upper, lower = guess_active_set(C, lo, hi, y, z)
    seen: set[bytes] = set()
    for k in range(max_corrections + 1):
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
) -> CertifiedPoint | None:
    """Primal active-set iterations from a feasible point y, until the certificate passes.

    Each step solves the stage on the working set exactly and moves towards that point as far
    as the other rows allow (ratio test; the blocking row joins the set). At the working set's
    optimum a row whose multiplier has the wrong sign leaves it; a direction of zero curvature
    along which the objective still decreases (a semi-definite stage) is followed until a row
    blocks it. The objective never increases, so the iterations do not cycle on a
    non-degenerate stage; ties go to the lowest row index (deterministic).

    Returns:
        The certified point, or None (no certificate within ``max_steps``).
    """
    m = C.shape[0]
    cy = C @ y
    upper = (hi - cy) <= GUESS_NEAR
    lower = ((cy - lo) <= GUESS_NEAR) & ~upper
    for k in range(max_steps):
        yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        if not np.all(np.isfinite(yp)):
            return None
        step = yp - y
        if float(np.abs(step).max(initial=0.0)) <= 1e-12 * max(
            1.0, float(np.abs(y).max(initial=0.0))
        ):
            zn = signed_multipliers(H, g, C, upper, lower, y)
            cert = certify(H, g, C, lo, hi, y, zn, k)
            if cert.passed:
                return CertifiedPoint(y, zn, upper.copy(), lower.copy(), cert)
            wrong = np.where(upper, -zp, 0.0) + np.where(lower, zp, 0.0)
            j = int(np.argmax(wrong)) if m else 0
            scale = max(1.0, float(np.abs(zp).max(initial=0.0)))
            if m and wrong[j] > DUAL_TOL * scale:
                upper[j] = lower[j] = False
                continue
            # stationarity fails on a consistent set: a zero-curvature descent direction
            step = -(H @ y + g + C.T @ zp)
            if float(np.abs(H @ step).max(initial=0.0)) > 1e-9 * float(
                np.abs(step).max(initial=1.0)
            ):
                return None
            reach = np.inf
        else:
            reach = 1.0
        cs = C @ step
        cy = C @ y
        free = ~(upper | lower)
        t_hi = np.where(free & (cs > 1e-14), (hi - cy) / np.where(cs > 1e-14, cs, 1.0), np.inf)
        t_lo = np.where(free & (cs < -1e-14), (lo - cy) / np.where(cs < -1e-14, cs, 1.0), np.inf)
        t = np.maximum(np.minimum(t_hi, t_lo), 0.0)
        i = int(np.argmin(t)) if m else 0
        alpha = min(reach, float(t[i])) if m else reach
        if not np.isfinite(alpha):
            return None  # unbounded along the step: the stage is not bounded below
        y = y + alpha * step
        if m and float(t[i]) <= reach:
            if t_hi[i] <= t_lo[i]:
                upper[i] = True
            else:
                lower[i] = True
    return None


def _violation(cx: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    if cx.size == 0:
        return 0.0
    return float(max(0.0, float(np.max(lo - cx)), float(np.max(cx - hi))))


def _inf_norm(a: np.ndarray) -> float:
    return float(np.abs(a).max(initial=0.0))
