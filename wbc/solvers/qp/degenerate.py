"""Degenerate vertices of a stage: more rows meet at the point than the stage has directions.

There the active-set corrections of :mod:`wbc.solvers.qp.active_set` can fail for a reason
that has nothing to do with the stage: the held rows are (nearly) dependent, a singular value
of the held block sits near the rank threshold of the equality-constrained solve, and 1e-15 of
round-off decides whether the solve moves the point by 1e-9 or by 1e2 along that sliver. The
corrections then cycle or stop, depending on the last digits of the backend's point.

:func:`resolve_degenerate_vertex` removes that dependence. It first holds every row near its
bound on the *well-conditioned* span of those rows (singular values above ``WELL_CONDITIONED``
of the largest, far from any rank threshold), then well-conditioned subsets of them in a fixed
order (fewer rows first, then lexicographically by row index: the smallest-index rule), and
takes the first whose point is certified with a margin (every residual under ``MARGIN`` of its
tolerance); when none has that margin, the first certified one in the same order. Every
decision thus sits far from a threshold: which rows are near (margins of 1e-9 against
``NEAR``), which sets are well-conditioned (1e-1 against 1e-11 on such vertices), which points
certify (a margin of 10).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator

import numpy as np

from wbc.solvers.qp.certificate import (
    COMPLEMENTARITY_TOL,
    DUAL_TOL,
    GAP_TOL,
    KKT_RCOND,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    KKTCertificate,
    _kernel,
    certify,
    kkt_engine,
)
from wbc.solvers.qp.compiled_corrections import _point, _remaining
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


def _candidates(C: np.ndarray, near: np.ndarray, rank: int, n: int) -> Iterator[np.ndarray]:
    """The held sets tried, in order: every near row (held on its well-conditioned span), then
    the well-conditioned subsets, fewer rows first, then by smallest indices."""
    yield near
    for size in range(1, min(rank, n) + 1):
        for pick in itertools.combinations(range(near.size), size):
            idx = near[list(pick)]
            if _well_conditioned(C[idx]):
                yield idx


def _try(H, g, C, lo, hi, y, held, at_hi, rcond: float, k: int) -> CertifiedPoint | None:
    """The certified point with the rows ``held`` (``at_hi``: at their upper bound) held, or
    None. Infeasible points are rejected before the certificate (the cheap test)."""
    m = C.shape[0]
    upper = np.zeros(m, dtype=bool)
    lower = np.zeros(m, dtype=bool)
    upper[held], lower[held] = at_hi, ~at_hi
    yp, zp = solve_on_active_set(H, g, C, lo, hi, upper, lower, y, rcond)
    cy = C @ yp
    if not np.all(np.isfinite(yp)) or (cy < lo - PRIMAL_TOL).any() or (cy > hi + PRIMAL_TOL).any():
        return None
    cert = certify(H, g, C, lo, hi, yp, zp, k)
    if not cert.passed:
        zp = signed_multipliers(H, g, C, upper, lower, yp)
        cert = certify(H, g, C, lo, hi, yp, zp, k)
    return CertifiedPoint(yp, zp, upper, lower, cert) if cert.passed else None


def resolve_degenerate_vertex(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """The certified point of the rows near their bound at y, held on a well-conditioned span.

    First every near row is held, with the rank of the held block decided at
    :data:`WELL_CONDITIONED` (so the sliver of a nearly dependent block is not held); then each
    well-conditioned subset of them, in the order of the module docstring. Subsets larger than
    the rank of the near rows are never well-conditioned and are not formed; at most
    :data:`MAX_SUBSETS` sets are solved.

    Args:
        H, g, C, lo, hi: The stage (:mod:`wbc.solvers.qp.certificate`).
        y: A feasible point at (or near) the vertex (n,).
        deadline: ``time.perf_counter()`` value after which no further set is tried.

    With the compiled engine (:func:`wbc.solvers.qp.certificate.kkt_engine`) the whole
    resolution is one call of the kernel (``wbc._kernel.qp_resolve_degenerate_vertex``, the
    same candidate rows, order and acceptance); :func:`resolve_degenerate_vertex_reference` is
    the numpy reference.

    Returns:
        A :class:`wbc.solvers.qp.equality.CertifiedPoint`, or None (no candidate rows, too
        many of them, independent ones (not a degenerate vertex), or no set certifies).

    Raises:
        ShapeError: (kernel) An argument of the wrong shape.
        NonFiniteError: (kernel) NaN or ±inf in H, g, C or y, NaN in a bound.
    """
    if kkt_engine() == "kernel":
        out = _kernel.qp_resolve_degenerate_vertex(H, g, C, lo, hi, y, _remaining(deadline))
        return None if out is None else _point(out)
    return resolve_degenerate_vertex_reference(H, g, C, lo, hi, y, deadline)


def resolve_degenerate_vertex_reference(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """:func:`resolve_degenerate_vertex` in numpy (its solves and certificates by
    :func:`wbc.solvers.qp.certificate.kkt_engine`): the reference of the compiled one."""
    n = y.shape[0]
    near, at_hi = near_rows(C, lo, hi, y)
    if n == 0 or near.size == 0 or near.size > MAX_ROWS:
        return None  # no vertex, or too many rows
    rank = _rank(C[near])
    if rank == near.size:
        return None  # independent rows: not a degenerate vertex
    side = dict(zip(near.tolist(), at_hi.tolist(), strict=True))
    first = None
    for k, held in enumerate(_candidates(C, near, rank, n)):
        if k >= MAX_SUBSETS or (k and time.perf_counter() > deadline):
            break
        rcond = WELL_CONDITIONED if k == 0 else KKT_RCOND
        sides = np.array([side[i] for i in held.tolist()], dtype=bool)
        point = _try(H, g, C, lo, hi, y, held, sides, rcond, k + 1)
        if point is not None and with_margin(point.certificate):
            return point
        first = first or point
    return first
