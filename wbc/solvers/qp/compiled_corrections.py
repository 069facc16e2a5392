"""The compiled active-set corrections of a stage and their tightening (``wbc._kernel``).

Twins of the guessed-set corrections of :func:`wbc.solvers.qp.active_set.correct_active_set`
and of :func:`wbc.solvers.qp.refine.tighten`: the same guess margins, tie rules, cycle test,
sign-constrained (NNLS) multipliers and tightening steps, on the compiled KKT point and
certificate, in one call per stage. They run when :func:`wbc.solvers.qp.certificate.kkt_engine`
is ``"kernel"``; the numpy code stays the reference.
"""

from __future__ import annotations

import math
import time

import numpy as np

from wbc.solvers.qp.certificate import KKTCertificate, _kernel
from wbc.solvers.qp.equality import CertifiedPoint


def _remaining(deadline: float) -> float:
    """Seconds left until a ``time.perf_counter()`` deadline (inf for none): the kernel counts
    them down on its own monotonic clock from the call."""
    return math.inf if deadline == math.inf else deadline - time.perf_counter()


def _point(out: tuple) -> CertifiedPoint:
    y, z, side, (primal, stat, dual, comp, active, gap), corrections = out
    cert = KKTCertificate(primal, stat, dual, comp, corrections, active, gap)
    return CertifiedPoint(y, z, side > 0, side < 0, cert)


def corrections_and_feasible(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
    max_corrections: int,
    deadline: float,
    tighten: bool,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[CertifiedPoint | None, np.ndarray | None]:
    """The guessed-set corrections from (y, z) in one compiled call, then (``tighten``) the
    tightening of the certified point; when no guessed set certifies, the feasible point of
    least objective the corrections solved (primal residual within the certificate's
    tolerance), or None when none was: where the start is not feasible, the fallbacks start
    from it.

    Args:
        H, g, C, lo, hi: The stage (:mod:`wbc.solvers.qp.certificate`).
        y: The start point (n,), finite.
        z: Multipliers (m,) of the guess, or None (ignored when of another shape).
        max_corrections: Bound on the set changes.
        deadline: ``time.perf_counter()`` value after which no further correction starts.
        tighten: Whether :func:`wbc.solvers.qp.refine.tighten` follows in the same call.
        start: (upper, lower) boolean masks of a set (the previous tick's active set), or
            None: with one, y is the start of that set's KKT point and the corrections run
            from that point and its multipliers, in the same call.

    Returns:
        (the certified point or None, the feasible point (n,) or None).

    Raises:
        ShapeError: An argument of the wrong shape.
        NonFiniteError: NaN or ±inf in H, g, C or y, NaN in a bound.
        InvalidParameterError: A negative ``max_corrections`` or a NaN deadline.
    """
    zz = z if (z is not None and z.shape == lo.shape) else None
    side = None if start is None else start[0].astype(np.int8) - (start[1] & ~start[0])
    out, feasible = _kernel.qp_correct_active_set(
        H, g, C, lo, hi, y, zz, max_corrections, _remaining(deadline), tighten, side, True
    )
    return (None if out is None else _point(out)), feasible


def certified_kernel(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None,
    max_corrections: int,
    deadline: float,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    fallbacks: bool = True,
) -> CertifiedPoint | None:
    """The compiled twin of :func:`wbc.solvers.qp.active_set.certified_optimum_reference` (same
    arguments and result) in one call of ``wbc._kernel.qp_certified_optimum``: the guessed-set
    corrections, their fallbacks (with ``fallbacks``), the tightening and the flat-face
    descent.

    Raises:
        ShapeError: An argument of the wrong shape.
        NonFiniteError: NaN or ±inf in H, g, C or y, NaN in a bound.
        InvalidParameterError: A negative ``max_corrections`` or a NaN deadline.
    """
    zz = z if (z is not None and z.shape == lo.shape) else None
    side = None if start is None else start[0].astype(np.int8) - (start[1] & ~start[0])
    out = _kernel.qp_certified_optimum(
        H, g, C, lo, hi, y, zz, max_corrections, _remaining(deadline), side, fallbacks
    )
    return None if out is None else _point(out)


def tighten_kernel(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    point: CertifiedPoint,
    deadline: float,
) -> CertifiedPoint:
    """The compiled twin of :func:`wbc.solvers.qp.refine.tighten` (same arguments and result:
    ``point`` itself when no change is due or the tightened point is not accepted)."""
    side = point.upper.astype(np.int8) - (point.lower & ~point.upper).astype(np.int8)
    out = _kernel.qp_tighten(
        H,
        g,
        C,
        lo,
        hi,
        point.y,
        point.z,
        side,
        point.certificate.corrections,
        _remaining(deadline),
    )
    return point if out is None else _point(out)


def primal_kernel(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    y: np.ndarray,
    max_steps: int,
    deadline: float = math.inf,
) -> CertifiedPoint | None:
    """The compiled twin of :func:`wbc.solvers.qp.active_set.primal_active_set` (same arguments
    and result), in one call of ``wbc._kernel.qp_primal_active_set``.

    Raises:
        ShapeError: An argument of the wrong shape.
        NonFiniteError: NaN or ±inf in H, g, C or y, NaN in a bound.
        InvalidParameterError: ``max_steps`` below 0.
    """
    out = _kernel.qp_primal_active_set(H, g, C, lo, hi, y, max_steps, _remaining(deadline))
    return None if out is None else _point(out)
