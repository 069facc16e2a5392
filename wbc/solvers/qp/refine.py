"""From a certified stage point to the stage's exact optimum: the active set tightened until the
KKT conditions hold to round-off, not only to the certificate's tolerances.

The certificate of :mod:`wbc.solvers.qp.certificate` accepts a point whose active set is off by
a row whose multiplier has the wrong sign by less than its tolerance (1e-9 of the largest), or a
free row beyond its bound by less than 1e-8. Several such sets pass on one stage, and which one
the active-set corrections reach depends on the last digits of the backend's point, which a
vectorized backend does not reproduce from one process to the next (1e-9 within its own
accuracy). Their points differ by up to the tolerances. :func:`tighten` takes any of them to the
same point: the free row most beyond its bound by more than :data:`TIGHT` joins the set, else the
held row whose multiplier has the wrong sign by more than :data:`TIGHT` of the largest leaves it
(ties to the lowest row index), the stage solved exactly on each set, until no such row is left.
On a strictly convex stage that point is the unique optimum, to round-off; on a semi-definite
one it is a point of the optimal set, the later stages of the cascade decide the rest.
"""

from __future__ import annotations

import math
import time

import numpy as np

from wbc.solvers.linalg import least_squares
from wbc.solvers.qp.certificate import KKT_RCOND, certify, kkt_engine
from wbc.solvers.qp.compiled_corrections import tighten_kernel
from wbc.solvers.qp.equality import CertifiedPoint, signed_multipliers, solve_on_active_set

#: A free row beyond its bound by more than TIGHT × max(1, ‖C y‖∞), or a held row whose
#: multiplier has the wrong sign by more than TIGHT × max(‖z‖∞, ‖g‖∞), is an error of the active
#: set (the round-off of an exact solve on it is 1e-15 of those scales).
TIGHT = 1e-11

#: A point that costs more than ROUND_OFF × max(1, |cost|) above another is worse than it.
ROUND_OFF = 1e-12

#: At most this many set changes (then the certified point stays as it was).
MAX_CHANGES = 40


def _objective(H: np.ndarray, g: np.ndarray, y: np.ndarray) -> float:
    return float(0.5 * y @ (H @ y) + g @ y)


def _first_max(a: np.ndarray) -> int:
    """The lowest index whose value is the largest (exact ties only: the values compared are
    already known to exceed a threshold with a margin)."""
    return int(np.flatnonzero(a == a.max())[0])


def _wrong_sign(z, upper, lower, ranged) -> np.ndarray:
    """How far each held row's multiplier has the wrong sign (0 when right, and on rows whose
    bounds coincide, ``ranged`` False: either sign holds them)."""
    wrong = np.where(upper, -z, 0.0) + np.where(lower, z, 0.0)
    return np.where(ranged, wrong, 0.0)


def _change(C, lo, hi, y, z, upper, lower, g) -> bool:
    """One change of the set (in place) towards the exact optimum; False when none is due."""
    cy = C @ y
    free = ~(upper | lower)
    v_hi = np.where(free, cy - hi, -np.inf)
    v_lo = np.where(free, lo - cy, -np.inf)
    worst = np.maximum(v_hi, v_lo)
    tol_p = TIGHT * max(1.0, float(np.abs(cy).max(initial=0.0)))
    if worst.size and float(worst.max()) > tol_p:
        i = _first_max(worst)
        upper[i], lower[i] = bool(v_hi[i] >= v_lo[i]), bool(v_hi[i] < v_lo[i])
        return True
    wrong = _wrong_sign(z, upper, lower, hi - lo > tol_p)
    tol_d = TIGHT * max(float(np.abs(z).max(initial=0.0)), float(np.abs(g).max(initial=0.0)))
    if wrong.size and float(wrong.max()) > tol_d:
        j = _first_max(wrong)
        upper[j] = lower[j] = False
        return True
    return False


