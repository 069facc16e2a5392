"""Degenerate vertices of a stage: more rows meet at the point than the stage has directions.

There the active-set corrections of :mod:`wbc.solvers.qp.active_set` can fail for a reason
that has nothing to do with the stage: the held rows are (nearly) dependent, a singular value
of the held block sits near the rank threshold of the equality-constrained solve, and 1e-15 of
round-off decides whether the solve moves the point by 1e-9 or by 1e2 along that sliver. The
corrections then cycle or stop, depending on the last digits of the backend's point.

:func:`resolve_degenerate_vertex` removes that dependence. It holds only *well-conditioned*
subsets of the rows near their bound (smallest singular value above ``WELL_CONDITIONED`` of the
largest, far from any rank threshold), tries them in a fixed order (fewer rows first, then
lexicographically by row index: the smallest-index rule) and takes the first whose point is
certified with a margin (every residual under ``MARGIN`` of its tolerance); when none has that
margin, the first certified one in the same order. Every decision thus sits far from a
threshold: which rows are near (margins of 1e-9 against ``NEAR``), which subsets are
well-conditioned (1e-1 against 1e-11 on such vertices), which points certify (a margin of 10).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from wbc.solvers.qp.certificate import (
    COMPLEMENTARITY_TOL,
    DUAL_TOL,
    GAP_TOL,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    KKTCertificate,
    certify,
)
from wbc.solvers.qp.equality import CertifiedPoint, signed_multipliers, solve_on_active_set

#: Rows within this distance of a bound (unit-norm rows) are candidates for the held set.
NEAR = 1e-6

#: A held subset is used only when its smallest singular value is above this fraction of its
#: largest: the solve on it then does not depend on a rank decision.
WELL_CONDITIONED = 1e-6

#: More candidate rows than this and the enumeration is not tried (it grows as 2^rows).
MAX_ROWS = 10

#: At most this many subsets are solved (the first ones of the order), whatever the rows.
MAX_SUBSETS = 128

#: A certificate "with a margin": every residual under this fraction of its tolerance.
MARGIN = 0.1


def with_margin(cert: KKTCertificate, margin: float = MARGIN) -> bool:
    """Whether every residual of ``cert`` is under ``margin`` of its tolerance."""
    return (
        cert.primal <= margin * PRIMAL_TOL
        and cert.stationarity <= margin * STATIONARITY_TOL
        and cert.dual <= margin * DUAL_TOL
        and cert.complementarity <= margin * COMPLEMENTARITY_TOL
        and cert.gap <= margin * GAP_TOL
    )


def near_rows(
    C: np.ndarray, lo: np.ndarray, hi: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the rows within :data:`NEAR` of a bound at y (ascending), and whether each is
    at its upper bound (the nearer one)."""
    cy = C @ y
    m_lo, m_hi = cy - lo, hi - cy
    near = np.flatnonzero(np.minimum(m_lo, m_hi) <= NEAR)
    return near, m_hi[near] <= m_lo[near]


def _rank(Cs: np.ndarray) -> int:
    """Rank of Cs, counting singular values above :data:`WELL_CONDITIONED` of the largest."""
    if Cs.shape[0] == 0:
        return 0
    sv = np.linalg.svd(Cs, compute_uv=False)
    return int(np.count_nonzero(sv > WELL_CONDITIONED * sv[0]))


def _well_conditioned(Cs: np.ndarray) -> bool:
    return _rank(Cs) == Cs.shape[0]


def resolve_degenerate_vertex(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """The certified point of a well-conditioned subset of the rows near their bound at y.

    Args:
        H, g, C, lo, hi: The stage (:mod:`wbc.solvers.qp.certificate`).
        y: A feasible point at (or near) the vertex (n,).
        deadline: ``time.perf_counter()`` value after which no further subset is tried.

    Subsets larger than the rank of the candidate rows are never well-conditioned and are not
    formed; at most :data:`MAX_SUBSETS` subsets are solved.

    Returns:
        A :class:`wbc.solvers.qp.equality.CertifiedPoint`, or None (no candidate rows, too
        many of them, independent ones (not a degenerate vertex), or no subset certifies).
    """
    n, m = y.shape[0], C.shape[0]
    near, at_hi = near_rows(C, lo, hi, y)
    if n == 0 or near.size == 0 or near.size > MAX_ROWS:
        return None  # no vertex, or too many rows
    rank = _rank(C[near])
    if rank == near.size:
        return None  # independent rows: not a degenerate vertex
    first = None
    tried = 0
    for size in range(1, min(rank, n) + 1):
        for pick in itertools.combinations(range(near.size), size):
            idx = near[list(pick)]
            if not _well_conditioned(C[idx]):
                continue
            if tried >= MAX_SUBSETS or (tried and time.perf_counter() > deadline):
                return first
            tried += 1
            upper = np.zeros(m, dtype=bool)
            lower = np.zeros(m, dtype=bool)
            upper[idx] = at_hi[list(pick)]
            lower[idx] = ~at_hi[list(pick)]
            yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
            cy = C @ yp
            if (
                not np.all(np.isfinite(yp))
                or (cy < lo - PRIMAL_TOL).any()
                or (cy > hi + PRIMAL_TOL).any()
            ):
                continue  # infeasible: not the vertex's point (checked before the certificate)
            cert = certify(H, g, C, lo, hi, yp, zp, tried)
            if not cert.passed:
                zn = signed_multipliers(H, g, C, upper, lower, yp)
                cert_n = certify(H, g, C, lo, hi, yp, zn, tried)
                if cert_n.passed:
                    cert, zp = cert_n, zn
            if not cert.passed:
                continue
            point = CertifiedPoint(yp, zp, upper, lower, cert)
            if with_margin(cert):
                return point
            first = first or point
    return first
