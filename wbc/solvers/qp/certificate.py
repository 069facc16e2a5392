"""KKT certificate of one cascade stage, and the active-set correction that earns it.

Every stage of the cascade is the convex QP

    minimize ½ yᵀ H y + gᵀ y   subject to   l ≤ C y ≤ u        (H ⪰ 0, unit-norm rows of C).

A point y with multipliers z (z_i > 0 pushes row i down from its upper bound, z_i < 0 up from
its lower bound) is optimal exactly when the four KKT conditions hold:

* primal feasibility: l ≤ C y ≤ u;
* stationarity: H y + g + Cᵀ z = 0;
* dual feasibility: z_i ≥ 0 on rows at their upper bound, z_i ≤ 0 at their lower bound;
* complementarity: z_i = 0 on rows strictly inside their bounds.

:func:`certify` measures each one from the stage's own data (relative to the data's scale),
plus the objective decrease still available on the active face (which stationarity alone misses
on a semi-definite stage), and :class:`KKTCertificate` passes only when all five are below their
tolerance. A backend's answer is an *approximation* of that point;
:func:`wbc.solvers.qp.active_set.correct_active_set` turns it into the exact one. A stage is
``solved`` only with a passing certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError
from wbc.solvers.linalg import null_space

try:
    from wbc import _kernel
except ImportError:  # a source tree used without building the kernel: the numpy reference
    _kernel = None  # type: ignore[assignment]

#: Engines of the stage's KKT solve on an active set and of its certificate: the compiled
#: kernel (``wbc._kernel``, default) or the numpy reference (same results to round-off).
KKT_ENGINES = ("kernel", "python")
_ENGINE = ["kernel" if _kernel is not None else "python"]

#: Row violation tolerated by the certificate (unit-norm rows, so in the rows' own units).
PRIMAL_TOL = 1e-8

#: Stationarity tolerance, relative to max(‖g‖∞, ‖H y‖∞, ‖Cᵀ z‖∞, 1e-12).
STATIONARITY_TOL = 1e-8

#: Largest multiplier of the wrong sign, relative to max(‖z‖∞, ‖g‖∞).
DUAL_TOL = 1e-9

#: Largest |z_i| × margin_i, relative to max(‖z‖∞, ‖g‖∞): margins in unit-norm row units, so
#: this is the row tolerance (PRIMAL_TOL) on the rows that carry the largest multiplier.
COMPLEMENTARITY_TOL = 1e-8

#: Largest objective decrease left on the active face, relative to the stage's cost scale
#: (max(1, |objective|, ½ ‖g‖² / λ_max(H)), :func:`face_gap`).
GAP_TOL = 1e-10

#: Curvature under which a direction of the active face counts as flat, relative to the largest
#: eigenvalue of the stage's Hessian (a few thousand ε: the round-off of Nᵀ H N).
FLAT_RCOND = 1e-12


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
            the stage's cost scale); a direction of curvature under ``FLAT_RCOND`` of the
            stage Hessian's largest is charged as if its curvature were that
            (:func:`face_gap`). The stationarity residual alone cannot see that on a
            semi-definite stage: a residual of 1e-9 along a curvature of 1e-18 is worth a
            decrease of order 1.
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


def kkt_engine() -> str:
    """The engine of :func:`certify` and of the active-set solves (:data:`KKT_ENGINES`)."""
    return _ENGINE[0]


def set_kkt_engine(name: str) -> str:
    """Choose the engine of :func:`certify` and of the active-set solves; returns the old one.

    Raises:
        InvalidParameterError: Not one of :data:`KKT_ENGINES`, or ``"kernel"`` when the
            compiled kernel is not built.
    """
    if name not in KKT_ENGINES:
        raise InvalidParameterError(f"KKT engine must be one of {KKT_ENGINES}, got {name!r}")
    if name == "kernel" and _kernel is None:
        raise InvalidParameterError("the KKT engine 'kernel' needs the compiled wbc._kernel")
    old, _ENGINE[0] = _ENGINE[0], name
    return old


def kkt_point_kernel(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    y: np.ndarray,
    rcond: float = KKT_RCOND,
) -> tuple[np.ndarray, np.ndarray]:
    """The compiled twin of :func:`wbc.solvers.qp.equality.solve_on_active_set`: the exact
    KKT point with the rows ``upper``/``lower`` (boolean masks, m) held at their bounds, nearest
    y, and its multipliers (m,), zero off the held rows; ``rcond`` is the relative rank
    threshold of the held rows.

    Raises:
        ShapeError: An argument of the wrong shape.
        NonFiniteError: NaN or ±inf in H, g, C or y, NaN in a bound.
    """
    side = np.asarray(upper, dtype=np.int8) - (np.asarray(lower, dtype=bool) & ~upper)
    return _kernel.qp_kkt_point(H, g, C, lo, hi, side.astype(np.int8, copy=False), y, rcond)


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
    """The KKT residuals of (y, z) for the stage (H, g, C, lo, hi) (module docstring), by the
    engine :func:`kkt_engine` (the compiled kernel, or :func:`certify_reference`).

    Raises:
        ShapeError: (kernel) An argument of the wrong shape.
        NonFiniteError: (kernel) NaN or ±inf in H, g or C, NaN in a bound.
    """
    if _ENGINE[0] != "kernel":
        return certify_reference(H, g, C, lo, hi, y, z, corrections)
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
        inf = float("inf")
        return KKTCertificate(inf, inf, inf, inf, corrections, 0)
    primal, stat, dual, comp, active, gap = _kernel.qp_certificate(H, g, C, lo, hi, y, z)
    return KKTCertificate(primal, stat, dual, comp, corrections, active, gap)


def certify_reference(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    corrections: int = 0,
) -> KKTCertificate:
    """The KKT residuals of (y, z) for the stage (H, g, C, lo, hi) (module docstring): the
    numpy reference of the compiled certificate.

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
    decrease along a flat one where v_iᵀ r ≠ 0.

    Flat is relative to the stage, not to the face: λ_i ≤ ``FLAT_RCOND`` λ_max(H). P is computed
    from H with an absolute round-off of a few ε λ_max(H); on a face that the held rows leave
    flat, P is all round-off (1e-17 of H) and a threshold relative to P's own largest eigenvalue
    would take that round-off for curvature. A flat direction is charged as if its curvature
    were ``FLAT_RCOND`` λ_max(H). Every stage of the cascade is a least-squares one (H = AᵀA,
    g = Aᵀc), so g has no component along null(H) but round-off, which an exact "zero gradient
    on flat directions" test rejects for ever, while a residual of 1e-9 along a curvature of
    1e-18 still fails.

    Returned relative to the stage's cost scale, max(1, |½ yᵀ H y + gᵀ y|, ½ ‖g‖² / λ_max(H)):
    the last term is a lower bound of the stage's cost at y = 0 (½ ‖c‖² ≥ ½ ‖Aᵀc‖² / ‖A‖²), the
    cost that the objective ½ yᵀ H y + gᵀ y measures from. A flat direction then passes
    ``GAP_TOL`` with a gradient under ~1e-11 of ‖g‖, 1e3 times tighter than the stationarity
    test (1e-8 of the gradient's scale) on every direction.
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
    top_h = float(np.linalg.eigvalsh(0.5 * (H + H.T)).max(initial=0.0))
    top = max(top_h, 1e-300)
    flat = lam <= FLAT_RCOND * top
    # (a stage without curvature, H = 0, has no cost scale from g: the objective's own)
    start = 0.5 * float(g @ g) / top_h if top_h > 0.0 else 0.0
    cost = max(1.0, abs(float(0.5 * y @ (H @ y) + g @ y)), start)
    # a flat direction is charged the curvature of the flattest curved one it could be
    curv = np.where(flat, FLAT_RCOND * top, lam)
    return float(0.5 * np.sum(r**2 / curv)) / cost


def _inf_norm(a: np.ndarray) -> float:
    return float(np.abs(a).max(initial=0.0))