def _least_squares_multipliers(H, g, C, y, upper, lower) -> np.ndarray:
    """The least-squares multipliers of the held rows at y (m,), zero off them."""
    z = np.zeros(C.shape[0])
    act = upper | lower
    if act.any():
        z[act] = least_squares(C[act].T, -(H @ y + g), KKT_RCOND)
    return z


def _multipliers(H, g, C, lo, hi, y, z, upper, lower) -> np.ndarray:
    """The least-squares multipliers, or the sign-constrained ones (NNLS) when those have the
    wrong sign (a degenerate vertex: the multipliers are not unique) and NNLS fits as well."""
    wrong = _wrong_sign(z, upper, lower, hi - lo > 0.0)
    tol_d = TIGHT * max(float(np.abs(z).max(initial=0.0)), float(np.abs(g).max(initial=0.0)))
    if not wrong.size or float(wrong.max()) <= tol_d:
        return z
    zn = signed_multipliers(H, g, C, upper, lower, y)
    stat = float(np.abs(H @ y + g + C.T @ zn).max(initial=0.0))
    scale = max(float(np.abs(g).max(initial=0.0)), float(np.abs(H @ y).max(initial=0.0)), 1e-12)
    return zn if stat <= TIGHT * scale else z


def tighten(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    point: CertifiedPoint,
    deadline: float = math.inf,
) -> CertifiedPoint:
    """The stage's exact optimum reached from a certified point (module docstring).

    Args:
        H, g, C, lo, hi: The stage (:mod:`wbc.solvers.qp.certificate`).
        point: A certified point of the stage, exact on its active set.
        deadline: ``time.perf_counter()`` value after which no further change starts.

    Returns:
        The tightened point with its certificate, or ``point`` itself (unchanged, to the bit)
        when no change was due, or when the tightened point does not certify, cycles, or costs
        more (beyond :data:`ROUND_OFF`).
    """
    if kkt_engine() == "kernel":  # the compiled twin of tighten_reference
        return tighten_kernel(H, g, C, lo, hi, point, deadline)
    return tighten_reference(H, g, C, lo, hi, point, deadline)


def tighten_reference(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    point: CertifiedPoint,
    deadline: float = math.inf,
) -> CertifiedPoint:
    """:func:`tighten` in numpy (its solves and certificate by :func:`kkt_engine`): the
    reference of the compiled one."""
    upper, lower = point.upper.copy(), point.lower.copy()
    # the given multipliers may be sign-constrained ones (NNLS) that hide a held row pulling
    # the point to its bound: the least-squares ones at the same point show it
    y = point.y
    z = _multipliers(
        H, g, C, lo, hi, y, _least_squares_multipliers(H, g, C, y, upper, lower), upper, lower
    )
    seen = {np.packbits(np.concatenate([upper, lower])).tobytes()}
    for _ in range(MAX_CHANGES):
        if not _change(C, lo, hi, y, z, upper, lower, g):
            break
        key = np.packbits(np.concatenate([upper, lower])).tobytes()
        if key in seen or time.perf_counter() > deadline:
            return point  # cycling (or out of time): keep the certified point
        seen.add(key)
        y, z = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        if not np.all(np.isfinite(y)):
            return point
        z = _multipliers(H, g, C, lo, hi, y, z, upper, lower)
    else:
        return point
    if y is point.y:
        return point
    f0, f1 = _objective(H, g, point.y), _objective(H, g, y)
    if f1 > f0 + ROUND_OFF * max(1.0, abs(f0)):
        return point
    return _with(H, g, C, lo, hi, point, y, z, upper, lower)


def _with(H, g, C, lo, hi, point, y, z, upper, lower) -> CertifiedPoint:
    """(y, z) on the set (upper, lower) as a certified point, or ``point`` when it fails."""
    k = point.certificate.corrections
    cert = certify(H, g, C, lo, hi, y, z, k)
    if not cert.passed:
        return point
    return CertifiedPoint(y, z, upper, lower, cert)
